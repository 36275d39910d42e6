//! The island system as processes: migration along the topology (read from the islands' own
//! logs), replacement, malformed migrants injected over iceoryx2, determinism whatever the
//! workers do, and every fault with a real SIGKILL, SIGSTOP or SIGTERM. Each test has its own
//! run name; they run one at a time ([`serial`]) since they share 2 cores and the iceoryx2
//! directories; every wait is bounded.

use selfplan_e2e::{
    Scratch, alive, binary, children, fixed_walk, ipc_files, read_jsonl, run, scenario, scratch,
    serial, signal, start, wait_for, wait_until,
};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(300);

fn run_name(test: &str) -> String {
    format!("t{}-{test}", std::process::id())
}

/// The walk cut to 6 in on `islands` islands of the GA alone: the gait search walks it in its
/// first generation, and these tests act on a run while it goes on (faults, migration, stops).
fn short_walk(islands: u32) -> impl Fn(String) -> String {
    move |s| {
        s.replace("goal_x = 0.6096            # 24 in", "goal_x = 0.1524")
            .replace(
                "count = 4",
                &format!("count = {islands}\nstrategies = [\"ga\"]"),
            )
    }
}

fn plan_args<'a>(dir: &'a Scratch, sc: &'a Path, run: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "plan",
        sc.to_str().expect("utf-8 path"),
        "--run",
        run,
        "--log",
        dir.to_str().expect("utf-8 path"),
        "--out",
        "plan.json",
        "--quiet",
    ];
    a.extend_from_slice(extra);
    a
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("JSON")
}

fn events<'a>(log: &'a [Value], kind: &str) -> Vec<&'a Value> {
    log.iter().filter(|e| e["event"] == kind).collect()
}

fn island_logs(dir: &Path, islands: u32) -> Vec<Vec<Value>> {
    (0..islands)
        .map(|i| read_jsonl(&dir.join(format!("island-{i}.jsonl"))))
        .collect()
}

/// Every sent migrant reaches exactly the destinations `expect(from)`, exactly once, with the
/// same genes (hash) and fitness; nothing else arrives. Returns the number sent.
fn check_deliveries(logs: &[Vec<Value>], expect: impl Fn(u64) -> BTreeSet<u64>) -> usize {
    let mut sent: BTreeMap<(u64, u64, u64, u64), (u64, f64)> = BTreeMap::new();
    for (i, log) in logs.iter().enumerate() {
        let mut to_seen: BTreeSet<u64> = BTreeSet::new();
        for s in events(log, "sent") {
            assert_eq!(s["from"].as_u64(), Some(i as u64), "{s}");
            let key = (
                s["from"].as_u64().expect("from"),
                s["to"].as_u64().expect("to"),
                s["generation"].as_u64().expect("generation"),
                s["rank"].as_u64().expect("rank"),
            );
            to_seen.insert(key.1);
            let v = (
                s["plan_hash"].as_u64().expect("hash"),
                s["fitness"].as_f64().expect("fitness"),
            );
            assert!(sent.insert(key, v).is_none(), "sent twice: {s}");
        }
        assert!(
            events(log, "undelivered").is_empty(),
            "island {i} lost migrants"
        );
        assert_eq!(
            to_seen,
            expect(i as u64),
            "island {i} sends to exactly its neighbours"
        );
    }
    let mut received: BTreeMap<(u64, u64, u64, u64), usize> = BTreeMap::new();
    for (i, log) in logs.iter().enumerate() {
        for r in events(log, "received") {
            assert_eq!(r["to"].as_u64(), Some(i as u64), "{r}");
            let from = r["from"].as_u64().expect("from");
            let generation = r["generation"].as_u64().expect("generation");
            let hash = r["plan_hash"].as_u64().expect("hash");
            let fitness = r["fitness"].as_f64().expect("fitness");
            // The sent migrant with these genes and fitness, from `from` to `i` at `generation`.
            let matching: Vec<_> = sent
                .iter()
                .filter(|((f, t, g, _), (h, x))| {
                    *f == from
                        && *t == i as u64
                        && *g == generation
                        && *h == hash
                        && x.to_bits() == fitness.to_bits()
                })
                .map(|(k, _)| *k)
                .collect();
            assert!(!matching.is_empty(), "received but never sent: {r}");
            let reason = r["reason"].as_str();
            assert!(
                matches!(
                    reason,
                    None | Some("not_better") | Some("restart_quarantine")
                ),
                "{r}"
            );
            // Replacement: a migrant replaces the worst only if it is better.
            let worst = r["worst_before"].as_f64().expect("worst_before");
            match (r["accepted"].as_bool(), reason) {
                (Some(true), _) => assert!(fitness > worst, "{r}"),
                (Some(false), Some("not_better")) => assert!(fitness <= worst, "{r}"),
                _ => {}
            }
            for k in matching {
                *received.entry(k).or_default() += 1;
            }
        }
    }
    for k in sent.keys() {
        // Identical migrants (same genes and fitness) sent twice match each other's arrival.
        let n = received.get(k).copied().unwrap_or(0);
        assert!(n >= 1, "sent but never received: {k:?}");
    }
    let arrivals: usize = logs.iter().map(|l| events(l, "received").len()).sum();
    assert_eq!(arrivals, sent.len(), "each migrant arrives exactly once");
    sent.len()
}

