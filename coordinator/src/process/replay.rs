//! The MuJoCo replay's process (`selfplan physics`): the Python environment that has the replay's
//! pinned packages (made on first use: `python3 -m venv`, `pip install -r`), and the replay run as
//! a child that SIGINT/SIGTERM stop.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Why the replay's environment could not be made or the replay not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(
        "neither SELFPLAN_PHYSICS_VENV, XDG_CACHE_HOME nor HOME is set: give --python (a Python with mujoco)"
    )]
    NoHome,
    #[error("{}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "`{command}` failed ({status}): the physics environment needs python3 with venv and PyPI"
    )]
    Failed { command: String, status: String },
    #[error("cannot start {}", python.display())]
    Start {
        python: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("interrupted: the replay was stopped")]
    Interrupted,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ReplayError + '_ {
    move |source| ReplayError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Where the environment lives: `$SELFPLAN_PHYSICS_VENV`, else `selfplan/physics-venv` under
/// `$XDG_CACHE_HOME` or `~/.cache`.
pub fn venv_dir() -> Result<PathBuf, ReplayError> {
    if let Some(v) = std::env::var_os("SELFPLAN_PHYSICS_VENV") {
        return Ok(PathBuf::from(v));
    }
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| Path::new(&h).join(".cache")))
        .ok_or(ReplayError::NoHome)?;
    Ok(cache.join("selfplan").join("physics-venv"))
}

/// The Python of the environment at `venv` holding `requirements` (a requirements file's text),
/// made first if it does not hold them yet. It is made beside its place and renamed into it, so
/// two commands making it at once do not see half of one.
pub fn python_with(venv: &Path, requirements: &str) -> Result<PathBuf, ReplayError> {
    let python = venv.join("bin").join("python");
    let stamp = |v: &Path| v.join("selfplan-requirements.txt");
    if python.exists() && std::fs::read_to_string(stamp(venv)).ok().as_deref() == Some(requirements)
    {
        return Ok(python);
    }
    let parent = venv.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(io(parent))?;
    let fresh = parent.join(format!(
        ".{}-{}",
        venv.file_name().and_then(|n| n.to_str()).unwrap_or("venv"),
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&fresh);
    tracing::info!(venv = %venv.display(), "making the physics environment");
    run_ok(Command::new("python3").arg("-m").arg("venv").arg(&fresh))?;
    let req = fresh.join("requirements.txt");
    std::fs::write(&req, requirements).map_err(io(&req))?;
    run_ok(
        Command::new(fresh.join("bin").join("python"))
            .args(["-m", "pip", "install", "-q", "-r"])
            .arg(&req),
    )?;
    std::fs::write(stamp(&fresh), requirements).map_err(io(&fresh))?;
    let _ = std::fs::remove_dir_all(venv);
    if let Err(e) = std::fs::rename(&fresh, venv) {
        let _ = std::fs::remove_dir_all(&fresh);
        // Another command made it meanwhile: use theirs if it is whole.
        if std::fs::read_to_string(stamp(venv)).ok().as_deref() != Some(requirements) {
            return Err(io(venv)(e));
        }
    }
    Ok(python)
}

fn run_ok(c: &mut Command) -> Result<(), ReplayError> {
    let status = c.status().map_err(|source| ReplayError::Start {
        python: PathBuf::from(c.get_program()),
        source,
    })?;
    if status.success() {
        Ok(())
    } else {
        Err(ReplayError::Failed {
            command: format!("{c:?}"),
            status: status.to_string(),
        })
    }
}

/// Runs `python args` (output to the terminal) until it exits or `interrupted` is set (then it is
/// killed); its exit code (`None` when a signal ended it).
pub fn run_replay(
    python: &Path,
    args: &[&Path],
    interrupted: &Arc<AtomicBool>,
) -> Result<Option<i32>, ReplayError> {
    let mut command = Command::new(python);
    command.args(args);
    // Offscreen rendering (`--render`) through EGL unless the caller chose.
    if std::env::var_os("MUJOCO_GL").is_none() {
        command.env("MUJOCO_GL", "egl");
    }
    let mut child = command.spawn().map_err(|source| ReplayError::Start {
        python: python.to_path_buf(),
        source,
    })?;
    loop {
        if interrupted.load(Ordering::SeqCst) {
            let _ = child.kill();
            let _ = child.wait();
            return Err(ReplayError::Interrupted);
        }
        match child.try_wait() {
            Ok(Some(s)) => return Ok(s.code()),
            Ok(None) => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => return Err(io(python)(e)),
        }
    }
}
