//! `selfplan plan`, `verify`, `inventory` and `filters` run as a user runs them.

use selfplan_e2e::{Run, binary, run, scenario, scratch};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(240);

/// A short walk on a small budget: 3 in forward.
fn short_walk(s: String) -> String {
    s.replace("goal_x = 0.6096            # 24 in", "goal_x = 0.0762")
        .replace("max_generations = 2000", "max_generations = 400")
        .replace("count = 4", "count = 2")
}

/// `selfplan SUBCOMMAND SCENARIO ARGS...` in `dir`, bounded by `LIMIT`.
fn selfplan(dir: &std::path::Path, subcommand: &str, sc: &std::path::Path, args: &[&str]) -> Run {
    let mut all = vec![subcommand, sc.to_str().unwrap_or_default()];
    all.extend_from_slice(args);
    run(&binary("selfplan"), &all, dir, LIMIT)
}

fn json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("plan file")).expect("JSON")
}

#[test]
fn plan_reaches_a_short_goal_and_writes_a_verified_plan() {
    let dir = scratch("plan-ok");
    let sc = scenario(&dir, short_walk);
    let out = dir.join("plan.json");
    let r = selfplan(
        &dir,
        "plan",
        &sc,
        &["--seed", "3", "--out", "plan.json", "--quiet"],
    );
    assert_eq!(r.code, Some(0), "{}\n{}", r.stdout, r.stderr);
    let v = json(&out);
    assert_eq!(v["reached"], true);
    assert_eq!(v["verified"], true);
    assert_eq!(v["finished"], true);
    assert_eq!(v["seed"], 3);
    assert_eq!(v["scenario"]["name"], "walk-24in");
    assert_eq!(v["scenario"]["sha256"].as_str().map(str::len), Some(64));
    assert_eq!(v["reduced_inventory"].as_array().map(Vec::len), Some(28));
    let plan = v["plan"].as_array().expect("plan");
    let executed = v["executed"].as_u64().expect("executed");
    assert!(executed >= 1 && executed as usize <= plan.len());
    for key in [
        "fitness",
        "energy",
        "evaluations",
        "wall_seconds",
        "generations",
    ] {
        assert!(v[key].is_number(), "{key}");
    }
    assert!(
        r.stdout.contains("script #"),
        "prints the plan as the paper's Table 2"
    );
    let check = selfplan(&dir, "verify", &sc, &["plan.json"]);
    assert_eq!(check.code, Some(0), "{}\n{}", check.stdout, check.stderr);
    assert!(check.stdout.contains("reached true"));
}

#[test]
fn plan_without_reaching_exits_1_and_still_writes_the_best() {
    let dir = scratch("plan-short");
    let sc = scenario(&dir, |s| {
        short_walk(s).replace("max_generations = 400", "max_generations = 2")
    });
    let r = selfplan(&dir, "plan", &sc, &["--out", "p.json", "--quiet"]);
    assert_eq!(r.code, Some(1), "{}\n{}", r.stdout, r.stderr);
    let v = json(&dir.join("p.json"));
    assert_eq!(v["reached"], false);
    assert_eq!(v["stop_reason"], "generations");
    let check = selfplan(&dir, "verify", &sc, &["p.json"]);
    assert_eq!(check.code, Some(1));
}

#[test]
fn the_same_seed_gives_the_same_plan() {
    let dir = scratch("determinism");
    let sc = scenario(&dir, |s| {
        short_walk(s).replace("max_generations = 400", "max_generations = 30")
    });
    let mut plans = Vec::new();
    for (name, threads) in [("a.json", "1"), ("b.json", "2")] {
        let r = selfplan(
            &dir,
            "plan",
            &sc,
            &[
                "--seed",
                "9",
                "--out",
                name,
                "--threads",
                threads,
                "--quiet",
            ],
        );
        assert!(matches!(r.code, Some(0 | 1)), "{}", r.stderr);
        let v = json(&dir.join(name));
        plans.push((v["plan"].clone(), v["fitness"].as_f64().map(f64::to_bits)));
    }
    assert_eq!(plans[0], plans[1]);
}

