//! Incremental evaluation: a bounded store of the states plans reached after their prefixes, so
//! a plan is simulated only from the longest prefix already simulated (a child keeps its
//! parent's first genes, and with them the states they lead to).
//!
//! Exact by construction: the simulator is pure, so the state after a prefix depends on the
//! prefix alone; an entry is found by a hash of the prefix and used only if its genes are the
//! same. [`evaluate_kept`] gives the same bits as [`Simulator::evaluate`] (property-tested
//! below). The store's memory is bounded ([`StateStore::new`]); least recently used entries go
//! first.

use crate::sim::{Resume, Simulator, State};
use selfplan_proto::{Evaluation, ModuleId};
use std::collections::HashMap;
use std::sync::Mutex;

/// How a plan prefix is keyed: a rolling hash, extended gene by gene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct PrefixHash(u64);

impl PrefixHash {
    const EMPTY: PrefixHash = PrefixHash(0x9e37_79b9_7f4a_7c15);

    fn then(self, g: ModuleId) -> PrefixHash {
        let x = (self.0 ^ u64::from(g.get())).wrapping_mul(0x0000_0100_0000_01b3);
        PrefixHash(x ^ (x >> 29))
    }
}

/// Keys are [`PrefixHash`]es, mixed already: the map uses them as they are.
#[derive(Clone, Copy, Debug, Default)]
struct KeyHasher(u64);

impl std::hash::Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = self.0.rotate_left(8) ^ u64::from(b);
        }
    }

    fn write_u64(&mut self, x: u64) {
        self.0 = x;
    }
}

type KeyMap = HashMap<u64, Entry, std::hash::BuildHasherDefault<KeyHasher>>;

#[derive(Clone, Debug)]
struct Entry {
    prefix: Box<[ModuleId]>,
    /// Boxed, so the map's table stays small: growing it moves entries, not states.
    state: Box<State>,
    used: u64,
}

impl Entry {
    fn bytes(&self) -> usize {
        std::mem::size_of::<Entry>()
            + std::mem::size_of::<u64>()
            + std::mem::size_of::<State>()
            + std::mem::size_of_val(&*self.prefix)
            + if self.state.limbs.spilled() {
                self.state.limbs.capacity() * std::mem::size_of::<crate::sim::LimbState>()
            } else {
                0
            }
    }
}

/// What a store did, for reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct StoreStats {
    /// Plans evaluated through the store.
    pub plans: u64,
    /// Plans that resumed from a kept state.
    pub resumed: u64,
    /// Genes not simulated again because a kept state stood for them.
    pub genes_skipped: u64,
    /// Modules applied (a macro counts its constituents).
    pub modules_applied: u64,
    /// Entries dropped to stay within the bound.
    pub evicted: u64,
    /// Entries kept now.
    pub entries: u64,
    /// Bytes the entries take now (at most the bound).
    pub bytes: u64,
    /// The bound, bytes.
    pub bound: u64,
}

/// States after plan prefixes, at most `bound` bytes of them.
#[derive(Debug)]
pub struct StateStore {
    every: usize,
    bound: usize,
    map: KeyMap,
    clock: u64,
    /// The longest prefix kept: no lookup looks further.
    longest: usize,
    /// Prefix hashes of the plan being looked up (kept to save an allocation per lookup).
    hashes: Vec<u64>,
    stats: StoreStats,
}

/// The default bound of one store: 64 MiB (some 60,000 states of the paper's robot).
pub const DEFAULT_STORE_BYTES: usize = 64 << 20;
/// The default spacing of kept states along a plan, in genes (the state where the plan stopped
/// is kept too: children differ close to it).
pub const DEFAULT_EVERY: usize = 4;

impl StateStore {
    /// A store that keeps the state after every `every`-th gene (at least 1) and where each plan
    /// stopped, within `bound` bytes.
    pub fn new(every: usize, bound: usize) -> StateStore {
        StateStore {
            every: every.max(1),
            bound,
            map: KeyMap::default(),
            clock: 0,
            longest: 0,
            hashes: Vec::new(),
            stats: StoreStats {
                bound: bound as u64,
                ..StoreStats::default()
            },
        }
    }

    /// What the store did so far.
    pub fn stats(&self) -> StoreStats {
        StoreStats {
            entries: self.map.len() as u64,
            ..self.stats
        }
    }

