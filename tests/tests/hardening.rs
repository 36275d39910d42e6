//! Hostile use of the real binary, as issue 12 found it: each test is the regression test of a
//! defect (a run that never ended, two runs of one name, a planted run directory, flags that
//! panicked or exhausted the machine, a small `/dev/shm`, a plan lost after the search, a
//! stopped island, and the smaller ones). Every wait is bounded.

use selfplan_e2e::{
    alive, binary, children, run, scenario, scenario_from, scratch, serial, signal, start,
    wait_for, wait_until,
};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(300);
/// A refusal comes before any search: well within this.
const QUICK: Duration = Duration::from_secs(30);

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_default()).unwrap_or(Value::Null)
}

fn text(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// The 5 in step cut to `gens` generations, not stopping at the goal.
fn step(dir: &Path, gens: u64) -> String {
    let p = scenario_from(dir, "scenarios/step-5in.toml", |s| {
        s.replace(
            "max_generations = 2000",
            &format!("max_generations = {gens}"),
        )
        .replace("max_evaluations = 320000", "max_evaluations = 100000000")
        .replace("stop_on_goal = true", "stop_on_goal = false")
    });
    p.to_str().expect("utf-8").to_string()
}

/// Runs selfplan with `args` and extra environment, bounded by `limit`; (exit code, stderr).
fn run_env(
    dir: &Path,
    args: &[&str],
    env: &[(&str, &str)],
    limit: Duration,
) -> (Option<i32>, String) {
    let err = dir.join("env.err");
    let mut cmd = Command::new(binary("selfplan"));
    cmd.args(args)
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&err).expect("log"));
    for (k, v) in env {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().expect("spawn");
    let status = wait_for(&mut child, limit);
    (status.and_then(|s| s.code()), text(&err))
}

fn expect_2(dir: &Path, args: &[&str], mentions: &[&str]) {
    let r = run(&binary("selfplan"), args, dir, QUICK);
    assert_eq!(
        r.code,
        Some(2),
        "{args:?}: want exit 2 within {QUICK:?}: {}\n{}",
        r.stdout,
        r.stderr
    );
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    for m in mentions {
        assert!(
            r.stderr.contains(m),
            "{args:?} should mention {m:?}: {}",
            r.stderr
        );
    }
}

fn run_dir(name: &str) -> std::path::PathBuf {
    selfplan_e2e::run_root().join(format!("run-{name}"))
}

#[test]
fn no_migrants_ends_and_gives_the_in_process_plan() {
    let _s = serial();
    let dir = scratch("hard-migrants0");
    let sc = step(&dir, 60);
    let processes = run(
        &binary("selfplan"),
        &["plan", &sc, "--migrants", "0", "--quiet", "--out", "p.json"],
        &dir,
        LIMIT,
    );
    assert!(
        matches!(processes.code, Some(0 | 1)),
        "{}",
        processes.stderr
    );
    let inproc = run(
        &binary("selfplan"),
        &[
            "plan",
            &sc,
            "--migrants",
            "0",
            "--in-process",
            "--quiet",
            "--out",
            "i.json",
        ],
        &dir,
        LIMIT,
    );
    assert!(matches!(inproc.code, Some(0 | 1)), "{}", inproc.stderr);
    let (p, i) = (json(&dir.join("p.json")), json(&dir.join("i.json")));
    for k in ["plan", "evaluations", "generations", "fitness"] {
        assert_eq!(p[k], i[k], "{k}");
    }
    assert_eq!(p["generations"], 60);
    assert_eq!(p["faults"]["migrants_sent"], 0);
}

