//! Fuzz targets on the stable toolchain (proptest): every decoder and parser that takes bytes
//! from outside the process, fed random inputs and mutations of valid ones. Each asserts no
//! panic, no hang (a per-case timeout) and, for what is refused, a named error.
//!
//! - the plan header and its ids (`check_plan`, an island's arrivals, a worker's and an island's
//!   acceptance of results);
//! - each iceoryx2 message (results, reports, orders) as the supervisor and tracker take them;
//! - the Zenoh envelope (`envelope::decode`, the stream's reassembly, the bridge's admission,
//!   the run key's tag check);
//! - the files: scenario, robot, inventory (macros), run file, plan file, and the spec files
//!   the children read.
//!
//! CI runs `SELFPLAN_FUZZ_CASES` cases per target (default 256); the long run is in
//! BENCHMARKS ("Fuzzing"): `SELFPLAN_FUZZ_CASES=100000 cargo test --release -p
//! selfplan-coordinator --test fuzz -- --nocapture` prints the inputs tried per target.

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use selfplan_coordinator::decide::supervise::{
    Admission, Deadlines, RunEvent, RunSupervisor, Side,
};
use selfplan_coordinator::formats::runkey::RunKey;
use selfplan_coordinator::{HostMap, RunFile, Scenario, read_plan};
use selfplan_island::{Arrivals, Dispatch, IslandSpec, StopRules};
use selfplan_proto::wire::envelope::{self, Body, Envelope, Inbound};
use selfplan_proto::wire::{Control, EvalResult, Report};
use selfplan_proto::{
    Inventory, MessageKind, ModuleId, PROTOCOL_VERSION, PlanHeader, PlanRules, check_plan,
};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

const RUN: u64 = 0x5e1f;

fn cases() -> u32 {
    std::env::var("SELFPLAN_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

/// Seconds one input may take before it counts as a hang.
const HANG_S: u64 = 10;

/// Runs `body` on `cases()` inputs of `strategy` and reports how many were tried. A watchdog
/// aborts the test process, printing the input, if one input takes more than [`HANG_S`].
fn fuzz<S: Strategy>(name: &str, strategy: S, body: impl Fn(S::Value) -> Result<(), TestCaseError>)
where
    S::Value: std::fmt::Debug,
{
    use std::sync::{Arc, Mutex};
    let tried = AtomicU64::new(0);
    let current: Arc<Mutex<Option<(std::time::Instant, String)>>> = Arc::new(Mutex::new(None));
    let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let watchdog = {
        let (current, done, name) = (Arc::clone(&current), Arc::clone(&done), name.to_string());
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(200));
                let hung = current.lock().ok().and_then(|c| {
                    c.as_ref()
                        .filter(|(t, _)| t.elapsed() > Duration::from_secs(HANG_S))
                        .map(|(_, input)| input.clone())
                });
                if let Some(input) = hung {
                    eprintln!("fuzz {name}: an input took more than {HANG_S} s (a hang): {input}");
                    std::process::abort();
                }
            }
        })
    };
    let mut runner = TestRunner::new(Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    });
    let result = runner.run(&strategy, |v| {
        tried.fetch_add(1, Ordering::Relaxed);
        if let Ok(mut c) = current.lock() {
            *c = Some((std::time::Instant::now(), format!("{v:?}")));
        }
        let r = body(v);
        if let Ok(mut c) = current.lock() {
            *c = None;
        }
        r
    });
    done.store(true, Ordering::Relaxed);
    let _ = watchdog.join();
    println!(
        "fuzz {name}: {} inputs, no failure",
        tried.load(Ordering::Relaxed)
    );
    if let Err(e) = result {
        panic!("fuzz {name}: {e}");
    }
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("selfplan-fuzz-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("a scratch directory");
    d
}

fn rules() -> PlanRules {
    PlanRules::new(RUN, 4, Inventory::paper().ids(), 1, 800)
}

/// Random bytes decoded into a value of `T` with postcard, as a generator of field values of
/// every kind (any bit pattern of a float, huge lengths, out-of-range enums as integers).
fn from_random<T: serde::de::DeserializeOwned + std::fmt::Debug>()
-> impl Strategy<Value = Option<T>> {
    proptest::collection::vec(any::<u8>(), 0..256).prop_map(|b| postcard::from_bytes(&b).ok())
}

fn genes() -> impl Strategy<Value = Vec<u16>> {
    let id = prop_oneof![0u16..1100, any::<u16>()];
    proptest::collection::vec(id, 0..1200)
}

