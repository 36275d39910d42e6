//! `horizon`, `learn` and `show` run as a user runs them, on the island system: their files
//! exist and hold what they claim; a learned macro is usable by a scenario and by `verify`.

use selfplan_e2e::{binary, run, scenario, scratch, serial};
use std::path::Path;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(300);

/// The walk cut to 6 in on 2 islands: a few seconds a seed.
fn short_walk(s: String) -> String {
    s.replace("goal_x = 0.6096            # 24 in", "goal_x = 0.1524")
        .replace("count = 4", "count = 2")
}

fn selfplan(dir: &Path, args: &[&str]) -> selfplan_e2e::Run {
    let r = run(&binary("selfplan"), args, dir, LIMIT);
    assert_eq!(
        r.code,
        Some(0),
        "selfplan {args:?}:\n{}\n{}",
        r.stdout,
        r.stderr
    );
    r
}

fn is_picture(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    match path.extension().and_then(|e| e.to_str()) {
        Some("png") => assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display()),
        _ => assert!(
            String::from_utf8_lossy(&bytes).contains("<svg"),
            "{}",
            path.display()
        ),
    }
}

#[test]
fn horizon_writes_every_improvement_and_its_histogram() {
    let _s = serial();
    let dir = scratch("horizon");
    let sc = scenario(&dir, short_walk);
    let r = selfplan(
        &dir,
        &[
            "horizon",
            sc.to_str().expect("utf-8"),
            "--seeds",
            "2",
            "--out",
            "h",
            "--quiet",
        ],
    );
    assert!(r.stdout.contains("% under 5 modules"), "{}", r.stdout);
    let csv = std::fs::read_to_string(dir.join("h/horizon.csv")).expect("csv");
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("seed,island,generation,old_fitness,new_fitness,first_difference,executed,size")
    );
    let mut n = 0;
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let num = |i: usize| f[i].parse::<f64>().expect("a number");
        // Each improvement improves, and its size is the executed prefix past the first change.
        assert!(num(4) > num(3), "{l}");
        assert_eq!(num(7), (num(6) - num(5)).max(0.0), "{l}");
        n += 1;
    }
    assert!(n > 0, "some improvements");
    for ext in ["svg", "png"] {
        is_picture(&dir.join(format!("h/horizon.{ext}")));
    }
}

