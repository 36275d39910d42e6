//! The Zenoh side of a run across hosts: the session (peer mode, multicast scouting off, explicit
//! endpoints, QUIC with mutual TLS certificates), the key expressions, liveliness, and the streams
//! between hosts ([`selfplan_proto::wire::envelope`]'s `Outbound` and `Inbound`: numbered, acknowledged,
//! put again after a reconnection, handed on once).
//!
//! Keys: `selfplan/run/<run>/to/<host>` carries every message for a host; liveliness tokens
//! `selfplan/run/<run>/alive/<host>` tell who is up (Zenoh withdraws a token when its session's
//! lease expires); an agent waiting for work holds `selfplan/agent/<host>` and answers queries on
//! `selfplan/agent/<host>/start`.

use crate::formats::runfile::HostMap;
use crate::formats::runfile::{HostEntry, RunFile};
use crate::formats::runkey::RunKey;
use crate::process::run_error::{RunError, zenoh};
use selfplan_proto::wire::envelope::{self as net, Body, Envelope, NetRefusal, Outbound};
use serde::Serialize;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait as _;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

type Result<T> = std::result::Result<T, RunError>;

/// Unacknowledged messages a stream keeps for a receiver that is away.
const KEEP: usize = 1 << 16;

pub fn data_key(run: &str, host: &str) -> String {
    format!("selfplan/run/{run}/to/{host}")
}

pub fn alive_key(run: &str, host: &str) -> String {
    format!("selfplan/run/{run}/alive/{host}")
}

pub fn agent_key(host: &str) -> String {
    format!("selfplan/agent/{host}")
}

pub fn start_key(host: &str) -> String {
    format!("selfplan/agent/{host}/start")
}

/// Zenoh's configuration for host `me` of the run file: peer mode, no scouting, listening on its
/// endpoint, dialling the hosts before it in the file (one dialler per pair, which redials after a
/// lost link), the run's lease, and QUIC's TLS with mutual authentication.
pub fn zenoh_config(rf: &RunFile, me: &HostEntry) -> Result<zenoh::Config> {
    let connect: Vec<&str> = rf
        .hosts
        .iter()
        .take_while(|h| h.name != me.name)
        .map(|h| h.endpoint.as_str())
        .collect();
    zenoh_config_for(&me.endpoint, &connect, me.tls.as_ref(), rf.lease_ms, false)
}

/// The same for any listening endpoint and dial list (the probe uses it too).
pub fn zenoh_config_for(
    listen: &str,
    connect: &[&str],
    tls: Option<&crate::HostTls>,
    lease_ms: u64,
    identity_optional: bool,
) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| RunError::ZenohConfig {
                key: key.to_string(),
                value: value.clone(),
                detail: e.to_string(),
            })
    };
    set("mode", json(&"peer"))?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    set(
        "listen/endpoints",
        json(&if listen.is_empty() {
            Vec::new()
        } else {
            vec![listen]
        }),
    )?;
    set("connect/endpoints", json(&connect))?;
    set("connect/timeout_ms", "-1".into())?;
    set("connect/exit_on_failure", "false".into())?;
    set(
        "connect/retry",
        "{period_init_ms: 200, period_max_ms: 1000, period_increase_factor: 2}".into(),
    )?;
    set("transport/link/tx/lease", lease_ms.to_string())?;
    set("transport/shared_memory/enabled", "false".into())?;
    if let Some(t) = tls {
        for (key, path) in [
            ("root_ca_certificate", &t.ca),
            ("listen_certificate", &t.cert),
            ("listen_private_key", &t.key),
            ("connect_certificate", &t.cert),
            ("connect_private_key", &t.key),
        ] {
            if !path.is_file() {
                // Only the probe goes without an identity of its own (an outsider).
                if identity_optional && key != "root_ca_certificate" {
                    continue;
                }
                return Err(RunError::Tls {
                    key,
                    path: path.clone(),
                });
            }
            set(
                &format!("transport/link/tls/{key}"),
                json(&path.display().to_string()),
            )?;
        }
        set("transport/link/tls/enable_mtls", "true".into())?;
        // Peers are known by their CA-signed certificate, not by DNS names.
        set("transport/link/tls/verify_name_on_connect", "false".into())?;
    }
    Ok(c)
}