/// One edit of a text: a character replaced, a range removed or repeated, a number replaced by
/// an extreme value, a line duplicated.
#[derive(Debug, Clone)]
enum Edit {
    Byte(usize, u8),
    Cut(usize, usize),
    Repeat(usize, usize),
    Number(usize, &'static str),
    Line(usize),
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    let extreme = prop_oneof![
        Just("1e308"),
        Just("-1e308"),
        Just("nan"),
        Just("inf"),
        Just("-0.0"),
        Just("0"),
        Just("-1"),
        Just("18446744073709551615"),
        Just("99999999999999999999999"),
        Just("4294967296"),
        Just("1e-320"),
        Just("\"x\""),
        Just("[]"),
    ];
    let edit = prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Byte(i, b)),
        (any::<usize>(), 0usize..40).prop_map(|(i, n)| Edit::Cut(i, n)),
        (any::<usize>(), 0usize..40).prop_map(|(i, n)| Edit::Repeat(i, n)),
        (any::<usize>(), extreme).prop_map(|(i, x)| Edit::Number(i, x)),
        any::<usize>().prop_map(Edit::Line),
    ];
    proptest::collection::vec(edit, 1..6)
}

fn apply(text: &str, edits: &[Edit]) -> Vec<u8> {
    let mut b = text.as_bytes().to_vec();
    for e in edits {
        if b.is_empty() {
            break;
        }
        match *e {
            Edit::Byte(i, x) => {
                let i = i % b.len();
                b[i] = x;
            }
            Edit::Cut(i, n) => {
                let i = i % b.len();
                let j = (i + n).min(b.len());
                b.drain(i..j);
            }
            Edit::Repeat(i, n) => {
                let i = i % b.len();
                let j = (i + n).min(b.len());
                let part = b[i..j].to_vec();
                b.splice(i..i, part);
            }
            Edit::Number(i, x) => {
                // The k-th number of the text (k = i mod count) becomes `x`.
                let s = String::from_utf8_lossy(&b).into_owned();
                let spans: Vec<(usize, usize)> = number_spans(&s);
                if let Some(&(a, z)) = spans.get(i % spans.len().max(1)) {
                    let mut t = s[..a].to_string();
                    t.push_str(x);
                    t.push_str(&s[z..]);
                    b = t.into_bytes();
                }
            }
            Edit::Line(i) => {
                let s = String::from_utf8_lossy(&b).into_owned();
                let lines: Vec<&str> = s.lines().collect();
                if !lines.is_empty() {
                    let k = i % lines.len();
                    let mut out: Vec<&str> = lines.clone();
                    out.insert(k, lines[k]);
                    b = out.join("\n").into_bytes();
                }
            }
        }
    }
    b
}

fn number_spans(s: &str) -> Vec<(usize, usize)> {
    let bytes = s.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i].is_ascii_digit() {
            let a = i;
            while i < bytes.len() && (bytes[i].is_ascii_digit() || b".eE-+_".contains(&bytes[i])) {
                i += 1;
            }
            out.push((a, i));
        } else {
            i += 1;
        }
    }
    out
}

#[test]
fn fuzz_plan_header_and_ids() {
    let rules = rules();
    let strategy = (from_random::<PlanHeader>(), genes(), 0u16..4);
    fuzz("plan header and ids", strategy, |(h, g, kind)| {
        let h = h.unwrap_or_default();
        let kind = match kind {
            0 => MessageKind::Migrant,
            1 => MessageKind::Evaluate,
            _ => MessageKind::Best,
        };
        if let Err(r) = check_plan(&h, &g, kind, &rules) {
            prop_assert!(!r.name().is_empty() && !r.to_string().is_empty());
        }
        let mut arrivals = Arrivals::new(rules.clone(), [0, 1, 2, 3]);
        if let Err(r) = arrivals.offer(&h, &g, &mut |_| h.evaluation()) {
            prop_assert!(!r.name().is_empty() && !r.to_string().is_empty());
        }
        for g in 0..4 {
            let _ = arrivals.missing(g);
            let _ = arrivals.take(g);
        }
        Ok(())
    });
}