/// The best fitness of every island never decreases, generation after generation.
fn check_progress(logs: &[Vec<Value>], gens: u64) {
    for (i, log) in logs.iter().enumerate() {
        let p = events(log, "progress");
        let g: Vec<u64> = p.iter().filter_map(|e| e["generation"].as_u64()).collect();
        assert_eq!(
            g,
            (1..=gens).collect::<Vec<_>>(),
            "island {i} reports every generation"
        );
        let best: Vec<f64> = p
            .iter()
            .filter_map(|e| e["best_fitness"].as_f64())
            .collect();
        assert!(
            best.windows(2).all(|w| w[1] >= w[0]),
            "island {i}'s best fitness decreased: {best:?}"
        );
    }
}

/// Removes what an earlier run in `dir` wrote (plan, island logs), so waits see this run's.
fn fresh(dir: &Path) {
    let _ = std::fs::remove_file(dir.join("plan.json"));
    for i in 0..16 {
        let _ = std::fs::remove_file(dir.join(format!("island-{i}.jsonl")));
    }
}

/// Starts `selfplan plan` in the background after [`fresh`].
fn start_plan(
    dir: &Scratch,
    sc: &Path,
    run: &str,
    extra: &[&str],
    log: &str,
) -> std::process::Child {
    fresh(dir);
    start(
        &binary("selfplan"),
        &plan_args(dir, sc, run, extra),
        dir,
        log,
    )
}

fn plan(dir: &Scratch, sc: &Path, run: &str, extra: &[&str]) -> (Option<i32>, Value) {
    fresh(dir);
    let r = selfplan_e2e::run(
        &binary("selfplan"),
        &plan_args(dir, sc, run, extra),
        dir,
        LIMIT,
    );
    assert!(
        matches!(r.code, Some(0 | 1)),
        "selfplan plan failed: {:?}\n{}\n{}",
        r.code,
        r.stdout,
        r.stderr
    );
    (r.code, json(&dir.join("plan.json")))
}

#[test]
fn on_a_ring_each_islands_migrants_reach_exactly_its_successor_once() {
    let _s = serial();
    let dir = scratch("ring");
    let sc = scenario(&dir, fixed_walk(40, 3));
    let before = ipc_files();
    let (_, v) = plan(
        &dir,
        &sc,
        &run_name("ring"),
        &["--seed", "5", "--workers", "2"],
    );
    assert_eq!(v["generations"], 40);
    assert_eq!(v["verified"], true);
    let logs = island_logs(&dir, 3);
    // 8 migrations (generations 5, 10, ..., 40) x 2 migrants x 3 islands.
    let n = check_deliveries(&logs, |from| BTreeSet::from([(from + 1) % 3]));
    assert_eq!(n, 8 * 2 * 3);
    assert_eq!(v["faults"]["migrants_sent"], 48);
    assert_eq!(v["faults"]["migrants_refused"], 0);
    check_progress(&logs, 40);
    let left: Vec<_> = ipc_files().difference(&before).cloned().collect();
    assert!(left.is_empty(), "iceoryx2 resources left behind: {left:?}");
}

