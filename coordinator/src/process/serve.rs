//! `selfplan serve`: a planning service over Zenoh. A rover's software or a ground tool (in any
//! language Zenoh has) asks for plans with queries:
//!
//! - `selfplan/plan`, payload JSON `{"scenario": "<TOML text>", "seed": 1, ...plan options}`;
//! - `selfplan/replan`, the same with `"plan": [ids]` and `"executed": K`;
//! - `selfplan/view`, `{"job": "<id>"}` or `{"scenario", "plan"}`: the 3D viewer page of a plan
//!   the service made or of one sent in ([`super::serve_view`]).
//!
//! Each accepted request is a job: its first reply says `{"job", "status": "queued" | "running",
//! "place"}`, its last is the plan file's JSON (the document `plan --out` writes) or an error
//! naming the problem (the messages `plan` gives with exit 2). Progress goes to
//! `selfplan/progress/<job>`; a put on `selfplan/cancel/<job>` cancels a job (a queued one is
//! answered with an error, a running one with its best plan so far, `"finished": false`). More
//! than `--max-jobs` jobs at once wait in a queue. SIGINT/SIGTERM: queued jobs are refused,
//! running ones stopped and answered with their best plans, then the service exits 0.
//!
//! Plain TCP only on loopback addresses; any other endpoint is QUIC with the mutual TLS of
//! a run file's first host (`--cluster`). Inline scenarios may name robot and inventory files only
//! inside `--allow-dir`.

use super::serve_view::{MADE_KEPT, Made, view_page};
use crate::decide::progress::{Event, Progressor, Summary};
use crate::error_chain;
use crate::formats::planfile::{PlanFile, ReplannedFrom};
use crate::formats::runfile::{RunFile, RunFileError};
use crate::formats::scenario::{Scenario, ScenarioError};
use crate::process::hostlinks as net;
use crate::process::run_error::RunError;
use crate::run::error::SearchError;
use crate::run::flags::SearchFlags;
use crate::run::prepared::Prepared;
use crate::run::view::RunView;
use crate::search as lib;
use selfplan_island::Progress;
use selfplan_proto::wire::Report;
use selfplan_proto::{Exit, ModuleId};
use serde::Deserialize;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait as _;

