//! Checkpoints of a search (`selfplan plan --checkpoint FILE`, `selfplan resume FILE`): the
//! whole search state at a barrier generation (every island's population, results, random
//! streams and counters; the best-fitness history), with what the run was made of (the
//! scenario's path and SHA-256, the seed, the search settings, how it ran, the executed prefix of
//! a re-planning) so that a resumed run continues exactly where the saved one was.
//!
//! No migration buffers are kept: a checkpoint is taken after the barrier's exchange, and any
//! migrant sent after it is sent again by the resumed islands. The stop rules need nothing but
//! the islands' state (evaluations, goal, stall), so they are not kept either.
//!
//! The file is `MAGIC`, the format version (u32, little endian), the SHA-256 of the body and the
//! body (postcard). A file of another format version, a damaged one (any byte changed) or one
//! that is not a checkpoint is refused with the reason ([`CheckpointError`]). Encoding and
//! decoding are pure; writing is [`crate::formats::files::write_file`] (a fresh temporary file, fsync, rename).

use crate::formats::planfile::ReplannedFrom;
use crate::run::plan::RunPlan;
use selfplan_island::{Island, SearchSpec};
use selfplan_proto::{Macro, ModuleId};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The first bytes of every checkpoint file.
pub const MAGIC: &[u8; 8] = b"selfplCK";
/// The format version this build writes and reads.
/// Version 2: the run's plain settings ([`RunPlan`]) in place of the command line's flags.
/// Version 3: each island's strategy and climbers in the islands' states and the search.
pub const CHECKPOINT_VERSION: u32 = 5;
const HEADER: usize = 8 + 4 + 32;

/// A search saved at a barrier generation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The scenario file, as given, and its SHA-256 then.
    pub scenario: PathBuf,
    pub scenario_sha256: String,
    pub seed: u64,
    /// Where the plan was to be written.
    pub out: PathBuf,
    /// The search as it ran (islands, GA, stop rules, migration, genes, warm plans).
    pub search: SearchSpec,
    /// How it ran (processes or in process, workers, migration mode, incremental evaluation,
    /// the checkpoint's own file and interval): plain settings, not the command line.
    pub plan: RunPlan,
    /// Modules the robot had executed (a re-planning), and the plan they came from.
    pub prefix: Vec<ModuleId>,
    pub replanned_from: Option<ReplannedFrom>,
    /// Where the robot stood instead of the scenario's start (`plan --start-state`).
    pub start_state: Option<selfplan_sim::StartState>,
    /// Macro modules a library added to the scenario's inventory (`plan --library`), kept
    /// here whole: the library file may have grown since.
    pub library: Vec<Macro>,
    /// The generation every island completed (and exchanged migrants at).
    pub generation: u64,
    /// The islands after `generation`, before they breed the next.
    pub islands: Vec<Island>,
    /// Best fitness over all islands after each generation up to `generation`.
    pub history: Vec<f64>,
    /// (generation, evaluations) when a plan first reached the goal, if one did.
    pub first_success: Option<(u64, u64)>,
    /// Wall time the run had taken, seconds.
    pub elapsed_s: f64,
}

/// Why a checkpoint cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot read {}", path.display())]
    Read {
        path: PathBuf,
        source: crate::formats::files::InputError,
    },
    #[error("{}: not a selfplan checkpoint (it does not start with {MAGIC:?})", path.display())]
    NotACheckpoint { path: PathBuf },
    #[error(
        "{}: checkpoint format version {got}; this selfplan reads version {CHECKPOINT_VERSION}",
        path.display()
    )]
    Version { path: PathBuf, got: u32 },
    #[error("{}: damaged: {why}", path.display())]
    Damaged { path: PathBuf, why: String },
    #[error(
        "{}: saved for scenario {} with SHA-256 {want}; that file now has SHA-256 {got}",
        path.display(),
        scenario.display()
    )]
    Scenario {
        path: PathBuf,
        scenario: PathBuf,
        want: String,
        got: String,
    },
    #[error("{}: {why}", path.display())]
    Mismatch { path: PathBuf, why: String },
    #[error("cannot encode the checkpoint: {0}")]
    Encode(String),
}

