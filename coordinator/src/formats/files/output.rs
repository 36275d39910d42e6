//! The one way selfplan writes a file: the path is checked before a long search starts
//! ([`check_output`]) and again when written; it must be absent or a regular file (never a
//! device, FIFO, socket or directory), not any file this process read, in a directory. A file
//! is written whole ([`write_file`]): into a temporary file beside it, created exclusively with
//! a random name and never through a link, synced, renamed into place and the directory synced,
//! so a reader (or a crash) never sees half of it. A path that is a link to a regular file is
//! written through (the link stays). A write past the file-size limit (`EFBIG`; SIGXFSZ is
//! caught) fails like a full disk, and [`write_or_save`] puts the bytes elsewhere.

use super::input::{file_type_name, input_at};
use rand::TryRngCore as _;
use std::fs::File;
use std::io::Write as _;
use std::os::unix::fs::OpenOptionsExt as _;
use std::path::{Path, PathBuf};

/// Why an output path cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{}: is a directory; give a file name", path.display())]
    IsDirectory { path: PathBuf },
    #[error("{}: is {what}, not a regular file; selfplan writes only regular files (or - where a stream is meant)", path.display())]
    NotRegular { path: PathBuf, what: &'static str },
    #[error("{}: is {}, an input of this command; choose another output", path.display(), input.display())]
    IsInput { path: PathBuf, input: PathBuf },
    #[error("{}: is a symbolic link to nothing", path.display())]
    Dangling { path: PathBuf },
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
    #[error("{}: larger than the file-size limit (ulimit -f)", path.display())]
    TooLarge { path: PathBuf },
    #[error("{}: cannot create the directory (its parent must exist): {source}", path.display())]
    MakeDirectory {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: the same file as {}; every output needs its own", path.display(), other.display())]
    SameOutput { path: PathBuf, other: PathBuf },
}

fn write_error(path: &Path, source: std::io::Error) -> OutputError {
    if source.raw_os_error() == Some(rustix::io::Errno::FBIG.raw_os_error()) {
        OutputError::TooLarge {
            path: path.to_path_buf(),
        }
    } else {
        OutputError::Write {
            path: path.to_path_buf(),
            source,
        }
    }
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
    check_output(&dir.join("probe")).map(|_| ())
}

fn dir_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Checks that `path` can be written and returns the file to write: `path`, or the regular
/// file a link at `path` points to. Refused: a directory, a device, FIFO or socket, a link to
/// nothing, a file this process read (an input), a path whose directory does not exist or
/// takes no new file (tried with a probe file, created exclusively and removed at once).
/// Nothing of `path` itself is changed.
pub fn check_output(path: &Path) -> Result<PathBuf, OutputError> {
    let target = match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => {
            std::fs::canonicalize(path).map_err(|_| OutputError::Dangling {
                path: path.to_path_buf(),
            })?
        }
        _ => path.to_path_buf(),
    };
    match std::fs::metadata(&target) {
        Ok(m) if m.is_dir() => {
            return Err(OutputError::IsDirectory {
                path: path.to_path_buf(),
            });
        }
        Ok(m) if !m.file_type().is_file() => {
            return Err(OutputError::NotRegular {
                path: path.to_path_buf(),
                what: file_type_name(m.file_type()),
            });
        }
        Ok(m) => {
            if let Some(input) = input_at(&m) {
                return Err(OutputError::IsInput {
                    path: path.to_path_buf(),
                    input,
                });
            }
        }
        Err(_) => {}
    }
    let dir = dir_of(&target);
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
    let (probe, _) = create_temp(dir, "probe").map_err(unwritable)?;
    std::fs::remove_file(&probe).map_err(unwritable)?;
    Ok(target)
}

/// Checks that outputs of one command are different files (as paths, and as files when they
/// exist): `--out`, `--checkpoint` and `--progress` on one file would destroy each other.
pub fn check_distinct(paths: &[&Path]) -> Result<(), OutputError> {
    use std::os::unix::fs::MetadataExt as _;
    let id = |p: &Path| std::fs::metadata(p).ok().map(|m| (m.dev(), m.ino()));
    for (i, a) in paths.iter().enumerate() {
        for b in &paths[..i] {
            let same_file = matches!((id(a), id(b)), (Some(x), Some(y)) if x == y);
            if a == b || same_file {
                return Err(OutputError::SameOutput {
                    path: a.to_path_buf(),
                    other: b.to_path_buf(),
                });
            }
        }
    }
    Ok(())
}

