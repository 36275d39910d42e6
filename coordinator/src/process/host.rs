//! The processes of one host: writes their spec files, starts the sim-workers (and waits until
//! they are subscribed) and then the islands, restarts dead workers, orders them over the host's
//! `control` service, reaps exits, and shuts everything down. The coordinator runs one for its own
//! host; `selfplan agent` runs one on every other host.

use crate::decide::supervise::ExitHow;
use crate::limits::{Machine, RunSize};
use crate::process::run_error::RunError;
use crate::process::rundir::RunDir;
use iceoryx2::prelude::*;
use selfplan_island::IslandSpec;
use selfplan_island::process::{ISLAND_NAME, IslandProcessSpec};
use selfplan_proto::services::{self as ipc, ControlPublisher, Ipc};
use selfplan_proto::wire::{Control, ControlKind};
use selfplan_proto::{Layout, Wake};
use selfplan_sim::WorkerSpec;
use selfplan_sim::process::WORKER_NAME;
use std::os::unix::process::{CommandExt as _, ExitStatusExt as _};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How long workers get to start, and processes to exit when told.
pub const START_TIMEOUT: Duration = Duration::from_secs(60);
/// Processes a core may start at once: up to this many per core, the islands start beside the
/// workers (see [`HostProcs::start`]).
const OVERLAP_PER_CORE: usize = 4;
const EXIT_TIMEOUT: Duration = Duration::from_secs(5);
/// How long the start-up waits at most between looks for workers' readiness. Short: a
/// worker's report can land just after the wake-up that announced it was looked at (the
/// coordinator's subscriber connects to a new publisher on that look), and a search of a
/// second should not wait a run's tick for it.
pub const START_TICK: Duration = Duration::from_millis(2);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Island(u32),
    Worker(u32),
}

struct Proc {
    role: Role,
    child: Child,
}

/// One host's islands and sim-workers.
pub struct HostProcs {
    pub layout: Layout,
    dir: RunDir,
    /// This executable: it runs the island and worker processes under their names.
    exe: PathBuf,
    procs: Vec<Proc>,
    pub node: Node<Ipc>,
    control: ControlPublisher,
    wakes: Vec<ipc::WakeNotifier>,
    /// This host's islands.
    pub islands: Vec<u32>,
}

impl std::fmt::Debug for HostProcs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HostProcs")
            .field("layout", &self.layout)
            .field("dir", &self.dir)
            .field("islands", &self.islands)
            .finish_non_exhaustive()
    }
}

impl HostProcs {
    /// Checks that the run fits this machine ([`crate::limits`]), writes the specs into a fresh
    /// private run directory (named after `run_dir`; a name in use is refused) and opens this
    /// process's iceoryx2 node and ports. Nothing is started yet.
    pub fn new(
        layout: Layout,
        run_dir: &str,
        islands: Vec<u32>,
        mut island_spec: IslandSpec,
        mut worker_spec: WorkerSpec,
    ) -> Result<HostProcs, RunError> {
        let exe = std::env::current_exe().map_err(|source| RunError::Io {
            what: "cannot find this executable",
            path: PathBuf::from("/proc/self/exe"),
            source,
        })?;
        let topology = &island_spec.search.migration.topology;
        let links = (0..layout.islands)
            .map(|from| {
                topology
                    .neighbours(from, layout.islands)
                    .iter()
                    .filter(|to| islands.contains(to))
                    .count()
            })
            .sum::<usize>();
        let size = RunSize::of(
            &layout,
            u32::try_from(islands.len()).unwrap_or(u32::MAX),
            u32::try_from(links).unwrap_or(u32::MAX),
        )
        .with_state(if worker_spec.incremental.enabled {
            worker_spec.incremental.bound as u64
        } else {
            0
        });
        size.check(&Machine::probe())?;
        let dir = RunDir::create(run_dir)?;
        let parent = std::process::id();
        island_spec.parent = parent;
        island_spec.state_dir = Some(dir.path().to_path_buf());
        worker_spec.parent = parent;
        let island_file = IslandProcessSpec {
            island: island_spec,
            check: WorkerSpec {
                crash_modulo: None,
                ..worker_spec.clone()
            },
        };
        for (name, bytes) in [
            ("island.spec", postcard::to_stdvec(&island_file)),
            ("worker.spec", postcard::to_stdvec(&worker_spec)),
        ] {
            let bytes = bytes.map_err(|source| RunError::Encode { what: name, source })?;
            dir.write(name, &bytes)?;
        }
        let node = ipc::create_node("selfplan-coordinator")?;
        let stale = ipc::cleanup_dead_nodes(&node);
        if stale > 0 {
            tracing::info!(
                "cleaned the resources of {stale} dead iceoryx2 node(s) of earlier runs"
            );
        }
        let mut wakes = Vec::new();
        for &i in &islands {
            wakes.push(layout.wake(&node, Wake::Island(i))?.notifier()?);
        }
        for w in 0..layout.workers {
            wakes.push(layout.wake(&node, Wake::Worker(w))?.notifier()?);
        }
        Ok(HostProcs {
            control: layout.control(&node)?.publisher()?,
            layout,
            dir,
            exe,
            procs: Vec::new(),
            node,
            wakes,
            islands,
        })
    }

