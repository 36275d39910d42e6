//! The chaos soak: a deterministic run during which sim-workers are SIGKILLed and SIGSTOPped
//! (some for longer than the worker deadline, so the coordinator kills them) at random, seeded
//! moments; the plan, evaluations and generations must equal the undisturbed run's bit for bit,
//! and the islands' logs must show every migrant sent once and received once. Then islands are
//! killed at random moments: the run completes, the lost islands are reported, and nothing is
//! received twice.
//!
//! CI runs a short soak. The long one (BENCHMARKS, "Chaos soak", measured before incremental
//! evaluation; with it, a run of the same length needs about 5x the generations):
//! `SELFPLAN_CHAOS_FAULTS=60 SELFPLAN_CHAOS_GENERATIONS=2000 cargo test --release -p selfplan-e2e --test chaos -- --nocapture`.

use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use selfplan_e2e::{
    alive, binary, children, fixed_walk, read_jsonl, run, scenario, scratch, serial, signal, start,
    wait_for, wait_until,
};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

const LIMIT: Duration = Duration::from_secs(1200);

fn env(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_default()).unwrap_or(Value::Null)
}

fn args<'a>(sc: &'a str, log: &'a str, run_name: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "plan",
        sc,
        "--seed",
        "5",
        "--workers",
        "2",
        "--worker-deadline",
        "1",
        "--run",
        run_name,
        "--log",
        log,
        "--out",
        out,
        "--quiet",
    ]
}

/// Migrants by (from, to, generation, plan hash): how many were sent and how many received
/// (accepted or not), over the logs of `islands` islands in `log`, and each island's last
/// generation. Also the received lines refused as duplicates.
type Key = (u64, u64, u64, u64);

struct Migrations {
    sent: BTreeMap<Key, usize>,
    received: BTreeMap<Key, usize>,
    last: Vec<u64>,
    duplicates: usize,
}

fn migrations(log: &Path, islands: u32) -> Migrations {
    let mut m = Migrations {
        sent: BTreeMap::new(),
        received: BTreeMap::new(),
        last: Vec::new(),
        duplicates: 0,
    };
    for i in 0..islands {
        let events = read_jsonl(&log.join(format!("island-{i}.jsonl")));
        let last = events
            .iter()
            .filter(|e| e["event"] == "progress")
            .filter_map(|e| e["generation"].as_u64())
            .max()
            .unwrap_or(0);
        m.last.push(last);
        for e in &events {
            let k = (
                e["from"].as_u64().unwrap_or(u64::MAX),
                e["to"].as_u64().unwrap_or(u64::MAX),
                e["generation"].as_u64().unwrap_or(u64::MAX),
                e["plan_hash"].as_u64().unwrap_or(u64::MAX),
            );
            if e["event"] == "sent" {
                *m.sent.entry(k).or_default() += 1;
            } else if e["event"] == "received" {
                *m.received.entry(k).or_default() += 1;
                if e["reason"] == "duplicate" {
                    m.duplicates += 1;
                }
            }
        }
    }
    m
}

/// Every migrant sent to a live island before its last generation was received there exactly
/// as often as it was sent; returns how many were checked.
fn assert_sent_once_received_once(m: &Migrations, lost: &[u64]) -> usize {
    let mut checked = 0;
    for (k, &n) in &m.sent {
        let (from, to, g, _) = *k;
        if lost.contains(&to) || lost.contains(&from) || g >= m.last[to as usize] {
            continue;
        }
        assert_eq!(
            m.received.get(k).copied().unwrap_or(0),
            n,
            "migrant {k:?} from {from} to {to} at {g}: sent {n} time(s)"
        );
        checked += n;
    }
    assert_eq!(m.duplicates, 0, "migrants received twice");
    checked
}

/// Worker processes of the run whose coordinator is `pid`.
fn workers(pid: u32) -> Vec<u32> {
    children(pid)
        .into_iter()
        .filter(|(_, cmd)| cmd.contains("selfplan-sim-worker"))
        .map(|(p, _)| p)
        .collect()
}

fn islands_of(pid: u32) -> Vec<(u32, u32)> {
    children(pid)
        .into_iter()
        .filter_map(|(p, cmd)| {
            let n = cmd.split("--island ").nth(1)?.split_whitespace().next()?;
            Some((p, n.parse().ok()?))
        })
        .collect()
}