#[test]
fn show_draws_a_plan_and_marks_where_a_failing_one_stopped() {
    let _s = serial();
    let dir = scratch("show");
    let sc = scenario(&dir, short_walk);
    let sc = sc.to_str().expect("utf-8");
    selfplan(&dir, &["plan", sc, "--out", "plan.json", "--quiet"]);
    selfplan(&dir, &["show", sc, "plan.json", "--out", "ok"]);
    for ext in ["svg", "png"] {
        is_picture(&dir.join(format!("ok/side-view.{ext}")));
    }
    // Raising the body three times is out of reach: the picture says where and why.
    std::fs::write(dir.join("bad.json"), r#"{"plan": [5, 5, 5]}"#).expect("write");
    selfplan(&dir, &["show", sc, "bad.json", "--out", "bad"]);
    let svg = std::fs::read_to_string(dir.join("bad/side-view.svg")).expect("svg");
    assert!(
        svg.contains("stopped: module #3 (005): kinematic_limit"),
        "the stop is marked"
    );
    is_picture(&dir.join("bad/side-view.png"));
}

/// The walk cut to 12 in: long enough for a gait that repeats.
fn walk_12in(s: String) -> String {
    s.replace("goal_x = 0.6096            # 24 in", "goal_x = 0.3048")
        .replace("count = 4", "count = 2")
}

#[test]
fn learn_finds_a_macro_that_a_scenario_and_verify_can_use() {
    let _s = serial();
    let dir = scratch("learn");
    let sc = scenario(&dir, walk_12in);
    let r = selfplan(
        &dir,
        &[
            "learn",
            sc.to_str().expect("utf-8"),
            "--seeds",
            "1",
            "--out",
            "l",
            "--quiet",
        ],
    );
    assert!(r.stdout.contains("before: 1/1 seeds"), "{}", r.stdout);
    assert!(r.stdout.contains("after:"), "{}", r.stdout);
    let inv = std::fs::read_to_string(dir.join("l/augmented-inventory.toml")).expect("inventory");
    assert!(
        inv.contains("[[macro]]") && inv.contains("id = 1001"),
        "{inv}"
    );
    let conv = std::fs::read_to_string(dir.join("l/convergence.csv")).expect("csv");
    assert!(conv.lines().any(|l| l.starts_with("before,1,")));
    assert!(conv.lines().any(|l| l.starts_with("after,1,")));
    let summary = std::fs::read_to_string(dir.join("l/summary.csv")).expect("csv");
    assert_eq!(summary.lines().count(), 3, "{summary}");
    for ext in ["svg", "png"] {
        is_picture(&dir.join(format!("l/convergence.{ext}")));
    }
    // A scenario that names the augmented inventory: the macro is in its reduced inventory and
    // a plan made of it verifies, expanded to its primitive modules.
    let text = std::fs::read_to_string(&sc).expect("scenario");
    let with = text.replacen(
        "robot = \"robot.toml\"",
        "robot = \"robot.toml\"\ninventory = \"l/augmented-inventory.toml\"",
        1,
    );
    std::fs::write(dir.join("with-macro.toml"), with).expect("write");
    let f = run(
        &binary("selfplan"),
        &["filters", "with-macro.toml"],
        &dir,
        LIMIT,
    );
    assert!(f.stdout.contains("1001"), "{}", f.stdout);
    std::fs::write(dir.join("macro.json"), r#"{"plan": [1001, 1001]}"#).expect("write");
    let v = run(
        &binary("selfplan"),
        &["verify", "with-macro.toml", "macro.json", "--expand"],
        &dir,
        LIMIT,
    );
    assert!(matches!(v.code, Some(0 | 1)), "{}", v.stderr);
    assert!(v.stdout.contains("expanded to"), "{}", v.stdout);
    assert!(v.stdout.contains("macro 1001"), "{}", v.stdout);
    // Without the augmented inventory the id is unknown: bad input.
    let bad = run(
        &binary("selfplan"),
        &["verify", sc.to_str().expect("utf-8"), "macro.json"],
        &dir,
        LIMIT,
    );
    assert_eq!(bad.code, Some(2), "{}", bad.stderr);
}

#[test]
fn learn_grows_a_library_that_plan_takes_and_verify_checks_on_the_scenario_alone() {
    let _s = serial();
    let dir = scratch("library");
    let sc = scenario(&dir, walk_12in);
    let sc = sc.to_str().expect("utf-8");
    let learn = |out: &str| {
        selfplan(
            &dir,
            &[
                "learn",
                sc,
                "--seeds",
                "1",
                "--out",
                out,
                "--quiet",
                "--library",
                "lib.toml",
            ],
        )
    };
    let r = learn("l1");
    assert!(
        r.stdout.contains("wrote lib.toml (1 entries"),
        "{}",
        r.stdout
    );
    let text = std::fs::read_to_string(dir.join("lib.toml")).expect("library");
    for field in [
        "format = 1",
        "[[entry]]",
        "found = 1",
        "tried = 1",
        "[[entry.origin]]",
        "seed = 1",
    ] {
        assert!(text.contains(field), "{field}: {text}");
    }
    assert!(text.contains("kind = \"gait\"") || text.contains("kind = \"macro\""));
    // Learned again with the same seed: the same macro, found and tried once more.
    learn("l2");
    let again = std::fs::read_to_string(dir.join("lib.toml")).expect("library");
    assert!(
        again.contains("found = 2") && again.contains("tried = 2"),
        "{again}"
    );
    assert_eq!(again.matches("[[entry]]").count(), 1, "{again}");

    // plan --library: the entry joins the inventory; the plan file spells it out.
    let p = selfplan(
        &dir,
        &[
            "plan",
            sc,
            "--library",
            "lib.toml",
            "--out",
            "plan.json",
            "--in-process",
            "--seed",
            "2",
        ],
    );
    assert!(
        p.stderr.contains("library lib.toml: 1 of 1 entries taken"),
        "{}",
        p.stderr
    );
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("plan.json")).expect("plan"))
            .expect("json");
    assert_eq!(file["verified"], true, "{file}");
    assert_eq!(file["library"].as_array().map(Vec::len), Some(1), "{file}");
    let plan = file["plan"].as_array().expect("plan");
    assert!(
        plan.iter().all(|g| g.as_u64().is_some_and(|g| g < 1000)),
        "{file}"
    );
    let reduced = file["reduced_inventory"].as_array().expect("reduced");
    assert!(
        reduced.iter().all(|g| g.as_u64().is_some_and(|g| g < 1000)),
        "{file}"
    );
    // The plan holds on the scenario alone, with the figures the file claims.
    let v = run(
        &binary("selfplan"),
        &["verify", sc, "plan.json"],
        &dir,
        LIMIT,
    );
    assert_eq!(v.code, Some(0), "{}\n{}", v.stdout, v.stderr);

    // A library that is not one: exit 2, naming the file and the key; nothing written.
    std::fs::write(dir.join("bad.toml"), "format = 9\n").expect("write");
    let bad = run(
        &binary("selfplan"),
        &["plan", sc, "--library", "bad.toml", "--out", "bad.json"],
        &dir,
        LIMIT,
    );
    assert_eq!(bad.code, Some(2), "{}", bad.stderr);
    assert!(
        bad.stderr.contains("bad.toml") && bad.stderr.contains("format"),
        "{}",
        bad.stderr
    );
    assert!(!dir.join("bad.json").exists());
    // Nor may the library be the scenario.
    let same = run(
        &binary("selfplan"),
        &["learn", sc, "--seeds", "1", "--out", "l3", "--library", sc],
        &dir,
        LIMIT,
    );
    assert_eq!(same.code, Some(2), "{}", same.stderr);
    assert!(
        std::fs::read_to_string(sc)
            .expect("scenario")
            .contains("goal_x")
    );
}
