//! `selfplan replan` and `selfplan resume` as a user runs them: a re-plan keeps the executed
//! modules and reaches the new goal, or says which executed module cannot run on the new
//! terrain; a coordinator killed mid-run resumes from its checkpoint to the plan, evaluations and
//! generations of the run that was never interrupted (processes and in process); a damaged
//! checkpoint, one of another format version and one whose scenario changed are refused (exit 2).

use selfplan_e2e::{
    binary, children, fixed_walk, run, scenario, scratch, serial, signal, start, wait_for,
    wait_until,
};
use serde_json::Value;
use std::path::Path;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(300);

fn selfplan(dir: &Path, args: &[&str]) -> selfplan_e2e::Run {
    run(&binary("selfplan"), args, dir, LIMIT)
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("plan file")).expect("JSON")
}

/// A short walk: 3 in forward, 2 islands.
fn short_walk(s: String) -> String {
    s.replace("goal_x = 0.6096            # 24 in", "goal_x = 0.0762")
        .replace("max_generations = 2000", "max_generations = 400")
        .replace("count = 4", "count = 2")
}

#[test]
fn a_replan_keeps_the_executed_modules_and_reaches_the_new_goal() {
    let _s = serial();
    let dir = scratch("replan");
    let sc = scenario(&dir, short_walk);
    let r = selfplan(
        &dir,
        &[
            "plan",
            sc.to_str().unwrap_or_default(),
            "--seed",
            "2",
            "--quiet",
            "--out",
            "old.json",
        ],
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let old = json(&dir.join("old.json"));
    let executed = old["executed"].as_u64().expect("executed") as usize;
    let k = executed / 2;
    // The goal turns out 1 in further.
    let further = dir.join("further.toml");
    let text = std::fs::read_to_string(&sc).expect("scenario");
    std::fs::write(&further, text.replace("goal_x = 0.0762", "goal_x = 0.1016")).expect("write");
    let ks = k.to_string();
    let args = [
        "replan",
        further.to_str().unwrap_or_default(),
        "old.json",
        "--executed",
        &ks,
        "--seed",
        "2",
        "--quiet",
        "--out",
        "new.json",
    ];
    let r = selfplan(&dir, &args);
    assert_eq!(r.code, Some(0), "{}\n{}", r.stdout, r.stderr);
    let new = json(&dir.join("new.json"));
    assert_eq!(new["reached"], true);
    assert_eq!(new["verified"], true);
    let (a, b) = (
        old["plan"].as_array().expect("plan"),
        new["plan"].as_array().expect("plan"),
    );
    assert_eq!(a[..k], b[..k], "the executed modules are kept");
    assert_eq!(new["replanned_from"]["executed"], k);
    assert_eq!(new["replanned_from"]["plan"], "old.json");
    assert_eq!(
        new["replanned_from"]["sha256"].as_str().map(str::len),
        Some(64)
    );
    // `verify` agrees from the start.
    let r = selfplan(
        &dir,
        &["verify", further.to_str().unwrap_or_default(), "new.json"],
    );
    assert_eq!(r.code, Some(0), "{}", r.stdout);
    // More modules than the plan has: refused.
    let many = (a.len() + 1).to_string();
    let mut bad = args;
    bad[4] = &many;
    let r = selfplan(&dir, &bad);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("--executed"), "{}", r.stderr);
    // A wall where the robot walked: the executed modules cannot run there.
    let wall = dir.join("wall.toml");
    std::fs::write(
        &wall,
        format!("{text}\n[[terrain.step]]\nat = 0.14\nrise = 0.3\n"),
    )
    .expect("write");
    let all = executed.to_string();
    let r = selfplan(
        &dir,
        &[
            "replan",
            wall.to_str().unwrap_or_default(),
            "old.json",
            "--executed",
            &all,
            "--quiet",
            "--out",
            "wall.json",
        ],
    );
    assert_eq!(r.code, Some(2), "{}\n{}", r.stdout, r.stderr);
    assert!(
        r.stderr.contains("cannot be where the plan says")
            && r.stderr.contains("executed module #"),
        "{}",
        r.stderr
    );
    assert!(!dir.join("wall.json").exists());
}