/// Why the service cannot start, or a request is refused (its error reply).
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// A flag that does not fit (exit 2).
    #[error("{flag} {value}: {why}")]
    Flag {
        flag: &'static str,
        value: String,
        why: String,
    },
    /// A request that does not fit (its reply; exit 2 for the same input to `plan`).
    #[error("request: {0}")]
    Request(String),
    #[error("--cluster")]
    RunFile(#[from] RunFileError),
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Search(#[from] SearchError),
    #[error(transparent)]
    Run(#[from] RunError),
    /// Zenoh refused to declare what the service answers on (exit 3).
    #[error("Zenoh: cannot declare {what}: {detail}")]
    Declare { what: &'static str, detail: String },
    #[error("cannot encode the plan file: {0}")]
    Encode(#[from] serde_json::Error),
}

impl ServeError {
    /// The exit code this error means.
    pub fn exit(&self) -> Exit {
        match self {
            ServeError::Search(e) => e.exit(),
            ServeError::Run(e) => e.exit(),
            ServeError::Declare { .. } | ServeError::Encode(_) => Exit::Internal,
            _ => Exit::BadInput,
        }
    }
}

fn flag(flag: &'static str, value: &str, why: impl Into<String>) -> ServeError {
    ServeError::Flag {
        flag,
        value: value.to_string(),
        why: why.into(),
    }
}

/// `selfplan serve`'s arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct ServeArgs {
    /// Zenoh endpoint to listen on. Plain `tcp/` only on a loopback address; another address
    /// needs `quic/` with the mutual TLS of --cluster's first host.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    listen: String,
    /// Run file whose first host's TLS (CA, certificate, key) secures a non-loopback endpoint.
    #[arg(long, value_name = "RUN.toml")]
    cluster: Option<PathBuf>,
    /// Jobs run at once; more wait in a queue.
    #[arg(long, default_value_t = 1)]
    max_jobs: usize,
    /// The directory inline scenarios may name files in (robot, inventory).
    #[arg(long, default_value = ".")]
    allow_dir: PathBuf,
    /// Seconds a job may run: then it is stopped and answered with its best plan so far
    /// (`"finished": false`), so no request holds a runner longer.
    #[arg(long, value_name = "SECONDS", default_value_t = 3600)]
    request_timeout: u64,
}

/// Seconds a request's scenario and files may take to be read and checked; a request that
/// takes longer is refused (and reading it goes on apart, holding nobody).
const PREPARE_TIMEOUT: Duration = Duration::from_secs(20);
/// Requests read and checked at once; more are refused as busy.
const MAX_PREPARING: usize = 16;

/// A request's options beside the scenario: the flags of `plan` a caller may set.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Request {
    scenario: String,
    /// Where the scenario is read as if it were a file, relative to the allowed directory (its
    /// robot and inventory paths are relative to it): `scenarios/near.toml`, say.
    #[serde(default = "request_toml")]
    path: String,
    #[serde(default = "one")]
    seed: u64,
    /// Replan: the old plan and the modules of it executed.
    #[serde(default)]
    plan: Option<Vec<u16>>,
    #[serde(default)]
    executed: Option<usize>,
    #[serde(default)]
    islands: Option<u32>,
    #[serde(default)]
    workers: Option<u32>,
    #[serde(default)]
    in_process: bool,
    #[serde(default)]
    threads: Option<usize>,
    #[serde(default, rename = "async")]
    asynchronous: bool,
    #[serde(default)]
    topology: Option<String>,
    #[serde(default)]
    migration_interval: Option<u64>,
    #[serde(default)]
    migrants: Option<usize>,
    #[serde(default)]
    full_simulation: bool,
}

fn one() -> u64 {
    1
}

fn request_toml() -> String {
    "request.toml".into()
}

/// An accepted request, prepared.
struct Job {
    id: String,
    query: zenoh::query::Query,
    prepared: Prepared,
    seed: u64,
    flags: SearchFlags,
    replanned_from: Option<ReplannedFrom>,
    cancel: Arc<AtomicBool>,
}

#[derive(Default)]
struct Jobs {
    queue: VecDeque<Job>,
    /// Running jobs' cancel flags and when they started.
    running: Vec<(String, Arc<AtomicBool>, Instant)>,
    stopping: bool,
    /// The plans of the last jobs, for `selfplan/view`, newest last.
    made: VecDeque<Arc<Made>>,
}

type Shared = Arc<(Mutex<Jobs>, Condvar)>;

fn lock(s: &Shared) -> std::sync::MutexGuard<'_, Jobs> {
    s.0.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Whether plain `tcp/` (or `udp/`) on this endpoint stays on the machine.
fn loopback(endpoint: &str) -> bool {
    let Some((_, addr)) = endpoint.split_once('/') else {
        return false;
    };
    let addr = addr.split('#').next().unwrap_or(addr);
    let host = match addr.rsplit_once(':') {
        Some((h, _)) => h.trim_start_matches('[').trim_end_matches(']'),
        None => addr,
    };
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// The service's Zenoh configuration: peer mode, no scouting, listening on `listen`.
fn config(args: &ServeArgs) -> Result<zenoh::Config, ServeError> {
    let listen = &args.listen;
    let proto = listen.split('/').next().unwrap_or_default();
    // The address: HOST:PORT (a port Zenoh can listen on), checked here so a typo is the
    // user's error (exit 2), not Zenoh's.
    let addr = listen
        .split_once('/')
        .map(|(_, a)| a.split('#').next().unwrap_or(a));
    let port_ok = addr
        .and_then(|a| a.rsplit_once(':'))
        .is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok());
    if matches!(proto, "tcp" | "quic") && !port_ok {
        return Err(flag(
            "--listen",
            listen,
            format!("give {proto}/HOST:PORT, the port a number within [0, 65535]"),
        ));
    }
    let tls = match proto {
        "tcp" if loopback(listen) => None,
        "tcp" => {
            return Err(flag(
                "--listen",
                listen,
                "plain tcp only on a loopback address; for another address use quic/ with --cluster RUN.toml (its mutual TLS)",
            ));
        }
        "udp" | "tls" => {
            return Err(flag(
                "--listen",
                listen,
                format!(
                    "{proto}/ is not built into this selfplan (Zenoh's tcp and quic transports only; tls/ shares one TLS stream between tasks, eclipse-zenoh/zenoh#2557): use tcp/ on loopback, or quic/ with --cluster RUN.toml"
                ),
            ));
        }
        "quic" => {
            let Some(path) = &args.cluster else {
                return Err(flag(
                    "--listen",
                    listen,
                    "needs --cluster RUN.toml for its mutual TLS",
                ));
            };
            let rf = RunFile::load(path)?;
            let Some(tls) = rf.hosts.first().and_then(|h| h.tls.clone()) else {
                return Err(flag(
                    "--cluster",
                    &path.display().to_string(),
                    "its first host has no TLS settings",
                ));
            };
            Some(tls)
        }
        other => {
            return Err(flag(
                "--listen",
                listen,
                format!(
                    "protocol {other:?}: use tcp/ on loopback, or quic/ with --cluster RUN.toml"
                ),
            ));
        }
    };
    Ok(net::zenoh_config_for(
        listen,
        &[],
        tls.as_ref(),
        10_000,
        false,
    )?)
}

/// Serves plans until `interrupted` (SIGINT/SIGTERM): exit 0 then, whatever the requests were.
pub fn serve(args: &ServeArgs, interrupted: &Arc<AtomicBool>) -> Result<Exit, ServeError> {
    if !(1..=64).contains(&args.max_jobs) {
        return Err(flag(
            "--max-jobs",
            &args.max_jobs.to_string(),
            "must be within [1, 64]",
        ));
    }
    if !(1..=86_400).contains(&args.request_timeout) {
        return Err(flag(
            "--request-timeout",
            &args.request_timeout.to_string(),
            "must be within [1, 86400] seconds",
        ));
    }
    if !args.allow_dir.is_dir() {
        return Err(flag(
            "--allow-dir",
            &args.allow_dir.display().to_string(),
            "not a directory",
        ));
    }
    let session = net::open(config(args)?)?;
    let zerr = |what: &'static str| {
        move |e: zenoh::Error| {
            let e = ServeError::Declare {
                what,
                detail: e.to_string(),
            };
            tracing::error!("{e}");
            e
        }
    };
    let plans = session
        .declare_queryable("selfplan/plan")
        .wait()
        .map_err(zerr("queryable selfplan/plan"))?;
    let replans = session
        .declare_queryable("selfplan/replan")
        .wait()
        .map_err(zerr("queryable selfplan/replan"))?;
    let cancels = session
        .declare_subscriber("selfplan/cancel/*")
        .wait()
        .map_err(zerr("subscriber selfplan/cancel/*"))?;
    // The same as a query, answered with what was done.
    let cancel_queries = session
        .declare_queryable("selfplan/cancel/*")
        .wait()
        .map_err(zerr("queryable selfplan/cancel/*"))?;
    let views = session
        .declare_queryable("selfplan/view")
        .wait()
        .map_err(zerr("queryable selfplan/view"))?;
    let shared: Shared = Arc::new((Mutex::new(Jobs::default()), Condvar::new()));
    let viewing = Arc::new(AtomicU64::new(0));
    let runners: Vec<_> = (0..args.max_jobs)
        .map(|_| {
            let (shared, session) = (Arc::clone(&shared), session.clone());
            std::thread::spawn(move || run_jobs(&shared, &session))
        })
        .collect();
    crate::errln!(
        "selfplan serve: listening on {} (selfplan/plan, selfplan/replan, selfplan/view; {} job(s) at once)",
        args.listen,
        args.max_jobs
    );
    let counter = AtomicU64::new(0);
    let mut preparing: Vec<Preparing> = Vec::new();
    let timeout = Duration::from_secs(args.request_timeout);
    while !interrupted.load(Ordering::SeqCst) {
        let mut idle = true;
        for (q, replan) in [(&plans, false), (&replans, true)] {
            while let Ok(Some(query)) = q.try_recv() {
                idle = false;
                start_preparing(query, replan, args, &counter, &mut preparing);
            }
        }
        idle &= !finish_preparing(&mut preparing, args, &shared);
        while let Ok(Some(query)) = views.try_recv() {
            idle = false;
            start_view(query, args, &shared, &viewing);
        }
        // A job past its time is stopped: it answers with its best plan so far.
        for (id, flag, started) in &lock(&shared).running {
            if started.elapsed() > timeout && !flag.swap(true, Ordering::SeqCst) {
                tracing::warn!(
                    job = id,
                    "stopped after --request-timeout {}s",
                    args.request_timeout
                );
            }
        }
        while let Ok(Some(sample)) = cancels.try_recv() {
            idle = false;
            let key = sample.key_expr().as_str();
            if let Some(id) = key.strip_prefix("selfplan/cancel/") {
                cancel(&shared, id);
            }
        }
        while let Ok(Some(q)) = cancel_queries.try_recv() {
            idle = false;
            let id = q
                .key_expr()
                .as_str()
                .strip_prefix("selfplan/cancel/")
                .unwrap_or_default()
                .to_string();
            let _ = match cancel(&shared, &id) {
                Some(what) => q.reply(q.key_expr().clone(), what).wait(),
                None => q.reply_err(format!("no job {id}")).wait(),
            };
        }
        if idle {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    for p in preparing.drain(..) {
        let _ = p
            .query
            .reply_err("the service is stopping; not started")
            .wait();
    }
    crate::errln!(
        "selfplan serve: stopping: queued jobs refused, running jobs answered with their best plans"
    );
    {
        let mut jobs = lock(&shared);
        jobs.stopping = true;
        for job in jobs.queue.drain(..) {
            let _ = job
                .query
                .reply_err(format!(
                    "job {}: the service is stopping; not started",
                    job.id
                ))
                .wait();
        }
        for (_, flag, _) in &jobs.running {
            flag.store(true, Ordering::SeqCst);
        }
    }
    shared.1.notify_all();
    for r in runners {
        let _ = r.join();
    }
    let _ = session.close().wait();
    Ok(Exit::Success)
}

/// A query's payload (empty without one).
fn payload_of(query: &zenoh::query::Query) -> Vec<u8> {
    query
        .payload()
        .map(|p| p.to_bytes().to_vec())
        .unwrap_or_default()
}

/// Refuses `query` as busy: `what` is at its bound.
fn refuse_busy(query: &zenoh::query::Query, what: &str) {
    let _ = query.reply_err(format!("busy: {what}; try again")).wait();
}

/// Pages drawn at once; more `selfplan/view` queries are refused as busy.
const MAX_VIEWING: u64 = 4;

/// Answers a `selfplan/view` query on a thread of its own (a page takes a simulation of the plan
/// and its scenario may be read from files), refused as busy past [`MAX_VIEWING`].
fn start_view(
    query: zenoh::query::Query,
    args: &ServeArgs,
    shared: &Shared,
    viewing: &Arc<AtomicU64>,
) {
    if viewing.fetch_add(1, Ordering::SeqCst) >= MAX_VIEWING {
        viewing.fetch_sub(1, Ordering::SeqCst);
        return refuse_busy(&query, &format!("{MAX_VIEWING} pages are being drawn"));
    }
    let bytes = payload_of(&query);
    let (shared, viewing, dir) = (
        Arc::clone(shared),
        Arc::clone(viewing),
        args.allow_dir.clone(),
    );
    let spawned = std::thread::Builder::new()
        .name("view".into())
        .spawn(move || {
            let made = |job: &str| lock(&shared).made.iter().find(|m| m.job == job).cloned();
            let key = query.key_expr().clone();
            let _ = match view_page(&bytes, &made, &dir) {
                Ok(html) => query.reply(key, html).wait(),
                Err(e) => {
                    tracing::warn!("selfplan/view: {}", error_chain(&e));
                    query.reply_err(error_chain(&e)).wait()
                }
            };
            viewing.fetch_sub(1, Ordering::SeqCst);
        });
    if let Err(e) = spawned {
        tracing::error!("cannot start drawing a page: {e}");
    }
}

/// A request being read and checked apart from the service's loop, so no request (a slow
/// file system, a huge scenario) holds another.
struct Preparing {
    id: String,
    query: zenoh::query::Query,
    started: Instant,
    result: std::sync::mpsc::Receiver<Result<Accepted, ServeError>>,
}

/// A request read and checked: what its job runs.
type Accepted = (Prepared, u64, SearchFlags, Option<ReplannedFrom>);

/// Starts reading and checking a request on a thread of its own (refused as busy when
/// [`MAX_PREPARING`] are already).
fn start_preparing(
    query: zenoh::query::Query,
    replan: bool,
    args: &ServeArgs,
    counter: &AtomicU64,
    preparing: &mut Vec<Preparing>,
) {
    let n = counter.fetch_add(1, Ordering::Relaxed) + 1;
    let id = format!("{}-{n}", std::process::id());
    if preparing.len() >= MAX_PREPARING {
        return refuse_busy(&query, &format!("{MAX_PREPARING} requests are being read"));
    }
    let bytes = payload_of(&query);
    let (tx, rx) = std::sync::mpsc::channel();
    let args = args.clone();
    let spawned = std::thread::Builder::new()
        .name(format!("prepare-{id}"))
        .spawn(move || {
            let _ = tx.send(prepare(&bytes, replan, &args));
        });
    if let Err(e) = spawned {
        tracing::error!("cannot start reading request {id}: {e}");
        let _ = query.reply_err(format!("busy: {e}")).wait();
        return;
    }
    preparing.push(Preparing {
        id,
        query,
        started: Instant::now(),
        result: rx,
    });
}

/// Accepts the requests whose reading and checking is done, and refuses those past
/// [`PREPARE_TIMEOUT`]. Says whether any was.
fn finish_preparing(preparing: &mut Vec<Preparing>, args: &ServeArgs, shared: &Shared) -> bool {
    let mut any = false;
    let mut i = 0;
    while i < preparing.len() {
        let p = &preparing[i];
        let result = match p.result.try_recv() {
            Ok(r) => r,
            Err(std::sync::mpsc::TryRecvError::Empty) if p.started.elapsed() < PREPARE_TIMEOUT => {
                i += 1;
                continue;
            }
            Err(_) => Err(ServeError::Request(format!(
                "its scenario and files were not read and checked within {} s",
                PREPARE_TIMEOUT.as_secs()
            ))),
        };
        let p = preparing.swap_remove(i);
        any = true;
        accept(p.id, p.query, result, args, shared);
    }
    any
}

/// A request read and checked: an error reply naming the problem, or a job queued (its first
/// reply says where).
fn accept(
    id: String,
    query: zenoh::query::Query,
    prepared: Result<Accepted, ServeError>,
    args: &ServeArgs,
    shared: &Shared,
) {
    let job = match prepared {
        Ok((prepared, seed, flags, replanned_from)) => Job {
            id: id.clone(),
            query,
            prepared,
            seed,
            flags,
            replanned_from,
            cancel: Arc::new(AtomicBool::new(false)),
        },
        Err(e) => {
            let _ = query.reply_err(error_chain(&e)).wait();
            return;
        }
    };
    let mut jobs = lock(shared);
    // Runners free for it, after the jobs already waiting.
    let free = args.max_jobs.saturating_sub(jobs.running.len());
    let ahead = jobs.queue.len();
    let status = if ahead < free {
        serde_json::json!({"job": id, "status": "running", "place": 0})
    } else {
        serde_json::json!({"job": id, "status": "queued", "place": ahead - free + 1})
    };
    let key = job.query.key_expr().clone();
    let _ = job.query.reply(key, status.to_string()).wait();
    jobs.queue.push_back(job);
    drop(jobs);
    shared.1.notify_one();
}

/// Decodes a request's JSON: an error names the key (`seed`, `plan[3]`) and, for a count of
/// the bounds table ([`crate::limits::BOUNDS`]), its allowed range; a count out of its bounds is
/// refused here, naming the key as the request spells it.
pub fn decode_request(bytes: &[u8]) -> Result<Request, ServeError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let r: Request = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let key = e.path().to_string();
        let range = crate::limits::BOUNDS
            .iter()
            .find(|b| b.request == key)
            .map(|b| format!(" (allowed {})", b.range()))
            .unwrap_or_default();
        let why = e.into_inner();
        // serde_json's position is of the whole payload; the key says where.
        let why = why.to_string();
        let why = why.split(" at line ").next().unwrap_or_default();
        if key == "." || key.is_empty() {
            ServeError::Request(why.to_string())
        } else {
            ServeError::Request(format!("{key}: {why}{range}"))
        }
    })?;
    de.end()
        .map_err(|e| ServeError::Request(format!("after the request's JSON: {e}")))?;
    use crate::limits::{INTERVAL, ISLANDS, MIGRANTS, THREADS, WORKERS};
    let counts = [
        (&ISLANDS, r.islands.map(u64::from)),
        (&WORKERS, r.workers.map(u64::from)),
        (&THREADS, r.threads.map(|n| n as u64)),
        (&INTERVAL, r.migration_interval),
        (&MIGRANTS, r.migrants.map(|n| n as u64)),
    ];
    for (b, v) in counts {
        if let Some(v) = v
            && !b.admits(v)
        {
            return Err(ServeError::Request(format!(
                "{} = {v}: must be within {}",
                b.request,
                b.range()
            )));
        }
    }
    if let (Some(plan), Some(k)) = (&r.plan, r.executed)
        && k > plan.len()
    {
        return Err(ServeError::Request(format!(
            "executed = {k}: must be within [0, {}] (the modules of \"plan\")",
            plan.len()
        )));
    }
    Ok(r)
}