fn json<T: Serialize + ?Sized>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

pub fn open(config: zenoh::Config) -> Result<zenoh::Session> {
    zenoh::open(config)
        .wait()
        .map_err(zenoh("cannot open the session"))
}

/// What the network tells the process that owns the [`Net`].
#[derive(Debug)]
pub enum NetEvent {
    /// Host `host`'s liveliness token appeared (again).
    HostUp(u32),
    /// Host `host`'s token went: its session's lease expired or it closed.
    HostDown(u32),
}

/// Counters of the network side, shown at the end of a run.
#[derive(Debug, Default)]
pub struct NetStats {
    pub duplicates: AtomicU64,
    pub resent: AtomicU64,
    pub sent: AtomicU64,
}

struct Link {
    out: Outbound,
    /// The key expression its messages are put on: the context of their tags.
    key_expr: String,
    publisher: Option<zenoh::pubsub::Publisher<'static>>,
    /// Whether the host's liveliness token is there.
    up: bool,
    /// When the stream last made progress (an ack that released something, a put after an
    /// empty queue, a resend): unacknowledged messages older than [`RESEND_AFTER`] go again.
    since: Instant,
}

/// How long a message may wait for its acknowledgement, from a host that is up, before it is
/// put again (it was lost: put before the receiver's subscription was known here, say).
const RESEND_AFTER: Duration = Duration::from_secs(1);

impl Link {
    /// Puts every unacknowledged message again; returns how many.
    fn resend(&mut self, key: Option<&RunKey>) -> u64 {
        self.since = Instant::now();
        let Some(p) = &self.publisher else { return 0 };
        let mut n = 0u64;
        for bytes in self.out.unacked() {
            if p.put(seal(key, &self.key_expr, bytes)).wait().is_ok() {
                n += 1;
            }
        }
        n
    }
}

/// `bytes` tagged with the run's key for `key_expr` (as they are without a key: insecure runs).
pub fn seal(key: Option<&RunKey>, key_expr: &str, bytes: &[u8]) -> Vec<u8> {
    match key {
        Some(k) => k.seal(key_expr, bytes),
        None => bytes.to_vec(),
    }
}

/// A host's place on the network during a run.
pub struct Net {
    /// The run's key: every message out is tagged with it, every one in checked.
    key: Option<Arc<RunKey>>,
    /// Held so the session lives as long as the run (dropping the last handle closes it).
    _session: zenoh::Session,
    pub me: u32,
    links: Mutex<Vec<Link>>,
    pub stats: NetStats,
    /// What the Zenoh callbacks hand over: acks and counters.
    shared: Arc<Shared>,
    /// Hosts whose tokens came (true) or went (false), for the next tick.
    liveness: Arc<Mutex<Vec<(u32, bool)>>>,
    _token: zenoh::liveliness::LivelinessToken,
    _alive: zenoh::pubsub::Subscriber<()>,
    _data: zenoh::pubsub::Subscriber<()>,
}

impl std::fmt::Debug for Net {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Net").field("me", &self.me).finish()
    }
}

/// The receiving ends: envelopes for this host, and host events.
#[derive(Debug)]
pub struct NetInbox {
    pub envelopes: Receiver<Envelope>,
    pub events: Receiver<NetEvent>,
}