#[test]
fn fuzz_mutations_of_a_valid_migrant() {
    let rules = rules();
    let strategy = (0usize..20, any::<u64>(), genes());
    fuzz("mutated migrants", strategy, |(field, value, g)| {
        let mut h = PlanHeader::new(MessageKind::Migrant, RUN, 1, 20, 1.5, 3, &[1, 101, 410]);
        h.of = 2;
        let genes: Vec<u16> = if field == 19 { g } else { vec![1, 101, 410] };
        let v32 = value as u32;
        match field {
            0 => h.version = value as u16,
            1 => h.kind = value as u16,
            2 => h.island = v32,
            3 => h.run = value,
            4 => h.generation = value,
            5 => h.fitness = f64::from_bits(value),
            6 => h.executed = v32,
            7 => h.len = v32,
            8 => h.plan_hash = value,
            9 => h.to = v32,
            10 => h.rank = value as u16,
            11 => h.of = value as u16,
            12 => h.energy = f64::from_bits(value),
            13 => h.distance = f64::from_bits(value),
            14 => h.stop_index = v32,
            15 => h.stop_module = value as u16,
            16 => h.constraint = value as u8,
            17 => h.reached = value as u8,
            _ => h.evaluations = value,
        }
        let mut arrivals = Arrivals::new(rules.clone(), [1]);
        match arrivals.offer(&h, &genes, &mut |_| h.evaluation()) {
            Ok(()) => prop_assert!(check_plan(&h, &genes, MessageKind::Migrant, &rules).is_ok()),
            Err(r) => prop_assert!(!r.name().is_empty()),
        }
        Ok(())
    });
}

#[test]
fn fuzz_results_reports_and_orders() {
    let strategy = (
        proptest::collection::vec(from_random::<EvalResult>(), 0..20),
        proptest::collection::vec(from_random::<Report>(), 0..40),
        proptest::collection::vec(from_random::<Control>(), 0..10),
    );
    fuzz(
        "iceoryx2 messages",
        strategy,
        |(results, reports, controls)| {
            let mut dispatch = Dispatch::new(2, 3, Duration::from_secs(1));
            let batch: Vec<selfplan_proto::Plan> = vec![vec![ModuleId(1)]; 4];
            dispatch.start(0, &batch);
            let _ = dispatch.assign(Duration::ZERO);
            for r in results.into_iter().flatten() {
                let e = r.evaluation();
                let _ = selfplan_proto::wire::result_is_for(&r, RUN);
                let _ = dispatch.accept(
                    r.generation,
                    r.index,
                    r.attempt,
                    r.worker,
                    e,
                    Duration::from_millis(5),
                );
            }
            let _ = dispatch.take_results();
            let mut sup = RunSupervisor::new(
                4,
                true,
                2,
                StopRules::default(),
                true,
                None,
                Deadlines::default(),
            );
            let mut t = 0.0;
            for r in reports.into_iter().flatten() {
                let r = Report {
                    run: RUN,
                    version: PROTOCOL_VERSION,
                    ..r
                };
                if let Some(kind) = r.kind_for(RUN) {
                    sup.on(RunEvent::Report(kind, r));
                }
                t += 0.5;
                sup.on(RunEvent::Tick {
                    elapsed: t,
                    interrupted: false,
                });
            }
            for c in controls.into_iter().flatten() {
                let _ = c.kind_for(RUN);
            }
            Ok(())
        },
    );
}

fn host_map() -> HostMap {
    HostMap {
        run: "r".into(),
        run_id: RUN,
        names: vec!["a".into(), "b".into()],
        owners: vec![0, 0, 1, 1],
        coordinator: 0,
        lease_ms: 1000,
        grace_s: 5.0,
    }
}

fn valid_envelopes() -> Vec<Vec<u8>> {
    let genes = vec![1u16, 101, 410];
    let mut h = PlanHeader::new(MessageKind::Migrant, RUN, 2, 20, 1.5, 3, &genes);
    h.to = 0;
    let bodies = vec![
        Body::Migrant {
            header: h,
            genes: genes.clone(),
        },
        Body::Best {
            header: PlanHeader {
                kind: MessageKind::Best as u16,
                ..h
            },
            genes,
        },
        Body::Report(Report {
            version: PROTOCOL_VERSION,
            run: RUN,
            from: 2,
            kind: 1,
            ..Report::default()
        }),
        Body::Control(Control::new(
            RUN,
            selfplan_proto::wire::ControlKind::StopAt,
            0,
            40,
        )),
        Body::Exited {
            island: 3,
            clean: false,
            how: "signal 9".into(),
        },
        Body::Health {
            workers_restarted: 1,
            workers_down: 0,
            note: "n".into(),
        },
        Body::Ack { next: 9 },
    ];
    bodies
        .into_iter()
        .enumerate()
        .map(|(seq, body)| {
            envelope::encode(&Envelope {
                version: PROTOCOL_VERSION,
                run: RUN,
                from: 1,
                to: 0,
                seq: seq as u64,
                body,
            })
        })
        .collect()
}