#[test]
fn fully_connected_and_edge_list_topologies_deliver_to_exactly_the_listed_neighbours() {
    let _s = serial();
    let dir = scratch("topologies");
    let sc = scenario(&dir, fixed_walk(20, 3));
    let (_, v) = plan(
        &dir,
        &sc,
        &run_name("full"),
        &["--seed", "6", "--workers", "1", "--topology", "full"],
    );
    assert_eq!(v["verified"], true);
    let n = check_deliveries(&island_logs(&dir, 3), |from| {
        (0..3).filter(|&i| i != from).collect()
    });
    assert_eq!(n, 4 * 2 * 3 * 2);
    let (_, v) = plan(
        &dir,
        &sc,
        &run_name("edges"),
        &["--seed", "6", "--workers", "1", "--edges", "0-1,0-2,2-1"],
    );
    assert_eq!(v["verified"], true);
    let edges = BTreeMap::from([(0u64, vec![1u64, 2]), (1, vec![]), (2, vec![1])]);
    let n = check_deliveries(&island_logs(&dir, 3), |from| {
        edges[&from].iter().copied().collect()
    });
    assert_eq!(n, 4 * 2 * 3);
    check_progress(&island_logs(&dir, 3), 20);
}

/// The reduced inventory of a scenario, from `selfplan filters`.
fn reduced(dir: &Path, sc: &Path) -> Vec<u16> {
    let r = run(
        &binary("selfplan"),
        &["filters", sc.to_str().expect("utf-8")],
        dir,
        LIMIT,
    );
    let line = r
        .stdout
        .lines()
        .find(|l| l.starts_with("reduced inventory"))
        .expect("a reduced inventory line")
        .to_string();
    line.split(':')
        .nth(1)
        .expect("ids")
        .split_whitespace()
        .map(|x| x.parse().expect("an id"))
        .collect()
}

