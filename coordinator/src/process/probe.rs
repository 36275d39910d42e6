//! `selfplan probe` (hidden): the network seen from outside a run, for tests and benchmarks.
//!
//! - `probe outsider --connect EP | --listen EP [--tls-dir DIR]`: joins as a peer with whatever
//!   credentials it is given (no certificate, another CA's, or a certificate of the run's CA
//!   without the run's key), dialling a host or listening at a host's endpoint as an impostor
//!   would; for a while it puts forged migrants and orders (tagged with a key of its own) on
//!   every key of the run it can name and asks the agent to start, and prints what it managed
//!   as one JSON line (`{"peers": N, "heard": M, "put": K, "answers": A, "refusals": R}`). A
//!   peer without a certificate of the run's CA shows 0 peers; one with such a certificate but
//!   without the run's key gets no answer that counts (A = 0).
//! - `probe echo RUN.toml --host NAME` answers pings as host NAME (its endpoint and identity).
//! - `probe ping RUN.toml --host NAME --to OTHER` measures round trips to OTHER's echo and prints
//!   p50 and p99 of half the round trip, in microseconds, as one JSON line.

use crate::formats::runfile::{HostTls, RunFile};
use crate::process::hostlinks as net;
use crate::process::run_error::{RunError, zenoh};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait as _;

#[derive(clap::Args, Debug)]
pub struct ProbeArgs {
    #[command(subcommand)]
    what: ProbeKind,
}

#[derive(clap::Subcommand, Debug)]
pub enum ProbeKind {
    /// Prints the directory the runs of this user keep their private directories in.
    RunRoot,
    Outsider {
        /// The endpoint to try (a host of the run).
        #[arg(long, required_unless_present = "listen")]
        connect: Option<String>,
        /// Listen at this endpoint instead (an impostor at a host's address).
        #[arg(long, conflicts_with = "connect")]
        listen: Option<String>,
        /// The host whose agent it asks to start.
        #[arg(long, default_value = "b")]
        agent: String,
        /// Directory with the CA to trust (ca.pem) and, optionally, the identity to present
        /// (cert.pem, key.pem): none, another CA's, or the run's own (a control).
        #[arg(long)]
        tls_dir: Option<PathBuf>,
        /// The run's name, to forge messages on its keys.
        #[arg(long, default_value = "x")]
        run: String,
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
    },
    Echo {
        run_file: PathBuf,
        #[arg(long)]
        host: String,
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
    },
    Ping {
        run_file: PathBuf,
        #[arg(long)]
        host: String,
        #[arg(long)]
        to: String,
        #[arg(long, default_value_t = 2000)]
        count: usize,
        /// Payload bytes (a 200-gene migrant is about 420 B).
        #[arg(long, default_value_t = 420)]
        size: usize,
    },
}

/// Runs the probe the arguments name.
pub fn probe(args: &ProbeArgs) -> Result<(), RunError> {
    match &args.what {
        ProbeKind::RunRoot => {
            crate::outln!("{}", crate::process::rundir::user_root()?.display());
            Ok(())
        }
        ProbeKind::Outsider {
            connect,
            listen,
            agent,
            tls_dir,
            run,
            seconds,
        } => outsider(
            connect.as_deref(),
            listen.as_deref(),
            agent,
            tls_dir.as_ref(),
            run,
            *seconds,
        ),
        ProbeKind::Echo {
            run_file,
            host,
            seconds,
        } => {
            let (session, _) = join(run_file, host)?;
            let s2 = session.clone();
            let _sub = session
                .declare_subscriber(format!("selfplan/probe/ping/{host}"))
                .callback(move |sample| {
                    let _ = s2
                        .put(
                            sample.key_expr().as_str().replace("/ping/", "/pong/"),
                            sample.payload().clone(),
                        )
                        .congestion_control(zenoh::qos::CongestionControl::Block)
                        .express(true)
                        .wait();
                })
                .wait()
                .map_err(zenoh("echo subscriber"))?;
            std::thread::sleep(Duration::from_secs_f64(*seconds));
            Ok(())
        }
        ProbeKind::Ping {
            run_file,
            host,
            to,
            count,
            size,
        } => {
            let (session, _) = join(run_file, host)?;
            ping(&session, to, *count, *size)
        }
    }
}

fn join(run_file: &Path, host: &str) -> Result<(zenoh::Session, RunFile), RunError> {
    let rf = RunFile::load(run_file).map_err(|e| RunError::BadInput(e.to_string()))?;
    let Some(me) = rf.host(host) else {
        return Err(RunError::BadInput(format!(
            "{}: no host {host:?}",
            run_file.display()
        )));
    };
    let entry = rf.hosts[me as usize].clone();
    // Dial every other host: the probe is not part of the run's dialling order.
    let others: Vec<&str> = rf
        .hosts
        .iter()
        .filter(|h| h.name != host)
        .map(|h| h.endpoint.as_str())
        .collect();
    let config = net::zenoh_config_for(
        &entry.endpoint,
        &others,
        entry.tls.as_ref(),
        rf.lease_ms,
        false,
    )?;
    let session = net::open(config)?;
    Ok((session, rf))
}