impl Net {
    /// Joins the run as host `me`: declares its token, subscribes to its stream and to the
    /// others' tokens, and declares a publisher towards every other host. With `key`, every
    /// message is tagged and checked with it.
    pub fn join(
        session: zenoh::Session,
        map: HostMap,
        me: u32,
        key: Option<Arc<RunKey>>,
    ) -> Result<(Arc<Net>, NetInbox)> {
        let map = Arc::new(map);
        let hosts = map.hosts();
        let mut links = Vec::new();
        for h in 0..hosts {
            let publisher = if h == me {
                None
            } else {
                let key = data_key(&map.run, map.name(h));
                Some(
                    session
                        .declare_publisher(key.clone())
                        .congestion_control(CongestionControl::Block)
                        .express(true)
                        .wait()
                        .map_err(zenoh(format!("publisher {key}")))?,
                )
            };
            links.push(Link {
                out: Outbound::new(map.run_id, me, h, KEEP),
                key_expr: data_key(&map.run, map.name(h)),
                publisher,
                up: false,
                since: Instant::now(),
            });
        }
        let (env_tx, envelopes) = channel::<Envelope>();
        let (ev_tx, events) = channel::<NetEvent>();
        let token_key = alive_key(&map.run, map.name(me));
        let token = session
            .liveliness()
            .declare_token(token_key.clone())
            .wait()
            .map_err(zenoh(format!("liveliness token {token_key}")))?;
        let liveness: Arc<Mutex<Vec<(u32, bool)>>> = Arc::new(Mutex::new(Vec::new()));
        let shared = Arc::new(Shared {
            acks: Mutex::new(Vec::new()),
            received: AtomicU64::new(0),
            refused: AtomicU64::new(0),
        });
        let alive = {
            let m = Arc::clone(&map);
            let ev_tx = ev_tx.clone();
            let liveness = Arc::clone(&liveness);
            let prefix = alive_key(&map.run, "");
            session
                .liveliness()
                .declare_subscriber(alive_key(&map.run, "*"))
                .history(true)
                .callback(move |s| {
                    let key = s.key_expr().as_str();
                    let Some(name) = key.strip_prefix(&prefix) else {
                        return;
                    };
                    let Some(h) = m.names.iter().position(|n| n == name) else {
                        tracing::warn!("liveliness of an unknown host {name:?}");
                        return;
                    };
                    let h = h as u32;
                    let up = s.kind() == SampleKind::Put;
                    if let Ok(mut l) = liveness.lock() {
                        l.push((h, up));
                    }
                    let ev = if up {
                        NetEvent::HostUp(h)
                    } else {
                        NetEvent::HostDown(h)
                    };
                    let _ = ev_tx.send(ev);
                })
                .wait()
                .map_err(zenoh("liveliness subscriber"))?
        };
        let tagging = key.clone();
        let data = {
            let m = Arc::clone(&map);
            let shared = Arc::clone(&shared);
            let key = data_key(&map.run, map.name(me));
            let run_key = tagging.map(|k| (k, key.clone()));
            session
                .declare_subscriber(key.clone())
                .callback(move |s| {
                    let sealed = s.payload().to_bytes();
                    shared.received.fetch_add(1, Ordering::Relaxed);
                    let bytes = match &run_key {
                        Some((k, ctx)) => match k.open(ctx, &sealed) {
                            Some(b) => b,
                            None => {
                                refuse_unauthenticated(&shared, sealed.len());
                                return;
                            }
                        },
                        None => &sealed[..],
                    };
                    match net::decode(bytes, m.run_id, me, m.hosts()) {
                        Ok(Envelope {
                            from,
                            body: Body::Ack { next },
                            ..
                        }) => {
                            if let Ok(mut a) = shared.acks.lock() {
                                a.push((from, next));
                            }
                        }
                        Ok(e) => {
                            let _ = env_tx.send(e);
                        }
                        Err(why) => refuse(&shared, &why, bytes.len()),
                    }
                })
                .wait()
                .map_err(zenoh(format!("subscriber {key}")))?
        };
        let net = Arc::new(Net {
            key,
            _session: session,
            me,
            links: Mutex::new(links),
            stats: NetStats::default(),
            shared,
            liveness,
            _token: token,
            _alive: alive,
            _data: data,
        });
        Ok((net, NetInbox { envelopes, events }))
    }

