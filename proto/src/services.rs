//! The iceoryx2 services of one run (feature `ipc`): their names and the one place where every
//! service is sized and opened; the messages they carry are `crate::wire`. Every process opens the services through these functions,
//! so all openers ask for the same settings and iceoryx2 never refuses a mismatch.
//!
//! Sizing (iceoryx2 defaults would silently drop the oldest sample of a full buffer):
//! - safe overflow is off everywhere and publishers discard rather than block; a sender compares
//!   [`Publisher::send`]'s delivery count with what it expected, so a lost message is counted and
//!   logged where it is made;
//! - buffers are sized from the run's [`Layout`] so that a correct run cannot fill them: an
//!   island has at most one batch of `batch` plans outstanding, spread over the workers, and a
//!   worker answers each plan once; migrants may run `MIGRATION_LEAD` migrations ahead (past
//!   that, or before their island has subscribed, the sending island holds them and retries).
//!
//! Service names are `selfplan/<run>/...`; the run name is unique per run, so two runs on one
//! machine never mix.

use crate::layout::{Layout, MIGRATION_LEAD, Wake};
use crate::wire::{Control, EvalResult, PlanHeader, Report};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

/// The iceoryx2 service variant used between processes.
pub type Ipc = ipc::Service;
/// A plan-carrying publisher / subscriber.
pub type PlanPublisher = Publisher<Ipc, [u16], PlanHeader>;
pub type PlanSubscriber = Subscriber<Ipc, [u16], PlanHeader>;
pub type ResultPublisher = Publisher<Ipc, EvalResult, ()>;
pub type ResultSubscriber = Subscriber<Ipc, EvalResult, ()>;
pub type ReportPublisher = Publisher<Ipc, Report, ()>;
pub type ReportSubscriber = Subscriber<Ipc, Report, ()>;
pub type ControlPublisher = Publisher<Ipc, Control, ()>;
pub type ControlSubscriber = Subscriber<Ipc, Control, ()>;
pub type WakeNotifier = Notifier<Ipc>;
pub type WakeListener = Listener<Ipc>;

/// A service could not be named, opened or given a port.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error("iceoryx2 service {service}: {what}: {detail}")]
    Service {
        service: String,
        what: &'static str,
        detail: String,
    },
    #[error("iceoryx2 node {name}: {detail}")]
    Node { name: String, detail: String },
    #[error("iceoryx2 wait on a wake-up event: {detail}")]
    Wait { detail: String },
    /// A port could not receive, send or notify.
    #[error("iceoryx2 {what}: {detail}")]
    Port { what: &'static str, detail: String },
}

impl IpcError {
    /// The error of a port operation `what` (receive, send, notify), for `map_err`.
    pub fn port<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> IpcError {
        move |e| IpcError::Port {
            what,
            detail: format!("{e:?}"),
        }
    }
}

fn fail(service: &str, what: &'static str, e: impl std::fmt::Debug) -> IpcError {
    IpcError::Service {
        service: service.to_string(),
        what,
        detail: format!("{e:?}"),
    }
}

/// Creates this process's node, named `name` (for `iceoryx2 node list`), with iceoryx2's own
/// signal handling off: the binaries handle SIGINT and SIGTERM themselves.
pub fn create_node(name: &str) -> Result<Node<Ipc>, IpcError> {
    // iceoryx2 warns on stderr that it found no config file; its defaults are what we want, and
    // every service is sized here. Its errors still show.
    set_log_level(LogLevel::Error);
    let node_err = |detail: String| IpcError::Node {
        name: name.to_string(),
        detail,
    };
    let node_name = NodeName::new(name).map_err(|e| node_err(format!("{e:?}")))?;
    NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| node_err(format!("{e:?}")))
}

/// The settings every publish-subscribe service of a run gets: no silent overflow, no history,
/// room for the run's nodes, and the given ports and buffer.
macro_rules! sized {
    ($builder:expr, $layout:expr, $publishers:expr, $subscribers:expr, $buffer:expr) => {
        $builder
            .enable_safe_overflow(false)
            .subscriber_max_buffer_size($buffer)
            .history_size(0)
            .max_publishers($publishers)
            .max_subscribers($subscribers)
            .max_nodes($layout.nodes())
    };
}

impl Layout {
    fn name(&self, what: &str) -> Result<(String, ServiceName), IpcError> {
        let full = format!("selfplan/{}/{what}", self.run);
        let name = ServiceName::new(&full).map_err(|e| fail(&full, "invalid name", e))?;
        Ok((full, name))
    }

