//! The bounds of a run: fixed upper bounds of every size a flag or a scenario sets, and a check
//! of a run's needs (shared memory, processes, memory) against what this machine has, so a run
//! that cannot fit is refused before anything starts, naming the bound. The arithmetic is pure
//! ([`RunSize::check`] against a [`Machine`]); [`Machine::probe`] reads the machine.

use selfplan_proto::Layout;

/// Islands of one run (all hosts together).
pub const MAX_ISLANDS: u32 = 1024;
/// Sim-worker processes of one host.
pub const MAX_WORKERS: u32 = 256;
/// Evaluation threads of `--in-process`.
pub const MAX_THREADS: usize = 1024;
/// Migrants an island sends each neighbour per migration.
pub const MAX_MIGRANTS: usize = 1024;
/// Generations between migrations.
pub const MAX_INTERVAL: u64 = 1_000_000;
/// Seconds of `--worker-deadline` and `--island-deadline`.
pub const MAX_DEADLINE_S: f64 = 86_400.0;
/// Lost attempts before a plan is quarantined (`--max-tries`).
pub const MAX_TRIES: u32 = 1000;
/// Memory for kept states per sim-worker (`--state-memory`), MiB.
pub const MAX_STATE_MIB: u64 = 65_536;
/// A run file's liveliness lease between hosts (`lease_ms`), milliseconds.
pub const MIN_LEASE_MS: u64 = 100;
pub const MAX_LEASE_MS: u64 = 600_000;
/// Planners of `compare`: beam width and hill climbers.
pub const MAX_BEAM_WIDTH: usize = 100_000;
pub const MAX_CLIMBERS: usize = 100_000;

/// A count that a flag, a scenario key and a service request's key set, with its bounds: one
/// table ([`BOUNDS`]), so the three are refused alike and their errors name the same range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bound {
    /// The command line's flag (`--islands`).
    pub flag: &'static str,
    /// The scenario file's key, if it has one (`islands.count`).
    pub scenario: Option<&'static str>,
    /// The service request's JSON key (`islands`).
    pub request: &'static str,
    pub lo: u64,
    pub hi: u64,
}

impl Bound {
    /// Whether `v` is within the bound.
    pub fn admits(&self, v: u64) -> bool {
        (self.lo..=self.hi).contains(&v)
    }

    /// The allowed range, as the errors say it.
    pub fn range(&self) -> String {
        format!("[{}, {}]", self.lo, self.hi)
    }
}

pub const ISLANDS: Bound = Bound {
    flag: "--islands",
    scenario: Some("islands.count"),
    request: "islands",
    lo: 1,
    hi: MAX_ISLANDS as u64,
};
pub const WORKERS: Bound = Bound {
    flag: "--workers",
    scenario: None,
    request: "workers",
    lo: 1,
    hi: MAX_WORKERS as u64,
};
pub const THREADS: Bound = Bound {
    flag: "--threads",
    scenario: None,
    request: "threads",
    lo: 1,
    hi: MAX_THREADS as u64,
};
pub const INTERVAL: Bound = Bound {
    flag: "--migration-interval",
    scenario: Some("islands.interval"),
    request: "migration_interval",
    lo: 1,
    hi: MAX_INTERVAL,
};
/// At most [`MAX_MIGRANTS`], and at most the population (checked where it is known).
pub const MIGRANTS: Bound = Bound {
    flag: "--migrants",
    scenario: Some("islands.migrants"),
    request: "migrants",
    lo: 0,
    hi: MAX_MIGRANTS as u64,
};
pub const SEED: Bound = Bound {
    flag: "--seed",
    scenario: None,
    request: "seed",
    lo: 0,
    hi: u64::MAX,
};

/// Every bound of the table.
pub const BOUNDS: [&Bound; 6] = [&ISLANDS, &WORKERS, &THREADS, &INTERVAL, &MIGRANTS, &SEED];

/// What a run asks of one host.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunSize {
    /// Islands whose services live on this host (all of the run's on one host).
    pub islands: u32,
    pub workers: u32,
    /// Plans per generation of an island (its population).
    pub batch: u32,
    /// The longest plan (genes).
    pub max_len: u32,
    pub migrants: u32,
    /// Directed migration edges into this host's islands.
    pub links: u32,
    /// Members of every island together, for the memory estimate.
    pub members: u64,
    /// The bound of one sim-worker's kept states (`--state-memory`), bytes; islands keep a
    /// quarter of it each, for the migrants they simulate again.
    pub state_bytes: u64,
}

/// What this machine has; `None` where it could not be read (that check is skipped).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Machine {
    /// Bytes free on `/dev/shm`, where iceoryx2 keeps its segments.
    pub shm_free: Option<u64>,
    /// Processes this user may still start (`RLIMIT_NPROC` minus those running).
    pub processes_free: Option<u64>,
    /// Bytes of memory available (`MemAvailable`).
    pub memory_available: Option<u64>,
    /// The largest file this process may write (`ulimit -f`), if limited: iceoryx2's
    /// segments are files in `/dev/shm`, sized when they are made.
    pub file_size_limit: Option<u64>,
}