#[test]
fn workers_killed_and_stopped_at_random_change_nothing() {
    let _s = serial();
    let faults = env("SELFPLAN_CHAOS_FAULTS", 12);
    // Long enough for every fault at CI's pace: incremental evaluation made 800 generations
    // too short (the run ended after 4 of 12 faults), and the faster islands the walk's
    // 320,000 evaluations (11 of 12): the generations bound the run, not the evaluations.
    let gens = env("SELFPLAN_CHAOS_GENERATIONS", 8000);
    let dir = scratch("chaos-workers");
    let walk = fixed_walk(gens, 3);
    let sc = scenario(&dir, move |s| {
        walk(s).replace("max_evaluations = 320000", "max_evaluations = 100000000")
    });
    let sc = sc.to_str().expect("utf-8");
    for d in ["ref", "chaos"] {
        std::fs::create_dir_all(dir.join(d)).expect("log dir");
    }
    let name = format!("t{}-chaos-ref", std::process::id());
    let started = Instant::now();
    let r = run(
        &binary("selfplan"),
        &args(sc, "ref", &name, "ref.json"),
        &dir,
        LIMIT,
    );
    assert!(
        matches!(r.code, Some(0 | 1)),
        "undisturbed run: {}",
        r.stderr
    );
    let undisturbed_s = started.elapsed().as_secs_f64();
    let reference = json(&dir.join("ref.json"));

    let name = format!("t{}-chaos", std::process::id());
    let mut child = start(
        &binary("selfplan"),
        &args(sc, "chaos", &name, "chaos.json"),
        &dir,
        "chaos",
    );
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let (mut kills, mut stops, mut long_stops) = (0u64, 0u64, 0u64);
    let started = Instant::now();
    assert!(
        wait_until(Duration::from_secs(60), || !workers(child.id()).is_empty()),
        "no worker started"
    );
    while kills + stops < faults && alive(child.id()) {
        std::thread::sleep(Duration::from_secs_f64(rng.random_range(0.1..0.5)));
        let ws = workers(child.id());
        if ws.is_empty() {
            continue;
        }
        let w = ws[rng.random_range(0..ws.len())];
        if rng.random_bool(0.5) {
            signal(w, "-KILL");
            kills += 1;
        } else {
            // Stopped for up to 2 s: past the 1 s deadline the coordinator kills it.
            let pause = rng.random_range(0.2..2.0);
            signal(w, "-STOP");
            std::thread::sleep(Duration::from_secs_f64(pause));
            // Past the deadline the coordinator has killed it: then there is nobody to wake.
            let _ = std::process::Command::new("kill")
                .args(["-CONT", &w.to_string()])
                .stderr(std::process::Stdio::null())
                .status();
            stops += 1;
            if pause > 1.0 {
                long_stops += 1;
            }
        }
    }
    let status = wait_for(&mut child, LIMIT).expect("the disturbed run ends");
    let disturbed_s = started.elapsed().as_secs_f64();
    assert!(matches!(status.code(), Some(0 | 1)), "{status:?}");
    assert_eq!(
        kills + stops,
        faults,
        "the run ended before every fault was injected: make it longer"
    );
    let chaos = json(&dir.join("chaos.json"));
    for k in [
        "plan",
        "fitness",
        "evaluations",
        "generations",
        "simulations",
    ] {
        assert_eq!(
            chaos[k], reference[k],
            "{k} differs from the undisturbed run's"
        );
    }
    assert_eq!(chaos["verified"], true);
    let restarted = chaos["faults"]["workers_restarted"].as_u64().unwrap_or(0);
    assert!(restarted >= kills, "{restarted} restarts for {kills} kills");
    let m = migrations(&dir.join("chaos"), 3);
    let checked = assert_sent_once_received_once(&m, &[]);
    assert!(checked > 0, "no migration was checked");
    println!(
        "chaos workers: {faults} faults injected ({kills} SIGKILL, {stops} SIGSTOP of which {long_stops} past the deadline), all survived; {restarted} worker restarts; evaluations {} = undisturbed ({} lost); {checked} migrants sent once and received once; {disturbed_s:.1} s vs {undisturbed_s:.1} s undisturbed",
        chaos["evaluations"],
        reference["evaluations"].as_u64().unwrap_or(0) - chaos["evaluations"].as_u64().unwrap_or(0)
    );
}

#[test]
fn islands_killed_at_random_are_reported_and_nothing_is_received_twice() {
    let _s = serial();
    // Long enough for both kills (up to 2 s apart) at CI's pace with incremental evaluation.
    let gens = env("SELFPLAN_CHAOS_GENERATIONS", 1500);
    let dir = scratch("chaos-islands");
    let sc = scenario(&dir, fixed_walk(gens, 4));
    let sc = sc.to_str().expect("utf-8");
    std::fs::create_dir_all(dir.join("log")).expect("log dir");
    let name = format!("t{}-chaos-islands", std::process::id());
    let mut child = start(
        &binary("selfplan"),
        &args(sc, "log", &name, "plan.json"),
        &dir,
        "run",
    );
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut killed: Vec<u64> = Vec::new();
    assert!(
        wait_until(Duration::from_secs(60), || islands_of(child.id()).len()
            == 4),
        "the islands did not start"
    );
    while killed.len() < 2 && alive(child.id()) {
        std::thread::sleep(Duration::from_secs_f64(rng.random_range(0.5..2.0)));
        let live = islands_of(child.id());
        if live.len() <= 2 {
            continue;
        }
        let (pid, island) = live[rng.random_range(0..live.len())];
        signal(pid, "-KILL");
        killed.push(u64::from(island));
    }
    let status = wait_for(&mut child, LIMIT).expect("the run ends");
    assert!(matches!(status.code(), Some(0 | 1)), "{status:?}");
    assert_eq!(
        killed.len(),
        2,
        "the run ended before both islands were killed"
    );
    killed.sort_unstable();
    let v = json(&dir.join("plan.json"));
    let lost: Vec<u64> = v["faults"]["islands_lost"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_u64).collect())
        .unwrap_or_default();
    assert_eq!(lost, killed, "the lost islands are reported");
    assert_eq!(v["verified"], true);
    let m = migrations(&dir.join("log"), 4);
    for (k, &n) in &m.received {
        let sent = m.sent.get(k).copied().unwrap_or(0);
        // A killed sender's log may have lost its last lines (it was buffered when the signal
        // came): then all that is known is that it sends at most `migrants` (2) to a neighbour
        // a migration, two of them alike when its best two plans are the same genes.
        let most = if killed.contains(&k.0) {
            2
        } else {
            sent.max(1)
        };
        assert!(n <= most, "{k:?} received {n} times, sent {sent}");
    }
    let checked = assert_sent_once_received_once(&m, &killed);
    println!(
        "chaos islands: killed {killed:?}, reported lost {lost:?}; {checked} migrants between live islands sent once and received once; none received twice"
    );
}