    /// Sends `body` to host `to` on its stream.
    pub fn send(&self, to: u32, body: Body) {
        let Ok(mut links) = self.links.lock() else {
            tracing::error!("network state poisoned: message lost");
            return;
        };
        let Some(link) = links.get_mut(to as usize) else {
            tracing::error!("no host {to}: message lost");
            return;
        };
        let what = body.name();
        if link.out.pending() == 0 {
            link.since = Instant::now();
        }
        let bytes = link.out.send(body);
        let dropped = link.out.dropped();
        if let Some(p) = &link.publisher {
            match p
                .put(seal(self.key.as_deref(), &link.key_expr, &bytes))
                .wait()
            {
                Ok(()) => {
                    self.stats.sent.fetch_add(1, Ordering::Relaxed);
                }
                // Kept: it goes again when the host is back.
                Err(e) => tracing::warn!(to, what, "Zenoh put failed: {e}"),
            }
        }
        if dropped > 0 && dropped.is_power_of_two() {
            tracing::error!(
                to,
                dropped,
                "host {to} has been away too long: {dropped} unacknowledged messages given up"
            );
        }
    }

    /// Housekeeping, every tick: applies acks; puts again what a returning host has not
    /// acknowledged, and what a host that is up has left unacknowledged for [`RESEND_AFTER`].
    pub fn tick(&self) {
        let acks = self
            .shared
            .acks
            .lock()
            .map(|mut a| std::mem::take(&mut *a))
            .unwrap_or_default();
        let changes = self
            .liveness
            .lock()
            .map(|mut r| std::mem::take(&mut *r))
            .unwrap_or_default();
        let Ok(mut links) = self.links.lock() else {
            return;
        };
        for (from, next) in acks {
            if let Some(l) = links.get_mut(from as usize) {
                let before = l.out.pending();
                l.out.ack(next);
                if l.out.pending() < before {
                    l.since = Instant::now();
                }
            }
        }
        for (h, up) in changes {
            let Some(l) = links.get_mut(h as usize) else {
                continue;
            };
            l.up = up;
            if up {
                let n = l.resend(self.key.as_deref());
                if n > 0 {
                    self.stats.resent.fetch_add(n, Ordering::Relaxed);
                    tracing::info!(
                        host = h,
                        resent = n,
                        "host back: unacknowledged messages put again"
                    );
                }
            }
        }
        for (h, l) in links.iter_mut().enumerate() {
            if l.up && l.out.pending() > 0 && l.since.elapsed() >= RESEND_AFTER {
                let n = l.resend(self.key.as_deref());
                self.stats.resent.fetch_add(n, Ordering::Relaxed);
                tracing::debug!(
                    host = h,
                    resent = n,
                    "unacknowledged for {RESEND_AFTER:?}: put again"
                );
            }
        }
    }

    /// Messages waiting for host `to`'s acknowledgement.
    pub fn pending(&self, to: u32) -> usize {
        self.links
            .lock()
            .ok()
            .and_then(|l| l.get(to as usize).map(|x| x.out.pending()))
            .unwrap_or(0)
    }

    /// Messages from the network refused here (malformed, other version or run, ...).
    pub fn refused(&self) -> u64 {
        self.shared.refused.load(Ordering::Relaxed)
    }

    pub fn received(&self) -> u64 {
        self.shared.received.load(Ordering::Relaxed)
    }

    /// Counts a refusal made after decoding (a plan that fails its checks), with its reason.
    pub fn refuse_after_decoding(&self, what: &str, from: u32, reason: &str, detail: &str) {
        self.shared.refused.fetch_add(1, Ordering::Relaxed);
        tracing::warn!(from, reason, "{what} from host {from} refused: {detail}");
    }
}