/// A run that does not fit this machine.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LimitError {
    #[error(
        "the run needs about {} MiB of shared memory in /dev/shm ({islands} islands, {workers} sim-workers, plans up to {max_len} modules) but {} MiB are free: use fewer islands or workers, a shorter ga.max_length, or a larger /dev/shm",
        needed / MIB, free / MIB
    )]
    SharedMemory {
        needed: u64,
        free: u64,
        islands: u32,
        workers: u32,
        max_len: u32,
    },
    #[error(
        "the run starts {needed} processes but this user may start only {free} more (ulimit -u): use fewer islands or workers"
    )]
    Processes { needed: u64, free: u64 },
    #[error(
        "the populations and kept states need about {} MiB of memory but {} MiB are available: use fewer islands or workers, a smaller ga.population, a shorter ga.max_length or a smaller --state-memory",
        needed / MIB, free / MIB
    )]
    Memory { needed: u64, free: u64 },
    #[error(
        "the run's shared-memory segments are files of up to about {} KiB in /dev/shm, but ulimit -f allows {} KiB: raise it (ulimit -f unlimited) or plan --in-process",
        needed / 1024, limit / 1024
    )]
    FileSize { needed: u64, limit: u64 },
}

const MIB: u64 = 1 << 20;

impl RunSize {
    /// This host's share of a run laid out as `layout`.
    pub fn of(layout: &Layout, islands: u32, links: u32) -> RunSize {
        RunSize {
            islands,
            workers: layout.workers,
            batch: layout.batch,
            max_len: layout.max_len,
            migrants: layout.migrants,
            links,
            members: u64::from(islands) * u64::from(layout.batch),
            state_bytes: 0,
        }
    }

    /// The same, with kept states of `bytes` per sim-worker.
    pub fn with_state(self, bytes: u64) -> RunSize {
        RunSize {
            state_bytes: bytes,
            ..self
        }
    }

    /// Bytes of `/dev/shm` the run's iceoryx2 services touch on this host. Their segments are
    /// far larger (room for every subscriber's buffers: an island's `best` publisher alone has
    /// 4096 samples of the longest plan) but tmpfs gives a page only when it is first touched,
    /// and a run touches few of them: its management structures per island, per worker, per
    /// island and worker pair, per member of a batch and worker, per inbox link and migrant, and
    /// the few plans in flight. Fitted to `du -sk /dev/shm` (pages in use) on the calibration
    /// runs (BENCHMARKS, "Shared memory"; flat over a 90 s run, and within 15 % whatever the
    /// plans' length), then a quarter and 2 MiB added: at 1.3 to 1.6 times the use measured.
    /// A page touched past the free space is a SIGBUS, hence the margin.
    pub fn shm_needed(&self) -> u64 {
        let islands = u64::from(self.islands);
        let workers = u64::from(self.workers);
        let batch = u64::from(self.batch.max(1));
        // In tenths of a KiB, so every coefficient is an integer.
        let tenths = islands * 13_250
            + workers * 2_600
            + islands * workers * 370
            + islands * batch * (22 + 11 * workers)
            + islands * u64::from(self.max_len)
            + u64::from(self.links) * 190 * (u64::from(self.migrants) + 1);
        tenths * 1024 / 10 * 5 / 4 + 2 * MIB
    }

    /// Processes the run starts on this host: islands, workers and room for one restarted
    /// worker each.
    pub fn processes(&self) -> u64 {
        u64::from(self.islands) + 2 * u64::from(self.workers)
    }

    /// Bytes the populations hold (each member's plan twice, parents and children, and its
    /// evaluation), and the kept states at their bound (every worker's, a quarter of that for
    /// each island).
    pub fn memory_needed(&self) -> u64 {
        let states = self
            .state_bytes
            .saturating_mul(u64::from(self.workers) + u64::from(self.islands).div_ceil(4));
        (self.members * (2 * 2 * u64::from(self.max_len) + 512)).saturating_add(states)
    }

    /// Checks the run against what `machine` has.
    /// Bytes of the run's largest iceoryx2 segment (its size when made, touched or not): an
    /// island's `best` publisher (4096 samples) or a worker's `work` service (its share of
    /// every island's batches), a sample the longest plan and its header.
    pub fn largest_segment(&self) -> u64 {
        let sample = 2 * u64::from(self.max_len) + 900;
        let work = u64::from(self.islands) * (33 * u64::from(self.batch.max(1)) / 10 + 12);
        sample * work.max(4096)
    }

    pub fn check(&self, machine: &Machine) -> Result<(), LimitError> {
        if let Some(limit) = machine.file_size_limit {
            let needed = self.largest_segment();
            if needed > limit {
                return Err(LimitError::FileSize { needed, limit });
            }
        }
        if let Some(free) = machine.shm_free {
            let needed = self.shm_needed();
            if needed > free {
                return Err(LimitError::SharedMemory {
                    needed,
                    free,
                    islands: self.islands,
                    workers: self.workers,
                    max_len: self.max_len,
                });
            }
        }
        if let Some(free) = machine.processes_free {
            let needed = self.processes();
            if needed > free {
                return Err(LimitError::Processes { needed, free });
            }
        }
        if let Some(free) = machine.memory_available {
            let needed = self.memory_needed();
            if needed > free / 2 {
                return Err(LimitError::Memory { needed, free });
            }
        }
        Ok(())
    }
}

