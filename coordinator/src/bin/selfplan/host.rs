//! The processes of one host: writes their spec files, starts the sim-workers (and waits until
//! they are subscribed) and then the islands, restarts dead workers, orders them over the host's
//! `control` service, reaps exits, and shuts everything down. The coordinator runs one for its own
//! host; `selfplan agent` runs one on every other host.

use anyhow::{Context as _, bail};
use iceoryx2::prelude::*;
use selfplan_island::IslandSpec;
use selfplan_proto::ipc::{self, Control, ControlKind, ControlPublisher, Ipc, Layout, Wake};
use selfplan_sim::WorkerSpec;
use std::os::unix::process::{CommandExt as _, ExitStatusExt as _};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How long workers get to start, and processes to exit when told.
pub const START_TIMEOUT: Duration = Duration::from_secs(60);
const EXIT_TIMEOUT: Duration = Duration::from_secs(5);
/// Worker restarts over a run before a dead slot stays dead.
pub const MAX_RESTARTS: u32 = 200;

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
    pub restarts: u32,
    /// Worker slots restarted and not yet ready again.
    down: Vec<u32>,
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
    ) -> anyhow::Result<HostProcs> {
        let exe = std::env::current_exe().context("cannot find this executable")?;
        remove_stale_run_dirs();
        let dir = std::env::temp_dir().join(format!("{RUN_DIR_PREFIX}{run_dir}"));
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let parent = std::process::id();
        std::fs::write(dir.join("pid"), parent.to_string())
            .with_context(|| format!("cannot write {}", dir.join("pid").display()))?;
        island_spec.parent = parent;
        worker_spec.parent = parent;
        for (name, bytes) in [
            ("island.spec", postcard::to_stdvec(&island_spec)),
            ("worker.spec", postcard::to_stdvec(&worker_spec)),
        ] {
            let bytes = bytes.with_context(|| format!("cannot encode {name}"))?;
            let path = dir.join(name);
            std::fs::write(&path, bytes)
                .with_context(|| format!("cannot write {}", path.display()))?;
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
            restarts: 0,
            down: Vec::new(),
        })
    }

    pub fn spawn(&mut self, role: Role) -> anyhow::Result<()> {
        let (name, spec, flag, n) = match role {
            Role::Island(i) => (crate::ISLAND_NAME, "island.spec", "--island", i),
            Role::Worker(w) => (crate::WORKER_NAME, "worker.spec", "--slot", w),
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
            .with_context(|| format!("cannot start {} as {name}", exe.display()))?;
        self.procs.push(Proc { role, child });
        Ok(())
    }

    /// Starts every worker, waits until each reported ready (`ready` drains what arrived and
    /// returns the slots; `wait` blocks briefly), then starts the islands.
    pub fn start(
        &mut self,
        mut ready: impl FnMut() -> anyhow::Result<Vec<u32>>,
        wait: impl Fn() -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        for w in 0..self.layout.workers {
            self.spawn(Role::Worker(w))?;
        }
        let mut up = vec![false; self.layout.workers as usize];
        let until = Instant::now() + START_TIMEOUT;
        while up.iter().any(|r| !r) {
            if Instant::now() > until {
                bail!("sim-workers not ready after {} s", START_TIMEOUT.as_secs());
            }
            if let Some((role, how)) = self.reap().into_iter().next() {
                bail!("{role:?} ended during start-up ({how}); see its error above");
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

    /// A worker died: its plans go to the others, and it is restarted while restarts last.
    /// Returns what to tell the operator.
    pub fn worker_exited(&mut self, w: u32, how: &str) -> anyhow::Result<(bool, String)> {
        self.order_kind(ControlKind::WorkerLost, w);
        if self.restarts < MAX_RESTARTS {
            self.restarts += 1;
            self.down.push(w);
            self.spawn(Role::Worker(w))?;
            Ok((
                true,
                format!("sim-worker {w} ended ({how}); its plans go to the others; restarting it"),
            ))
        } else {
            Ok((
                false,
                format!(
                    "sim-worker {w} ended ({how}); {MAX_RESTARTS} restarts used, it stays down"
                ),
            ))
        }
    }

    /// A worker reported ready: if it was restarted, the islands may use it again.
    pub fn worker_ready(&mut self, w: u32) {
        if let Some(pos) = self.down.iter().position(|&d| d == w) {
            self.down.remove(pos);
            self.order_kind(ControlKind::WorkerUp, w);
        }
    }

    /// Worker slots restarted and not ready yet.
    pub fn workers_down(&self) -> u32 {
        u32::try_from(self.down.len()).unwrap_or(u32::MAX)
    }

    pub fn workers_running(&self) -> bool {
        self.procs.iter().any(|p| matches!(p.role, Role::Worker(_)))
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
