//! The library of learned gaits and macros (`learn --library FILE` grows it, `plan --library
//! FILE` uses it): TOML `[[entry]]` tables, each a sequence of primitive modules with its kind
//! (a gait cycle or a macro), where it was learned and how often it helped. Parsing,
//! validation, merging and encoding; the only I/O is reading and writing the file whole.

use crate::formats::files::{FileKind, read_input_text};
use selfplan_proto::{FIRST_MACRO_ID, Inventory, ModuleId};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The format version this selfplan reads and writes.
pub const LIBRARY_VERSION: u32 = 1;
/// The most entries a library holds (far above any learned one; a bound on what a file costs).
pub const MAX_ENTRIES: usize = 4096;
/// The longest entry, in primitive modules.
pub const MAX_ENTRY_MODULES: usize = 1000;
/// The most origins kept per entry (the earliest ones; `found` counts them all).
pub const MAX_ORIGINS: usize = 64;

/// What an entry is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EntryKind {
    /// A gait cycle: run where it was found, it returns every limb to its contact and to where
    /// it stood relative to the body, the body moved and not turned: it can be repeated.
    Gait,
    /// Any other repeated pattern (a riser's climb, a body shift).
    Macro,
}

impl EntryKind {
    /// The word the file uses.
    pub fn name(self) -> &'static str {
        match self {
            EntryKind::Gait => "gait",
            EntryKind::Macro => "macro",
        }
    }
}

/// Where an entry was learned.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Origin {
    /// The scenario's name and the SHA-256 of its file.
    pub scenario: String,
    pub sha256: String,
    /// The seed whose best plan it was mined from, and that plan's fitness.
    pub seed: u64,
    pub fitness: f64,
}

/// One learned sequence.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    pub name: String,
    pub kind: EntryKind,
    /// Primitive module ids (the paper's numbers), in order.
    pub modules: Vec<u16>,
    /// Times it was learned (on any scenario).
    pub found: u64,
    /// Searches with it in their inventory whose best plan reached the goal executing it.
    pub helped: u64,
    /// Searches with it in their inventory (`helped` of `tried`).
    pub tried: u64,
    #[serde(default, rename = "origin")]
    pub origins: Vec<Origin>,
}

impl Entry {
    /// The modules as ids.
    pub fn ids(&self) -> Vec<ModuleId> {
        self.modules.iter().copied().map(ModuleId).collect()
    }
}

/// A library file's content.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Library {
    pub format: u32,
    #[serde(default, rename = "entry")]
    pub entries: Vec<Entry>,
}

/// Why a library file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum LibraryError {
    #[error("cannot read {}", path.display())]
    Read {
        path: PathBuf,
        source: crate::formats::files::InputError,
    },
    #[error("cannot write {}", path.display())]
    Write {
        path: PathBuf,
        source: crate::formats::files::OutputError,
    },
    #[error("{}: {message}", path.display())]
    Parse { path: PathBuf, message: String },
    #[error("{}: {key} = {value}: {reason}", path.display())]
    Invalid {
        path: PathBuf,
        key: String,
        value: String,
        reason: String,
    },
}

impl Library {
    /// An empty library.
    pub fn new() -> Library {
        Library {
            format: LIBRARY_VERSION,
            entries: Vec::new(),
        }
    }