#[test]
fn malformed_migrants_are_refused_counted_and_the_island_keeps_running() {
    use selfplan_proto::services as ipc;
    use selfplan_proto::{Layout, Wake};
    use selfplan_proto::{MessageKind, PROTOCOL_VERSION, PlanHeader};

    let _s = serial();
    let dir = scratch("malformed");
    let gens = 150;
    let sc = scenario(&dir, fixed_walk(gens, 3));
    let genes = reduced(&dir, &sc);
    assert_eq!(genes.len(), 28);
    let name = run_name("malformed");
    let mut child = start_plan(&dir, &sc, &name, &["--seed", "7", "--workers", "2"], "run");
    let log0 = dir.join("island-0.jsonl");
    let running = wait_until(Duration::from_secs(120), || {
        events(&read_jsonl(&log0), "progress").len() >= 3
    });
    assert!(running, "island 0 never reported progress");
    // The run's layout, as the coordinator sizes it (walk scenario: population 40, GA
    // max_length 800, 2 migrants, 3 islands, 2 workers).
    let layout = Layout {
        run: name.clone(),
        run_id: selfplan_proto::run_id(&name),
        islands: 3,
        workers: 2,
        batch: 40,
        max_len: 800,
        migrants: 2,
    };
    let node = ipc::create_node("selfplan-test-injector").expect("node");
    let inbox = layout
        .inbox(&node, 0)
        .expect("inbox")
        .publisher()
        .expect("publisher");
    let wake = layout
        .wake(&node, Wake::Island(0))
        .expect("wake")
        .notifier()
        .expect("notifier");
    let good: Vec<u16> = genes.iter().copied().take(5).collect();
    let base = |g: &[u16]| {
        let mut h = PlanHeader::new(MessageKind::Migrant, layout.run_id, 99, 10_000, 1.0, 1, g);
        h.to = 0;
        h.of = 1;
        h
    };
    let long: Vec<u16> = vec![genes[0]; 801];
    let cases: Vec<(PlanHeader, Vec<u16>, &str)> = vec![
        (base(&[good[0], 999]), vec![good[0], 999], "unknown_module"),
        (
            PlanHeader {
                len: 9,
                ..base(&good)
            },
            good.clone(),
            "declared_length",
        ),
        (base(&long), long.clone(), "length"),
        (
            PlanHeader {
                fitness: f64::NAN,
                ..base(&good)
            },
            good.clone(),
            "non_finite_fitness",
        ),
        (
            PlanHeader {
                version: PROTOCOL_VERSION + 1,
                ..base(&good)
            },
            good.clone(),
            "version",
        ),
        // Well formed, but island 1 does not send to island 0 on a ring of 3.
        (
            PlanHeader {
                island: 1,
                ..base(&good)
            },
            good.clone(),
            "not_neighbour",
        ),
        // From a true sender, but with genes that do not hash to what the header says.
        (
            PlanHeader {
                island: 2,
                plan_hash: 1,
                ..base(&good)
            },
            good.clone(),
            "hash",
        ),
        // From a true sender, well formed, but claiming a fitness its plan does not have: the
        // island simulates it again and refuses it.
        (
            PlanHeader {
                island: 2,
                rank: 1,
                of: 2,
                fitness: 1.0e9,
                reached: 1,
                ..base(&good)
            },
            good.clone(),
            "fitness",
        ),
    ];
    for (h, g, _) in &cases {
        // `send_plan` sets len and plan_hash from the genes: write the header by hand.
        let mut sample = inbox.loan_slice_uninit(g.len()).expect("loan");
        *sample.user_header_mut() = *h;
        let sample = sample.write_from_slice(g);
        assert_eq!(
            sample.send().expect("send"),
            1,
            "the island's inbox took it"
        );
    }
    wake.notify().expect("notify");
    // A forged best plan for the coordinator: reaching the goal with a fitness of 1e9.
    let best = layout
        .best(&node)
        .expect("best")
        .publisher()
        .expect("publisher");
    let mut forged = PlanHeader::new(MessageKind::Best, layout.run_id, 0, 1, 1.0e9, 5, &good);
    forged.reached = 1;
    assert_eq!(
        ipc::send_plan(&best, forged, &good).expect("send"),
        1,
        "the coordinator took it"
    );
    let status = wait_for(&mut child, LIMIT).expect("the run ends");
    assert!(matches!(status.code(), Some(0 | 1)), "{status:?}");
    let err = std::fs::read_to_string(dir.join("run.err")).unwrap_or_default();
    assert!(
        err.contains("refused a best-plan report") && err.contains("fitness"),
        "the coordinator did not refuse the forged best plan: {err}"
    );
    let log = read_jsonl(&log0);
    let refused: Vec<&str> = events(&log, "received")
        .into_iter()
        .filter(|r| r["accepted"] == false && r["generation"] == 10_000)
        .filter_map(|r| r["reason"].as_str())
        .collect();
    let want: Vec<&str> = cases.iter().map(|c| c.2).collect();
    assert_eq!(refused, want);
    // The island kept running to the end, and the refusals are counted.
    assert_eq!(events(&log, "progress").len() as u64, gens);
    let v = json(&dir.join("plan.json"));
    assert_eq!(v["faults"]["migrants_refused"], cases.len());
    assert_eq!(v["verified"], true);
    assert!(v["fitness"].as_f64().unwrap_or(f64::MAX) < 1.0e9, "{v}");
}

/// Waits until `island`'s log shows `n` generations.
fn wait_generations(dir: &Path, island: u32, n: usize) -> bool {
    let path = dir.join(format!("island-{island}.jsonl"));
    wait_until(Duration::from_secs(120), || {
        events(&read_jsonl(&path), "progress").len() >= n
    })
}

fn child_named(pid: u32, what: &str) -> Option<u32> {
    children(pid)
        .into_iter()
        .find(|(_, cmd)| cmd.contains(what))
        .map(|(p, _)| p)
}