/// Creates a new file in `dir` named `.selfplan-<16 random hex>-<name>` (the name's extension
/// kept, for writers that choose a format by it), exclusively (`O_EXCL`, so never through a
/// link or over a planted file) and never following a link.
fn create_temp(dir: &Path, name: &str) -> std::io::Result<(PathBuf, File)> {
    let mut last = None;
    for _ in 0..16 {
        let r = rand::rngs::OsRng
            .try_next_u64()
            .map_err(|e| std::io::Error::other(format!("no random name: {e}")))?;
        let p = dir.join(format!(".selfplan-{r:016x}-{name}"));
        match exclusive(&p) {
            Ok(f) => return Ok((p, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last = Some(e),
            Err(e) => return Err(e),
        }
    }
    Err(last.unwrap_or_else(|| std::io::Error::other("no free temporary name")))
}

/// Opens a new file at `p` for writing: exclusively, not following a link, not blocking.
fn exclusive(p: &Path) -> std::io::Result<File> {
    use rustix::fs::OFlags;
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o644)
        .custom_flags((OFlags::NOFOLLOW | OFlags::NONBLOCK | OFlags::CLOEXEC).bits() as i32)
        .open(p)
}

fn stem_of(path: &Path) -> String {
    path.file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned())
}

/// Writes `bytes` to `path` whole: checked ([`check_output`]), written into a fresh temporary
/// file beside it, synced, renamed over it and the directory synced, so after a crash `path`
/// holds the old file or the new one. On an error the temporary file is removed.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_with(path, |tmp, file| {
        file.write_all(bytes).map_err(|e| write_error(tmp, e))
    })
}

/// Writes `path` whole through `fill`, which gets the temporary file's path and the file open
/// on it (a drawing library that opens the path itself may write there), then as
/// [`write_file`].
pub fn write_with(
    path: &Path,
    fill: impl FnOnce(&Path, &mut File) -> Result<(), OutputError>,
) -> Result<(), OutputError> {
    let target = check_output(path)?;
    let dir = dir_of(&target);
    let (tmp, mut file) =
        create_temp(dir, &stem_of(&target)).map_err(|source| OutputError::Unwritable {
            path: path.to_path_buf(),
            dir: dir.to_path_buf(),
            source,
        })?;
    let written = fill(&tmp, &mut file).and_then(|()| {
        (|| {
            // A file the fill wrote through its own handle is synced through a new one.
            File::open(&tmp)?.sync_all()?;
            file.sync_all()?;
            drop(file);
            std::fs::rename(&tmp, &target)?;
            File::open(dir)?.sync_all()
        })()
        .map_err(|e| write_error(path, e))
    });
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written.map_err(|e| match e {
        OutputError::TooLarge { .. } => OutputError::TooLarge {
            path: path.to_path_buf(),
        },
        OutputError::Write { source, .. } => write_error(path, source),
        other => other,
    })
}

/// Writes `bytes` to a new file at `path` that nothing else holds: created exclusively, never
/// through a link, never over an existing file. The fallbacks of [`write_or_save`].
fn write_new(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let mut f = exclusive(path).map_err(|e| write_error(path, e))?;
    let written = f
        .write_all(bytes)
        .and_then(|()| f.sync_all())
        .map_err(|e| write_error(path, e));
    if written.is_err() {
        let _ = std::fs::remove_file(path);
    }
    written
}

/// Writes `bytes` to `path`, or, if that fails, to the first place that takes them as a new
/// file: beside it (`<path>.saved-<pid>`), the current directory, the temporary directory.
/// Returns where they went, with the error of `path` when it was not `path`.
pub fn write_or_save(path: &Path, bytes: &[u8]) -> (Option<PathBuf>, Option<OutputError>) {
    let Err(first) = write_file(path, bytes) else {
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
        if write_new(&p, bytes).is_ok() {
            return (Some(p), Some(first));
        }
    }
    (None, Some(first))
}