    /// The run's private directory (specs, islands' saved states).
    pub fn dir(&self) -> &Path {
        self.dir.path()
    }

    /// Writes the states the islands of a resumed run start from (before they are started).
    pub fn write_resume(&self, islands: &[selfplan_island::Island]) -> Result<(), RunError> {
        for i in islands.iter().filter(|i| self.islands.contains(&i.id())) {
            let bytes = postcard::to_stdvec(i).map_err(|source| RunError::Encode {
                what: "an island's saved state",
                source,
            })?;
            let path = selfplan_island::spec::resume_file(self.dir.path(), i.id());
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
            self.dir
                .write(name.as_deref().unwrap_or("island.resume"), &bytes)?;
        }
        Ok(())
    }

    pub fn spawn(&mut self, role: Role) -> Result<(), RunError> {
        let (name, spec, flag, n) = match role {
            Role::Island(i) => (ISLAND_NAME, "island.spec", "--island", i),
            Role::Worker(w) => (WORKER_NAME, "worker.spec", "--slot", w),
        };
        let exe = &self.exe;
        let child = Command::new(exe)
            .arg0(name)
            .arg("--spec")
            .arg(self.dir.path().join(spec))
            .arg(flag)
            .arg(n.to_string())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            // Its own process group: a terminal's Ctrl-C reaches the coordinator (or agent)
            // only, which then stops everyone in order.
            .process_group(0)
            .spawn()
            .map_err(|source| RunError::Io {
                what: if matches!(role, Role::Island(_)) {
                    "cannot start an island process from"
                } else {
                    "cannot start a sim-worker process from"
                },
                path: exe.clone(),
                source,
            })?;
        self.procs.push(Proc { role, child });
        Ok(())
    }

    /// Starts every worker and island, and waits until each worker reported ready (`ready`
    /// drains what arrived and returns the slots, keeping the islands' reports for the run;
    /// `wait` blocks briefly): the islands beside the workers for a run of a few processes a
    /// core, after them for a bigger one. A child that ends meanwhile fails the start.
    pub fn start(
        &mut self,
        mut ready: impl FnMut() -> Result<Vec<u32>, RunError>,
        wait: impl Fn() -> Result<(), RunError>,
    ) -> Result<(), RunError> {
        for w in 0..self.layout.workers {
            self.spawn(Role::Worker(w))?;
        }
        // A small run (a rover's few processes) starts its islands beside the workers: their
        // set-up overlaps the workers', and each island sends its first plans once every worker
        // has subscribed to its work. Many processes on few cores start the workers first:
        // dozens of processes opening their services at once slow each other down so much that
        // the workers are the later for it (64 islands and 32 workers on 2 cores: over a minute).
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let overlap = self.islands.len() + self.layout.workers as usize <= OVERLAP_PER_CORE * cores;
        if overlap {
            self.spawn_islands()?;
        }
        let mut up = vec![false; self.layout.workers as usize];
        let until = Instant::now() + START_TIMEOUT;
        while up.iter().any(|r| !r) {
            if Instant::now() > until {
                return Err(RunError::StartUp(format!(
                    "sim-workers not ready after {} s",
                    START_TIMEOUT.as_secs()
                )));
            }
            if let Some((role, how)) = self.reap().into_iter().next() {
                return Err(RunError::StartUp(format!(
                    "{role:?} ended during start-up ({how}); see its error above"
                )));
            }
            for w in ready()? {
                if let Some(x) = up.get_mut(w as usize) {
                    *x = true;
                }
            }
            wait()?;
        }
        if overlap {
            // Every worker is up: the islands waiting for them look now.
            self.wake_all();
        } else {
            self.spawn_islands()?;
        }
        Ok(())
    }