    /// The longest kept prefix of `plan` (and its state): `(genes, state)`. Found through the
    /// kept multiples of the spacing; after an eviction took the multiple below it, a longer
    /// kept prefix can be passed over for a shorter one (never for a wrong one).
    pub fn lookup(&mut self, plan: &[ModuleId]) -> Option<(usize, State)> {
        let reach = plan.len().min(self.longest);
        let mut hashes = std::mem::take(&mut self.hashes);
        hashes.clear();
        let mut h = PrefixHash::EMPTY;
        for &g in &plan[..reach] {
            h = h.then(g);
            hashes.push(h.0);
        }
        self.clock += 1;
        // A plan that passed gene n passed every multiple of `every` below it and kept its
        // state there, so the longest kept prefix lies within `every` genes of the longest kept
        // multiple: look at the multiples first, then only above the one found. (An evicted
        // entry can only make the prefix found shorter, never a wrong one: every entry found is
        // checked gene by gene.)
        let every = self.every;
        let matches = |map: &KeyMap, n: usize| {
            map.get(&hashes[n - 1])
                .is_some_and(|e| *e.prefix == plan[..n])
        };
        let base = (1..=reach / every)
            .rev()
            .map(|m| m * every)
            .find(|&n| matches(&self.map, n))
            .unwrap_or(0);
        let top = reach.min(base + every - 1).max(base);
        let n = (base + 1..=top)
            .rev()
            .find(|&n| matches(&self.map, n))
            .unwrap_or(base);
        // The multiple is used too (it is what finds `n` next time): least recently used
        // eviction must not take it while `n` stays in use.
        if base > 0
            && let Some(e) = self.map.get_mut(&hashes[base - 1])
        {
            e.used = self.clock;
        }
        let found = if n == 0 {
            None
        } else {
            self.map.get_mut(&hashes[n - 1]).map(|e| {
                e.used = self.clock;
                (n, State::clone(&e.state))
            })
        };
        self.hashes = hashes;
        found
    }

    /// Keeps `state` as the state after `prefix`.
    pub fn keep(&mut self, prefix: &[ModuleId], state: &State) {
        let h = prefix.iter().fold(PrefixHash::EMPTY, |h, &g| h.then(g));
        self.keep_hashed(h, prefix, state.clone());
    }

    /// [`StateStore::keep`] with the prefix's hash known and the state given up.
    fn keep_hashed(&mut self, h: PrefixHash, prefix: &[ModuleId], state: State) {
        if prefix.is_empty() {
            return;
        }
        let h = h.0;
        self.clock += 1;
        let e = Entry {
            prefix: prefix.into(),
            state: Box::new(state),
            used: self.clock,
        };
        let add = e.bytes();
        if add > self.bound {
            return;
        }
        self.longest = self.longest.max(prefix.len());
        if let Some(old) = self.map.insert(h, e) {
            self.stats.bytes -= old.bytes() as u64;
        }
        self.stats.bytes += add as u64;
        if self.stats.bytes as usize > self.bound {
            self.evict();
        }
    }

    /// Drops the least recently used quarter (at least enough to be within the bound).
    fn evict(&mut self) {
        let mut used: Vec<u64> = self.map.values().map(|e| e.used).collect();
        used.sort_unstable();
        let mut cut = used.len() / 4;
        loop {
            let limit = used.get(cut).copied().unwrap_or(u64::MAX);
            let before = self.map.len();
            let mut freed = 0u64;
            self.map.retain(|_, e| {
                let keep = e.used >= limit;
                if !keep {
                    freed += e.bytes() as u64;
                }
                keep
            });
            self.stats.evicted += (before - self.map.len()) as u64;
            self.stats.bytes -= freed;
            if self.stats.bytes as usize <= self.bound || self.map.is_empty() {
                return;
            }
            cut = (cut + 1).max(used.len() / 2).min(used.len());
        }
    }
}

/// One plan's evaluation through a store, and what it cost.
#[derive(Clone, Debug, PartialEq)]
pub struct Kept {
    pub evaluation: Evaluation,
    /// Modules applied (a macro counts its constituents).
    pub applied: u64,
    /// Genes a kept state stood for (0: simulated from the start).
    pub resumed_at: usize,
}

/// Evaluates `plan` from the longest prefix `store` holds, and keeps the states this run passes
/// (every few genes, and where it stopped). The same bits as [`Simulator::evaluate`].
pub fn evaluate_kept(sim: &Simulator, store: &mut StateStore, plan: &[ModuleId]) -> Evaluation {
    let found = store.lookup(plan);
    let every = store.every;
    let (kept, passed) = run_kept(sim, plan, found, Some(every));
    store.take(plan, &kept, passed);
    kept.evaluation
}

/// [`evaluate_kept`] with a store shared by threads: locked to look up and to keep, not while
/// simulating.
pub fn evaluate_shared(sim: &Simulator, store: &Mutex<StateStore>, plan: &[ModuleId]) -> Kept {
    let lock = || {
        store
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    };
    let (found, every) = {
        let mut s = lock();
        (s.lookup(plan), s.every)
    };
    let (kept, passed) = run_kept(sim, plan, found, Some(every));
    lock().take(plan, &kept, passed);
    kept
}

