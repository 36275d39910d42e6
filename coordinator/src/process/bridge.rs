//! The bridge between one host's iceoryx2 world and the other hosts: two threads, one each way.
//! The islands never know it is there: an island sends a migrant for a remote island to that
//! island's `inbox/<i>` service and notifies `wake/island/<i>` as it would locally; on this host
//! the bridge is that service's subscriber and that event's listener. What arrives from the
//! network is admitted by [`Admission::admit`] (the pure rules: [`selfplan_proto::check_plan`]
//! for plans, the one host-ownership check, orders from the coordinator only) before it is
//! published on this host, and refused with a logged, counted reason otherwise.
//!
//! What crosses: migrants, best plans and progress (agent → coordinator), control (coordinator →
//! agents), island exits (agent → coordinator). Evaluation batches stay on their host.

use crate::decide::supervise::{Admission, Side};
use crate::formats::runfile::HostMap;
use crate::process::hostlinks::Net;
use crate::process::run_error::RunError;
use iceoryx2::prelude::*;
use selfplan_island::IslandSpec;
use selfplan_proto::services as ipc;
use selfplan_proto::wire::envelope::{Body, Envelope, Inbound};
use selfplan_proto::wire::{Control, ControlKind, Report, ReportKind};
use selfplan_proto::{Layout, PlanHeader, PlanRules, Wake};
use std::collections::{BTreeSet, VecDeque};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How often the bridge's threads look at their stop flag, acks and retries.
const TICK: Duration = Duration::from_millis(50);
/// How long a migrant for a local island that has not subscribed yet (still starting) is kept.
const DELIVERY_PATIENCE: Duration = Duration::from_secs(30);

/// What the bridge hands the process that runs it.
#[derive(Debug)]
pub enum Local {
    /// Agent: a report of this host's processes (worker readiness, islands finishing).
    Report(ReportKind, Report),
    /// Agent: the coordinator's order.
    Control(Control),
    /// Coordinator: host `host`'s sim-workers.
    Health {
        host: u32,
        workers_restarted: u32,
        workers_down: u32,
        note: String,
    },
    /// Coordinator: an island of host `host` ended.
    Exited {
        host: u32,
        island: u32,
        clean: bool,
        how: String,
    },
}

/// What the bridge needs to know.
#[derive(Debug, Clone)]
pub struct BridgeSpec {
    pub layout: Layout,
    pub map: HostMap,
    pub me: u32,
    pub role: Side,
    /// What a plan from the network must satisfy.
    pub rules: PlanRules,
    /// Remote islands that some island of this host sends migrants to.
    pub remote_destinations: Vec<u32>,
    /// This host's run directory: where its islands save their states for a checkpoint (an
    /// agent sends them on), or where the coordinator's host puts the states it receives.
    pub state_dir: Option<PathBuf>,
}

impl BridgeSpec {
    /// The bridge of host `me`, for islands of `island`'s spec (its layout is this host's).
    pub fn for_host(island: &IslandSpec, map: &HostMap, me: u32, role: Side) -> BridgeSpec {
        let layout = island.layout.clone();
        let topology = &island.search.migration.topology;
        // The islands of other hosts that this host's islands send migrants to.
        let mut remote_destinations: Vec<u32> = map
            .islands_of(me)
            .into_iter()
            .flat_map(|i| topology.neighbours(i, layout.islands))
            .filter(|&to| map.owner(to) != Some(me))
            .collect();
        remote_destinations.sort_unstable();
        remote_destinations.dedup();
        BridgeSpec {
            rules: island.plan_rules(),
            layout,
            map: map.clone(),
            me,
            role,
            remote_destinations,
            state_dir: None,
        }
    }
}

/// The two running threads.
pub struct Bridge {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    pub local: Receiver<Local>,
}

impl std::fmt::Debug for Bridge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bridge").finish_non_exhaustive()
    }
}