impl Checkpoint {
    /// The file's bytes.
    pub fn encode(&self) -> Result<Vec<u8>, CheckpointError> {
        let body = postcard::to_stdvec(self).map_err(|e| CheckpointError::Encode(e.to_string()))?;
        let mut out = Vec::with_capacity(HEADER + body.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
        out.extend_from_slice(&Sha256::digest(&body));
        out.extend_from_slice(&body);
        Ok(out)
    }

    /// Reads a checkpoint from `bytes` (read from `path`, named in errors): the magic, the
    /// version, the checksum and the body, in that order.
    pub fn decode(path: &Path, bytes: &[u8]) -> Result<Checkpoint, CheckpointError> {
        let path = path.to_path_buf();
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            return Err(CheckpointError::NotACheckpoint { path });
        }
        if bytes.len() < HEADER {
            return Err(CheckpointError::Damaged {
                path,
                why: format!("{} bytes, shorter than its header", bytes.len()),
            });
        }
        let mut v = [0u8; 4];
        v.copy_from_slice(&bytes[8..12]);
        let got = u32::from_le_bytes(v);
        if got != CHECKPOINT_VERSION {
            return Err(CheckpointError::Version { path, got });
        }
        let body = &bytes[HEADER..];
        if Sha256::digest(body).as_slice() != &bytes[12..HEADER] {
            return Err(CheckpointError::Damaged {
                path,
                why: "its checksum does not match its contents".into(),
            });
        }
        let ck: Checkpoint = postcard::from_bytes(body).map_err(|e| CheckpointError::Damaged {
            path: path.clone(),
            why: format!("cannot decode it: {e}"),
        })?;
        ck.check(&path)?;
        Ok(ck)
    }

    /// Reads and decodes the checkpoint at `path`.
    pub fn load(path: &Path) -> Result<Checkpoint, CheckpointError> {
        let bytes =
            crate::formats::files::read_input(path, crate::formats::files::FileKind::Checkpoint)
                .map_err(|source| CheckpointError::Read {
                    path: path.to_path_buf(),
                    source,
                })?;
        Checkpoint::decode(path, &bytes)
    }

    /// What a well-formed checkpoint holds together: one island per island of the search, all
    /// at its generation, a history of that length.
    fn check(&self, path: &Path) -> Result<(), CheckpointError> {
        let bad = |why: String| {
            Err(CheckpointError::Mismatch {
                path: path.to_path_buf(),
                why,
            })
        };
        if self.islands.len() != self.search.islands.max(1) as usize {
            return bad(format!(
                "{} islands saved for a search of {}",
                self.islands.len(),
                self.search.islands
            ));
        }
        if let Some((k, i)) = self
            .islands
            .iter()
            .enumerate()
            .find(|(k, i)| i.id() as usize != *k || i.generation() != self.generation)
        {
            return bad(format!(
                "island {} in place {k} is at generation {}, the checkpoint at {}",
                i.id(),
                i.generation(),
                self.generation
            ));
        }
        if self.history.len() as u64 != self.generation {
            return bad(format!(
                "{} generations of history for generation {}",
                self.history.len(),
                self.generation
            ));
        }
        Ok(())
    }

    /// Refuses a scenario whose file is not the one the checkpoint was saved for.
    pub fn check_scenario(&self, path: &Path, sha256: &str) -> Result<(), CheckpointError> {
        if sha256 != self.scenario_sha256 {
            return Err(CheckpointError::Scenario {
                path: path.to_path_buf(),
                scenario: self.scenario.clone(),
                want: self.scenario_sha256.clone(),
                got: sha256.to_string(),
            });
        }
        Ok(())
    }
}

/// Where and how often a search saves itself, and what its checkpoints hold beside the state.
#[derive(Clone, Debug)]
pub struct Saver {
    pub path: PathBuf,
    /// Generations between checkpoints.
    pub every: u64,
    /// Everything but the state.
    pub base: Checkpoint,
    /// Wall time spent before this process (a resumed run's), seconds.
    pub before: f64,
}

impl Saver {
    /// Whether generation `g` is checkpointed.
    pub fn due(&self, g: u64) -> bool {
        self.every > 0 && g > 0 && g.is_multiple_of(self.every)
    }