/// The request's scenario (files only inside the allowed directory), options and, for a
/// re-plan, the robot's state after the executed modules.
fn prepare(
    bytes: &[u8],
    replan: bool,
    args: &ServeArgs,
) -> Result<(Prepared, u64, SearchFlags, Option<ReplannedFrom>), ServeError> {
    let r = decode_request(bytes)?;
    let sc = Scenario::from_text_within(&r.scenario, &args.allow_dir, &r.path)?;
    let flags = SearchFlags {
        islands: r.islands,
        workers: r.workers,
        in_process: r.in_process,
        threads: r.threads,
        asynchronous: r.asynchronous,
        topology: r.topology,
        migration_interval: r.migration_interval,
        migrants: r.migrants,
        full_simulation: r.full_simulation,
        quiet: true,
        ..SearchFlags::default()
    };
    crate::run::plan::resolve(&flags, &sc, None)?;
    match (replan, r.plan, r.executed) {
        (false, None, None) => Ok((crate::run::prepared::prepare(sc)?, r.seed, flags, None)),
        (false, _, _) => Err(ServeError::Request(
            "\"plan\" and \"executed\" belong to selfplan/replan".into(),
        )),
        (true, Some(plan), Some(k)) => {
            let inv = sc.inventory();
            let ids: Vec<ModuleId> = plan.iter().copied().map(ModuleId).collect();
            if let Some((i, id)) = ids.iter().enumerate().find(|(_, id)| !inv.contains(**id)) {
                return Err(ServeError::Request(format!(
                    "plan[{i}] = {}: not a module id of the inventory",
                    id.get()
                )));
            }
            let text: String = plan.iter().map(|g| format!("{g},")).collect();
            let from = ReplannedFrom {
                plan: "request".into(),
                sha256: crate::formats::scenario::sha256_hex(text.as_bytes()),
                executed: k,
            };
            let p = crate::run::prepared::prepare_replan(sc, &ids, k, "the request's plan")?;
            Ok((p, r.seed, flags, Some(from)))
        }
        (true, _, _) => Err(ServeError::Request(
            "selfplan/replan needs \"plan\" (module ids) and \"executed\" (K)".into(),
        )),
    }
}