/// What the callbacks of a [`Net`] share with it.
struct Shared {
    acks: Mutex<Vec<(u32, u64)>>,
    received: AtomicU64,
    refused: AtomicU64,
}

/// A message whose tag does not verify with the run's key: an impostor (a peer some trusted CA
/// signed, without this run's key), a host of another run, or bytes altered on the way. Logged
/// (the first ten, then at every power of two) and counted.
fn refuse_unauthenticated(shared: &Shared, len: usize) {
    let n = shared.refused.fetch_add(1, Ordering::Relaxed) + 1;
    if n <= 10 || n.is_power_of_two() {
        tracing::warn!(
            reason = "auth",
            bytes = len,
            refused = n,
            "message from the network refused: not tagged with the run's key (an impostor, a host of another run, or altered on the way)"
        );
    }
}

fn refuse(shared: &Shared, why: &NetRefusal, len: usize) {
    shared.refused.fetch_add(1, Ordering::Relaxed);
    tracing::warn!(
        reason = why.name(),
        bytes = len,
        "message from the network refused: {why}"
    );
}

/// Waits up to `timeout` for every host in `names` to hold its agent token.
pub fn wait_for_agents(
    session: &zenoh::Session,
    names: &[String],
    timeout: std::time::Duration,
) -> Result<()> {
    let until = std::time::Instant::now() + timeout;
    let mut missing: Vec<String> = names.to_vec();
    while !missing.is_empty() {
        let replies = session
            .liveliness()
            .get(agent_key("*"))
            .timeout(std::time::Duration::from_millis(500))
            .wait()
            .map_err(zenoh("liveliness query"))?;
        while let Ok(r) = replies.recv() {
            if let Ok(s) = r.result() {
                let key = s.key_expr().as_str().to_string();
                missing.retain(|n| agent_key(n) != key);
            }
        }
        if missing.is_empty() {
            break;
        }
        if std::time::Instant::now() > until {
            return Err(RunError::StartUp(format!(
                "no agent answered for host(s) {} within {} s (is `selfplan agent` running there, with this run file and valid certificates?)",
                missing.join(", "),
                timeout.as_secs()
            )));
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    Ok(())
}

/// The context of the tag on an agent's answer to its start order.
pub fn answer_context(host: &str) -> String {
    format!("{}/answer", start_key(host))
}

/// Asks host `name`'s agent to start its part of the run; returns its answer. With `key`, the
/// order is tagged with it and only an answer tagged with it counts: others (an impostor
/// answering for the host) are logged and ignored.
pub fn ask_agent(
    session: &zenoh::Session,
    name: &str,
    payload: Vec<u8>,
    timeout: std::time::Duration,
    key: Option<&RunKey>,
) -> Result<Vec<u8>> {
    let key_expr = start_key(name);
    let replies = session
        .get(key_expr.clone())
        .payload(seal(key, &key_expr, &payload))
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(timeout)
        .wait()
        .map_err(zenoh(format!("query {key_expr}")))?;
    let mut refusal = None;
    while let Ok(r) = replies.recv() {
        match r.result() {
            Ok(s) => {
                let bytes = s.payload().to_bytes();
                match key {
                    None => return Ok(bytes.to_vec()),
                    Some(k) => match k.open(&answer_context(name), &bytes) {
                        Some(b) => return Ok(b.to_vec()),
                        None => tracing::warn!(
                            host = name,
                            reason = "auth",
                            "an answer to the start order not tagged with the run's key: ignored (an impostor answering for the host?)"
                        ),
                    },
                }
            }
            Err(e) => refusal = Some(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned()),
        }
    }
    Err(RunError::StartUp(match refusal {
        Some(why) => format!("starting the run's hosts: agent {name} refused: {why}"),
        None => format!(
            "starting the run's hosts: agent {name} did not answer within {} s",
            timeout.as_secs()
        ),
    }))
}
