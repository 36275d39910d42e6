//! Ground-station scale on one machine: 64 islands and 32 sim-workers on this (2-core) machine,
//! without hitting an iceoryx2 limit, giving the in-process plan bit for bit.

use selfplan_e2e::{binary, run, scenario_from, scratch, serial};
use std::time::Duration;

#[test]
fn sixty_four_islands_and_thirty_two_workers_run_and_match_in_process() {
    let _g = serial();
    let dir = scratch("scale-64");
    let scenario = scenario_from(&dir, "scenarios/step-5in.toml", |s| {
        s.replace("max_generations = 2000", "max_generations = 25")
            .replace("population = 40", "population = 20")
    });
    let bin = binary("selfplan");
    let common = [
        "plan",
        scenario.to_str().expect("utf-8"),
        "--islands",
        "64",
        "--seed",
        "11",
        "--quiet",
        "--migration-interval",
        "5",
    ];
    let mut procs: Vec<&str> = common.to_vec();
    procs.extend(["--workers", "32", "--out", "procs.json"]);
    let r = run(&bin, &procs, &dir, Duration::from_secs(900));
    assert!(matches!(r.code, Some(0 | 1)), "{}\n{}", r.stdout, r.stderr);
    let mut inproc: Vec<&str> = common.to_vec();
    inproc.extend(["--in-process", "--out", "inproc.json"]);
    let q = run(&bin, &inproc, &dir, Duration::from_secs(900));
    assert!(matches!(q.code, Some(0 | 1)), "{}", q.stderr);
    let read = |f: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join(f)).expect("plan")).expect("json")
    };
    let (p, i) = (read("procs.json"), read("inproc.json"));
    assert_eq!(p["islands"], 64);
    assert_eq!(p["workers"], 32);
    assert_eq!(
        p["plan"], i["plan"],
        "64 island processes and in-process differ"
    );
    assert_eq!(p["evaluations"], i["evaluations"]);
    assert_eq!(p["generations"], 25);
    assert_eq!(p["faults"]["undelivered"], 0, "{}", p["faults"]);
    assert_eq!(p["faults"]["islands_lost"], serde_json::json!([]));
    assert!(p["faults"]["migrants_sent"].as_u64().unwrap_or(0) >= 64 * 4);
    assert!(!r.stderr.contains("ERROR"), "{}", r.stderr);
}