    /// Parses and validates library text (`path` names it in errors): the format version,
    /// at most [`MAX_ENTRIES`] entries, each named once, of 1..=[`MAX_ENTRY_MODULES`]
    /// primitive modules of the paper's inventory, its modules not another entry's,
    /// `helped <= tried`, finite fitness.
    pub fn parse(text: &str, path: &Path) -> Result<Library, LibraryError> {
        let lib: Library = toml::from_str(text).map_err(|e| LibraryError::Parse {
            path: path.into(),
            message: e.to_string(),
        })?;
        let bad = |key: String, value: String, reason: &str| LibraryError::Invalid {
            path: path.into(),
            key,
            value,
            reason: reason.into(),
        };
        if lib.format != LIBRARY_VERSION {
            return Err(bad(
                "format".into(),
                lib.format.to_string(),
                &format!("this selfplan reads library format {LIBRARY_VERSION}"),
            ));
        }
        if lib.entries.len() > MAX_ENTRIES {
            return Err(bad(
                "entry".into(),
                format!("{} entries", lib.entries.len()),
                &format!("at most {MAX_ENTRIES}"),
            ));
        }
        let paper = Inventory::paper();
        for (i, e) in lib.entries.iter().enumerate() {
            let key = |k: &str| format!("entry[{i}].{k}");
            if e.name.trim().is_empty() || e.name.len() > 200 {
                return Err(bad(
                    key("name"),
                    format!("{:?}", e.name),
                    "1 to 200 characters, not blank",
                ));
            }
            if e.modules.is_empty() || e.modules.len() > MAX_ENTRY_MODULES {
                return Err(bad(
                    key("modules"),
                    format!("{} modules", e.modules.len()),
                    &format!("1 to {MAX_ENTRY_MODULES} modules"),
                ));
            }
            if let Some((j, m)) = e
                .modules
                .iter()
                .enumerate()
                .find(|(_, m)| **m >= FIRST_MACRO_ID || !paper.contains(ModuleId(**m)))
            {
                return Err(bad(
                    format!("entry[{i}].modules[{j}]"),
                    m.to_string(),
                    "not a primitive module of the paper's Table 1",
                ));
            }
            if e.helped > e.tried {
                return Err(bad(
                    key("helped"),
                    e.helped.to_string(),
                    &format!("at most tried ({})", e.tried),
                ));
            }
            if let Some(o) = e.origins.iter().find(|o| !o.fitness.is_finite()) {
                return Err(bad(
                    key("origin.fitness"),
                    o.fitness.to_string(),
                    "a finite number",
                ));
            }
            if let Some(k) = lib.entries[..i].iter().position(|x| x.name == e.name) {
                return Err(bad(
                    key("name"),
                    format!("{:?}", e.name),
                    &format!("entry[{k}] has that name"),
                ));
            }
            if let Some(k) = lib.entries[..i].iter().position(|x| x.modules == e.modules) {
                return Err(bad(
                    key("modules"),
                    format!("{:?}", e.modules),
                    &format!("entry[{k}] has those modules"),
                ));
            }
        }
        Ok(lib)
    }

    /// Reads and validates a library file.
    pub fn load(path: &Path) -> Result<Library, LibraryError> {
        let text =
            read_input_text(path, FileKind::Library).map_err(|source| LibraryError::Read {
                path: path.into(),
                source,
            })?;
        Library::parse(&text, path)
    }