#[test]
fn fuzz_envelopes() {
    let valid = valid_envelopes();
    let admission = Admission {
        map: host_map(),
        me: 0,
        side: Side::Coordinator,
        rules: rules(),
    };
    let key = RunKey::new(&[9; 32]);
    let strategy = (
        0usize..8,
        proptest::collection::vec(any::<u8>(), 0..600),
        proptest::collection::vec((any::<usize>(), any::<u8>()), 0..8),
        any::<usize>(),
    );
    fuzz(
        "Zenoh envelopes",
        strategy,
        |(which, random, flips, cut)| {
            let mut bytes = match valid.get(which) {
                Some(v) => v.clone(),
                None => random,
            };
            for (i, x) in flips {
                if !bytes.is_empty() {
                    let i = i % bytes.len();
                    bytes[i] ^= x;
                }
            }
            if cut % 3 == 0 && !bytes.is_empty() {
                bytes.truncate(cut % bytes.len());
            }
            let _ = key.open("selfplan/run/r/to/a", &bytes);
            match envelope::decode(&bytes, RUN, 0, 2) {
                Ok(e) => {
                    let mut inbound = Inbound::new();
                    for body in inbound.accept(e.seq, e.body) {
                        if let Err(r) = admission.admit(e.from, body) {
                            prop_assert!(!r.reason.is_empty());
                        }
                    }
                }
                Err(r) => prop_assert!(!r.name().is_empty() && !r.to_string().is_empty()),
            }
            Ok(())
        },
    );
}