/// A runner: takes queued jobs one at a time until the service stops.
fn run_jobs(shared: &Shared, session: &zenoh::Session) {
    loop {
        let job = {
            let mut jobs = lock(shared);
            loop {
                if jobs.stopping {
                    return;
                }
                if let Some(job) = jobs.queue.pop_front() {
                    jobs.running
                        .push((job.id.clone(), Arc::clone(&job.cancel), Instant::now()));
                    break job;
                }
                jobs = shared
                    .1
                    .wait(jobs)
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
            }
        };
        let id = job.id.clone();
        run_job(job, session, shared);
        lock(shared).running.retain(|(j, _, _)| *j != id);
    }
}

fn run_job(job: Job, session: &zenoh::Session, shared: &Shared) {
    let started = Instant::now();
    let mut view = ProgressView {
        session: session.clone(),
        key: format!("selfplan/progress/{}", job.id),
        job: job.id.clone(),
        progress: Progressor::new(1.0),
        started,
    };
    view.publish(serde_json::json!({"job": job.id, "status": "running"}));
    let res = lib::Resumable {
        out: PathBuf::from(format!("{}.json", job.id)),
        replanned_from: job.replanned_from.clone(),
        from: None,
    };
    let (recipe, inventory, scenario) = (
        job.prepared.recipe.clone(),
        job.prepared.sc.inventory().clone(),
        job.prepared.sc.name.clone(),
    );
    let mut made_plan = None;
    let outcome = lib::search_resumable(
        &job.flags,
        &job.prepared,
        job.seed,
        &res,
        &job.cancel,
        &mut view,
    );
    let answer = outcome
        .and_then(|o| PlanFile::of_search(job.prepared, job.seed, o, started, res.replanned_from))
        .map_err(ServeError::from)
        .and_then(|file| {
            made_plan = Some(file.plan.iter().copied().map(ModuleId).collect());
            view.event(&crate::decide::progress::end_of(&file));
            Ok(serde_json::to_string(&file)?)
        });
    if let Some(plan) = made_plan {
        let mut jobs = lock(shared);
        if jobs.made.len() >= MADE_KEPT {
            jobs.made.pop_front();
        }
        jobs.made.push_back(Arc::new(Made {
            job: job.id.clone(),
            recipe,
            inventory,
            plan,
            scenario,
        }));
    }
    let key = job.query.key_expr().clone();
    let done = match answer {
        Ok(text) => {
            let _ = job.query.reply(key, text).wait();
            "done"
        }
        Err(e) => {
            tracing::warn!(job = job.id, "{}", error_chain(&e));
            let _ = job.query.reply_err(error_chain(&e)).wait();
            "failed"
        }
    };
    view.publish(serde_json::json!({"job": job.id, "status": done}));
}

