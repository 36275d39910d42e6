//! The one way selfplan reads a file it is given: regular files only (or `-`, standard input),
//! opened without blocking (a FIFO or a device is refused at once, never waited on), checked
//! with `fstat` on the open file, and read up to a bound per kind of file. Every file read is
//! remembered by its identity (device, inode), so that no output of the same process can
//! replace it ([`super::output`]).

use std::io::Read as _;
use std::os::unix::fs::{FileTypeExt as _, MetadataExt as _, OpenOptionsExt as _};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The kinds of file selfplan reads, each with its size bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    Scenario,
    Robot,
    /// An augmented inventory (macro modules).
    Inventory,
    Plan,
    Checkpoint,
    /// The run file of a run across hosts.
    RunFile,
    /// A run's HMAC key.
    RunKey,
    /// A comparison's runs (CSV).
    Runs,
    /// The library of learned gaits and macros.
    Library,
    /// Where a robot stands (`plan --start-state`).
    StartState,
    /// An elevation map (ESRI ASCII grid, PNG or PGM).
    ElevationMap,
}

const KIB: u64 = 1024;
const MIB: u64 = 1024 * KIB;

impl FileKind {
    /// The largest file of this kind read, in bytes: far above any real one (a scenario is a
    /// few KiB; a checkpoint of 256 islands of 1,000 plans of 400 modules is 200 MiB).
    pub fn limit(self) -> u64 {
        match self {
            FileKind::Scenario | FileKind::Robot | FileKind::RunFile | FileKind::StartState => MIB,
            FileKind::Inventory | FileKind::Library => 4 * MIB,
            FileKind::Plan => 16 * MIB,
            FileKind::Checkpoint => 1024 * MIB,
            FileKind::RunKey => 4 * KIB,
            FileKind::Runs | FileKind::ElevationMap => 64 * MIB,
        }
    }

    /// What the errors call it.
    pub fn name(self) -> &'static str {
        match self {
            FileKind::Scenario => "a scenario file",
            FileKind::Robot => "a robot file",
            FileKind::Inventory => "an inventory file",
            FileKind::Plan => "a plan file",
            FileKind::Checkpoint => "a checkpoint",
            FileKind::RunFile => "a run file",
            FileKind::RunKey => "a run key",
            FileKind::Runs => "a comparison's runs file",
            FileKind::Library => "a library file",
            FileKind::StartState => "a start state file",
            FileKind::ElevationMap => "an elevation map",
        }
    }

    /// Whether outputs of the same process may replace a file of this kind once read: a
    /// checkpoint, which the search resuming from it goes on writing, and a library, which
    /// `learn --library` reads and grows (a command that only reads one names it among the
    /// inputs its outputs are checked against).
    fn replaceable(self) -> bool {
        matches!(self, FileKind::Checkpoint | FileKind::Library)
    }
}

/// Why a file cannot be read. Its text names no path: the error of the format reading it does
/// (`cannot read s.toml: not a regular file but a FIFO`).
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    // Transparent: the I/O error is the message (a `{source}` message would be printed
    // twice by a chain that also prints the source).
    #[error(transparent)]
    Open { source: std::io::Error },
    #[error("not a regular file but {what}")]
    NotRegular { what: &'static str },
    #[error("larger than {limit} bytes, the bound for {}", kind.name())]
    TooLarge { kind: FileKind, limit: u64 },
    #[error(transparent)]
    Read { source: std::io::Error },
    #[error("not UTF-8 text")]
    NotUtf8 { source: std::string::FromUtf8Error },
}

/// The identities (device, inode) of the files this process has read that no output may
/// replace, with their paths (for the error). Bounded: a long-lived service reads many.
static READ: Mutex<Vec<(u64, u64, PathBuf)>> = Mutex::new(Vec::new());
const REMEMBERED: usize = 4096;

fn remember(meta: &std::fs::Metadata, path: &Path) {
    let mut read = READ
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    // The same identity under another path: the file of that path was removed and its inode
    // reused (or it is a hard link); the path read now is the one to name.
    if let Some(known) = read
        .iter_mut()
        .find(|(d, i, _)| *d == meta.dev() && *i == meta.ino())
    {
        known.2 = path.to_path_buf();
        return;
    }
    if read.len() >= REMEMBERED {
        read.remove(0);
    }
    read.push((meta.dev(), meta.ino(), path.to_path_buf()));
}

/// The path of an input of this process that is the file `meta` describes, if one is. An
/// input since removed (its inode perhaps reused by a new file) is forgotten: it is one only if
/// its path still names the same file.
pub fn input_at(meta: &std::fs::Metadata) -> Option<PathBuf> {
    let mut read = READ
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let same = |m: &std::fs::Metadata| m.dev() == meta.dev() && m.ino() == meta.ino();
    let i = read
        .iter()
        .position(|(d, i, _)| *d == meta.dev() && *i == meta.ino())?;
    if std::fs::metadata(&read[i].2).is_ok_and(|m| same(&m)) {
        return Some(read[i].2.clone());
    }
    read.remove(i);
    None
}

