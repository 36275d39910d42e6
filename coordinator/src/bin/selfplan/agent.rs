//! `selfplan agent RUN.toml --host NAME`: one host of a run across hosts. Joins the network
//! (the run file's endpoint and TLS identity for NAME), waits for the coordinator to ask it to
//! start, then runs this host's sim-workers and islands, bridges their migrants, progress, best
//! plans and exits to the network and the coordinator's orders back, restarts its dead workers,
//! and stops everything when the coordinator says so or when the coordinator's host has been
//! unreachable for longer than the run file's grace. One agent serves one run (a service
//! manager restarts it for the next).
//!
//! Exit codes: 0 the run ended (shut down by the coordinator, the coordinator lost, or SIGINT /
//! SIGTERM); 2 bad input (run file, host name, certificates); 3 an internal or network error.

use crate::bridge::{self, Bridge, BridgeSpec, Local};
use crate::host::{HostProcs, Role};
use crate::net::{self, HostMap, Net, NetEvent};
use crate::{Failure, bad_input};
use anyhow::anyhow;
use selfplan_coordinator::RunFile;
use selfplan_island::IslandSpec;
use selfplan_proto::ipc::{ControlKind, ReportKind};
use selfplan_proto::net::Body;
use selfplan_sim::WorkerSpec;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait as _;

const TICK: Duration = Duration::from_millis(50);
/// How long the agent gives its last messages (island exits) to be acknowledged.
const FLUSH_TIMEOUT: Duration = Duration::from_secs(2);

/// The coordinator's order to start a host's part of the run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StartRun {
    pub map: HostMap,
    /// Which host this is.
    pub host: u32,
    /// The specs of this host's islands and workers (their layout has this host's workers).
    pub island: IslandSpec,
    pub worker: WorkerSpec,
}

#[derive(clap::Args, Debug)]
pub struct AgentArgs {
    /// The run file (the same on every host).
    run_file: PathBuf,
    /// This host's name in the run file.
    #[arg(long)]
    host: String,
    /// Where this host's islands write their logs, if the coordinator's log directory does not
    /// exist here.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Seconds to wait for a coordinator before exiting (0: for ever).
    #[arg(long, default_value_t = 0.0)]
    wait: f64,
}

fn internal(e: anyhow::Error) -> Failure {
    Failure { code: 3, error: e }
}