/// Marks job `id` cancelled: a queued one is answered at once, a running one stops at its next
/// generation and answers with its best plan so far. Says which, or `None` for no such job.
fn cancel(shared: &Shared, id: &str) -> Option<&'static str> {
    let mut jobs = lock(shared);
    if let Some(i) = jobs.queue.iter().position(|j| j.id == id) {
        if let Some(job) = jobs.queue.remove(i) {
            let _ = job
                .query
                .reply_err(format!("job {id}: cancelled before it started"))
                .wait();
        }
        return Some("cancelled before it started");
    }
    let (_, flag, _) = jobs.running.iter().find(|(j, _, _)| j == id)?;
    flag.store(true, Ordering::SeqCst);
    Some("cancelled: it answers with its best plan so far")
}

/// Publishes a job's progress on `selfplan/progress/<job>`: the same events as `--progress`
/// writes ([`crate::decide::progress`]), each with the job's id.
struct ProgressView {
    session: zenoh::Session,
    key: String,
    job: String,
    progress: Progressor,
    started: Instant,
}

impl ProgressView {
    fn publish(&self, v: serde_json::Value) {
        if let Err(e) = self.session.put(&self.key, v.to_string()).wait() {
            tracing::warn!(job = self.job, "cannot publish progress: {e}");
        }
    }

    fn event(&self, e: &Event) {
        let mut v = serde_json::to_value(e).unwrap_or_default();
        if let Some(m) = v.as_object_mut() {
            m.insert("job".into(), self.job.clone().into());
        }
        self.publish(v);
    }
}

impl RunView for ProgressView {
    fn note(&mut self, msg: &str) {
        self.event(&self.progress.fault(msg));
    }

    fn islands(&mut self, latest: &[Option<Report>], summary: &Summary) {
        let t = self.started.elapsed().as_secs_f64();
        for e in self.progress.on_reports(t, latest, summary) {
            self.event(&e);
        }
    }

    fn lockstep(&mut self, p: &Progress) {
        let t = self.started.elapsed().as_secs_f64();
        for e in self.progress.on_lockstep(t, p) {
            self.event(&e);
        }
    }

    fn finish(&mut self) {}
}