/// What a file that is not a regular one is, for the errors.
pub fn file_type_name(t: std::fs::FileType) -> &'static str {
    if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_symlink() {
        "a symbolic link"
    } else {
        "a regular file"
    }
}

/// Reads the file at `path` (or standard input for `-`), of kind `kind`: a regular file of at
/// most `kind.limit()` bytes.
pub fn read_input(path: &Path, kind: FileKind) -> Result<Vec<u8>, InputError> {
    if path.as_os_str() == "-" {
        return read_bounded(std::io::stdin().lock(), kind);
    }
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(rustix::fs::OFlags::NONBLOCK.bits() as i32)
        .open(path)
        .map_err(|source| InputError::Open { source })?;
    let meta = file
        .metadata()
        .map_err(|source| InputError::Read { source })?;
    if !meta.file_type().is_file() {
        return Err(InputError::NotRegular {
            what: file_type_name(meta.file_type()),
        });
    }
    if meta.len() > kind.limit() {
        return Err(InputError::TooLarge {
            kind,
            limit: kind.limit(),
        });
    }
    if !kind.replaceable() {
        remember(&meta, path);
    }
    read_bounded(file, kind)
}

/// Reads a text file the way [`read_input`] does.
pub fn read_input_text(path: &Path, kind: FileKind) -> Result<String, InputError> {
    String::from_utf8(read_input(path, kind)?).map_err(|source| InputError::NotUtf8 { source })
}

/// Reads at most the bound of `kind` (a file still growing past it is refused too).
fn read_bounded(r: impl std::io::Read, kind: FileKind) -> Result<Vec<u8>, InputError> {
    let mut bytes = Vec::new();
    r.take(kind.limit() + 1)
        .read_to_end(&mut bytes)
        .map_err(|source| InputError::Read { source })?;
    if bytes.len() as u64 > kind.limit() {
        return Err(InputError::TooLarge {
            kind,
            limit: kind.limit(),
        });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::File;

    /// Whether `file` is one this process read.
    fn was_read(file: &File) -> bool {
        file.metadata().ok().and_then(|m| input_at(&m)).is_some()
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("selfplan-input-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("a scratch directory");
        d
    }

    #[test]
    fn a_fifo_a_device_or_a_directory_is_refused_at_once() {
        let d = scratch("special");
        let fifo = d.join("fifo");
        rustix::fs::mkfifoat(
            rustix::fs::CWD,
            &fifo,
            rustix::fs::Mode::from_raw_mode(0o600),
        )
        .expect("a FIFO");
        for (p, what) in [
            (fifo.as_path(), "a FIFO"),
            (Path::new("/dev/null"), "a character device"),
            (d.as_path(), "a directory"),
        ] {
            match read_input(p, FileKind::Scenario) {
                Err(InputError::NotRegular { what: w }) => assert_eq!(w, what),
                other => panic!("{}: {other:?}", p.display()),
            }
        }
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_file_over_its_bound_is_refused_naming_the_bound() {
        let d = scratch("big");
        let p = d.join("key");
        std::fs::write(&p, vec![b'a'; 4 * 1024 + 1]).expect("written");
        let e = read_input(&p, FileKind::RunKey).expect_err("too large");
        assert!(
            e.to_string()
                .contains("4096 bytes, the bound for a run key"),
            "{e}"
        );
        std::fs::write(&p, vec![b'a'; 4 * 1024]).expect("written");
        assert_eq!(
            read_input(&p, FileKind::RunKey).map(|b| b.len()).ok(),
            Some(4096)
        );
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn an_identity_read_again_under_another_path_is_named_by_it() {
        // As when a file removed has its inode reused by another one read later: the entry
        // must follow the path read last, or the new file would pass as never read.
        let d = scratch("moved");
        let (a, b) = (d.join("a.toml"), d.join("b.toml"));
        std::fs::write(&a, "x").expect("written");
        read_input(&a, FileKind::Scenario).expect("read");
        std::fs::rename(&a, &b).expect("renamed");
        read_input(&b, FileKind::Scenario).expect("read");
        let meta = std::fs::metadata(&b).expect("metadata");
        assert_eq!(input_at(&meta), Some(b.clone()));
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_file_read_is_remembered_unless_it_is_a_checkpoint() {
        let d = scratch("remember");
        let (a, b) = (d.join("a.toml"), d.join("b.ck"));
        std::fs::write(&a, "x").expect("written");
        std::fs::write(&b, "x").expect("written");
        read_input(&a, FileKind::Scenario).expect("read");
        read_input(&b, FileKind::Checkpoint).expect("read");
        assert!(was_read(&File::open(&a).expect("open")));
        assert!(!was_read(&File::open(&b).expect("open")));
        std::fs::remove_dir_all(&d).ok();
    }
}
