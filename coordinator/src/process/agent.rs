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

use crate::RunFile;
use crate::decide::supervise::{AgentEvent, AgentSupervisor, Order, Side};
use crate::formats::runfile::HostMap;
use crate::process::bridge::{Bridge, BridgeSpec, Local};
use crate::process::host::{HostProcs, Role};
use crate::process::hostlinks::{self as net, Net, NetEvent};
use crate::process::run_error::{RunError, zenoh};
use selfplan_island::IslandSpec;
use selfplan_proto::wire::ReportKind;
use selfplan_proto::wire::envelope::Body;
use selfplan_sim::WorkerSpec;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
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
    /// A resumed run: the saved states of this host's islands.
    pub resume: Vec<selfplan_island::Island>,
}

#[derive(clap::Args, Debug)]
pub struct AgentArgs {
    /// The run file (the same on every host).
    pub run_file: PathBuf,
    /// This host's name in the run file.
    #[arg(long)]
    pub host: String,
    /// Where this host's islands write their logs, if the coordinator's log directory does not
    /// exist here.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Seconds to wait for a coordinator before exiting (0: for ever).
    #[arg(long, default_value_t = 0.0)]
    pub wait: f64,
}

/// Runs `selfplan agent`: serves one run, then returns (see the module's exit codes).
pub fn agent(args: &AgentArgs, interrupted: &Arc<AtomicBool>) -> Result<(), RunError> {
    let rf = RunFile::load(&args.run_file).map_err(|e| RunError::BadInput(e.to_string()))?;
    let Some(me) = rf.host(&args.host) else {
        let names: Vec<&str> = rf.hosts.iter().map(|h| h.name.as_str()).collect();
        return Err(RunError::BadInput(format!(
            "{}: no host {:?} (hosts: {})",
            args.run_file.display(),
            args.host,
            names.join(", ")
        )));
    };
    if me == 0 {
        return Err(RunError::BadInput(format!(
            "{}: host {} is the first, the coordinator's: run `selfplan plan SCENARIO --cluster {}` there",
            args.run_file.display(),
            args.host,
            args.run_file.display()
        )));
    }
    if !(args.wait.is_finite() && args.wait >= 0.0) {
        return Err(RunError::BadInput(format!(
            "--wait {}: seconds, 0 or more",
            args.wait
        )));
    }
    let entry = &rf.hosts[me as usize];
    let key = rf.load_key()?;
    let config = net::zenoh_config(&rf, entry)?;
    let session = net::open(config)?;
    let token = session
        .liveliness()
        .declare_token(net::agent_key(&entry.name))
        .wait()
        .map_err(zenoh("liveliness token"))?;
    let queryable = session
        .declare_queryable(net::start_key(&entry.name))
        .wait()
        .map_err(zenoh("queryable"))?;
    crate::errln!(
        "selfplan agent: host {} listening on {}; waiting for the coordinator",
        entry.name,
        entry.endpoint
    );
    let until = (args.wait > 0.0).then(|| Instant::now() + Duration::from_secs_f64(args.wait));
    let (query, start) = loop {
        if interrupted.load(Ordering::SeqCst) {
            crate::errln!("selfplan agent: interrupted while waiting");
            return Ok(());
        }
        if until.is_some_and(|u| Instant::now() > u) {
            crate::errln!("selfplan agent: no coordinator within {} s", args.wait);
            return Ok(());
        }
        let Ok(Some(q)) = queryable.recv_timeout(Duration::from_millis(200)) else {
            continue;
        };
        let sealed = q
            .payload()
            .map(|p| p.to_bytes().to_vec())
            .unwrap_or_default();
        let bytes = match &key {
            Some(k) => match k.open(&net::start_key(&entry.name), &sealed) {
                Some(b) => b.to_vec(),
                None => {
                    tracing::warn!(
                        reason = "auth",
                        "start order refused: not tagged with the run's key (an impostor, or a coordinator of another run); still waiting for the coordinator"
                    );
                    let _ = q.reply_err("not tagged with the run's key").wait();
                    continue;
                }
            },
            None => sealed,
        };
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
    let result = serve(args, &session, me, start, query, key, interrupted);
    drop(token);
    if let Err(e) = session.close().wait() {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    result
}

/// Runs this host's part of the run, answering `query` once it has started.
fn serve(
    args: &AgentArgs,
    session: &zenoh::Session,
    me: u32,
    start: StartRun,
    query: zenoh::query::Query,
    key: Option<Arc<crate::formats::runkey::RunKey>>,
    interrupted: &Arc<AtomicBool>,
) -> Result<(), RunError> {
    let StartRun {
        map,
        mut island,
        worker,
        resume,
        ..
    } = start;
    let layout = island.layout.clone();
    let name = map.name(me).to_string();
    if island.log_dir.as_ref().is_some_and(|d| !d.is_dir()) {
        island.log_dir.clone_from(&args.log);
    }
    let coordinator = map.coordinator;
    let worker_deadline = Duration::from_millis(island.worker_deadline_ms).as_secs_f64();
    let (net, inbox) = Net::join(session.clone(), map.clone(), me, key.clone())?;
    let run_dir = format!("{}-{name}", layout.run);
    let bridge = Bridge::start(
        BridgeSpec {
            state_dir: Some(crate::process::rundir::RunDir::path_of(&run_dir)?),
            ..BridgeSpec::for_host(&island, &map, me, Side::Agent)
        },
        Arc::clone(&net),
        inbox.envelopes,
    )?;
    let islands = map.islands_of(me);
    let mut host = HostProcs::new(layout.clone(), &run_dir, islands.clone(), island, worker)?;
    host.write_resume(&resume)?;
    let stash: RefCell<Vec<Local>> = RefCell::new(Vec::new());
    let started = host.start(
        || {
            let mut up = Vec::new();
            for l in bridge.local.try_iter() {
                match l {
                    Local::Report(ReportKind::WorkerReady, r) => up.push(r.from),
                    other => stash.borrow_mut().push(other),
                }
            }
            Ok(up)
        },
        || {
            std::thread::sleep(crate::process::host::START_TICK);
            Ok(())
        },
    );
    if let Err(e) = started {
        let _ = query
            .reply_err(format!("host {name}: {}", selfplan_child::chain(&e)))
            .wait();
        return Err(e);
    }
    query
        .reply(
            query.key_expr().clone(),
            net::seal(
                key.as_deref(),
                &net::answer_context(&name),
                format!(
                    "started {} island(s) {:?} and {} sim-worker(s)",
                    islands.len(),
                    islands,
                    layout.workers
                )
                .as_bytes(),
            ),
        )
        .wait()
        .map_err(zenoh("answer to the coordinator"))?;
    // Dropping the query sends the final reply: the coordinator stops waiting.
    drop(query);
    crate::errln!(
        "selfplan agent: run {} started: islands {islands:?}, {} sim-worker(s)",
        layout.run,
        layout.workers
    );
    let mut sup = AgentSupervisor::new(
        layout.run_id,
        coordinator,
        map.grace_s,
        layout.workers,
        worker_deadline,
    );
    let started_at = Instant::now();
    let why = loop {
        let mut events: Vec<AgentEvent> = Vec::new();
        for l in stash.borrow_mut().drain(..).chain(bridge.local.try_iter()) {
            match l {
                Local::Report(kind, r) => events.push(AgentEvent::Report(kind, r)),
                Local::Control(c) => events.push(AgentEvent::Control(c)),
                Local::Exited { .. } | Local::Health { .. } => {}
            }
        }
        for ev in inbox.events.try_iter() {
            events.push(match ev {
                NetEvent::HostDown(h) => AgentEvent::HostDown(h),
                NetEvent::HostUp(h) => AgentEvent::HostUp(h),
            });
        }
        for (role, how) in host.reap() {
            events.push(match role {
                Role::Worker(worker) => AgentEvent::WorkerExited { worker, how },
                Role::Island(island) => AgentEvent::IslandExited { island, how },
            });
        }
        events.push(AgentEvent::Tick {
            elapsed: started_at.elapsed().as_secs_f64(),
            interrupted: interrupted.load(Ordering::SeqCst),
        });
        let mut why = None;
        for ev in events {
            for order in sup.on(ev) {
                match order {
                    Order::WorkerLost(w, blame) => host.worker_lost(w, blame),
                    Order::WorkerUp(w) => host.worker_up(w),
                    Order::RestartWorker(w) => host.restart_worker(w)?,
                    Order::KillWorker(w) => host.kill(Role::Worker(w)),
                    Order::KillIsland(i) => host.kill(Role::Island(i)),
                    Order::Health {
                        workers_restarted,
                        workers_down,
                        note,
                    } => net.send(
                        coordinator,
                        Body::Health {
                            workers_restarted,
                            workers_down,
                            note,
                        },
                    ),
                    Order::Exited { island, clean, how } => {
                        net.send(coordinator, Body::Exited { island, clean, how });
                    }
                    Order::Log(msg) => crate::errln!("selfplan agent: {msg}"),
                    Order::ShutDown(reason) => why = Some(reason),
                    Order::StopAt(_)
                    | Order::StopNow
                    | Order::IslandLost(_)
                    | Order::GiveUpHost(_) => {}
                }
            }
        }
        if let Some(w) = why {
            break w;
        }
        // Block until the bridge hands something on, or a tick passes (for exits and time).
        if let Ok(l) = bridge.local.recv_timeout(TICK) {
            stash.borrow_mut().push(l);
        }
    };
    crate::errln!("selfplan agent: {why}");
    host.stop_all();
    let until = Instant::now() + FLUSH_TIMEOUT;
    while net.pending(coordinator) > 0 && Instant::now() < until && !sup.coordinator_down() {
        std::thread::sleep(TICK);
    }
    drop(bridge);
    drop(host);
    Ok(())
}
