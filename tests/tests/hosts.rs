//! Runs across simulated hosts (network namespaces with their own iceoryx2 worlds, joined by
//! veth links; `deploy/sim-hosts.sh`), over Zenoh (QUIC, mutual TLS): migrants cross hosts exactly
//! once along the topology, one host and two give the same plan, an outsider is refused, a cut
//! link and a lost host behave as the README says. Needs root; without it (or without network
//! namespaces) each test says so and skips. Every wait is bounded.

use selfplan_e2e::{
    HostLine, Scratch, SimHosts, binary, make_certs, read_jsonl, run, run_file, scenario_from,
    scratch, serial, wait_for, wait_until,
};
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(300);

/// The 5 in step scenario in `dir`, with `edit` applied.
fn step(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    scenario_from(dir, "scenarios/step-5in.toml", edit)
}

/// A run of `max` generations, not stopping at the goal (so it lasts long enough for faults).
fn long(max: u64) -> impl Fn(String) -> String {
    move |s: String| {
        s.replace(
            "max_generations = 2000",
            &format!("max_generations = {max}"),
        )
        .replace("max_evaluations = 320000", "max_evaluations = 100000000")
        .replace("stop_on_goal = true", "stop_on_goal = false")
    }
}

/// A test's simulated hosts with a run of hosts a and b on the first two, its scratch directory
/// and the islands' log directory in it.
struct Two {
    dir: Scratch,
    hosts: SimHosts,
    runfile: PathBuf,
    log: PathBuf,
}

/// `n` simulated hosts for test `name` (`None`: they cannot be made here, said why), with the
/// run file of hosts a and b and a log directory.
fn two_hosts(name: &str, n: usize, lease_ms: u64, grace_s: f64) -> Option<Two> {
    let dir = scratch(&format!("hosts-{name}"));
    let hosts = SimHosts::new(name, n)?;
    let runfile = two_host_run(&hosts, &dir, lease_ms, grace_s);
    let log = dir.join("log");
    std::fs::create_dir_all(&log).expect("log dir");
    Some(Two {
        dir,
        hosts,
        runfile,
        log,
    })
}

/// Hosts a and b (2 islands and 1 worker each) of `hosts`, in a run file in `dir`.
fn two_host_run(hosts: &SimHosts, dir: &Path, lease_ms: u64, grace_s: f64) -> PathBuf {
    let line = |k: usize, name: &str| HostLine {
        name: name.into(),
        endpoint: format!("quic/{}:7447", hosts.addr(k)),
        islands: 2,
        workers: 1,
    };
    run_file(dir, &[line(0, "a"), line(1, "b")], lease_ms, grace_s)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("plan file")).expect("JSON")
}

