//! The processes of one host: writes their spec files, starts the sim-workers (and waits until
//! they are subscribed) and then the islands, restarts dead workers, orders them over the host's
//! `control` service, reaps exits, and shuts everything down. The coordinator runs one for its own
//! host; `selfplan agent` runs one on every other host.

use crate::run_error::RunError;
use iceoryx2::prelude::*;
use selfplan_island::IslandSpec;
use selfplan_island::process::ISLAND_NAME;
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
const EXIT_TIMEOUT: Duration = Duration::from_secs(5);

/// Run directories (spec files) live in the temporary directory under this prefix.
const RUN_DIR_PREFIX: &str = "selfplan-run-";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Island(u32),
    Worker(u32),
}

struct Proc {
    role: Role,
    child: Child,
}

/// Removes the run directories of coordinators that died without cleaning up (SIGKILL).
fn remove_stale_run_dirs() {
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let is_run = e
            .file_name()
            .to_str()
            .is_some_and(|n| n.starts_with(RUN_DIR_PREFIX));
        if !is_run {
            continue;
        }
        let owner = std::fs::read_to_string(path.join("pid"))
            .ok()
            .and_then(|p| p.trim().parse::<u32>().ok());
        let alive = owner.is_some_and(|pid| Path::new(&format!("/proc/{pid}")).exists());
        if owner.is_some() && !alive {
            match std::fs::remove_dir_all(&path) {
                Ok(()) => tracing::info!("removed {} of a dead run", path.display()),
                Err(e) => tracing::warn!("cannot remove {}: {e}", path.display()),
            }
        }
    }
}

/// One host's islands and sim-workers.
pub struct HostProcs {
    pub layout: Layout,
    dir: PathBuf,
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
    /// Writes the specs into a fresh run directory (named after `run_dir`) and opens this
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
        remove_stale_run_dirs();
        let dir = std::env::temp_dir().join(format!("{RUN_DIR_PREFIX}{run_dir}"));
        let io =
            |what: &'static str, path: PathBuf| move |source| RunError::Io { what, path, source };
        std::fs::create_dir_all(&dir).map_err(io("cannot create", dir.clone()))?;
        let parent = std::process::id();
        std::fs::write(dir.join("pid"), parent.to_string())
            .map_err(io("cannot write", dir.join("pid")))?;
        island_spec.parent = parent;
        worker_spec.parent = parent;
        for (name, bytes) in [
            ("island.spec", postcard::to_stdvec(&island_spec)),
            ("worker.spec", postcard::to_stdvec(&worker_spec)),
        ] {
            let bytes = bytes.map_err(|source| RunError::Encode { what: name, source })?;
            let path = dir.join(name);
            std::fs::write(&path, bytes).map_err(io("cannot write", path.clone()))?;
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

    pub fn spawn(&mut self, role: Role) -> Result<(), RunError> {
        let (name, spec, flag, n) = match role {
            Role::Island(i) => (ISLAND_NAME, "island.spec", "--island", i),
            Role::Worker(w) => (WORKER_NAME, "worker.spec", "--slot", w),
        };
        let exe = &self.exe;
        let child = Command::new(exe)
            .arg0(name)
            .arg("--spec")
            .arg(self.dir.join(spec))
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

    /// Starts every worker, waits until each reported ready (`ready` drains what arrived and
    /// returns the slots; `wait` blocks briefly), then starts the islands.
    pub fn start(
        &mut self,
        mut ready: impl FnMut() -> Result<Vec<u32>, RunError>,
        wait: impl Fn() -> Result<(), RunError>,
    ) -> Result<(), RunError> {
        for w in 0..self.layout.workers {
            self.spawn(Role::Worker(w))?;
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
    pub fn reap(&mut self) -> Vec<(Role, String)> {
        let mut gone = Vec::new();
        self.procs.retain_mut(|p| match p.child.try_wait() {
            Ok(Some(status)) => {
                let how = match (status.code(), status.signal()) {
                    (Some(c), _) => format!("exit code {c}"),
                    (_, Some(s)) => format!("signal {s}"),
                    _ => "unknown status".to_string(),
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

    /// A worker died: its plans go to the others (its islands are told).
    pub fn worker_lost(&self, w: u32) {
        self.order_kind(ControlKind::WorkerLost, w);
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
        while !self.procs.is_empty() && Instant::now() < until {
            self.reap();
            std::thread::sleep(Duration::from_millis(20));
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
        if let Err(e) = std::fs::remove_dir_all(&self.dir) {
            tracing::warn!("cannot remove {}: {e}", self.dir.display());
        }
    }
}