impl Machine {
    /// Reads this machine: `/dev/shm`'s free space, the user's process limit and count, the
    /// available memory.
    pub fn probe() -> Machine {
        Machine {
            shm_free: shm_free(),
            processes_free: processes_free(),
            memory_available: memory_available(),
            file_size_limit: rustix::process::getrlimit(rustix::process::Resource::Fsize).current,
        }
    }
}

fn shm_free() -> Option<u64> {
    let s = rustix::fs::statvfs("/dev/shm").ok()?;
    Some(s.f_bavail.saturating_mul(s.f_frsize))
}

fn processes_free() -> Option<u64> {
    let limit = rustix::process::getrlimit(rustix::process::Resource::Nproc).current?;
    let uid = rustix::process::getuid().as_raw();
    let mut mine = 0u64;
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let is_pid = e
            .file_name()
            .to_str()
            .is_some_and(|n| n.bytes().all(|b| b.is_ascii_digit()));
        if is_pid && rustix::fs::stat(e.path()).is_ok_and(|s| s.st_uid == uid) {
            mine += 1;
        }
    }
    Some(limit.saturating_sub(mine))
}

fn memory_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn size(islands: u32, workers: u32, batch: u32, max_len: u32) -> RunSize {
        RunSize {
            islands,
            workers,
            batch,
            max_len,
            migrants: 2,
            links: islands,
            members: u64::from(islands) * u64::from(batch),
            state_bytes: 0,
        }
    }

    /// The estimate is above every use measured (BENCHMARKS, "Shared memory": pages of
    /// `/dev/shm` in use 8 s into a run) and within twice it.
    #[test]
    fn shm_estimate_covers_measured_use_within_twice() {
        // (islands, workers, population, max_length, links, migrants, KiB in use)
        let measured = [
            (4, 2, 40, 800, 4, 2, 7_092u64),
            (16, 2, 40, 800, 16, 2, 27_056),
            (32, 2, 40, 800, 32, 2, 53_960),
            (64, 2, 40, 800, 64, 2, 109_508),
            (4, 8, 40, 800, 4, 2, 10_516),
            (4, 16, 40, 800, 4, 2, 15_216),
            (16, 8, 40, 800, 16, 2, 36_348),
            (4, 2, 400, 800, 4, 2, 13_480),
            (16, 2, 400, 800, 16, 2, 51_520),
            (16, 2, 40, 3200, 16, 2, 30_588),
            (4, 8, 400, 800, 4, 2, 26_548),
            (16, 2, 40, 800, 240, 2, 39_564),
            (32, 2, 40, 800, 992, 2, 108_036),
            (16, 2, 40, 800, 16, 30, 35_504),
        ];
        for (i, w, b, l, links, m, kib) in measured {
            let s = RunSize {
                links,
                migrants: m,
                ..size(i, w, b, l)
            };
            let got = s.shm_needed();
            let real = kib * 1024;
            assert!(got > real, "{s:?}: {got} < {real}");
            assert!(got <= 2 * real, "{s:?}: {got} over twice {real}");
        }
    }

    #[test]
    fn a_run_too_big_for_the_machine_is_refused_naming_the_bound() {
        let s = size(4, 2, 40, 800);
        let small = Machine {
            shm_free: Some(4 * MIB),
            ..Machine::default()
        };
        let e = s.check(&small).unwrap_err();
        assert!(matches!(e, LimitError::SharedMemory { free, .. } if free == 4 * MIB));
        assert!(e.to_string().contains("/dev/shm"), "{e}");
        let few = Machine {
            processes_free: Some(5),
            ..Machine::default()
        };
        assert_eq!(
            s.check(&few),
            Err(LimitError::Processes { needed: 8, free: 5 })
        );
        let big = Machine {
            shm_free: Some(1 << 40),
            processes_free: Some(10_000),
            memory_available: Some(1 << 36),
            file_size_limit: None,
        };
        // ulimit -f 4 (4 KiB): iceoryx2's segments cannot be made.
        let tiny = Machine {
            file_size_limit: Some(4096),
            ..big
        };
        let e = s.check(&tiny).unwrap_err();
        assert!(matches!(e, LimitError::FileSize { limit: 4096, .. }), "{e}");
        assert!(e.to_string().contains("ulimit -f"), "{e}");
        assert_eq!(s.check(&big), Ok(()));
        assert_eq!(s.check(&Machine::default()), Ok(()));
        // Kept states count: 2 workers and 1 island's quarter at 16 GiB each do not fit 64 GiB.
        let states = s.with_state(16 << 30);
        let e = states.check(&big).unwrap_err();
        assert!(matches!(e, LimitError::Memory { .. }), "{e}");
        assert!(e.to_string().contains("--state-memory"), "{e}");
    }
}
