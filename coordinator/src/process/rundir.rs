//! A run's private directory: where the coordinator (or agent) writes the spec files its
//! children load. Every run directory lives in one per-user root, `$XDG_RUNTIME_DIR/selfplan`
//! or `<tmp>/selfplan-<uid>`, created with mode 0700 and used only when it is a real directory
//! (not a symlink) owned by this user and closed to everyone else. A run directory is created
//! exclusively, holds a `lock` file locked (`flock`) for the life of the run, and its files are
//! created new (`O_EXCL`, which never follows a symlink). A name whose directory is locked is in
//! use: refused before anything is touched. One whose lock is free belonged to a run that died:
//! it is removed and made again.

use rustix::fs::{FlockOperation, flock};
use std::fs::File;
use std::io::Write as _;
use std::os::unix::fs::{DirBuilderExt as _, MetadataExt as _, OpenOptionsExt as _};
use std::path::{Path, PathBuf};

/// Why a run directory could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    /// Another run of this name is running (exit 2).
    #[error(
        "run name {name:?} is in use by a running selfplan (its directory {} is locked{}): choose another --run",
        path.display(),
        pid.map(|p| format!(", pid {p}")).unwrap_or_default()
    )]
    InUse {
        name: String,
        path: PathBuf,
        pid: Option<u32>,
    },
    /// A directory of this name is there, without a lock a live selfplan holds, too young to
    /// be a dead run's: a selfplan starting now, or something else made it (exit 2).
    #[error(
        "run name {name:?} is taken: {} exists without the lock of a running selfplan (one may be starting now, or something else made it); choose another --run, or remove it",
        path.display()
    )]
    Taken { name: String, path: PathBuf },
    /// The temporary directory (TMPDIR) the run files would go in is not a directory (exit 2).
    #[error("TMPDIR={}: not a directory; set TMPDIR to one (or XDG_RUNTIME_DIR) for the run's files", dir.display())]
    NoTempDir { dir: PathBuf },
    /// The per-user root is not what it must be (exit 2).
    #[error("{}: {why}; refusing to use it for run files (remove it, or set XDG_RUNTIME_DIR)", path.display())]
    Unsafe { path: PathBuf, why: String },
    #[error("{what} {}: {source}", path.display())]
    Io {
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
}

impl RunDirError {
    /// Whether the user can fix it (exit 2) rather than an internal failure.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            RunDirError::InUse { .. }
                | RunDirError::Taken { .. }
                | RunDirError::NoTempDir { .. }
                | RunDirError::Unsafe { .. }
        )
    }
}

fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> RunDirError {
    let path = path.to_path_buf();
    move |source| RunDirError::Io { what, path, source }
}

/// The per-user directory every run directory of this user lives in, made if missing and
/// checked: a directory (not a symlink), owned by this user, mode without group or other bits.
pub fn user_root() -> Result<PathBuf, RunDirError> {
    let uid = rustix::process::getuid().as_raw();
    let root = match std::env::var_os("XDG_RUNTIME_DIR") {
        Some(x) if !x.is_empty() && Path::new(&x).is_absolute() => Path::new(&x).join("selfplan"),
        _ => {
            let tmp = std::env::temp_dir();
            if !tmp.is_dir() {
                return Err(RunDirError::NoTempDir { dir: tmp });
            }
            tmp.join(format!("selfplan-{uid}"))
        }
    };
    match std::fs::DirBuilder::new().mode(0o700).create(&root) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(io("cannot create", &root)(e)),
    }
    let meta = std::fs::symlink_metadata(&root).map_err(io("cannot inspect", &root))?;
    let unsafe_because = |why: String| RunDirError::Unsafe {
        path: root.clone(),
        why,
    };
    if meta.file_type().is_symlink() {
        return Err(unsafe_because("is a symbolic link".into()));
    }
    if !meta.is_dir() {
        return Err(unsafe_because("is not a directory".into()));
    }
    if meta.uid() != uid {
        return Err(unsafe_because(format!(
            "is owned by uid {}, not by this user ({uid})",
            meta.uid()
        )));
    }
    if meta.mode() & 0o077 != 0 {
        return Err(unsafe_because(format!(
            "has mode {:o}: others may write or read it (0700 expected)",
            meta.mode() & 0o7777
        )));
    }
    Ok(root)
}

/// One run's directory, locked while this value lives; removed when it is dropped.
#[derive(Debug)]
pub struct RunDir {
    path: PathBuf,
    /// Holds the `flock` that says the name is in use.
    _lock: File,
}