#[test]
fn deterministic_mode_gives_the_same_plan_with_one_or_two_workers_a_killed_or_a_stopped_one() {
    let _s = serial();
    let dir = scratch("determinism");
    let sc = scenario(&dir, short_walk(2));
    let (code, one) = plan(
        &dir,
        &sc,
        &run_name("d1"),
        &["--seed", "4", "--workers", "1"],
    );
    assert_eq!(code, Some(0), "the short walk is reached");
    let (_, two) = plan(
        &dir,
        &sc,
        &run_name("d2"),
        &["--seed", "4", "--workers", "2"],
    );
    let (_, inproc) = plan(&dir, &sc, &run_name("d0"), &["--seed", "4", "--in-process"]);
    for v in [&two, &inproc] {
        assert_eq!(v["plan"], one["plan"]);
        assert_eq!(v["evaluations"], one["evaluations"]);
        assert_eq!(v["generations"], one["generations"]);
    }
    // A worker SIGKILLed mid-run.
    let name = run_name("dk");
    let mut child = start_plan(
        &dir,
        &sc,
        &name,
        &["--seed", "4", "--workers", "2"],
        "killed",
    );
    assert!(wait_generations(&dir, 0, 5));
    let w = child_named(child.id(), "selfplan-sim-worker").expect("a worker");
    signal(w, "-KILL");
    let status = wait_for(&mut child, LIMIT).expect("the run ends");
    assert_eq!(status.code(), Some(0));
    let killed = json(&dir.join("plan.json"));
    assert_eq!(killed["plan"], one["plan"]);
    assert_eq!(killed["evaluations"], one["evaluations"]);
    assert!(killed["faults"]["workers_restarted"].as_u64() >= Some(1));
    // A worker SIGSTOPped past the deadline: its plans go to the other, and the coordinator
    // kills it (it has not said it is alive) and starts another.
    let name = run_name("ds");
    let mut child = start_plan(
        &dir,
        &sc,
        &name,
        &["--seed", "4", "--workers", "2", "--worker-deadline", "0.5"],
        "stopped",
    );
    assert!(wait_generations(&dir, 0, 3));
    let w = child_named(child.id(), "selfplan-sim-worker").expect("a worker");
    signal(w, "-STOP");
    let hung = wait_until(Duration::from_secs(60), || {
        island_logs(&dir, 2).iter().any(|l| {
            l.iter()
                .any(|e| e["status"] == "hung" || e["status"] == "lost")
        })
    });
    // Killed by the coordinator by now, most likely; if not, let it go.
    let _ = std::process::Command::new("kill")
        .args(["-CONT", &w.to_string()])
        .status();
    assert!(
        hung,
        "no island gave up on the stopped worker (hung, or lost when the coordinator killed it)"
    );
    let status = wait_for(&mut child, LIMIT).expect("the run ends");
    assert_eq!(status.code(), Some(0));
    let stopped = json(&dir.join("plan.json"));
    assert_eq!(stopped["plan"], one["plan"]);
    assert_eq!(stopped["evaluations"], one["evaluations"]);
    assert!(
        stopped["faults"]["plans_retried"].as_u64() >= Some(1),
        "{stopped}"
    );
    assert!(
        stopped["faults"]["workers_restarted"].as_u64() >= Some(1),
        "the stopped worker was not replaced: {stopped}"
    );
}

#[test]
fn asynchronous_mode_runs_without_barriers_and_verifies_its_plan() {
    let _s = serial();
    let dir = scratch("async");
    // Bounded: an asynchronous run depends on scheduling, so it may miss the goal; it must still
    // end within its generations and verify the plan it writes.
    let short = short_walk(3);
    let sc = scenario(&dir, move |s| {
        short(s).replace("max_generations = 2000", "max_generations = 300")
    });
    let (code, v) = plan(&dir, &sc, &run_name("async"), &["--seed", "2", "--async"]);
    assert!(matches!(code, Some(0 | 1)), "{code:?}");
    assert_eq!(
        code == Some(0),
        v["reached"] == true,
        "exit code follows the goal"
    );
    assert_eq!(v["mode"], "async");
    assert_eq!(v["verified"], true);
    assert!(
        v["generations"].as_u64().expect("generations") <= 300,
        "{v}"
    );
    assert!(v["evaluations"].as_u64().expect("evaluations") > 0, "{v}");
}

#[test]
fn a_plan_that_keeps_crashing_workers_is_quarantined_and_the_run_goes_on() {
    let _s = serial();
    let dir = scratch("crash");
    let sc = scenario(&dir, fixed_walk(20, 2));
    let (_, v) = plan(
        &dir,
        &sc,
        &run_name("crash"),
        &[
            "--seed",
            "8",
            "--workers",
            "2",
            "--fault-crash-modulo",
            "400",
        ],
    );
    assert_eq!(v["generations"], 20);
    assert_eq!(v["verified"], true);
    let f = &v["faults"];
    assert!(f["plans_quarantined"].as_u64() >= Some(1), "{f}");
    assert!(f["workers_restarted"].as_u64() >= Some(3), "{f}");
}