    /// Nodes that may have a service open at once: islands, workers and their replacements, the
    /// coordinator, and room for a test's injector.
    fn nodes(&self) -> usize {
        self.islands as usize + 2 * self.workers as usize + 4
    }

    fn batch(&self) -> usize {
        self.batch.max(1) as usize
    }

    fn plan_service(
        &self,
        node: &Node<Ipc>,
        what: &str,
        publishers: usize,
        subscribers: usize,
        buffer: usize,
    ) -> Result<PlanPorts, IpcError> {
        let (full, name) = self.name(what)?;
        let builder = node
            .service_builder(&name)
            .publish_subscribe::<[u16]>()
            .user_header::<PlanHeader>();
        let factory = sized!(builder, self, publishers, subscribers, buffer)
            .open_or_create()
            .map_err(|e| fail(&full, "open", e))?;
        Ok(PlanPorts {
            full,
            factory,
            max_len: self.max_len.max(1) as usize,
        })
    }

    fn fixed_service<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        node: &Node<Ipc>,
        what: &str,
        publishers: usize,
        subscribers: usize,
        buffer: usize,
    ) -> Result<FixedPorts<T>, IpcError> {
        let (full, name) = self.name(what)?;
        let builder = node.service_builder(&name).publish_subscribe::<T>();
        let factory = sized!(builder, self, publishers, subscribers, buffer)
            .open_or_create()
            .map_err(|e| fail(&full, "open", e))?;
        Ok(FixedPorts { full, factory })
    }

    /// Plans to evaluate, for worker slot `worker`: each island publishes, the worker subscribes.
    pub fn work(&self, node: &Node<Ipc>, worker: u32) -> Result<PlanPorts, IpcError> {
        self.plan_service(
            node,
            &format!("work/{worker}"),
            self.islands as usize + 2,
            2,
            2 * self.batch(),
        )
    }

    /// Results for island `island`: every worker publishes, the island subscribes. Room for a
    /// batch from each worker (late answers of a hung worker included).
    pub fn results(
        &self,
        node: &Node<Ipc>,
        island: u32,
    ) -> Result<FixedPorts<EvalResult>, IpcError> {
        self.fixed_service(
            node,
            &format!("results/{island}"),
            2 * self.workers as usize + 2,
            1,
            2 * self.batch(),
        )
    }

    /// Migrants for island `island`: its in-neighbours publish (and a test may inject).
    pub fn inbox(&self, node: &Node<Ipc>, island: u32) -> Result<PlanPorts, IpcError> {
        self.plan_service(
            node,
            &format!("inbox/{island}"),
            self.islands as usize + 2,
            1,
            self.migrants.max(1) as usize * MIGRATION_LEAD,
        )
    }

    /// Every island's improvements of its best plan, for the coordinator.
    pub fn best(&self, node: &Node<Ipc>) -> Result<PlanPorts, IpcError> {
        self.plan_service(node, "best", self.islands as usize + 2, 1, 4096)
    }

    /// Progress of islands and readiness of workers, for the coordinator.
    pub fn report(&self, node: &Node<Ipc>) -> Result<FixedPorts<Report>, IpcError> {
        self.fixed_service(node, "report", self.nodes(), 1, 8192)
    }

    /// The coordinator's orders to every island and worker.
    pub fn control(&self, node: &Node<Ipc>) -> Result<FixedPorts<Control>, IpcError> {
        self.fixed_service(node, "control", 2, self.nodes(), 1024)
    }

    /// The wake-up event of `who`: whoever sends it something notifies it, and it blocks on it.
    pub fn wake(&self, node: &Node<Ipc>, who: Wake) -> Result<EventPorts, IpcError> {
        let what = match who {
            Wake::Island(i) => format!("wake/island/{i}"),
            Wake::Worker(w) => format!("wake/worker/{w}"),
            Wake::Coordinator => "wake/coordinator".to_string(),
        };
        let (full, name) = self.name(&what)?;
        let factory = node
            .service_builder(&name)
            .event()
            .max_notifiers(self.nodes())
            .max_listeners(2)
            .max_nodes(self.nodes())
            .open_or_create()
            .map_err(|e| fail(&full, "open", e))?;
        Ok(EventPorts { full, factory })
    }
}

/// A plan-carrying service, opened.
#[derive(Debug)]
pub struct PlanPorts {
    full: String,
    factory:
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u16], PlanHeader>,
    max_len: usize,
}

impl PlanPorts {
    /// A publisher whose samples start with room for the longest plan.
    pub fn publisher(&self) -> Result<PlanPublisher, IpcError> {
        self.factory
            .publisher_builder()
            .initial_max_slice_len(self.max_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| fail(&self.full, "publisher", e))
    }