impl RunDir {
    /// Makes the directory of run `name` in the user's root, or says why not.
    pub fn create(name: &str) -> Result<RunDir, RunDirError> {
        let root = user_root()?;
        remove_dead_runs(&root);
        let path = root.join(format!("run-{name}"));
        for _ in 0..2 {
            match std::fs::DirBuilder::new().mode(0o700).create(&path) {
                Ok(()) => return RunDir::lock_new(path),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    // In use, or left by a run that died.
                    match try_lock(&path) {
                        Lock::Held(pid) => {
                            return Err(RunDirError::InUse {
                                name: name.to_string(),
                                path,
                                pid,
                            });
                        }
                        Lock::Young => {
                            return Err(RunDirError::Taken {
                                name: name.to_string(),
                                path,
                            });
                        }
                        Lock::Free | Lock::Missing => {
                            std::fs::remove_dir_all(&path)
                                .map_err(io("cannot remove the dead run's", &path))?;
                            tracing::info!("removed {} of a run that died", path.display());
                        }
                    }
                }
                Err(e) => return Err(io("cannot create", &path)(e)),
            }
        }
        Err(RunDirError::InUse {
            name: name.to_string(),
            path,
            pid: None,
        })
    }

    /// Locks a directory just made: the lock file is made, locked and written under another
    /// name and then renamed into place, so whoever opens `lock` finds it locked.
    fn lock_new(path: PathBuf) -> Result<RunDir, RunDirError> {
        let fresh = path.join("lock.new");
        let mut lock = create_new(&fresh)?;
        flock(&lock, FlockOperation::NonBlockingLockExclusive).map_err(|e| {
            io("cannot lock", &fresh)(std::io::Error::from_raw_os_error(e.raw_os_error()))
        })?;
        writeln!(lock, "{}", std::process::id()).map_err(io("cannot write", &fresh))?;
        let lock_path = path.join("lock");
        std::fs::rename(&fresh, &lock_path).map_err(io("cannot rename", &fresh))?;
        Ok(RunDir { path, _lock: lock })
    }

    /// Writes a new file `name` in the directory (never through a symlink, never over a file).
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<PathBuf, RunDirError> {
        let path = self.path.join(name);
        let mut f = create_new(&path)?;
        f.write_all(bytes).map_err(io("cannot write", &path))?;
        Ok(path)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Where [`RunDir::create`] makes run `name`'s directory.
    pub fn path_of(name: &str) -> Result<PathBuf, RunDirError> {
        Ok(user_root()?.join(format!("run-{name}")))
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        if let Err(e) = std::fs::remove_dir_all(&self.path) {
            tracing::warn!("cannot remove {}: {e}", self.path.display());
        }
    }
}

fn create_new(path: &Path) -> Result<File, RunDirError> {
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .map_err(io("cannot create", path))
}

enum Lock {
    /// Another process holds it (its pid, as written).
    Held(Option<u32>),
    /// No lock yet, and the directory under 10 s old: a run starting now, or not a run's.
    Young,
    Free,
    Missing,
}

/// Whether the run directory at `path` is locked by a live run.
fn try_lock(path: &Path) -> Lock {
    let lock_path = path.join("lock");
    let Ok(f) = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(rustix::fs::OFlags::NOFOLLOW.bits() as i32)
        .open(&lock_path)
    else {
        // A run that died between making its directory and its lock, or one starting now:
        // young directories are taken as in use.
        let young = std::fs::symlink_metadata(path)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_none_or(|age| age.as_secs() < 10);
        return if young { Lock::Young } else { Lock::Missing };
    };
    if flock(&f, FlockOperation::NonBlockingLockExclusive).is_ok() {
        return Lock::Free;
    }
    let pid = std::fs::read_to_string(&lock_path)
        .ok()
        .and_then(|t| t.trim().parse().ok());
    Lock::Held(pid)
}

/// Removes the run directories in `root` whose lock is free (their run died).
fn remove_dead_runs(root: &Path) {
    let Ok(entries) = std::fs::read_dir(root) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let is_run = e
            .file_name()
            .to_str()
            .is_some_and(|n| n.starts_with("run-"));
        if is_run && matches!(try_lock(&path), Lock::Free | Lock::Missing) {
            match std::fs::remove_dir_all(&path) {
                Ok(()) => tracing::info!("removed {} of a run that died", path.display()),
                Err(e) => tracing::warn!("cannot remove {}: {e}", path.display()),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_name_in_use_is_refused_and_free_again_when_its_run_ends() {
        let name = format!("unit-{}", std::process::id());
        let first = RunDir::create(&name).expect("a fresh run directory");
        let spec = first.write("spec", b"x").expect("a new file");
        assert!(spec.starts_with(first.path()));
        assert!(first.write("spec", b"y").is_err(), "never over a file");
        let second = RunDir::create(&name).expect_err("the name is in use");
        assert!(second.is_bad_input(), "{second}");
        assert!(second.to_string().contains("in use"), "{second}");
        let path = first.path().to_path_buf();
        drop(first);
        assert!(!path.exists());
        let third = RunDir::create(&name).expect("free again");
        drop(third);
    }

    #[test]
    fn the_user_root_is_private() {
        let root = user_root().expect("a root");
        let meta = std::fs::symlink_metadata(&root).expect("it exists");
        assert!(meta.is_dir());
        assert_eq!(meta.mode() & 0o077, 0);
        assert_eq!(meta.uid(), rustix::process::getuid().as_raw());
    }
}