    /// The library as the file holds it.
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self).unwrap_or_default();
        format!(
            "# selfplan library of learned gaits and macros (selfplan learn --library; plan --library).\n{body}"
        )
    }

    /// Writes the library whole (as every output is written).
    pub fn write(&self, path: &Path) -> Result<(), LibraryError> {
        crate::formats::files::write_file(path, self.to_toml().as_bytes()).map_err(|source| {
            LibraryError::Write {
                path: path.into(),
                source,
            }
        })
    }

    /// Adds what a `learn` found: an entry with these modules is found once more (its origin
    /// kept, up to [`MAX_ORIGINS`]), a new one joins under `name` (made unique with a suffix).
    /// Returns the entry's index. A full library ([`MAX_ENTRIES`]) keeps what it has and
    /// returns `None`.
    pub fn add_found(
        &mut self,
        name: &str,
        kind: EntryKind,
        modules: &[ModuleId],
        origin: Origin,
    ) -> Option<usize> {
        let ids: Vec<u16> = modules.iter().map(|m| m.get()).collect();
        if let Some(i) = self.entries.iter().position(|e| e.modules == ids) {
            let e = &mut self.entries[i];
            e.found += 1;
            if e.origins.len() < MAX_ORIGINS {
                e.origins.push(origin);
            }
            return Some(i);
        }
        if self.entries.len() >= MAX_ENTRIES {
            return None;
        }
        let mut unique = name.to_string();
        let mut n = 2;
        while self.entries.iter().any(|e| e.name == unique) {
            unique = format!("{name}-{n}");
            n += 1;
        }
        self.entries.push(Entry {
            name: unique,
            kind,
            modules: ids,
            found: 1,
            helped: 0,
            tried: 0,
            origins: vec![origin],
        });
        Some(self.entries.len() - 1)
    }

    /// Counts searches that had the entry with these modules: `tried` of them, `helped` reached
    /// the goal executing it. Nothing for modules no entry has.
    pub fn record_use(&mut self, modules: &[ModuleId], tried: u64, helped: u64) {
        let ids: Vec<u16> = modules.iter().map(|m| m.get()).collect();
        if let Some(e) = self.entries.iter_mut().find(|e| e.modules == ids) {
            e.tried += tried;
            e.helped += helped.min(tried);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn origin() -> Origin {
        Origin {
            scenario: "walk".into(),
            sha256: "ab".into(),
            seed: 3,
            fitness: 108.5,
        }
    }

    fn ids(v: &[u16]) -> Vec<ModuleId> {
        v.iter().copied().map(ModuleId).collect()
    }

    #[test]
    fn a_library_written_reads_back_the_same() {
        let mut lib = Library::new();
        let i = lib.add_found("crawl", EntryKind::Gait, &ids(&[1, 401, 301, 2]), origin());
        assert_eq!(i, Some(0));
        lib.record_use(&ids(&[1, 401, 301, 2]), 5, 3);
        lib.add_found("climb", EntryKind::Macro, &ids(&[201, 101]), origin());
        let text = lib.to_toml();
        let back = Library::parse(&text, Path::new("lib.toml")).expect("parses");
        assert_eq!(back, lib);
        assert_eq!(back.entries[0].helped, 3);
        assert_eq!(back.entries[0].tried, 5);
    }

    #[test]
    fn the_same_modules_found_again_count_once_more_and_names_stay_unique() {
        let mut lib = Library::new();
        lib.add_found("a", EntryKind::Macro, &ids(&[1, 2]), origin());
        assert_eq!(
            lib.add_found("b", EntryKind::Macro, &ids(&[1, 2]), origin()),
            Some(0)
        );
        assert_eq!(lib.entries[0].found, 2);
        assert_eq!(lib.entries[0].origins.len(), 2);
        lib.add_found("a", EntryKind::Macro, &ids(&[2, 1]), origin());
        assert_eq!(lib.entries[1].name, "a-2");
        // Help is never more than the tries.
        lib.record_use(&ids(&[2, 1]), 1, 4);
        assert_eq!(lib.entries[1].helped, 1);
    }

    #[test]
    fn bad_libraries_are_refused_naming_the_key() {
        let p = Path::new("lib.toml");
        let entry = |modules: &str, extra: &str| {
            format!(
                "format = 1\n[[entry]]\nname = \"x\"\nkind = \"gait\"\nmodules = {modules}\nfound = 1\nhelped = 0\ntried = 0\n{extra}"
            )
        };
        for (text, key) in [
            ("format = 2\n".to_string(), "format"),
            (entry("[]", ""), "entry[0].modules"),
            (entry("[1, 1001]", ""), "entry[0].modules[1]"),
            (entry("[1, 9]", ""), "entry[0].modules[1]"),
            (
                entry("[1]", "").replace("helped = 0", "helped = 2"),
                "entry[0].helped",
            ),
            (
                format!("{}{}", entry("[1]", ""), &entry("[2]", "")[11..]),
                "entry[1].name",
            ),
        ] {
            let e = Library::parse(&text, p).expect_err(&text).to_string();
            assert!(e.contains(key), "{text}: {e}");
        }
        for text in [
            "format = 1\n[[entry]]\nname = 3\n",
            "format = 1\nbogus = 1\n",
            "not toml",
        ] {
            let e = Library::parse(text, p).expect_err(text).to_string();
            assert!(e.starts_with("lib.toml: "), "{e}");
        }
    }
}