fn same_result(a: &Value, b: &Value, what: &str) {
    for key in [
        "plan",
        "evaluations",
        "generations",
        "fitness",
        "modules_simulated",
        "reached",
    ] {
        assert_eq!(a[key], b[key], "{what}: {key}");
    }
}

#[test]
fn a_killed_coordinator_resumes_to_the_plan_of_the_run_never_interrupted() {
    let _s = serial();
    let dir = scratch("resume");
    let sc = scenario(&dir, fixed_walk(300, 2));
    let sc = sc.to_str().unwrap_or_default();
    let r = selfplan(
        &dir,
        &["plan", sc, "--seed", "5", "--quiet", "--out", "ref.json"],
    );
    // 0 if the plan reached the goal, 1 if not: the resumed runs must say the same.
    let code = r.code;
    assert!(matches!(code, Some(0 | 1)), "{}", r.stderr);
    let reference = json(&dir.join("ref.json"));
    let ck = dir.join("run.ck");
    let mut child = start(
        &binary("selfplan"),
        &[
            "plan",
            sc,
            "--seed",
            "5",
            "--quiet",
            "--out",
            "killed.json",
            "--checkpoint",
            "run.ck",
            "--checkpoint-every",
            "10",
        ],
        &dir,
        "killed",
    );
    // Killed after its first checkpoint, well before its end.
    assert!(wait_until(LIMIT, || ck.exists()), "no checkpoint written");
    let kids: Vec<u32> = children(child.id()).into_iter().map(|(p, _)| p).collect();
    signal(child.id(), "-KILL");
    let _ = wait_for(&mut child, LIMIT);
    assert!(
        wait_until(Duration::from_secs(20), || kids
            .iter()
            .all(|&k| !selfplan_e2e::alive(k))),
        "the killed coordinator's processes outlived it"
    );
    assert!(!dir.join("killed.json").exists(), "killed before its end");
    let saved = std::fs::read(&ck).expect("checkpoint");
    for (extra, out) in [
        (&[][..], "resumed.json"),
        (&["--in-process"][..], "in-process.json"),
    ] {
        let mut args = vec!["resume", "run.ck", "--quiet", "--out", out];
        args.extend_from_slice(extra);
        let r = selfplan(&dir, &args);
        assert_eq!(r.code, code, "{}\n{}", r.stdout, r.stderr);
        same_result(&json(&dir.join(out)), &reference, out);
        // A resumed run checkpoints on: put the killed run's checkpoint back for the next.
        std::fs::write(&ck, &saved).expect("restore");
    }
    // Refusals, exit 2 with the reason: a damaged file, another format version, not a
    // checkpoint, and a scenario that changed since.
    let mut damaged = saved.clone();
    let mid = damaged.len() / 2;
    damaged[mid] ^= 0x40;
    let mut version = saved.clone();
    version[8] = version[8].wrapping_add(1);
    for (bytes, why) in [
        (damaged, "damaged"),
        (version, "format version"),
        (b"{\"plan\": []}".to_vec(), "not a selfplan checkpoint"),
        (saved[..20].to_vec(), "damaged"),
    ] {
        std::fs::write(dir.join("bad.ck"), bytes).expect("write");
        let r = selfplan(&dir, &["resume", "bad.ck", "--quiet", "--out", "bad.json"]);
        assert_eq!(r.code, Some(2), "{why}: {}", r.stderr);
        assert!(r.stderr.contains(why), "{why}: {}", r.stderr);
    }
    let text = std::fs::read_to_string(sc).expect("scenario");
    std::fs::write(sc, text.replace("population = 40", "population = 42")).expect("edit");
    let r = selfplan(&dir, &["resume", "run.ck", "--quiet", "--out", "bad.json"]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("SHA-256"), "{}", r.stderr);
    assert!(!dir.join("bad.json").exists());
    // Checkpoints are taken at migration barriers (every 5 generations here).
    let r = selfplan(
        &dir,
        &[
            "plan",
            sc,
            "--quiet",
            "--checkpoint",
            "x.ck",
            "--checkpoint-every",
            "7",
        ],
    );
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr.contains("multiple of the migration interval"),
        "{}",
        r.stderr
    );
}
