//! Output files written so that nothing is lost: a path is checked for writing before a long
//! search starts ([`check_writable`]), and a file is written whole, synced and renamed into
//! place ([`write_atomically`]), so a reader (or a crash) never sees half of it.

use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Why an output path cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{}: is a directory; give a file name", path.display())]
    IsDirectory { path: PathBuf },
    #[error("{}: directory {} does not exist", path.display(), dir.display())]
    NoDirectory { path: PathBuf, dir: PathBuf },
    #[error("{}: cannot write in {}: {source}", path.display(), dir.display())]
    Unwritable {
        path: PathBuf,
        dir: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: cannot create the directory (its parent must exist): {source}", path.display())]
    MakeDirectory {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Makes an output directory: used if it exists, made if its parent exists (as `mkdir`, not
/// `mkdir -p`), then checked for writing (a probe file, removed at once).
pub fn make_out_dir(dir: &Path) -> Result<(), OutputError> {
    if !dir.is_dir() {
        std::fs::create_dir(dir).map_err(|source| OutputError::MakeDirectory {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    check_writable(&dir.join("probe"))
}

fn dir_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Checks that `path` can be written: not a directory, its directory exists and takes a new
/// file (tried with a probe file, removed at once), an existing file opens for writing. Nothing
/// of `path` itself is changed.
pub fn check_writable(path: &Path) -> Result<(), OutputError> {
    if path.is_dir() {
        return Err(OutputError::IsDirectory {
            path: path.to_path_buf(),
        });
    }
    let dir = dir_of(path);
    if !dir.is_dir() {
        return Err(OutputError::NoDirectory {
            path: path.to_path_buf(),
            dir: dir.to_path_buf(),
        });
    }
    let unwritable = |source| OutputError::Unwritable {
        path: path.to_path_buf(),
        dir: dir.to_path_buf(),
        source,
    };
    let probe = dir.join(format!(".selfplan-probe-{}", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map_err(unwritable)?;
    std::fs::remove_file(&probe).map_err(unwritable)?;
    if path.exists() {
        std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|source| OutputError::Write {
                path: path.to_path_buf(),
                source,
            })?;
    }
    Ok(())
}

/// Writes `bytes` to `path`: into `<path>.tmp` beside it, synced, renamed over `path`, and the
/// directory synced, so after a crash `path` holds the old file or the new one, whole. On an
/// error the `.tmp` is removed.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    let tmp = path.with_file_name(name);
    let written = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)?;
        File::open(dir_of(path))?.sync_all()
    })();
    written.map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        OutputError::Write {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// Writes `bytes` to `path`, or, if that fails, to the first place that takes them: beside it
/// (`<path>.saved-<pid>`), the current directory, the temporary directory. Returns where they
/// went, with the error of `path` when it was not `path`.
pub fn write_or_save(path: &Path, bytes: &[u8]) -> (Option<PathBuf>, Option<OutputError>) {
    let Err(first) = write_atomically(path, bytes) else {
        return (Some(path.to_path_buf()), None);
    };
    let name = path
        .file_name()
        .map_or_else(|| "plan.json".into(), |n| n.to_string_lossy().into_owned());
    let pid = std::process::id();
    let places = [
        path.with_file_name(format!("{name}.saved-{pid}")),
        PathBuf::from(format!("selfplan-{pid}-{name}")),
        std::env::temp_dir().join(format!("selfplan-{pid}-{name}")),
    ];
    for p in places {
        if write_atomically(&p, bytes).is_ok() {
            return (Some(p), Some(first));
        }
    }
    (None, Some(first))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("selfplan-files-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("a scratch directory");
        d
    }

    #[test]
    fn a_directory_or_a_missing_or_closed_directory_is_refused_before_anything_is_written() {
        let d = scratch("check");
        assert!(matches!(
            check_writable(&d),
            Err(OutputError::IsDirectory { .. })
        ));
        assert!(matches!(
            check_writable(&d.join("no/such/plan.json")),
            Err(OutputError::NoDirectory { .. })
        ));
        assert!(check_writable(Path::new("/proc/plan.json")).is_err());
        let ok = d.join("plan.json");
        check_writable(&ok).expect("writable");
        assert!(!ok.exists(), "the check writes nothing");
        assert_eq!(std::fs::read_dir(&d).map(Iterator::count).unwrap_or(9), 0);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_file_is_replaced_whole_and_no_tmp_is_left() {
        let d = scratch("write");
        let p = d.join("plan.json");
        write_atomically(&p, b"one").expect("written");
        write_atomically(&p, b"two").expect("written again");
        assert_eq!(std::fs::read(&p).expect("readable"), b"two");
        assert!(!d.join("plan.json.tmp").exists());
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn when_the_target_cannot_be_written_the_bytes_go_elsewhere_and_say_where() {
        let (to, err) = write_or_save(Path::new("/proc/selfplan-plan.json"), b"plan");
        assert!(err.is_some());
        let to = to.expect("saved somewhere");
        assert_eq!(std::fs::read(&to).expect("readable"), b"plan");
        std::fs::remove_file(&to).ok();
    }
}