pub fn agent(args: &AgentArgs, interrupted: &Arc<AtomicBool>) -> Result<u8, Failure> {
    let rf = RunFile::load(&args.run_file).map_err(bad_input)?;
    let Some(me) = rf.host(&args.host) else {
        let names: Vec<&str> = rf.hosts.iter().map(|h| h.name.as_str()).collect();
        return Err(bad_input(anyhow!(
            "{}: no host {:?} (hosts: {})",
            args.run_file.display(),
            args.host,
            names.join(", ")
        )));
    };
    if me == 0 {
        return Err(bad_input(anyhow!(
            "{}: host {} is the first, the coordinator's: run `selfplan plan SCENARIO --cluster {}` there",
            args.run_file.display(),
            args.host,
            args.run_file.display()
        )));
    }
    if !(args.wait.is_finite() && args.wait >= 0.0) {
        return Err(bad_input(anyhow!(
            "--wait {}: seconds, 0 or more",
            args.wait
        )));
    }
    let entry = &rf.hosts[me as usize];
    let config = net::zenoh_config(&rf, entry).map_err(bad_input)?;
    let session = net::open(config).map_err(internal)?;
    let token = session
        .liveliness()
        .declare_token(net::agent_key(&entry.name))
        .wait()
        .map_err(|e| internal(anyhow!("Zenoh liveliness token: {e}")))?;
    let queryable = session
        .declare_queryable(net::start_key(&entry.name))
        .wait()
        .map_err(|e| internal(anyhow!("Zenoh queryable: {e}")))?;
    eprintln!(
        "selfplan agent: host {} listening on {}; waiting for the coordinator",
        entry.name, entry.endpoint
    );
    let until = (args.wait > 0.0).then(|| Instant::now() + Duration::from_secs_f64(args.wait));
    let (query, start) = loop {
        if interrupted.load(Ordering::SeqCst) {
            eprintln!("selfplan agent: interrupted while waiting");
            return Ok(0);
        }
        if until.is_some_and(|u| Instant::now() > u) {
            eprintln!("selfplan agent: no coordinator within {} s", args.wait);
            return Ok(0);
        }
        let Ok(Some(q)) = queryable.recv_timeout(Duration::from_millis(200)) else {
            continue;
        };
        let bytes = q
            .payload()
            .map(|p| p.to_bytes().to_vec())
            .unwrap_or_default();
        match postcard::from_bytes::<StartRun>(&bytes) {
            Ok(s) if s.host == me && s.map.names.len() == rf.hosts.len() => break (q, s),
            Ok(s) => {
                let why = format!(
                    "this agent is host {me} of {} hosts, the order is for host {} of {}",
                    rf.hosts.len(),
                    s.host,
                    s.map.names.len()
                );
                tracing::warn!("start order refused: {why}");
                let _ = q.reply_err(why).wait();
            }
            Err(e) => {
                tracing::warn!("start order refused: not a start order of this build: {e}");
                let _ = q
                    .reply_err(format!("not a start order of this build: {e}"))
                    .wait();
            }
        }
    };
    drop(queryable);
    let result = serve(args, &session, me, start, query, interrupted);
    drop(token);
    if let Err(e) = session.close().wait() {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    result.map_err(internal)
}

/// Runs this host's part of the run, answering `query` once it has started.
fn serve(
    args: &AgentArgs,
    session: &zenoh::Session,
    me: u32,
    start: StartRun,
    query: zenoh::query::Query,
    interrupted: &Arc<AtomicBool>,
) -> anyhow::Result<u8> {
    let StartRun {
        map,
        mut island,
        worker,
        ..
    } = start;
    let layout = island.layout.clone();
    let name = map.name(me).to_string();
    if island.log_dir.as_ref().is_some_and(|d| !d.is_dir()) {
        island.log_dir.clone_from(&args.log);
    }
    let coordinator = map.coordinator;
    let grace = Duration::from_secs_f64(map.grace_s);
    let (net, inbox) = Net::join(session.clone(), map.clone(), me)?;
    let bridge = Bridge::start(
        BridgeSpec::for_host(&island, &map, me, bridge::Role::Agent),
        Arc::clone(&net),
        inbox.envelopes,
    )?;
    let islands = map.islands_of(me);
    let mut host = HostProcs::new(
        layout.clone(),
        &format!("{}-{name}", layout.run),
        islands.clone(),
        island,
        worker,
    )?;
    let stash: RefCell<Vec<Local>> = RefCell::new(Vec::new());
    let started = host.start(
        || {
            let mut up = Vec::new();
            for l in bridge.local.try_iter() {
                match l {
                    Local::Report(r) if r.kind == ReportKind::WorkerReady as u16 => up.push(r.from),
                    other => stash.borrow_mut().push(other),
                }
            }
            Ok(up)
        },
        || {
            std::thread::sleep(TICK);
            Ok(())
        },
    );
    if let Err(e) = started {
        let _ = query.reply_err(format!("host {name}: {e:#}")).wait();
        return Err(e);
    }
    query
        .reply(
            query.key_expr().clone(),
            format!(
                "started {} island(s) {:?} and {} sim-worker(s)",
                islands.len(),
                islands,
                layout.workers
            ),
        )
        .wait()
        .map_err(|e| anyhow!("cannot answer the coordinator: {e}"))?;
    // Dropping the query sends the final reply: the coordinator stops waiting.
    drop(query);
    eprintln!(
        "selfplan agent: run {} started: islands {islands:?}, {} sim-worker(s)",
        layout.run, layout.workers
    );
    let mut finished: BTreeSet<u32> = BTreeSet::new();
    let mut coordinator_down: Option<Instant> = None;
    let mut running: BTreeSet<u32> = islands.iter().copied().collect();
    let why = loop {
        if interrupted.load(Ordering::SeqCst) {
            break "interrupted".to_string();
        }
        let mut shutdown = false;
        let locals: Vec<Local> = stash
            .borrow_mut()
            .drain(..)
            .chain(bridge.local.try_iter())
            .collect();
        for l in locals {
            match l {
                Local::Report(r) if r.kind == ReportKind::WorkerReady as u16 => {
                    let was_down = host.workers_down();
                    host.worker_ready(r.from);
                    if host.workers_down() < was_down {
                        net.send(
                            coordinator,
                            Body::Health {
                                workers_restarted: host.restarts,
                                workers_down: host.workers_down(),
                                note: format!("sim-worker {} is ready again", r.from),
                            },
                        );
                    }
                }
                Local::Report(r) => {
                    finished.insert(r.from);
                }
                Local::Control(c) => {
                    if c.kind_for(layout.run_id) == Some(ControlKind::Shutdown) {
                        shutdown = true;
                    }
                }
                Local::Exited { .. } | Local::Health { .. } => {}
            }
        }
        if shutdown {
            break "shut down by the coordinator".to_string();
        }
        for ev in inbox.events.try_iter() {
            match ev {
                NetEvent::HostDown(h) if h == coordinator && coordinator_down.is_none() => {
                    coordinator_down = Some(Instant::now());
                    eprintln!(
                        "selfplan agent: the coordinator's host is unreachable; the islands go on, and stop after {} s without it",
                        grace.as_secs_f64()
                    );
                }
                NetEvent::HostUp(h) if h == coordinator && coordinator_down.take().is_some() => {
                    eprintln!("selfplan agent: the coordinator's host is reachable again");
                }
                _ => {}
            }
        }
        if coordinator_down.is_some_and(|t| t.elapsed() >= grace) {
            break format!(
                "the coordinator's host has been unreachable for {} s: stopping",
                grace.as_secs_f64()
            );
        }
        for (role, how) in host.reap() {
            match role {
                Role::Worker(w) => {
                    let (_, msg) = host.worker_exited(w, &how)?;
                    eprintln!("selfplan agent: {msg}");
                    net.send(
                        coordinator,
                        Body::Health {
                            workers_restarted: host.restarts,
                            workers_down: host.workers_down(),
                            note: msg,
                        },
                    );
                }
                Role::Island(i) => {
                    running.remove(&i);
                    let clean = finished.contains(&i);
                    if !clean {
                        eprintln!("selfplan agent: island {i} died ({how})");
                    }
                    net.send(
                        coordinator,
                        Body::Exited {
                            island: i,
                            clean,
                            how,
                        },
                    );
                }
            }
        }
        std::thread::sleep(TICK);
    };
    eprintln!("selfplan agent: {why}");
    host.stop_all();
    let until = Instant::now() + FLUSH_TIMEOUT;
    while net.pending(coordinator) > 0 && Instant::now() < until && coordinator_down.is_none() {
        std::thread::sleep(TICK);
    }
    drop(bridge);
    drop(host);
    Ok(0)
}