    /// Writes the checkpoint of generation `g` (these islands, the best-fitness history up to
    /// `g`, the first success, `elapsed_s` of this process) atomically (write, fsync, rename);
    /// the error says why not (the previous checkpoint stays whole).
    pub fn save(
        &self,
        g: u64,
        islands: &[Island],
        history: &[f64],
        first_success: Option<(u64, u64)>,
        elapsed_s: f64,
    ) -> Result<(), String> {
        let ck = Checkpoint {
            generation: g,
            islands: islands.to_vec(),
            history: history.iter().take(g as usize).copied().collect(),
            first_success,
            elapsed_s: self.before + elapsed_s,
            ..self.base.clone()
        };
        ck.encode()
            .map_err(|e| e.to_string())
            .and_then(|bytes| {
                crate::formats::files::write_file(&self.path, &bytes).map_err(|e| e.to_string())
            })
            .map_err(|e| format!("checkpoint of generation {g} not written: {e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use selfplan_island::{GaParams, MigrationPolicy, StopRules, fresh_islands};

    fn sample() -> Checkpoint {
        let search = SearchSpec {
            seed: 9,
            islands: 2,
            ga: GaParams {
                population: 6,
                ..GaParams::default()
            },
            stop: StopRules::default(),
            migration: MigrationPolicy::default(),
            genes: (1..=12).map(ModuleId).collect(),
            warm: vec![vec![ModuleId(3), ModuleId(4)]],
            strategies: vec![selfplan_island::Strategy::Gait],
        };
        Checkpoint {
            scenario: "/s/scenario.toml".into(),
            scenario_sha256: "ab".repeat(32),
            seed: 9,
            out: "/s/plan.json".into(),
            islands: fresh_islands(&search).expect("islands"),
            plan: crate::run::plan::RunPlan {
                islands: search.islands,
                migration: search.migration.clone(),
                incremental: selfplan_sim::IncrementalSpec::default(),
                mode: crate::run::plan::Mode::InProcess { threads: Some(2) },
                checkpoint: None,
                max_evaluations: None,
            },
            search,
            prefix: vec![ModuleId(1)],
            replanned_from: None,
            start_state: Some(selfplan_sim::StartState {
                body_position: [0.0, 0.0, 0.1524],
                body_rpy: [0.0, 0.01, 0.0],
                feet: vec![[0.1, 0.12, 0.0]; 4],
                energy: 1.5,
            }),
            library: vec![Macro {
                id: ModuleId(1001),
                name: "library-crawl".into(),
                modules: vec![ModuleId(1), ModuleId(401)],
            }],
            generation: 0,
            history: Vec::new(),
            first_success: None,
            elapsed_s: 1.5,
        }
    }

    #[test]
    fn a_checkpoint_decodes_to_what_was_encoded() {
        let ck = sample();
        let bytes = ck.encode().expect("encodes");
        assert_eq!(&bytes[..8], MAGIC);
        let back = Checkpoint::decode(Path::new("x"), &bytes).expect("decodes");
        assert_eq!(back, ck);
    }

    #[test]
    fn another_version_a_short_file_and_a_stranger_are_refused_by_name() {
        let bytes = sample().encode().expect("encodes");
        let mut v = bytes.clone();
        v[8..12].copy_from_slice(&7u32.to_le_bytes());
        let e = Checkpoint::decode(Path::new("x"), &v).expect_err("version");
        assert!(matches!(e, CheckpointError::Version { got: 7, .. }), "{e}");
        let e = Checkpoint::decode(Path::new("x"), &bytes[..30]).expect_err("short");
        assert!(matches!(e, CheckpointError::Damaged { .. }), "{e}");
        let e = Checkpoint::decode(Path::new("x"), b"{}").expect_err("stranger");
        assert!(matches!(e, CheckpointError::NotACheckpoint { .. }), "{e}");
        let ck = sample();
        let e = ck
            .check_scenario(Path::new("x"), "cd")
            .expect_err("scenario");
        assert!(e.to_string().contains("SHA-256"), "{e}");
    }

    #[test]
    fn parts_that_do_not_hold_together_are_refused() {
        let mut ck = sample();
        ck.islands.pop();
        let bytes = ck.encode().expect("encodes");
        let e = Checkpoint::decode(Path::new("x"), &bytes).expect_err("one island short");
        assert!(matches!(e, CheckpointError::Mismatch { .. }), "{e}");
        let mut ck = sample();
        ck.history.push(1.0);
        let bytes = ck.encode().expect("encodes");
        assert!(Checkpoint::decode(Path::new("x"), &bytes).is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Any changed byte is refused (the magic, the version or the checksum says so), never
        /// a panic; and any bytes at all decode to an error or a checkpoint, never a panic.
        #[test]
        fn a_changed_byte_is_refused(at in any::<prop::sample::Index>(), flip in 1u8..=255) {
            let mut bytes = sample().encode().expect("encodes");
            let i = at.index(bytes.len());
            bytes[i] ^= flip;
            prop_assert!(Checkpoint::decode(Path::new("x"), &bytes).is_err());
        }

        #[test]
        fn random_bytes_do_not_panic(mut bytes in prop::collection::vec(any::<u8>(), 0..400), magic in any::<bool>()) {
            if magic && bytes.len() >= 8 {
                bytes[..8].copy_from_slice(MAGIC);
            }
            let _ = Checkpoint::decode(Path::new("x"), &bytes);
        }
    }
}