    fn spawn_islands(&mut self) -> Result<(), RunError> {
        for i in self.islands.clone() {
            self.spawn(Role::Island(i))?;
        }
        Ok(())
    }

    /// Orders this host's processes.
    pub fn order(&self, c: Control) {
        if let Err(e) = ipc::send_fixed(&self.control, c) {
            tracing::error!("cannot send {:?}: {e}", c.kind);
        }
        self.wake_all();
    }

    fn wake_all(&self) {
        for n in &self.wakes {
            if let Err(e) = n.notify() {
                tracing::warn!("cannot wake a process: {e:?}");
            }
        }
    }

    fn order_kind(&self, kind: ControlKind, target: u32) {
        self.order(Control::new(self.layout.run_id, kind, target, 0));
    }

    /// Reaps exited children; returns their roles and how they ended.
    pub fn reap(&mut self) -> Vec<(Role, ExitHow)> {
        let mut gone = Vec::new();
        self.procs.retain_mut(|p| match p.child.try_wait() {
            Ok(Some(status)) => {
                let how = ExitHow {
                    code: status.code(),
                    signal: status.signal(),
                };
                gone.push((p.role, how));
                false
            }
            Ok(None) => true,
            Err(e) => {
                tracing::error!("cannot wait for {:?}: {e}", p.role);
                true
            }
        });
        if !gone.is_empty() {
            // Their iceoryx2 ports go, so nobody delivers into a dead process's buffers.
            let n = ipc::cleanup_dead_nodes(&self.node);
            tracing::debug!(cleaned = n, "dead nodes cleaned");
        }
        gone
    }

    /// Kills the process of `role` (SIGKILL works on a stopped process too); [`HostProcs::reap`]
    /// reports its exit.
    pub fn kill(&mut self, role: Role) {
        for p in &mut self.procs {
            if p.role == role
                && let Err(e) = p.child.kill()
            {
                tracing::warn!("cannot kill {role:?}: {e}");
            }
        }
    }

    /// A worker died: its plans go to the others (its islands are told), the plan it was on
    /// blamed if `blame`.
    pub fn worker_lost(&self, w: u32, blame: bool) {
        self.order(Control::new(
            self.layout.run_id,
            ControlKind::WorkerLost,
            w,
            u64::from(blame),
        ));
    }

    /// Starts worker slot `w` again; the islands may use it once it reports ready.
    pub fn restart_worker(&mut self, w: u32) -> Result<(), RunError> {
        self.spawn(Role::Worker(w))
    }

    /// A restarted worker is ready: the islands may use it again.
    pub fn worker_up(&self, w: u32) {
        self.order_kind(ControlKind::WorkerUp, w);
    }

    /// Tells everyone to exit, waits, kills what is left.
    pub fn stop_all(&mut self) {
        self.order_kind(ControlKind::Shutdown, 0);
        let until = Instant::now() + EXIT_TIMEOUT;
        while Instant::now() < until {
            self.reap();
            if self.procs.is_empty() {
                break;
            }
            // Children exit within milliseconds of the order: look often.
            std::thread::sleep(START_TICK);
        }
        for p in &mut self.procs {
            tracing::warn!("{:?} did not exit when told: killing it", p.role);
            let _ = p.child.kill();
            let _ = p.child.wait();
        }
        self.procs.clear();
        ipc::cleanup_dead_nodes(&self.node);
    }
}

impl Drop for HostProcs {
    fn drop(&mut self) {
        if !self.procs.is_empty() {
            self.stop_all();
        }
        // The run directory goes with `self.dir`.
    }
}