/// Opens a stream output (`--progress FILE`): checked as [`check_output`], opened without
/// following a link or blocking, checked again on the open file, then emptied unless
/// `append`. (`-`, standard output, is the caller's: a pipe or terminal by design.)
pub fn open_stream(path: &Path, append: bool) -> Result<File, OutputError> {
    use rustix::fs::OFlags;
    let target = check_output(path)?;
    let f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .append(append)
        .mode(0o644)
        .custom_flags((OFlags::NOFOLLOW | OFlags::NONBLOCK | OFlags::CLOEXEC).bits() as i32)
        .open(&target)
        .map_err(|e| write_error(path, e))?;
    let meta = f.metadata().map_err(|e| write_error(path, e))?;
    if !meta.file_type().is_file() {
        return Err(OutputError::NotRegular {
            path: path.to_path_buf(),
            what: file_type_name(meta.file_type()),
        });
    }
    if let Some(input) = input_at(&meta) {
        return Err(OutputError::IsInput {
            path: path.to_path_buf(),
            input,
        });
    }
    if !append {
        f.set_len(0).map_err(|e| write_error(path, e))?;
    }
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::super::input::{FileKind, read_input};
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("selfplan-files-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("a scratch directory");
        d
    }

    fn entries(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .map(|r| {
                r.filter_map(Result::ok)
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    }

    #[test]
    fn a_directory_or_a_missing_or_closed_directory_is_refused_before_anything_is_written() {
        let d = scratch("check");
        assert!(matches!(
            check_output(&d),
            Err(OutputError::IsDirectory { .. })
        ));
        assert!(matches!(
            check_output(&d.join("no/such/plan.json")),
            Err(OutputError::NoDirectory { .. })
        ));
        assert!(check_output(Path::new("/proc/plan.json")).is_err());
        let ok = d.join("plan.json");
        check_output(&ok).expect("writable");
        assert!(!ok.exists(), "the check writes nothing");
        assert!(entries(&d).is_empty());
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_device_a_fifo_or_a_link_to_one_is_refused_and_kept() {
        let d = scratch("special");
        let fifo = d.join("fifo");
        rustix::fs::mkfifoat(
            rustix::fs::CWD,
            &fifo,
            rustix::fs::Mode::from_raw_mode(0o600),
        )
        .expect("a FIFO");
        let link = d.join("stdout");
        std::os::unix::fs::symlink("/dev/null", &link).expect("a link");
        for p in [Path::new("/dev/null"), fifo.as_path(), link.as_path()] {
            assert!(
                matches!(write_file(p, b"x"), Err(OutputError::NotRegular { .. })),
                "{}",
                p.display()
            );
        }
        assert!(std::fs::symlink_metadata(&link).is_ok_and(|m| m.file_type().is_symlink()));
        assert_eq!(entries(&d), ["fifo", "stdout"]);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn an_input_of_this_process_is_never_replaced() {
        let d = scratch("input");
        let sc = d.join("s.toml");
        std::fs::write(&sc, "name = 'x'").expect("written");
        read_input(&sc, FileKind::Scenario).expect("read");
        assert!(matches!(
            write_file(&sc, b"plan"),
            Err(OutputError::IsInput { .. })
        ));
        assert!(matches!(
            open_stream(&sc, false),
            Err(OutputError::IsInput { .. })
        ));
        assert_eq!(std::fs::read(&sc).ok().as_deref(), Some(&b"name = 'x'"[..]));
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_planted_link_at_the_old_temporary_name_is_not_followed() {
        let d = scratch("planted");
        let victim = d.join("victim");
        std::fs::write(&victim, "precious").expect("written");
        std::os::unix::fs::symlink(&victim, d.join("plan.json.tmp")).expect("a link");
        std::os::unix::fs::symlink(
            &victim,
            d.join(format!("plan.json.saved-{}", std::process::id())),
        )
        .expect("a link");
        write_file(&d.join("plan.json"), b"plan").expect("written");
        assert_eq!(
            std::fs::read(&victim).ok().as_deref(),
            Some(&b"precious"[..])
        );
        let plan = d.join("plan.json");
        assert!(std::fs::symlink_metadata(&plan).is_ok_and(|m| m.file_type().is_file()));
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_link_to_a_regular_file_is_written_through_and_stays_a_link() {
        let d = scratch("through");
        let real = d.join("real.json");
        std::fs::write(&real, "old").expect("written");
        let link = d.join("latest.json");
        std::os::unix::fs::symlink(&real, &link).expect("a link");
        write_file(&link, b"new").expect("written");
        assert_eq!(std::fs::read(&real).ok().as_deref(), Some(&b"new"[..]));
        assert!(std::fs::symlink_metadata(&link).is_ok_and(|m| m.file_type().is_symlink()));
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_file_is_replaced_whole_and_no_temporary_file_is_left() {
        let d = scratch("write");
        let p = d.join("plan.json");
        write_file(&p, b"one").expect("written");
        write_file(&p, b"two").expect("written again");
        assert_eq!(std::fs::read(&p).expect("readable"), b"two");
        assert_eq!(entries(&d), ["plan.json"]);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn outputs_on_one_file_are_refused() {
        let d = scratch("distinct");
        let (a, b) = (d.join("a"), d.join("b"));
        check_distinct(&[&a, &b]).expect("different");
        assert!(check_distinct(&[&a, &b, &a]).is_err());
        std::fs::write(&a, "x").expect("written");
        std::fs::hard_link(&a, &b).expect("a hard link");
        assert!(check_distinct(&[&a, &b]).is_err());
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