#[test]
fn a_run_name_in_use_is_refused_and_the_first_run_goes_on_unharmed() {
    let _s = serial();
    let dir = scratch("hard-name");
    let sc = step(&dir, 300);
    let name = format!("t{}-name", std::process::id());
    let mut first = start(
        &binary("selfplan"),
        &[
            "plan",
            &sc,
            "--run",
            &name,
            "--quiet",
            "--out",
            "a.json",
            "--progress",
            "events.jsonl",
        ],
        &dir,
        "first",
    );
    // Past its start-up (a worker lost then fails the start): it reports progress.
    assert!(
        wait_until(Duration::from_secs(60), || {
            text(&dir.join("events.jsonl")).contains("\"event\":\"progress\"")
        }),
        "the first run did not start"
    );
    let spec_before = std::fs::read(run_dir(&name).join("worker.spec")).expect("its spec");
    let second = run(
        &binary("selfplan"),
        &["plan", &sc, "--run", &name, "--quiet", "--out", "b.json"],
        &dir,
        QUICK,
    );
    assert_eq!(second.code, Some(2), "{}", second.stderr);
    assert!(second.stderr.contains("in use"), "{}", second.stderr);
    assert_eq!(
        std::fs::read(run_dir(&name).join("worker.spec")).expect("still there"),
        spec_before,
        "the second run touched the first's files"
    );
    // The first run can still restart a killed worker.
    let w = children(first.id())
        .into_iter()
        .find(|(_, c)| c.contains("selfplan-sim-worker"))
        .map(|(p, _)| p)
        .expect("a worker");
    signal(w, "-KILL");
    let status = wait_for(&mut first, LIMIT).expect("the first run ends");
    assert!(
        matches!(status.code(), Some(0 | 1)),
        "{}",
        text(&dir.join("first.err"))
    );
    let a = json(&dir.join("a.json"));
    assert_eq!(a["finished"], true);
    assert!(a["faults"]["workers_restarted"].as_u64() >= Some(1), "{a}");
    assert!(
        !run_dir(&name).exists(),
        "the run's directory is removed at its end"
    );
}

#[test]
fn a_run_root_open_to_others_or_planted_is_refused_and_nothing_is_written_through_it() {
    let _s = serial();
    let dir = scratch("hard-root");
    let sc = step(&dir, 5);
    let uid = String::from_utf8(Command::new("id").arg("-u").output().expect("id -u").stdout)
        .expect("utf-8")
        .trim()
        .to_string();
    let tmp = dir.join("tmp");
    std::fs::create_dir_all(&tmp).expect("dir");
    let root = tmp.join(format!("selfplan-{uid}"));
    let victim = dir.join("victim.txt");
    std::fs::write(&victim, "precious\n").expect("write");
    let env = [
        ("TMPDIR", tmp.to_str().expect("utf-8")),
        ("XDG_RUNTIME_DIR", ""),
    ];
    let args = [
        "plan",
        sc.as_str(),
        "--run",
        "x",
        "--quiet",
        "--out",
        "p.json",
    ];
    // Open to everyone, with a planted run directory full of symlinks.
    std::fs::create_dir_all(root.join("run-x")).expect("dir");
    for f in ["lock", "island.spec", "worker.spec", "lock.new"] {
        std::os::unix::fs::symlink(&victim, root.join("run-x").join(f)).expect("symlink");
    }
    Command::new("chmod")
        .args(["-R", "777"])
        .arg(&root)
        .status()
        .expect("chmod");
    let (code, err) = run_env(&dir, &args, &env, QUICK);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("mode") && err.contains(root.to_str().expect("utf-8")),
        "{err}"
    );
    assert_eq!(text(&victim), "precious\n");
    // A symlink in its place.
    std::fs::remove_dir_all(&root).expect("remove");
    std::os::unix::fs::symlink(&dir, &root).expect("symlink");
    let (code, err) = run_env(&dir, &args, &env, QUICK);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("symbolic link"), "{err}");
    assert_eq!(text(&victim), "precious\n");
    // The old shared location is never used, even planted.
    std::fs::remove_file(&root).expect("remove");
    let plant = std::env::temp_dir().join(format!("selfplan-run-plant{}", std::process::id()));
    std::fs::create_dir_all(&plant).expect("dir");
    for f in ["pid", "island.spec", "worker.spec", "spec"] {
        let _ = std::os::unix::fs::symlink(&victim, plant.join(f));
    }
    let plant_name = format!("plant{}", std::process::id());
    let args = [
        "plan",
        sc.as_str(),
        "--run",
        &plant_name,
        "--quiet",
        "--out",
        "p.json",
    ];
    let r = run(&binary("selfplan"), &args, &dir, LIMIT);
    assert!(matches!(r.code, Some(0 | 1)), "{}", r.stderr);
    assert_eq!(text(&victim), "precious\n");
    std::fs::remove_dir_all(&plant).ok();
}