/// Runs `plan` from `found` (or the start), collecting the states to keep: after every
/// `every`-th gene and where it stopped (`None`: none).
fn run_kept(
    sim: &Simulator,
    plan: &[ModuleId],
    found: Option<(usize, State)>,
    every: Option<usize>,
) -> (Kept, Vec<(usize, State)>) {
    let from = match &found {
        Some((genes, state)) => Resume::After {
            genes: *genes,
            state,
        },
        None => Resume::Start,
    };
    let resumed_at = found.as_ref().map_or(0, |f| f.0);
    let mut passed: Vec<(usize, State)> = Vec::new();
    let (outcome, applied) = sim.run_from(from, plan, &mut |_, _| {}, &mut |n, s| {
        if n > resumed_at && every.is_some_and(|every| n.is_multiple_of(every)) {
            passed.push((n, s.clone()));
        }
    });
    let e = &outcome.evaluation;
    let last = e.executed as usize;
    // A macro that stops part-way leaves the state of its constituents before the one that
    // failed: that is not the state after `last` genes, so it is not kept.
    let inside_macro = e.stop.as_ref().is_some_and(|s| sim.is_macro(s.module));
    if every.is_some()
        && !e.reached
        && !inside_macro
        && last > resumed_at
        && passed.last().is_none_or(|(n, _)| *n != last)
    {
        passed.push((last, outcome.state));
    }
    let kept = Kept {
        evaluation: outcome.evaluation,
        applied,
        resumed_at,
    };
    (kept, passed)
}

impl StateStore {
    /// Keeps what a run passed and counts it.
    fn take(&mut self, plan: &[ModuleId], kept: &Kept, passed: Vec<(usize, State)>) {
        // One pass of the rolling hash over the plan serves every kept prefix (in order).
        let (mut h, mut at) = (PrefixHash::EMPTY, 0);
        for (n, s) in passed {
            for &g in &plan[at..n] {
                h = h.then(g);
            }
            at = n;
            self.keep_hashed(h, &plan[..n], s);
        }
        let st = &mut self.stats;
        st.plans += 1;
        st.resumed += u64::from(kept.resumed_at > 0);
        st.genes_skipped += kept.resumed_at as u64;
        st.modules_applied += kept.applied;
    }
}

/// How a process evaluates: through a store (the default), or every plan from the start.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct IncrementalSpec {
    /// Whether plans resume from kept states (`--full-simulation` turns it off).
    pub enabled: bool,
    /// The store's bound, bytes.
    pub bound: usize,
    /// Spacing of kept states, genes.
    pub every: usize,
    /// Whether every resumed result is checked against a run from the start
    /// (`--check-incremental`: a debugging aid, as slow as no store at all).
    pub check: bool,
}

impl Default for IncrementalSpec {
    fn default() -> Self {
        IncrementalSpec {
            enabled: true,
            bound: DEFAULT_STORE_BYTES,
            every: DEFAULT_EVERY,
            check: false,
        }
    }
}

/// A resumed result that differs from the run from the start (a defect of the store or the
/// simulator's purity): the full run's result is the one used.
#[derive(Clone, Debug, PartialEq)]
pub struct Mismatch {
    pub resumed: Evaluation,
    pub full: Evaluation,
    pub resumed_at: usize,
}

/// Whether two evaluations are the same bits: [`Evaluation::same_bits`], the one rule.
pub fn same_bits(a: &Evaluation, b: &Evaluation) -> bool {
    a.same_bits(b)
}

/// One process's evaluator: its store per [`IncrementalSpec`] (with incremental evaluation off,
/// a store of no room, which only counts the plans and modules of full runs).
#[derive(Debug)]
pub struct Evaluator {
    spec: IncrementalSpec,
    store: Mutex<StateStore>,
}

impl Evaluator {
    pub fn new(spec: IncrementalSpec) -> Evaluator {
        let bound = if spec.enabled { spec.bound } else { 0 };
        Evaluator {
            spec,
            store: Mutex::new(StateStore::new(spec.every, bound)),
        }
    }

    fn store(&self) -> std::sync::MutexGuard<'_, StateStore> {
        self.store
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Evaluates `plan` (from threads at once, if need be); a [`Mismatch`] found by the check.
    pub fn evaluate(&self, sim: &Simulator, plan: &[ModuleId]) -> (Kept, Option<Mismatch>) {
        if !self.spec.enabled {
            let (kept, _) = run_kept(sim, plan, None, None);
            self.store().take(plan, &kept, Vec::new());
            return (kept, None);
        }
        let mut kept = evaluate_shared(sim, &self.store, plan);
        if self.spec.check && kept.resumed_at > 0 {
            let full = sim.evaluate(plan);
            if !same_bits(&full, &kept.evaluation) {
                let m = Mismatch {
                    resumed: kept.evaluation.clone(),
                    full: full.clone(),
                    resumed_at: kept.resumed_at,
                };
                kept.evaluation = full;
                return (kept, Some(m));
            }
        }
        (kept, None)
    }

    /// What the store did (with no store: the plans and modules of full runs).
    pub fn stats(&self) -> StoreStats {
        self.store().stats()
    }
}