fn ping(session: &zenoh::Session, to: &str, count: usize, size: usize) -> Result<(), RunError> {
    let (tx, rx) = std::sync::mpsc::channel::<Instant>();
    let _sub = session
        .declare_subscriber(format!("selfplan/probe/pong/{to}"))
        .callback(move |_| {
            let _ = tx.send(Instant::now());
        })
        .wait()
        .map_err(zenoh("pong subscriber"))?;
    let publisher = session
        .declare_publisher(format!("selfplan/probe/ping/{to}"))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(zenoh("ping publisher"))?;
    let payload = vec![7u8; size];
    // Wait until the echo answers at all.
    let until = Instant::now() + Duration::from_secs(30);
    loop {
        publisher
            .put(payload.clone())
            .wait()
            .map_err(zenoh("ping"))?;
        if rx.recv_timeout(Duration::from_millis(200)).is_ok() {
            break;
        }
        if Instant::now() > until {
            return Err(RunError::StartUp(format!("no echo from {to} within 30 s")));
        }
    }
    while rx.try_recv().is_ok() {}
    let mut half_us = Vec::with_capacity(count);
    for _ in 0..count {
        let t = Instant::now();
        publisher
            .put(payload.clone())
            .wait()
            .map_err(zenoh("ping"))?;
        let back = rx.recv_timeout(Duration::from_secs(5)).map_err(|_| {
            RunError::StartUp(format!("an echo from {to} did not come back within 5 s"))
        })?;
        half_us.push(back.duration_since(t).as_secs_f64() * 1e6 / 2.0);
    }
    half_us.sort_by(f64::total_cmp);
    let q = |p: f64| half_us[((half_us.len() as f64 - 1.0) * p).round() as usize];
    crate::outln!(
        "{{\"count\": {count}, \"bytes\": {size}, \"p50_us\": {:.1}, \"p99_us\": {:.1}}}",
        q(0.5),
        q(0.99)
    );
    Ok(())
}

fn outsider(
    connect: Option<&str>,
    listen: Option<&str>,
    agent: &str,
    tls_dir: Option<&PathBuf>,
    run: &str,
    seconds: f64,
) -> Result<(), RunError> {
    let tls = tls_dir.map(|d| HostTls {
        ca: d.join("ca.pem"),
        cert: d.join("cert.pem"),
        key: d.join("key.pem"),
    });
    let dial: Vec<&str> = connect.into_iter().collect();
    let config = net::zenoh_config_for(listen.unwrap_or(""), &dial, tls.as_ref(), 2000, true)?;
    let session = net::open(config)?;
    let keys = [
        format!("selfplan/run/{run}/to/a"),
        format!("selfplan/run/{run}/to/b"),
        net::start_key(agent),
    ];
    // Its own key: what it sends is well formed and tagged, only not with the run's key.
    let forger = crate::formats::runkey::RunKey::new(&[0x5a; 32]);
    let (mut answers, mut refusals) = (0u64, 0u64);
    let heard = Arc::new(AtomicU64::new(0));
    let h = Arc::clone(&heard);
    let own = keys.clone();
    let _sub = session
        .declare_subscriber("selfplan/**")
        .callback(move |s| {
            // Zenoh also hands a session its own puts: only the others' count.
            if !own.iter().any(|k| k == s.key_expr().as_str()) {
                h.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(zenoh("subscriber"))?;
    let until = Instant::now() + Duration::from_secs_f64(seconds);
    let mut put = 0u64;
    let mut peers = 0usize;
    while Instant::now() < until {
        peers = peers.max(session.info().peers_zid().wait().count());
        for key in &keys {
            if session
                .put(key, forger.seal(key, &[1u8, 0, 0, 0, 9, 9]))
                .wait()
                .is_ok()
            {
                put += 1;
            }
        }
        if peers > 0
            && let Ok(replies) = session
                .get(net::start_key(agent))
                .payload(forger.seal(&net::start_key(agent), &[2u8, 0, 1]))
                .consolidation(zenoh::query::ConsolidationMode::None)
                .timeout(Duration::from_millis(500))
                .wait()
        {
            while let Ok(r) = replies.recv() {
                match r.result() {
                    Ok(_) => answers += 1,
                    Err(_) => refusals += 1,
                }
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    crate::outln!(
        "{{\"peers\": {peers}, \"heard\": {}, \"put\": {put}, \"answers\": {answers}, \"refusals\": {refusals}}}",
        heard.load(Ordering::Relaxed)
    );
    Ok(())
}