#[test]
fn hostile_flags_and_outputs_are_refused_before_any_search() {
    let dir = scratch("hard-flags");
    let long = step(&dir, 100_000);
    let l = long.as_str();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["plan", l, "--worker-deadline", "1e300"],
            vec!["--worker-deadline"],
        ),
        (
            vec!["plan", l, "--worker-deadline", "2e19"],
            vec!["--worker-deadline"],
        ),
        (
            vec!["plan", l, "--island-deadline", "nan"],
            vec!["--island-deadline"],
        ),
        (
            vec!["plan", l, "--islands", "10000"],
            vec!["--islands 10000", "1024"],
        ),
        (
            vec!["plan", l, "--workers", "1000"],
            vec!["--workers 1000", "256"],
        ),
        (
            vec!["plan", l, "--migrants", "100000000"],
            vec!["--migrants"],
        ),
        (vec!["plan", l, "--max-tries", "0"], vec!["--max-tries"]),
        (vec!["plan", l, "--edges", ""], vec!["--edges"]),
        (vec!["plan", l, "--edges", ",,,"], vec!["--edges"]),
        (vec!["plan", l, "--topology", "edges"], vec!["edge"]),
        (vec!["plan", l, "--out", "."], vec!["is a directory"]),
        (vec!["plan", l, "--out", "/sys/plan.json"], vec!["/sys"]),
        (
            vec!["plan", l, "--out", "no/such/dir/p.json"],
            vec!["does not exist"],
        ),
        (
            vec!["learn", l, "--seeds", "0", "--out", "learned"],
            vec!["--seeds 0"],
        ),
        (
            vec!["horizon", l, "--seeds", "0", "--out", "hz"],
            vec!["--seeds 0"],
        ),
    ];
    for (args, mentions) in &cases {
        expect_2(&dir, args, mentions);
    }
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .expect("dir")
        .flatten()
        .filter(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.ends_with(".tmp") || n.starts_with(".selfplan-")
        })
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // Sizes in the scenario file.
    let huge = scenario(&dir, |s| {
        s.replace("population = 40", "population = 1000000000")
    });
    expect_2(
        &dir,
        &["plan", huge.to_str().expect("utf-8")],
        &["ga.population", "100000"],
    );
    let zero = scenario(&dir, |s| s + "\n");
    let text0 = std::fs::read_to_string(&zero).expect("scenario");
    let with_zero = if text0.contains("max_length") {
        regex_free_replace(&text0, "max_length", "max_length = 0")
    } else {
        text0.replace("[ga]\n", "[ga]\nmax_length = 0\n")
    };
    std::fs::write(&zero, with_zero).expect("write");
    expect_2(
        &dir,
        &["plan", zero.to_str().expect("utf-8")],
        &["ga.max_length = 0"],
    );
    // show --out: a directory whose parent is missing.
    let plan = selfplan_e2e::root().join("plans/walk-24in.json");
    let walk = selfplan_e2e::root().join("scenarios/walk-24in.toml");
    expect_2(
        &dir,
        &[
            "show",
            walk.to_str().expect("utf-8"),
            plan.to_str().expect("utf-8"),
            "--out",
            "no/such/pictures",
        ],
        &["parent must exist"],
    );
}