    /// Subscribers connected now (a worker's `work/<w>` has one once the worker is up).
    pub fn subscribers(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    pub fn subscriber(&self) -> Result<PlanSubscriber, IpcError> {
        self.factory
            .subscriber_builder()
            .create()
            .map_err(|e| fail(&self.full, "subscriber", e))
    }

    /// The service's full name, for logs.
    pub fn name(&self) -> &str {
        &self.full
    }
}

/// Publishes `genes` behind `header` (its `len` and `plan_hash` are set here); returns how many
/// subscribers received it.
pub fn send_plan(
    publisher: &PlanPublisher,
    header: PlanHeader,
    genes: &[u16],
) -> Result<usize, String> {
    publish_plan(
        publisher,
        header,
        genes,
        crate::wire::plan_hash(genes),
        |g| *g,
    )
}

/// [`send_plan`] of a plan's ids, written straight into the loaned sample (no copy of the plan
/// on the way).
pub fn send_plan_ids(
    publisher: &PlanPublisher,
    header: PlanHeader,
    ids: &[crate::ModuleId],
) -> Result<usize, String> {
    publish_plan(
        publisher,
        header,
        ids,
        crate::wire::plan_hash_ids(ids),
        |g| g.get(),
    )
}

fn publish_plan<T>(
    publisher: &PlanPublisher,
    mut header: PlanHeader,
    genes: &[T],
    plan_hash: u64,
    id: impl Fn(&T) -> u16,
) -> Result<usize, String> {
    header.len = u32::try_from(genes.len()).unwrap_or(u32::MAX);
    header.plan_hash = plan_hash;
    let mut sample = publisher
        .loan_slice_uninit(genes.len())
        .map_err(|e| format!("loan: {e:?}"))?;
    *sample.user_header_mut() = header;
    let sample = sample.write_from_fn(|i| id(&genes[i]));
    sample.send().map_err(|e| format!("send: {e:?}"))
}

/// A fixed-size service, opened.
#[derive(Debug)]
pub struct FixedPorts<T: std::fmt::Debug + ZeroCopySend + 'static> {
    full: String,
    factory: iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> FixedPorts<T> {
    pub fn publisher(&self) -> Result<Publisher<Ipc, T, ()>, IpcError> {
        self.factory
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| fail(&self.full, "publisher", e))
    }

    pub fn subscriber(&self) -> Result<Subscriber<Ipc, T, ()>, IpcError> {
        self.factory
            .subscriber_builder()
            .create()
            .map_err(|e| fail(&self.full, "subscriber", e))
    }

    pub fn name(&self) -> &str {
        &self.full
    }
}

/// Publishes one fixed-size message; returns how many subscribers received it.
pub fn send_fixed<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    publisher: &Publisher<Ipc, T, ()>,
    value: T,
) -> Result<usize, String> {
    publisher
        .send_copy(value)
        .map_err(|e| format!("send: {e:?}"))
}

/// An event service, opened.
#[derive(Debug)]
pub struct EventPorts {
    full: String,
    factory: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
}

impl EventPorts {
    pub fn notifier(&self) -> Result<WakeNotifier, IpcError> {
        self.factory
            .notifier_builder()
            .create()
            .map_err(|e| fail(&self.full, "notifier", e))
    }

    pub fn listener(&self) -> Result<WakeListener, IpcError> {
        self.factory
            .listener_builder()
            .create()
            .map_err(|e| fail(&self.full, "listener", e))
    }

    pub fn name(&self) -> &str {
        &self.full
    }
}

/// Blocks until someone notifies `listener` or `timeout` passes, then consumes every pending
/// notification, so that the next wait blocks again instead of returning at once. A signal that
/// interrupts the wait (SIGINT, SIGTERM: the caller's handler has seen it) ends it like a
/// notification would.
pub fn wait_for_wake(
    listener: &WakeListener,
    timeout: std::time::Duration,
) -> Result<(), IpcError> {
    use iceoryx2::port::listener::ListenerWaitError;
    let check = |r: Result<u64, ListenerWaitError>| match r {
        Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
        Err(e) => Err(IpcError::Wait {
            detail: format!("{e:?}"),
        }),
    };
    check(listener.timed_wait(|_| {}, timeout))?;
    check(listener.try_wait(|_| {}))
}

/// Removes what dead nodes (SIGKILLed processes) of any run left behind: their node files and
/// their ports in every service, so a service whose last user died goes too. Returns how many
/// dead nodes were cleaned.
pub fn cleanup_dead_nodes(node: &Node<Ipc>) -> u64 {
    let state = node.try_cleanup_dead_nodes();
    state.cleanups
}