#[test]
fn inventory_and_filters_report_the_paper() {
    let dir = scratch("listings");
    let bin = binary("selfplan");
    let inv = run(&bin, &["inventory"], &dir, LIMIT);
    assert_eq!(inv.code, Some(0));
    assert!(inv.stdout.contains("66 modules"));
    for id in ["001", "016", "610", "051", "923"] {
        assert!(inv.stdout.lines().any(|l| l.starts_with(id)), "{id}");
    }
    let sc = selfplan_e2e::root().join("scenarios/step-5in.toml");
    let f = run(
        &bin,
        &["filters", sc.to_str().unwrap_or_default()],
        &dir,
        LIMIT,
    );
    assert_eq!(f.code, Some(0), "{}", f.stderr);
    assert!(f.stdout.contains("reduced inventory (28 modules)"));
    for id in [
        "901", "902", "910", "911", "912", "922", "923", "051", "052", "055", "056", "501", "610",
    ] {
        assert!(
            f.stdout.lines().any(|l| l.starts_with(id)),
            "{id} listed as removed"
        );
    }
}

#[test]
fn sigint_writes_the_best_plan_so_far_marked_unfinished() {
    let dir = scratch("sigint");
    let sc = selfplan_e2e::root().join("scenarios/stairs-4x4in.toml");
    let bin = binary("selfplan");
    let mut child = std::process::Command::new(&bin)
        .args([
            "plan",
            sc.to_str().unwrap_or_default(),
            "--out",
            "p.json",
            "--quiet",
        ])
        .current_dir(&dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    std::thread::sleep(Duration::from_millis(1500));
    let pid = child.id().to_string();
    let sent = std::process::Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .expect("kill");
    assert!(sent.success());
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no exit within 60 s of SIGINT"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(status.code(), Some(1));
    let v = json(&dir.join("p.json"));
    assert_eq!(v["finished"], false);
    assert_eq!(v["stop_reason"], "interrupted");
    assert!(v["plan"].as_array().is_some_and(|p| !p.is_empty()));
}

#[test]
fn incremental_evaluation_gives_the_plan_of_full_simulation_on_processes() {
    let dir = scratch("incremental");
    // A walk of 60 generations that does not stop at the goal: long plans, many children.
    let sc = scenario(&dir, |s| {
        s.replace("max_generations = 2000", "max_generations = 60")
            .replace("stop_on_goal = true", "stop_on_goal = false")
            .replace("count = 4", "count = 2")
    });
    let mut got = Vec::new();
    for (name, extra) in [
        ("inc.json", &[][..]),
        ("full.json", &["--full-simulation"][..]),
        ("checked.json", &["--check-incremental"][..]),
    ] {
        let mut args = vec!["--seed", "5", "--workers", "2", "--out", name, "--quiet"];
        args.extend_from_slice(extra);
        let r = selfplan(&dir, "plan", &sc, &args);
        assert!(
            matches!(r.code, Some(0 | 1)),
            "{name}: {:?}\n{}",
            r.code,
            r.stderr
        );
        assert!(!r.stderr.contains("mismatch"), "{name}: {}", r.stderr);
        assert!(
            r.stdout.contains("timing: first generation at"),
            "{}",
            r.stdout
        );
        got.push(json(&dir.join(name)));
    }
    let same = [
        "plan",
        "fitness",
        "evaluations",
        "simulations",
        "modules_simulated",
    ];
    for key in same {
        assert_eq!(got[0][key], got[1][key], "{key}");
        assert_eq!(got[0][key], got[2][key], "{key}");
    }
    let (inc, full) = (&got[0]["incremental"], &got[1]["incremental"]);
    assert_eq!(inc["enabled"], true);
    assert_eq!(full["enabled"], false);
    assert_eq!(full["plans_resumed"], 0);
    let applied = |v: &serde_json::Value| v["modules_applied"].as_u64().expect("applied");
    assert!(inc["plans_resumed"].as_u64() > Some(0), "{inc}");
    assert!(applied(inc) < applied(full), "{inc} against {full}");
    // Without a store every module of every plan is applied.
    assert_eq!(
        Some(applied(full)),
        got[1]["modules_simulated"].as_u64(),
        "{full}"
    );
    let bound = inc["store_bound"].as_u64().expect("bound");
    assert!(inc["store_bytes_max"].as_u64() <= Some(bound), "{inc}");
}

#[test]
fn progress_events_run_from_start_to_end_and_match_the_plan_file() {
    let dir = scratch("progress");
    let sc = scenario(&dir, |s| {
        s.replace("goal_x = 0.6096            # 24 in", "goal_x = 0.2032")
            .replace("count = 4", "count = 2")
    });
    for extra in [&[][..], &["--in-process"][..]] {
        let mut args = vec![
            "--seed",
            "1",
            "--out",
            "plan.json",
            "--progress",
            "events.jsonl",
        ];
        args.extend_from_slice(extra);
        // stderr is a pipe here, not a terminal: no escape codes on it.
        let r = selfplan(&dir, "plan", &sc, &args);
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        assert!(
            !r.stderr.contains('\x1b'),
            "escape codes on a pipe: {:?}",
            r.stderr
        );
        let plan = json(&dir.join("plan.json"));
        let events: Vec<serde_json::Value> = std::fs::read_to_string(dir.join("events.jsonl"))
            .expect("events")
            .lines()
            .map(|l| serde_json::from_str(l).expect("a JSON line"))
            .collect();
        let kinds: Vec<&str> = events.iter().filter_map(|e| e["event"].as_str()).collect();
        assert_eq!(kinds.first(), Some(&"start"), "{extra:?}");
        assert_eq!(kinds.last(), Some(&"end"), "{extra:?}");
        assert_eq!(
            kinds
                .iter()
                .filter(|k| **k == "start" || **k == "end")
                .count(),
            2
        );
        assert!(kinds.contains(&"progress"), "{kinds:?}");
        let n: Vec<u64> = events
            .iter()
            .filter_map(|e| e["evaluations"].as_u64())
            .collect();
        assert_eq!(n.len(), events.len(), "every event has its evaluations");
        assert!(
            n.windows(2).all(|w| w[0] <= w[1]),
            "evaluations decrease: {n:?}"
        );
        let end = events.last().expect("end");
        for key in [
            "evaluations",
            "generations",
            "reached",
            "fitness",
            "executed",
        ] {
            assert_eq!(end[key], plan[key], "{extra:?}: {key}");
        }
        assert_eq!(events[0]["seed"], 1);
        assert_eq!(events[0]["islands"], 2);
        assert_eq!(events[0]["budget"], 320000);
    }
}

#[test]
fn mixed_strategies_give_the_same_plan_on_any_layout() {
    // Four islands of four strategies, stopped by generations (not the goal): processes with
    // one and two workers and the islands in process give the same plan, evaluations and
    // fitness, bit for bit.
    let dir = scratch("mixed-layouts");
    let sc = scenario(&dir, |s| {
        s.replace("max_generations = 2000", "max_generations = 25")
            .replace(
                "count = 4",
                "count = 4\nstrategies = [\"ga\", \"rmhc\", \"memetic\", \"gait\"]",
            )
    });
    let mut got = Vec::new();
    for (name, layout) in [
        ("a.json", &["--workers", "2"][..]),
        ("b.json", &["--workers", "1"][..]),
        ("c.json", &["--in-process"][..]),
    ] {
        let mut args = vec!["--seed", "5", "--out", name, "--quiet"];
        args.extend_from_slice(layout);
        let r = selfplan(&dir, "plan", &sc, &args);
        assert!(matches!(r.code, Some(0 | 1)), "{layout:?}: {}", r.stderr);
        let v = json(&dir.join(name));
        got.push((
            v["plan"].clone(),
            v["evaluations"].as_u64(),
            v["generations"].as_u64(),
            v["fitness"].as_f64().map(f64::to_bits),
        ));
    }
    assert_eq!(got[0].2, Some(25), "stopped by generations");
    assert_eq!(got[0], got[1], "one worker against two");
    assert_eq!(got[0], got[2], "in process against processes");
}