fn text(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// The last generation island `i` logged progress for.
fn generation(log: &Path, i: u32) -> u64 {
    read_jsonl(&log.join(format!("island-{i}.jsonl")))
        .iter()
        .filter(|e| e["event"] == "progress")
        .filter_map(|e| e["generation"].as_u64())
        .max()
        .unwrap_or(0)
}

/// The single-host reference: the same islands on this host.
fn reference(dir: &Path, scenario: &Path, seed: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "plan",
        scenario.to_str().expect("utf-8"),
        "--islands",
        "4",
        "--workers",
        "2",
        "--seed",
        seed,
        "--out",
        "ref.json",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let r = run(&binary("selfplan"), &args, dir, LIMIT);
    assert!(matches!(r.code, Some(0 | 1)), "reference run: {}", r.stderr);
    json(&dir.join("ref.json"))
}

/// Starts b's agent and a's coordinator; returns (agent, coordinator).
fn start_run(
    hosts: &SimHosts,
    dir: &Path,
    scenario: &Path,
    runfile: &Path,
    extra: &[&str],
) -> (Child, Child) {
    let bin = binary("selfplan");
    let rf = runfile.to_str().expect("utf-8");
    let agent = start_agent(hosts, dir, runfile);
    let mut args = vec![
        "plan",
        scenario.to_str().expect("utf-8"),
        "--cluster",
        rf,
        "--out",
        "p.json",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let coordinator = hosts.start(0, &bin, &args, dir, "coordinator");
    (agent, coordinator)
}

/// Starts host b's agent, waiting up to 2 minutes for its coordinator.
fn start_agent(hosts: &SimHosts, dir: &Path, runfile: &Path) -> Child {
    let rf = runfile.to_str().expect("utf-8");
    hosts.start(
        1,
        &binary("selfplan"),
        &["agent", rf, "--host", "b", "--wait", "120"],
        dir,
        "agent",
    )
}

fn finish(mut agent: Child, mut coordinator: Child, dir: &Path) -> i32 {
    let status = wait_for(&mut coordinator, LIMIT);
    let a = wait_for(&mut agent, Duration::from_secs(30));
    let code = status.and_then(|s| s.code());
    assert!(
        matches!(code, Some(0 | 1)),
        "coordinator ended {status:?}:\n{}\nagent:\n{}",
        text(&dir.join("coordinator.err")),
        text(&dir.join("agent.err"))
    );
    assert!(
        a.is_some_and(|s| s.success()),
        "the agent did not exit cleanly after the run ({a:?}):\n{}",
        text(&dir.join("agent.err"))
    );
    code.unwrap_or(-1)
}

/// (from, to, generation, rank, plan hash) of every migrant sent, and of every one received.
type Key = (u64, u64, u64, u64, u64);

fn migrations(log: &Path, islands: u32) -> (Vec<Key>, Vec<Key>, Vec<u64>) {
    let mut sent = Vec::new();
    let mut received = Vec::new();
    let mut last = Vec::new();
    for i in 0..islands {
        let events = read_jsonl(&log.join(format!("island-{i}.jsonl")));
        last.push(generation(log, i));
        for e in &events {
            let k = |rank: &str| {
                (
                    e["from"].as_u64().unwrap_or(u64::MAX),
                    e["to"].as_u64().unwrap_or(u64::MAX),
                    e["generation"].as_u64().unwrap_or(u64::MAX),
                    e[rank].as_u64().unwrap_or(u64::MAX),
                    e["plan_hash"].as_u64().unwrap_or(u64::MAX),
                )
            };
            if e["event"] == "sent" {
                sent.push(k("rank"));
            } else if e["event"] == "received" {
                // Accepted or not, it arrived; its rank is not logged on acceptance, so the
                // position in the arrival order stands in and only (from, to, generation,
                // hash) is compared below.
                received.push(k("none"));
            }
        }
    }
    (sent, received, last)
}

/// Every migrant sent before the receiver's last generation arrived there exactly once.
fn assert_each_arrived_once(log: &Path, islands: u32) -> usize {
    let (sent, received, last) = migrations(log, islands);
    let mut checked = 0;
    for s in &sent {
        let (from, to, g, _, hash) = *s;
        if g >= last[to as usize] {
            continue; // the run ended before its barrier
        }
        let n = received
            .iter()
            .filter(|r| (r.0, r.1, r.2, r.4) == (from, to, g, hash))
            .count();
        let sent_alike = sent
            .iter()
            .filter(|x| (x.0, x.1, x.2, x.4) == (from, to, g, hash))
            .count();
        assert_eq!(
            n, sent_alike,
            "migrant {from}->{to} of generation {g} (hash {hash}) arrived {n} times, sent {sent_alike}"
        );
        checked += 1;
    }
    checked
}

#[test]
#[ignore = "needs root"]
fn two_hosts_give_the_plan_of_one_and_migrants_cross_hosts_exactly_once() {
    let _g = serial();
    let Some(Two {
        dir,
        hosts,
        runfile,
        log,
    }) = two_hosts("same-plan", 2, 1000, 30.0)
    else {
        return;
    };
    let scenario = step(&dir, |s| s);
    let reference = reference(&dir, &scenario, "3", &[]);
    let (agent, coordinator) = start_run(
        &hosts,
        &dir,
        &scenario,
        &runfile,
        &["--seed", "3", "--log", "log"],
    );
    // A sim-worker of host b dies: b's agent restarts it and tells the coordinator; the plan is
    // the same.
    assert!(
        wait_until(LIMIT, || generation(&log, 2) >= 5),
        "the run did not get going"
    );
    let worker = selfplan_e2e::children(agent.id())
        .into_iter()
        .find(|(_, cmd)| cmd.contains("worker.spec"))
        .map(|(pid, _)| pid);
    let worker = worker.expect("host b's sim-worker");
    selfplan_e2e::signal(worker, "-KILL");
    finish(agent, coordinator, &dir);
    let p = json(&dir.join("p.json"));
    assert!(
        p["faults"]["workers_restarted"].as_u64().unwrap_or(0) >= 1,
        "host b's worker restart was not reported: {}",
        p["faults"]
    );
    assert!(text(&dir.join("coordinator.err")).contains("host b: sim-worker 0 ended"));
    assert_eq!(
        p["plan"], reference["plan"],
        "2 hosts and 1 gave different plans"
    );
    assert_eq!(p["fitness"], reference["fitness"]);
    assert_eq!(p["generations"], reference["generations"]);
    assert_eq!(p["islands"], 4);
    assert_eq!(p["verified"], true);
    // Ring 0->1->2->3->0 with 0, 1 on a and 2, 3 on b: 1->2 and 3->0 cross hosts.
    let (sent, _, _) = migrations(&log, 4);
    for (from, to) in [(1, 2), (3, 0)] {
        assert!(
            sent.iter().any(|s| (s.0, s.1) == (from, to)),
            "no migrant went {from}->{to} across hosts"
        );
    }
    for s in &sent {
        assert_eq!((s.0 + 1) % 4, s.1, "a migrant left the ring: {s:?}");
    }
    let checked = assert_each_arrived_once(&log, 4);
    assert!(checked >= 8, "only {checked} migrants to check");
    assert_eq!(p["faults"]["network"]["refused"], 0);
    drop(hosts);
}

/// `dir/<name>` with `ca.pem`, `cert.pem`, `key.pem` for the probe.
fn identity(dir: &Path, name: &str, certs: &Path, host: &str) -> PathBuf {
    let d = dir.join(name);
    std::fs::create_dir_all(&d).expect("dir");
    for (from, to) in [
        ("ca.pem".to_string(), "ca.pem"),
        (format!("{host}.pem"), "cert.pem"),
        (format!("{host}.key"), "key.pem"),
    ] {
        std::fs::copy(certs.join(from), d.join(to)).expect("copy certificate");
    }
    d
}

fn probe(hosts: &SimHosts, k: usize, dir: &Path, args: &[&str]) -> serde_json::Value {
    let out = hosts
        .command(k, &binary("selfplan"), args, dir)
        .output()
        .expect("probe");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "probe failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.trim()).expect("probe output")
}

#[test]
#[ignore = "needs root"]
fn a_peer_without_the_runs_credentials_cannot_connect() {
    let _g = serial();
    let Some(Two {
        dir,
        hosts,
        runfile,
        ..
    }) = two_hosts("outsider", 3, 1000, 30.0)
    else {
        return;
    };
    let bin = binary("selfplan");
    let rf = runfile.to_str().expect("utf-8");
    let mut agent = hosts.start(
        1,
        &bin,
        &["agent", rf, "--host", "b", "--wait", "60"],
        &dir,
        "agent",
    );
    assert!(
        wait_until(Duration::from_secs(30), || text(&dir.join("agent.err"))
            .contains("waiting for the coordinator")),
        "the agent did not start: {}",
        text(&dir.join("agent.err"))
    );
    let target = format!("quic/{}:7447", hosts.addr(1));
    // Another CA's certificate, with the right host name in it.
    make_certs(&dir.join("other"), &["b"]);
    // An outsider trusts the run's CA (its certificate is no secret) and presents: nothing;
    // another CA's certificate with the right host name in it; the run's own (the control).
    let anonymous = dir.join("anonymous");
    std::fs::create_dir_all(&anonymous).expect("dir");
    std::fs::copy(dir.join("certs/ca.pem"), anonymous.join("ca.pem")).expect("copy");
    let forged = identity(&dir, "forged", &dir.join("other"), "b");
    std::fs::copy(dir.join("certs/ca.pem"), forged.join("ca.pem")).expect("copy");
    let genuine = identity(&dir, "genuine", &dir.join("certs"), "b");
    let try_with = |d: &Path| {
        probe(
            &hosts,
            2,
            &dir,
            &[
                "probe",
                "outsider",
                "--connect",
                &target,
                "--tls-dir",
                d.to_str().expect("utf-8"),
                "--seconds",
                "3",
            ],
        )
    };
    let plain = try_with(&anonymous);
    let other_ca = try_with(&forged);
    // The same probe with the run's own credentials does connect: the refusals above are the
    // credentials', not the probe's.
    let insider = try_with(&genuine);
    assert_eq!(plain["peers"], 0, "a peer without TLS connected: {plain}");
    assert_eq!(plain["heard"], 0);
    assert_eq!(
        other_ca["peers"], 0,
        "a peer of another CA connected: {other_ca}"
    );
    assert_eq!(other_ca["heard"], 0);
    assert!(
        insider["peers"].as_u64().unwrap_or(0) >= 1,
        "the run's own credentials did not connect: {insider}"
    );
    // Nothing reached the agent: it still waits, and has started nothing.
    let err = text(&dir.join("agent.err"));
    assert!(!err.contains("started"), "{err}");
    selfplan_e2e::signal(agent.id(), "-TERM");
    let status = wait_for(&mut agent, Duration::from_secs(20));
    assert!(status.is_some_and(|s| s.success()), "agent: {status:?}");
}

/// An impostor listening at the coordinator's endpoint, where the agent dials: with another
/// CA's certificate of the right name it gets no link at all; with a certificate of the run's
/// CA (stolen, or of another run of the same CA) but without the run's key, it gets a link,
/// yet nothing it sends is taken in: the agent refuses its start order and says why.
#[test]
#[ignore = "needs root"]
fn an_impostor_at_the_coordinators_endpoint_is_not_believed() {
    let _g = serial();
    let Some(Two {
        dir,
        hosts,
        runfile,
        ..
    }) = two_hosts("impostor", 2, 1000, 30.0)
    else {
        return;
    };
    let bin = binary("selfplan");
    let rf = runfile.to_str().expect("utf-8");
    let mut agent = hosts.start(
        1,
        &bin,
        &["agent", rf, "--host", "b", "--wait", "60"],
        &dir,
        "agent",
    );
    assert!(
        wait_until(Duration::from_secs(30), || text(&dir.join("agent.err"))
            .contains("waiting for the coordinator")),
        "the agent did not start: {}",
        text(&dir.join("agent.err"))
    );
    let at = format!("quic/{}:7447", hosts.addr(0));
    make_certs(&dir.join("other"), &["a"]);
    let other_ca = identity(&dir, "other-ca", &dir.join("other"), "a");
    let stolen = identity(&dir, "stolen", &dir.join("certs"), "a");
    let listen_with = |d: &Path| {
        probe(
            &hosts,
            0,
            &dir,
            &[
                "probe",
                "outsider",
                "--listen",
                &at,
                "--agent",
                "b",
                "--tls-dir",
                d.to_str().expect("utf-8"),
                "--seconds",
                "5",
            ],
        )
    };
    let o = listen_with(&other_ca);
    assert_eq!(
        o["peers"], 0,
        "the agent linked to another CA's impostor: {o}"
    );
    assert_eq!(o["answers"], 0, "{o}");
    let s = listen_with(&stolen);
    assert!(
        s["peers"].as_u64().unwrap_or(0) >= 1,
        "the run CA's certificate did not link (the control): {s}"
    );
    assert_eq!(s["answers"], 0, "the agent believed an impostor: {s}");
    assert!(s["refusals"].as_u64().unwrap_or(0) >= 1, "{s}");
    let err = text(&dir.join("agent.err"));
    assert!(
        err.contains("not tagged with the run's key"),
        "the agent did not say why it refused: {err}"
    );
    assert!(!err.contains("started"), "{err}");
    selfplan_e2e::signal(agent.id(), "-TERM");
    let status = wait_for(&mut agent, Duration::from_secs(20));
    assert!(status.is_some_and(|st| st.success()), "agent: {status:?}");
}

#[test]
#[ignore = "needs root"]
fn a_cut_link_holds_a_deterministic_run_which_then_gives_the_uncut_plan() {
    let _g = serial();
    let Some(Two {
        dir,
        hosts,
        runfile,
        log,
    }) = two_hosts("cut", 3, 500, 120.0)
    else {
        return;
    };
    let scenario = step(&dir, long(200));
    let reference = reference(&dir, &scenario, "5", &[]);
    // An authenticated peer outside the run (its CA signed it) will send garbage.
    make_certs(&dir.join("certs"), &["c"]);
    let c_identity = identity(&dir, "c", &dir.join("certs"), "c");
    let (agent, coordinator) = start_run(
        &hosts,
        &dir,
        &scenario,
        &runfile,
        &["--seed", "5", "--log", "log", "--run", "cutrun"],
    );
    assert!(
        wait_until(LIMIT, || generation(&log, 0) >= 20),
        "the run did not get going: {}",
        text(&dir.join("coordinator.err"))
    );
    hosts.cut(1);
    assert!(
        wait_until(Duration::from_secs(30), || text(
            &dir.join("coordinator.err")
        )
        .contains("host b is unreachable")),
        "the coordinator did not report the cut: {}",
        text(&dir.join("coordinator.err"))
    );
    assert!(text(&dir.join("coordinator.err")).contains("the run waits"));
    // Island 0 takes island 3's migrants (host b): it stops at its next barrier.
    let g1 = generation(&log, 0);
    std::thread::sleep(Duration::from_secs(3));
    let g2 = generation(&log, 0);
    assert!(
        g2 <= g1 + 20,
        "island 0 went from {g1} to {g2} without its migrants"
    );
    // Garbage from an authenticated peer outside the run is refused and counted.
    let garbage = probe(
        &hosts,
        2,
        &dir,
        &[
            "probe",
            "outsider",
            "--connect",
            &format!("quic/{}:7447", hosts.addr(0)),
            "--tls-dir",
            c_identity.to_str().expect("utf-8"),
            "--run",
            "cutrun",
            "--seconds",
            "2",
        ],
    );
    assert!(garbage["put"].as_u64().unwrap_or(0) > 0);
    hosts.mend(1);
    assert!(
        wait_until(Duration::from_secs(60), || text(
            &dir.join("coordinator.err")
        )
        .contains("host b is reachable again")),
        "the coordinator did not see the link return: {}",
        text(&dir.join("coordinator.err"))
    );
    finish(agent, coordinator, &dir);
    let p = json(&dir.join("p.json"));
    // Every migrant arrived once (a lost or doubled one would change the search).
    assert_eq!(p["plan"], reference["plan"], "the cut changed the plan");
    assert_eq!(p["fitness"], reference["fitness"]);
    assert_eq!(p["generations"], 200);
    assert_each_arrived_once(&log, 4);
    let refused = p["faults"]["network"]["refused"].as_u64().unwrap_or(0);
    assert!(refused > 0, "the garbage was not refused: {}", p["faults"]);
    assert_eq!(p["faults"]["migrants_refused"], 0);
}

#[test]
#[ignore = "needs root"]
fn a_cut_link_does_not_hold_an_asynchronous_run() {
    let _g = serial();
    let Some(Two {
        dir,
        hosts,
        runfile,
        log,
    }) = two_hosts("cutasync", 2, 500, 120.0)
    else {
        return;
    };
    let scenario = step(&dir, long(100_000));
    let (agent, mut coordinator) = start_run(
        &hosts,
        &dir,
        &scenario,
        &runfile,
        &["--seed", "5", "--log", "log", "--async"],
    );
    assert!(
        wait_until(LIMIT, || generation(&log, 0) >= 20),
        "the run did not get going"
    );
    hosts.cut(1);
    assert!(
        wait_until(Duration::from_secs(30), || text(
            &dir.join("coordinator.err")
        )
        .contains("host b is unreachable")),
        "the coordinator did not report the cut"
    );
    // Both sides go on: island 0 (host a) and island 2 (host b) pass several barriers.
    let (a1, b1) = (generation(&log, 0), generation(&log, 2));
    assert!(
        wait_until(Duration::from_secs(60), || generation(&log, 0) >= a1 + 60
            && generation(&log, 2) >= b1 + 60),
        "islands waited during the cut: island 0 {a1} -> {}, island 2 {b1} -> {}",
        generation(&log, 0),
        generation(&log, 2)
    );
    hosts.mend(1);
    assert!(
        wait_until(Duration::from_secs(60), || text(
            &dir.join("coordinator.err")
        )
        .contains("host b is reachable again")),
        "the link did not return"
    );
    selfplan_e2e::signal(coordinator.id(), "-INT");
    let _ = wait_for(&mut coordinator, LIMIT);
    finish(agent, coordinator, &dir);
    let p = json(&dir.join("p.json"));
    assert_eq!(p["verified"], true);
    // No migrant counted twice after the reconnection: never more arrivals of a plan than
    // sendings (an island may send one plan at two ranks).
    let (sent, received, _) = migrations(&log, 4);
    let key = |x: &Key| (x.0, x.1, x.2, x.4);
    for r in &received {
        let got = received.iter().filter(|x| key(x) == key(r)).count();
        let gave = sent.iter().filter(|x| key(x) == key(r)).count();
        assert!(
            got <= gave,
            "migrant {r:?} arrived {got} times, sent {gave}"
        );
    }
    assert!(!received.is_empty());
}

#[test]
#[ignore = "needs root"]
fn a_lost_host_is_reported_and_the_run_finishes_without_it() {
    let _g = serial();
    let Some(Two {
        dir,
        hosts,
        runfile,
        log,
    }) = two_hosts("lost", 2, 500, 2.0)
    else {
        return;
    };
    let scenario = step(&dir, long(150));
    let (mut agent, mut coordinator) = start_run(
        &hosts,
        &dir,
        &scenario,
        &runfile,
        &["--seed", "7", "--log", "log"],
    );
    assert!(
        wait_until(LIMIT, || generation(&log, 0) >= 20),
        "the run did not get going"
    );
    hosts.kill(1);
    let _ = wait_for(&mut agent, Duration::from_secs(10));
    let status = wait_for(&mut coordinator, LIMIT);
    let err = text(&dir.join("coordinator.err"));
    assert!(
        matches!(status.and_then(|s| s.code()), Some(0 | 1)),
        "{status:?}: {err}"
    );
    assert!(err.contains("host b is unreachable"), "{err}");
    assert!(err.contains("host b lost"), "{err}");
    let p = json(&dir.join("p.json"));
    assert_eq!(p["faults"]["hosts_lost"], serde_json::json!(["b"]));
    let lost = p["faults"]["islands_lost"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    assert!(
        lost.contains(&2.into()) && lost.contains(&3.into()),
        "{}",
        p["faults"]
    );
    assert_eq!(p["verified"], true);
    assert_eq!(
        p["generations"], 150,
        "the rest of the run did not go on to the end"
    );
}

#[test]
#[ignore = "needs root"]
fn agents_stop_their_processes_when_the_coordinators_host_is_lost() {
    let _g = serial();
    let Some(Two {
        dir,
        hosts,
        runfile,
        log,
    }) = two_hosts("coordlost", 2, 500, 2.0)
    else {
        return;
    };
    let scenario = step(&dir, long(100_000));
    let (mut agent, mut coordinator) = start_run(
        &hosts,
        &dir,
        &scenario,
        &runfile,
        &["--seed", "7", "--log", "log"],
    );
    assert!(
        wait_until(LIMIT, || generation(&log, 2) >= 20),
        "the run did not get going"
    );
    assert!(
        hosts.processes(1) >= 3,
        "b should run its agent, 2 islands and a worker"
    );
    hosts.kill(0);
    let _ = wait_for(&mut coordinator, Duration::from_secs(10));
    let status = wait_for(&mut agent, Duration::from_secs(60));
    let err = text(&dir.join("agent.err"));
    assert!(
        status.is_some_and(|s| s.success()),
        "agent: {status:?}: {err}"
    );
    assert!(err.contains("unreachable for"), "{err}");
    assert!(
        wait_until(Duration::from_secs(10), || hosts.processes(1) == 0),
        "processes left on host b after its agent exited"
    );
}

#[test]
#[ignore = "needs root"]
fn a_run_across_hosts_resumes_from_its_checkpoint_to_the_uninterrupted_plan() {
    let _g = serial();
    let Some(Two {
        dir,
        hosts,
        runfile,
        log,
    }) = two_hosts("resume", 2, 500, 2.0)
    else {
        return;
    };
    let scenario = step(&dir, long(120));
    let expected = reference(&dir, &scenario, "7", &[]);
    let (mut agent, mut coordinator) = start_run(
        &hosts,
        &dir,
        &scenario,
        &runfile,
        &[
            "--seed",
            "7",
            "--log",
            "log",
            "--checkpoint",
            "run.ck",
            "--checkpoint-every",
            "20",
        ],
    );
    let ck = dir.join("run.ck");
    assert!(
        wait_until(LIMIT, || ck.exists()),
        "no checkpoint: {}",
        text(&dir.join("coordinator.err"))
    );
    assert!(
        generation(&log, 0) < 120,
        "the run ended before it was stopped"
    );
    // The coordinator's host goes down; b's agent gives up on it.
    hosts.kill(0);
    let _ = wait_for(&mut coordinator, Duration::from_secs(10));
    let _ = wait_for(&mut agent, Duration::from_secs(60));
    assert!(!dir.join("p.json").exists(), "stopped before its end");
    // The run again, from the checkpoint: b's agent waits for it, a resumes.
    let agent = start_agent(&hosts, &dir, &runfile);
    let resumed = hosts.start(
        0,
        &binary("selfplan"),
        &["resume", "run.ck", "--out", "resumed.json", "--quiet"],
        &dir,
        "coordinator",
    );
    finish(agent, resumed, &dir);
    let got = json(&dir.join("resumed.json"));
    for key in ["plan", "evaluations", "generations", "fitness"] {
        assert_eq!(got[key], expected[key], "{key}");
    }
}