#[test]
fn a_killed_island_is_reported_and_the_others_go_on_to_the_end() {
    let _s = serial();
    let dir = scratch("island-kill");
    let gens = 120;
    let sc = scenario(&dir, fixed_walk(gens, 3));
    let mut child = start_plan(
        &dir,
        &sc,
        &run_name("ik"),
        &["--seed", "9", "--workers", "2"],
        "run",
    );
    assert!(wait_generations(&dir, 1, 10));
    let victim = child_named(child.id(), "--island 1").expect("island 1");
    signal(victim, "-KILL");
    let status = wait_for(&mut child, LIMIT).expect("the run ends");
    assert!(matches!(status.code(), Some(0 | 1)), "{status:?}");
    let v = json(&dir.join("plan.json"));
    assert_eq!(v["faults"]["islands_lost"], serde_json::json!([1]));
    assert_eq!(v["verified"], true);
    let logs = island_logs(&dir, 3);
    for i in [0, 2] {
        assert_eq!(
            events(&logs[i], "progress").len() as u64,
            gens,
            "island {i}"
        );
    }
    let err = std::fs::read_to_string(dir.join("run.err")).unwrap_or_default();
    assert!(err.contains("island 1 died"), "{err}");
}

#[test]
fn a_killed_coordinators_processes_exit_and_the_next_run_cleans_up() {
    let _s = serial();
    let dir = scratch("coordinator-kill");
    let before = ipc_files();
    let sc = scenario(&dir, fixed_walk(2000, 2));
    let name = run_name("ck");
    let mut child = start_plan(&dir, &sc, &name, &["--seed", "3", "--workers", "2"], "run");
    assert!(wait_generations(&dir, 0, 5));
    let kids: Vec<u32> = children(child.id()).into_iter().map(|(p, _)| p).collect();
    assert_eq!(kids.len(), 4, "2 islands and 2 workers");
    signal(child.id(), "-KILL");
    let _ = wait_for(&mut child, LIMIT);
    let gone = wait_until(Duration::from_secs(20), || kids.iter().all(|&k| !alive(k)));
    assert!(gone, "islands and workers outlived their coordinator");
    let run_dir = selfplan_e2e::run_root().join(format!("run-{name}"));
    assert!(run_dir.exists(), "a killed coordinator cannot clean up");
    // The next run starts normally and cleans the dead run's resources.
    let short = scratch("coordinator-kill-next");
    let sc = scenario(&short, short_walk(2));
    let (code, v) = plan(
        &short,
        &sc,
        &run_name("ck2"),
        &["--seed", "4", "--workers", "1"],
    );
    assert_eq!(code, Some(0));
    assert_eq!(v["verified"], true);
    assert!(!run_dir.exists(), "the dead run's directory is removed");
    let left: Vec<_> = ipc_files().difference(&before).cloned().collect();
    assert!(left.is_empty(), "iceoryx2 resources left behind: {left:?}");
}

#[test]
fn sigterm_stops_every_process_and_writes_the_best_plan_as_unfinished() {
    let _s = serial();
    let dir = scratch("sigterm");
    let before = ipc_files();
    let sc = scenario(&dir, fixed_walk(5000, 2));
    let mut child = start_plan(
        &dir,
        &sc,
        &run_name("term"),
        &["--seed", "3", "--workers", "2"],
        "run",
    );
    assert!(wait_generations(&dir, 0, 10));
    let kids: Vec<u32> = children(child.id()).into_iter().map(|(p, _)| p).collect();
    signal(child.id(), "-TERM");
    let status = wait_for(&mut child, LIMIT).expect("the run ends");
    assert!(matches!(status.code(), Some(0 | 1)), "{status:?}");
    assert!(kids.iter().all(|&k| !alive(k)), "every process exits");
    let v = json(&dir.join("plan.json"));
    assert_eq!(v["finished"], false);
    assert_eq!(v["stop_reason"], "interrupted");
    assert_eq!(v["verified"], true);
    let left: Vec<_> = ipc_files().difference(&before).cloned().collect();
    assert!(left.is_empty(), "iceoryx2 resources left behind: {left:?}");
}