impl Bridge {
    /// Starts both threads. Each opens its own iceoryx2 node; an error opening a service is
    /// returned here, before anything runs.
    pub fn start(
        spec: BridgeSpec,
        net: Arc<Net>,
        envelopes: Receiver<Envelope>,
    ) -> Result<Bridge, RunError> {
        let stop = Arc::new(AtomicBool::new(false));
        let (local_tx, local) = channel();
        let (ready_tx, ready_rx) = channel::<Result<(), String>>();
        let mut threads = Vec::new();
        {
            let (spec, net, stop, local_tx, ready_tx) = (
                spec.clone(),
                Arc::clone(&net),
                Arc::clone(&stop),
                local_tx.clone(),
                ready_tx.clone(),
            );
            threads.push(
                std::thread::Builder::new()
                    .name("bridge-out".into())
                    .spawn(move || outbound(&spec, &net, &stop, &local_tx, &ready_tx))
                    .map_err(|source| RunError::Thread {
                        what: "the bridge",
                        source,
                    })?,
            );
        }
        {
            let stop = Arc::clone(&stop);
            threads.push(
                std::thread::Builder::new()
                    .name("bridge-in".into())
                    .spawn(move || inbound(&spec, &net, &stop, &envelopes, &local_tx, &ready_tx))
                    .map_err(|source| RunError::Thread {
                        what: "the bridge",
                        source,
                    })?,
            );
        }
        let bridge = Bridge {
            stop,
            threads,
            local,
        };
        for _ in 0..2 {
            match ready_rx.recv_timeout(Duration::from_secs(30)) {
                Ok(Ok(())) => {}
                Ok(Err(e)) => return Err(RunError::StartUp(format!("bridge: {e}"))),
                Err(_) => {
                    return Err(RunError::StartUp(
                        "bridge: its threads did not start".to_string(),
                    ));
                }
            }
        }
        Ok(bridge)
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// iceoryx2 → network.
fn outbound(
    spec: &BridgeSpec,
    net: &Net,
    stop: &AtomicBool,
    local: &Sender<Local>,
    ready: &Sender<Result<(), String>>,
) {
    let ports = match OutPorts::open(spec) {
        Ok(p) => {
            let _ = ready.send(Ok(()));
            p
        }
        Err(e) => {
            tracing::error!("bridge (outbound): {e:#}");
            let _ = ready.send(Err(format!("{e:#}")));
            return;
        }
    };
    let waitset = match WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Ipc>()
    {
        Ok(w) => w,
        Err(e) => {
            tracing::error!("bridge (outbound): cannot make a wait set: {e:?}");
            return;
        }
    };
    let mut guards = Vec::new();
    for l in ports.listeners() {
        match waitset.attach_notification(l) {
            Ok(g) => guards.push(g),
            Err(e) => {
                tracing::error!("bridge (outbound): cannot wait on an event: {e:?}");
                return;
            }
        }
    }
    let coordinator = spec.map.coordinator;
    while !stop.load(Ordering::SeqCst) {
        if let Err(e) =
            waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, TICK)
        {
            tracing::error!("bridge (outbound): wait failed: {e:?}");
            std::thread::sleep(TICK);
        }
        for l in ports.listeners() {
            let _ = l.try_wait(|_| {});
        }
        // Migrants for remote islands.
        for (to, sub) in &ports.inboxes {
            if let Some(host) = spec.map.owner(*to) {
                each_plan(sub, format_args!("inbox/{to}"), |header, genes| {
                    net.send(host, Body::Migrant { header, genes });
                });
            }
        }
        // Agent: bests before reports (an island publishes its best before the report of the
        // same generation, so the coordinator never sees an island finish before its best).
        if let Some(best) = &ports.best {
            each_plan(best, format_args!("best"), |header, genes| {
                net.send(coordinator, Body::Best { header, genes });
            });
        }
        if let Some(report) = &ports.report {
            loop {
                match report.receive() {
                    Ok(Some(s)) => {
                        let r = *s.payload();
                        drop(s);
                        match r.kind_for(spec.layout.run_id) {
                            Some(k @ (ReportKind::WorkerReady | ReportKind::WorkerAlive)) => {
                                let _ = local.send(Local::Report(k, r));
                            }
                            Some(ReportKind::Finished) => {
                                let _ = local.send(Local::Report(ReportKind::Finished, r));
                                net.send(coordinator, Body::Report(r));
                            }
                            Some(ReportKind::Progress | ReportKind::IslandAlive) => {
                                net.send(coordinator, Body::Report(r));
                            }
                            // The state goes first, on the same ordered stream: when the report
                            // reaches the coordinator, the state is there.
                            Some(ReportKind::Saved) => {
                                let path = spec.state_dir.as_ref().map(|d| {
                                    selfplan_island::spec::saved_state_file(d, r.from, r.generation)
                                });
                                match path.map(|p| (std::fs::read(&p), p)) {
                                    Some((Ok(bytes), _)) => {
                                        net.send(
                                            coordinator,
                                            Body::State {
                                                island: r.from,
                                                generation: r.generation,
                                                bytes,
                                            },
                                        );
                                        net.send(coordinator, Body::Report(r));
                                    }
                                    Some((Err(e), p)) => tracing::error!(
                                        "bridge: island {} state {} not sent: {e}",
                                        r.from,
                                        p.display()
                                    ),
                                    None => {}
                                }
                            }
                            None => tracing::warn!("bridge: ignored a report of another run"),
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        tracing::error!("bridge: report receive: {e:?}");
                        break;
                    }
                }
            }
        }
        net.tick();
    }
    drop(guards);
}

/// Hands every plan waiting at `sub` to `f`, until none is left or receiving fails (logged).
fn each_plan(
    sub: &ipc::PlanSubscriber,
    what: std::fmt::Arguments<'_>,
    mut f: impl FnMut(PlanHeader, Vec<u16>),
) {
    loop {
        match sub.receive() {
            Ok(Some(s)) => {
                let header = *s.user_header();
                let genes = s.payload().to_vec();
                drop(s);
                f(header, genes);
            }
            Ok(None) => return,
            Err(e) => {
                tracing::error!("bridge: {what} receive: {e:?}");
                return;
            }
        }
    }
}

struct OutPorts {
    _node: Node<ipc::Ipc>,
    inboxes: Vec<(u32, ipc::PlanSubscriber)>,
    wakes: Vec<ipc::WakeListener>,
    report: Option<ipc::ReportSubscriber>,
    best: Option<ipc::PlanSubscriber>,
}

impl OutPorts {
    fn open(spec: &BridgeSpec) -> Result<OutPorts, RunError> {
        let l = &spec.layout;
        let node = ipc::create_node(&format!("selfplan-bridge-out-{}", spec.me))?;
        let mut inboxes = Vec::new();
        let mut wakes = Vec::new();
        for &to in &spec.remote_destinations {
            inboxes.push((to, l.inbox(&node, to)?.subscriber()?));
            wakes.push(l.wake(&node, Wake::Island(to))?.listener()?);
        }
        let (report, best) = if spec.role == Side::Agent {
            wakes.push(l.wake(&node, Wake::Coordinator)?.listener()?);
            (
                Some(l.report(&node)?.subscriber()?),
                Some(l.best(&node)?.subscriber()?),
            )
        } else {
            (None, None)
        };
        Ok(OutPorts {
            _node: node,
            inboxes,
            wakes,
            report,
            best,
        })
    }

    fn listeners(&self) -> &[ipc::WakeListener] {
        &self.wakes
    }
}

struct InPorts {
    _node: Node<ipc::Ipc>,
    /// Local island → its inbox publisher and wake-up.
    inboxes: Vec<(u32, ipc::PlanPublisher, ipc::WakeNotifier)>,
    /// Coordinator: where remote reports and bests go.
    report: Option<ipc::ReportPublisher>,
    best: Option<ipc::PlanPublisher>,
    coordinator: Option<ipc::WakeNotifier>,
    /// Agent: where the coordinator's orders go, and everyone to wake for them.
    control: Option<ipc::ControlPublisher>,
    everyone: Vec<ipc::WakeNotifier>,
}

impl InPorts {
    fn open(spec: &BridgeSpec) -> Result<InPorts, RunError> {
        let l = &spec.layout;
        let node = ipc::create_node(&format!("selfplan-bridge-in-{}", spec.me))?;
        let mut inboxes = Vec::new();
        for i in spec.map.islands_of(spec.me) {
            inboxes.push((
                i,
                l.inbox(&node, i)?.publisher()?,
                l.wake(&node, Wake::Island(i))?.notifier()?,
            ));
        }
        let mut p = InPorts {
            _node: node,
            inboxes,
            report: None,
            best: None,
            coordinator: None,
            control: None,
            everyone: Vec::new(),
        };
        match spec.role {
            Side::Coordinator => {
                p.report = Some(l.report(&p._node)?.publisher()?);
                p.best = Some(l.best(&p._node)?.publisher()?);
                p.coordinator = Some(l.wake(&p._node, Wake::Coordinator)?.notifier()?);
            }
            Side::Agent => {
                p.control = Some(l.control(&p._node)?.publisher()?);
                for i in spec.map.islands_of(spec.me) {
                    p.everyone
                        .push(l.wake(&p._node, Wake::Island(i))?.notifier()?);
                }
                for w in 0..l.workers {
                    p.everyone
                        .push(l.wake(&p._node, Wake::Worker(w))?.notifier()?);
                }
            }
        }
        Ok(p)
    }
}

/// network → iceoryx2.
fn inbound(
    spec: &BridgeSpec,
    net: &Net,
    stop: &AtomicBool,
    envelopes: &Receiver<Envelope>,
    local: &Sender<Local>,
    ready: &Sender<Result<(), String>>,
) {
    let ports = match InPorts::open(spec) {
        Ok(p) => {
            let _ = ready.send(Ok(()));
            p
        }
        Err(e) => {
            tracing::error!("bridge (inbound): {e:#}");
            let _ = ready.send(Err(format!("{e:#}")));
            return;
        }
    };
    let admission = Admission {
        map: spec.map.clone(),
        me: spec.me,
        side: spec.role,
        rules: spec.rules.clone(),
    };
    let hosts = spec.map.hosts() as usize;
    let mut streams = vec![Inbound::new(); hosts];
    let mut acked = vec![0u64; hosts];
    let mut last_ack = Instant::now();
    // Migrants for local islands not subscribed yet: (given up at, header, genes).
    let mut waiting: VecDeque<(Instant, PlanHeader, Vec<u16>)> = VecDeque::new();
    let mut lost: BTreeSet<u32> = BTreeSet::new();
    while !stop.load(Ordering::SeqCst) {
        let first = match envelopes.recv_timeout(TICK) {
            Ok(e) => Some(e),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let mut batch: Vec<Envelope> = first.into_iter().collect();
        batch.extend(envelopes.try_iter());
        let mut woke_coordinator = false;
        for e in batch {
            let from = e.from;
            let Some(stream) = streams.get_mut(from as usize) else {
                continue;
            };
            let before = stream.duplicates();
            let bodies = stream.accept(e.seq, e.body);
            let dups = stream.duplicates() - before;
            if dups > 0 {
                net.stats.duplicates.fetch_add(dups, Ordering::Relaxed);
                // Its sender may have missed our ack: say it again.
                acked[from as usize] = 0;
            }
            for body in bodies {
                match admission.admit(from, body) {
                    Err(r) => net.refuse_after_decoding(r.what, from, r.reason, &r.detail),
                    Ok(Body::Migrant { header, genes }) => {
                        if !deliver(&ports, &header, &genes) {
                            waiting.push_back((Instant::now() + DELIVERY_PATIENCE, header, genes));
                        }
                    }
                    Ok(Body::Best { header, genes }) => {
                        if let Some(p) = &ports.best {
                            match ipc::send_plan(p, header, &genes) {
                                Ok(n) if n > 0 => woke_coordinator = true,
                                other => tracing::error!(
                                    "bridge: a remote best plan not delivered to the coordinator: {other:?}"
                                ),
                            }
                        }
                    }
                    Ok(Body::Report(r)) => {
                        if let Some(p) = &ports.report {
                            match ipc::send_fixed(p, r) {
                                Ok(n) if n > 0 => woke_coordinator = true,
                                other => tracing::error!(
                                    "bridge: a remote report not delivered to the coordinator: {other:?}"
                                ),
                            }
                        }
                    }
                    Ok(Body::Control(c)) => {
                        if let Some(ControlKind::IslandLost) = c.kind_for(spec.layout.run_id) {
                            lost.insert(c.target);
                        }
                        if let Some(p) = &ports.control {
                            if let Err(e) = ipc::send_fixed(p, c) {
                                tracing::error!("bridge: an order not delivered: {e}");
                            }
                            for n in &ports.everyone {
                                let _ = n.notify();
                            }
                        }
                        let _ = local.send(Local::Control(c));
                    }
                    Ok(Body::Exited { island, clean, how }) => {
                        let _ = local.send(Local::Exited {
                            host: from,
                            island,
                            clean,
                            how,
                        });
                    }
                    Ok(Body::Health {
                        workers_restarted,
                        workers_down,
                        note,
                    }) => {
                        let _ = local.send(Local::Health {
                            host: from,
                            workers_restarted,
                            workers_down,
                            note,
                        });
                    }
                    Ok(Body::Ack { .. }) => {}
                    Ok(Body::State {
                        island,
                        generation,
                        bytes,
                    }) => {
                        if let Some(dir) = &spec.state_dir {
                            let path =
                                selfplan_island::spec::saved_state_file(dir, island, generation);
                            let tmp = path.with_extension("tmp");
                            if let Err(e) = std::fs::write(&tmp, &bytes)
                                .and_then(|()| std::fs::rename(&tmp, &path))
                            {
                                tracing::error!(
                                    "bridge: island {island}'s state not kept at {}: {e}",
                                    path.display()
                                );
                            }
                        }
                    }
                }
            }
        }
        if woke_coordinator && let Some(n) = &ports.coordinator {
            let _ = n.notify();
        }
        // Migrants that found their island not yet listening.
        let now = Instant::now();
        for _ in 0..waiting.len() {
            let Some((until, header, genes)) = waiting.pop_front() else {
                break;
            };
            if lost.contains(&header.to) {
                continue;
            }
            if deliver(&ports, &header, &genes) {
                continue;
            }
            if now > until {
                tracing::error!(
                    to = header.to,
                    from = header.island,
                    generation = header.generation,
                    "a migrant from the network found no island {} listening for {} s: dropped",
                    header.to,
                    DELIVERY_PATIENCE.as_secs()
                );
            } else {
                waiting.push_back((until, header, genes));
            }
        }
        // Acknowledge what was handed on (at most once a tick).
        if last_ack.elapsed() >= TICK {
            last_ack = Instant::now();
            for (h, s) in streams.iter().enumerate() {
                if s.next() > acked[h] {
                    acked[h] = s.next();
                    net.send(h as u32, Body::Ack { next: s.next() });
                }
            }
        }
    }
}

/// Publishes a migrant into its island's inbox; false if nobody subscribes there yet.
fn deliver(ports: &InPorts, header: &PlanHeader, genes: &[u16]) -> bool {
    let Some((_, p, wake)) = ports.inboxes.iter().find(|(i, _, _)| *i == header.to) else {
        return true;
    };
    match ipc::send_plan(p, *header, genes) {
        Ok(n) if n > 0 => {
            let _ = wake.notify();
            true
        }
        Ok(_) => false,
        Err(e) => {
            tracing::error!(to = header.to, "bridge: migrant not published: {e}");
            true
        }
    }
}