/// A file parser fed edits of a valid file: it loads or names what is wrong, never panics.
fn fuzz_file<T>(
    name: &str,
    valid: &Path,
    file_name: &str,
    load: impl Fn(&Path) -> Result<T, String>,
) {
    let text = std::fs::read_to_string(valid).expect("the valid file");
    let dir = scratch(name);
    // Files the valid one names, relative to it, are copied beside the edited copy.
    fuzz(name, edits(), |e| {
        let p = dir.join(file_name);
        std::fs::write(&p, apply(&text, &e)).expect("write");
        if let Err(msg) = load(&p) {
            prop_assert!(!msg.is_empty());
        }
        Ok(())
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn fuzz_scenario_files() {
    let dir = scratch("scenario-tree");
    let sc_dir = dir.join("scenarios");
    std::fs::create_dir_all(&sc_dir).expect("dir");
    std::fs::create_dir_all(dir.join("robots")).expect("dir");
    std::fs::create_dir_all(dir.join("inventories")).expect("dir");
    for f in [
        "robots/paper-robot.toml",
        "inventories/stairs-4x4in-learned.toml",
    ] {
        std::fs::copy(root().join(f), dir.join(f)).expect("copy");
    }
    let text = std::fs::read_to_string(root().join("scenarios/step-5in.toml")).expect("scenario");
    let p = sc_dir.join("fuzzed.toml");
    fuzz("scenario files", edits(), |e| {
        std::fs::write(&p, apply(&text, &e)).expect("write");
        match Scenario::load(&p) {
            Ok(sc) => {
                // A scenario that loads runs: its simulator is built and a plan simulated.
                if let Ok(prepared) = selfplan_coordinator::prepare(sc) {
                    let plan: Vec<ModuleId> =
                        prepared.genes.iter().copied().cycle().take(30).collect();
                    let _ = prepared.sim.evaluate(&plan);
                }
            }
            Err(err) => prop_assert!(!err.to_string().is_empty()),
        }
        Ok(())
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn fuzz_robot_files() {
    fuzz_file(
        "robot files",
        &root().join("robots/paper-robot.toml"),
        "robot.toml",
        |p| {
            let text = std::fs::read_to_string(p).map_err(|e| e.to_string())?;
            selfplan_coordinator::formats::scenario::parse_robot(&text, p)
                .map_err(|e| e.to_string())
        },
    );
}

#[test]
fn fuzz_inventory_files() {
    fuzz_file(
        "inventory files",
        &root().join("inventories/stairs-4x4in-learned.toml"),
        "inventory.toml",
        |p| selfplan_coordinator::load_macros(p).map_err(|e| e.to_string()),
    );
}

#[test]
fn fuzz_run_files() {
    fuzz_file(
        "run files",
        &root().join("deploy/example/run.toml"),
        "run.toml",
        |p| RunFile::load(p).map_err(|e| e.to_string()),
    );
}

#[test]
fn fuzz_plan_files() {
    let inv = Inventory::paper();
    fuzz_file(
        "plan files",
        &root().join("plans/step-5in.json"),
        "plan.json",
        |p| read_plan(p, &inv).map_err(|e| e.to_string()),
    );
}

#[test]
fn fuzz_spec_files() {
    let sc = Scenario::load(&root().join("scenarios/step-5in.toml")).expect("scenario");
    let p = selfplan_coordinator::prepare(sc).expect("prepared");
    let layout = selfplan_proto::Layout {
        run: "r".into(),
        run_id: RUN,
        islands: 2,
        workers: 1,
        batch: 40,
        max_len: 800,
        migrants: 2,
    };
    let worker = selfplan_sim::WorkerSpec {
        layout: layout.clone(),
        rules: rules(),
        recipe: p.recipe.clone(),
        crash_modulo: None,
        incremental: selfplan_sim::IncrementalSpec::default(),
        parent: 1,
    };
    let island = IslandSpec {
        layout,
        search: selfplan_island::SearchSpec {
            seed: 1,
            islands: 2,
            ga: p.sc.ga,
            stop: p.sc.stop,
            migration: selfplan_island::MigrationPolicy::default(),
            genes: p.genes.clone(),
            warm: Vec::new(),
            strategies: Vec::new(),
        },
        deterministic: true,
        worker_deadline_ms: 1000,
        max_tries: 3,
        log_dir: None,
        parent: 1,
        checkpoint_every: None,
        resume: false,
        state_dir: None,
    };
    let valid = postcard::to_stdvec(&selfplan_island::process::IslandProcessSpec {
        island,
        check: worker.clone(),
    })
    .expect("encodes");
    let valid_worker = postcard::to_stdvec(&worker).expect("encodes");
    let strategy = (
        any::<bool>(),
        proptest::collection::vec((any::<usize>(), any::<u8>()), 1..6),
        any::<usize>(),
    );
    fuzz("spec files", strategy, |(island, flips, cut)| {
        let mut b = if island {
            valid.clone()
        } else {
            valid_worker.clone()
        };
        for (i, x) in flips {
            let i = i % b.len();
            b[i] ^= x;
        }
        if cut % 4 == 0 {
            b.truncate(cut % b.len());
        }
        if island {
            let _ = postcard::from_bytes::<selfplan_island::process::IslandProcessSpec>(&b);
        } else if let Ok(w) = postcard::from_bytes::<selfplan_sim::WorkerSpec>(&b) {
            // A spec that decodes builds its simulator or says why.
            if let Err(e) = w.simulator() {
                prop_assert!(!e.to_string().is_empty());
            }
        }
        Ok(())
    });
}

/// The service's request decoder fed edits of a valid request: it decodes or names what is
/// wrong (the key, for a value that does not fit), never panics.
#[test]
fn fuzz_service_requests() {
    let scenario = std::fs::read_to_string(root().join("scenarios/step-5in.toml"))
        .expect("scenario")
        .replace("../robots/", "robots/");
    let text = serde_json::json!({
        "scenario": scenario,
        "seed": 3,
        "islands": 2,
        "migrants": 1,
        "migration_interval": 5,
        "plan": [1, 2, 3],
        "executed": 1,
    })
    .to_string();
    fuzz("service requests", edits(), |e| {
        let bytes = apply(&text, &e);
        if let Err(err) = selfplan_coordinator::process::serve::decode_request(&bytes) {
            prop_assert!(!err.to_string().is_empty());
        }
        Ok(())
    });
}

/// A robot file a request names, edited at random with a secret in it: whatever is wrong, the
/// answer never quotes a line of it, nor the secret.
#[test]
fn fuzz_files_a_request_names_are_never_quoted() {
    let dir = scratch("request-files");
    std::fs::create_dir_all(dir.join("robots")).expect("dir");
    let secret = "c0ffee5ec2e7c0ffee5ec2e7c0ffee5e";
    let robot = format!(
        "{secret}\n{}",
        std::fs::read_to_string(root().join("robots/paper-robot.toml")).expect("robot")
    );
    let scenario = std::fs::read_to_string(root().join("scenarios/step-5in.toml"))
        .expect("scenario")
        .replace("../robots/paper-robot.toml", "robots/r.toml");
    let p = dir.join("robots/r.toml");
    fuzz("files a request names", edits(), |e| {
        let bytes = apply(&robot, &e);
        std::fs::write(&p, &bytes).expect("write");
        if let Err(err) = Scenario::from_text_within(&scenario, &dir, "request.toml") {
            let msg = format!("{err:#}");
            let text = String::from_utf8_lossy(&bytes);
            prop_assert!(!msg.contains(secret), "{msg}");
            for line in text.lines().map(str::trim).filter(|l| l.len() >= 12) {
                prop_assert!(!msg.contains(line), "quotes {line:?}: {msg}");
            }
        }
        Ok(())
    });
    std::fs::remove_dir_all(&dir).ok();
}
