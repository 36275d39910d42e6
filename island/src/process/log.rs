//! The island's JSON-lines log (`--log DIR`: `island-<n>.jsonl`): one line per [`Note`] of its
//! node (migrants arrived, refused and competing, workers hung, lost or unreachable, islands
//! lost, progress) and per migrant sent by the process. The end-to-end tests read migration
//! from these lines, so their keys are a contract.

use super::IslandError;
use crate::IslandSpec;
use crate::node::Note;
use serde_json::{Value, json};
use std::io::Write as _;
use std::path::PathBuf;

/// The log file, if the run keeps logs; a write that fails is said once and logging stops.
pub(super) struct LogFile {
    id: u32,
    path: PathBuf,
    out: Option<std::io::BufWriter<std::fs::File>>,
}

/// Opens (and empties) a log file as every output is opened: never through a link (a planted
/// `island-<n>.jsonl` link is refused), never a FIFO or device (checked on the open file), never
/// blocking.
fn open_log(path: &std::path::Path) -> std::io::Result<std::fs::File> {
    use rustix::fs::OFlags;
    use std::os::unix::fs::OpenOptionsExt as _;
    let f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .custom_flags((OFlags::NOFOLLOW | OFlags::NONBLOCK | OFlags::CLOEXEC).bits() as i32)
        .open(path)?;
    if !f.metadata()?.file_type().is_file() {
        return Err(std::io::Error::other("not a regular file"));
    }
    f.set_len(0)?;
    Ok(f)
}

impl LogFile {
    /// Island `id`'s log in the run's log directory, if it has one.
    pub fn open(spec: &IslandSpec, id: u32) -> Result<LogFile, IslandError> {
        let Some(dir) = &spec.log_dir else {
            return Ok(LogFile {
                id,
                path: PathBuf::new(),
                out: None,
            });
        };
        let path = dir.join(format!("island-{id}.jsonl"));
        let f = open_log(&path).map_err(|source| IslandError::Log {
            path: path.clone(),
            source,
        })?;
        Ok(LogFile {
            id,
            path,
            out: Some(std::io::BufWriter::new(f)),
        })
    }

    pub fn is_on(&self) -> bool {
        self.out.is_some()
    }

    pub fn write(&mut self, line: Value) {
        if let Some(out) = &mut self.out
            && let Err(e) = writeln!(out, "{line}")
        {
            tracing::error!(island = self.id, "cannot write the island log: {e}");
            self.out = None;
        }
    }

    pub fn flush(&mut self) {
        if let Some(out) = &mut self.out
            && let Err(e) = out.flush()
        {
            tracing::error!(island = self.id, "cannot write the island log: {e}");
            self.out = None;
        }
    }

    /// Writes what is buffered; the error names the file.
    pub fn close(mut self) -> Result<(), IslandError> {
        match self.out.take() {
            Some(mut out) => out.flush().map_err(|source| IslandError::Log {
                path: self.path,
                source,
            }),
            None => Ok(()),
        }
    }
}

/// Microseconds since the Unix epoch, for the migration log's timestamps (one clock for every
/// process of a machine, so a sent and an arrived line give the migrant's latency).
pub(super) fn unix_micros() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

/// What island `id`'s diagnostics (stderr) say of a note, if anything.
pub(super) fn trace(id: u32, note: &Note) {
    match note {
        Note::WorkerHung(w) => tracing::warn!(
            island = id,
            worker = w,
            "worker silent past the deadline: its plans go to the others"
        ),
        Note::WorkerLost { worker, taken_back } => {
            tracing::info!(island = id, worker, resent = taken_back, "worker lost");
        }
        Note::Refused { header, why, .. } => tracing::warn!(
            island = id,
            from = header.island,
            generation = header.generation,
            reason = why.name(),
            "migrant refused: {why}"
        ),
        _ => {}
    }
}

/// Island `id`'s log line for a note.
pub(super) fn line(id: u32, note: Note) -> Value {
    match note {
        Note::WorkerHung(w) => {
            json!({"event": "worker", "island": id, "worker": w, "status": "hung"})
        }
        Note::WorkerLost { worker, taken_back } => json!({
            "event": "worker", "island": id, "worker": worker, "status": "lost",
            "taken_back": taken_back,
        }),
        Note::Undelivered { worker, why } => json!({
            "event": "worker", "island": id, "worker": worker, "status": "undelivered",
            "detail": why,
        }),
        Note::Arrived(h) => json!({
            "event": "arrived", "from": h.island, "to": id, "generation": h.generation,
            "rank": h.rank, "plan_hash": h.plan_hash, "t_us": unix_micros(),
        }),
        Note::Refused {
            header: h,
            plan_hash,
            len,
            why,
        } => {
            let fitness = if h.fitness.is_finite() {
                json!(h.fitness)
            } else {
                json!(h.fitness.to_string())
            };
            json!({
                "event": "received", "from": h.island, "to": id, "generation": h.generation,
                "rank": h.rank, "plan_hash": plan_hash, "fitness": fitness, "len": len,
                "accepted": false, "reason": why.name(), "detail": why.to_string(),
            })
        }
        Note::Received {
            from,
            generation,
            order,
            plan_hash,
            fitness,
            len,
            accepted,
            worst_before,
            reason,
        } => json!({
            "event": "received", "from": from, "to": id, "generation": generation,
            "order": order, "plan_hash": plan_hash, "fitness": fitness, "len": len,
            "accepted": accepted, "worst_before": worst_before, "reason": reason,
        }),
        Note::IslandLost(lost) => json!({"event": "island_lost", "island": id, "lost": lost}),
        Note::Progress {
            generation,
            evaluations,
            best_fitness,
            reached,
        } => json!({
            "event": "progress", "island": id, "generation": generation,
            "evaluations": evaluations, "best_fitness": best_fitness, "reached": reached,
        }),
    }
}