/// `text` with the line that starts with `key` replaced by `line`.
fn regex_free_replace(text: &str, key: &str, line: &str) -> String {
    text.lines()
        .map(|l| {
            if l.trim_start().starts_with(key) {
                line
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
#[ignore = "needs root"]
fn a_run_too_big_for_shared_memory_is_refused_naming_the_shortage() {
    let _s = serial();
    let dir = scratch("hard-shm");
    let sc = step(&dir, 50);
    let bin = binary("selfplan");
    // A private /dev/shm of 4 MiB (a mount namespace; needs root, else skipped with why).
    let probe = Command::new("unshare")
        .args(["-m", "sh", "-c", "mount -t tmpfs -o size=4m tmpfs /dev/shm"])
        .status();
    if !probe.is_ok_and(|s| s.success()) {
        eprintln!("skipped: cannot make a private /dev/shm here (unshare -m needs root)");
        return;
    }
    let script = format!(
        "mount -t tmpfs -o size=4m tmpfs /dev/shm && exec {} plan {sc} --quiet --out p.json",
        bin.display()
    );
    let out = Command::new("unshare")
        .args(["-m", "sh", "-c", &script])
        .current_dir(&dir)
        .output()
        .expect("unshare");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("/dev/shm") && err.contains("MiB"), "{err}");
    assert!(!dir.join("p.json").exists());
}

#[test]
fn a_stopped_island_is_waited_for_and_said_so_then_given_up_past_its_deadline() {
    let _s = serial();
    let dir = scratch("hard-island");
    let sc = step(&dir, 300);
    let island = |pid: u32| {
        children(pid)
            .into_iter()
            .find(|(_, c)| c.contains("--island 1"))
            .map(|(p, _)| p)
    };
    // Without a deadline: the run waits, says for whom, and goes on when it is let go.
    let mut child = start(
        &binary("selfplan"),
        &["plan", &sc, "--quiet", "--out", "w.json"],
        &dir,
        "waits",
    );
    assert!(wait_until(Duration::from_secs(60), || island(child.id()).is_some()));
    std::thread::sleep(Duration::from_secs(1));
    let i = island(child.id()).expect("island 1");
    signal(i, "-STOP");
    let said = wait_until(Duration::from_secs(40), || {
        let e = text(&dir.join("waits.err"));
        e.contains("island 1 silent") && e.contains("waits for it")
    });
    signal(i, "-CONT");
    assert!(
        said,
        "the run did not say it waits: {}",
        text(&dir.join("waits.err"))
    );
    let status = wait_for(&mut child, LIMIT).expect("the run ends");
    assert!(
        matches!(status.code(), Some(0 | 1)),
        "{}",
        text(&dir.join("waits.err"))
    );
    let w = json(&dir.join("w.json"));
    assert_eq!(w["faults"]["islands_lost"], serde_json::json!([]), "{w}");
    assert_eq!(w["generations"], 300);
    // With --island-deadline: given up, and the run ends without it.
    let mut child = start(
        &binary("selfplan"),
        &[
            "plan",
            &sc,
            "--quiet",
            "--island-deadline",
            "3",
            "--out",
            "d.json",
        ],
        &dir,
        "deadline",
    );
    assert!(wait_until(Duration::from_secs(60), || island(child.id()).is_some()));
    std::thread::sleep(Duration::from_secs(1));
    let i = island(child.id()).expect("island 1");
    signal(i, "-STOP");
    let status = wait_for(&mut child, LIMIT).expect("the run ends");
    assert!(!alive(i), "the silent island was not killed");
    assert!(
        matches!(status.code(), Some(0 | 1)),
        "{}",
        text(&dir.join("deadline.err"))
    );
    let d = json(&dir.join("d.json"));
    assert_eq!(d["faults"]["islands_lost"], serde_json::json!([1]), "{d}");
    assert!(text(&dir.join("deadline.err")).contains("--island-deadline"));
}

#[test]
fn smaller_ones_hash_warning_no_colour_in_files_and_exact_module_counts() {
    let _s = serial();
    let dir = scratch("hard-small");
    // verify warns when the plan was made for another scenario.
    let walk = scenario(&dir, |s| s);
    let plan = selfplan_e2e::root().join("plans/step-5in.json");
    let r = run(
        &binary("selfplan"),
        &[
            "verify",
            walk.to_str().expect("utf-8"),
            plan.to_str().expect("utf-8"),
        ],
        &dir,
        QUICK,
    );
    assert!(r.stderr.contains("different scenario"), "{}", r.stderr);
    // No escape codes in a log file, even with colourful logging asked for.
    let short = scenario(&dir, |s| {
        s.replace("goal_x = 0.6096            # 24 in", "goal_x = 0.1524")
    });
    let sc = short.to_str().expect("utf-8");
    let (code, err) = run_env(
        &dir,
        &["plan", sc, "--seed", "4", "--out", "a.json"],
        &[("RUST_LOG", "debug")],
        LIMIT,
    );
    assert!(matches!(code, Some(0 | 1)), "{err}");
    assert!(!err.is_empty(), "debug logging wrote nothing");
    assert!(!err.contains('\u{1b}'), "escape codes in a file: {err:?}");
    // Two runs of a seed that stop at the goal count the same modules.
    let again = run(
        &binary("selfplan"),
        &["plan", sc, "--seed", "4", "--quiet", "--out", "b.json"],
        &dir,
        LIMIT,
    );
    assert!(matches!(again.code, Some(0 | 1)), "{}", again.stderr);
    let (a, b) = (json(&dir.join("a.json")), json(&dir.join("b.json")));
    assert_eq!(a["stop_reason"], "goal");
    for k in ["plan", "evaluations", "modules_simulated"] {
        assert_eq!(a[k], b[k], "{k}");
    }
}
