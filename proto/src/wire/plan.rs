//! Messages of the island system and the checks every received plan passes before it is used.
//!
//! A plan travels as a slice of module ids behind a fixed `#[repr(C)]` header (written in place
//! by the transport, not serialised). Whatever the transport, a receiver runs [`check_plan`]:
//! protocol version, run id, declared and actual length within bounds, every id in the reduced
//! inventory, a finite fitness, an executed count within the plan. A refused plan is dropped with
//! its [`Refusal`] logged and counted; it never reaches a population.

use crate::eval::{Constraint, Evaluation, Stop};
use crate::module::ModuleId;
#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;
use std::fmt;

/// Bumped on any change of a message's layout or meaning.
pub const PROTOCOL_VERSION: u16 = 2;

/// What a message carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[repr(u16)]
pub enum MessageKind {
    /// An elite plan sent to a neighbour island, with its fitness.
    #[default]
    Migrant = 1,
    /// A plan to evaluate.
    Evaluate = 2,
    /// An island's best plan, reported to the coordinator.
    Best = 3,
}

/// The fixed header in front of a plan's module ids. One layout serves the three plan-carrying
/// messages; which fields mean something depends on `kind` (see each field).
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[cfg_attr(
    feature = "ipc",
    derive(ZeroCopySend),
    type_name("selfplan.PlanHeader.v2")
)]
#[repr(C)]
pub struct PlanHeader {
    pub version: u16,
    pub kind: u16,
    /// Sending island.
    pub island: u32,
    /// Identifies the run, so that two runs never mix.
    pub run: u64,
    pub generation: u64,
    pub fitness: f64,
    /// Modules the sender's simulation executed.
    pub executed: u32,
    /// Number of module ids that follow.
    pub len: u32,
    /// [`plan_hash`] of the ids, for the migration log.
    pub plan_hash: u64,
    /// Migrant: the destination island.
    pub to: u32,
    /// Evaluate: the plan's position in its island's batch.
    pub index: u32,
    /// Evaluate: which attempt at this plan (a result answers one attempt).
    pub attempt: u32,
    /// Migrant: rank among the migrants the sender sends this destination this generation, and
    /// how many it sends (so the receiver knows when it has them all).
    pub rank: u16,
    pub of: u16,
    /// Best: energy (J) and distance to the goal (m) of the sender's evaluation.
    pub energy: f64,
    pub distance: f64,
    /// Best: the island's evaluations so far.
    pub evaluations: u64,
    /// Migrant and Best: the stop of the sender's evaluation (see [`encode_stop`]).
    pub stop_index: u32,
    pub stop_module: u16,
    pub constraint: u8,
    /// Best: whether the plan reaches the goal (0 or 1).
    pub reached: u8,
}

// The header's size is the sum of its fields' (no implicit padding; the u8 fields come last).
const _: () =
    assert!(std::mem::size_of::<PlanHeader>() == 96 && std::mem::align_of::<PlanHeader>() == 8);

impl PlanHeader {
    /// Copies an evaluation's figures into the header (fitness, executed, reached, energy,
    /// distance, stop).
    pub fn set_evaluation(&mut self, e: &Evaluation) {
        self.fitness = e.fitness;
        self.executed = e.executed;
        self.reached = u8::from(e.reached);
        self.energy = e.energy;
        self.distance = e.distance;
        (self.constraint, self.stop_index, self.stop_module) = encode_stop(e.stop.as_ref());
    }

    /// The evaluation the header carries (the stop's free-text detail does not travel).
    pub fn evaluation(&self) -> Evaluation {
        wire_evaluation(
            self.fitness,
            self.executed,
            self.reached,
            self.energy,
            self.distance,
            (self.constraint, self.stop_index, self.stop_module),
        )
    }
}

/// A stop as (constraint's position in [`Constraint::ALL`] plus one, module index, module id);
/// (0, 0, 0) for none.
pub fn encode_stop(stop: Option<&Stop>) -> (u8, u32, u16) {
    match stop {
        Some(s) => {
            let pos = Constraint::ALL
                .iter()
                .position(|c| *c == s.constraint)
                .map_or(0, |p| p as u8 + 1);
            (pos, s.module_index, s.module.get())
        }
        None => (0, 0, 0),
    }
}

/// An evaluation from its fields as messages carry them (`reached` 0 or 1, the stop as
/// [`encode_stop`] writes it).
pub fn wire_evaluation(
    fitness: f64,
    executed: u32,
    reached: u8,
    energy: f64,
    distance: f64,
    (constraint, stop_index, stop_module): (u8, u32, u16),
) -> Evaluation {
    Evaluation {
        fitness,
        executed,
        reached: reached != 0,
        energy,
        distance,
        stop: decode_stop(constraint, stop_index, stop_module),
    }
}

/// The inverse of [`encode_stop`]; an unknown constraint code reads as no stop.
pub fn decode_stop(constraint: u8, module_index: u32, module: u16) -> Option<Stop> {
    let c = Constraint::ALL.get((constraint as usize).checked_sub(1)?)?;
    Some(Stop {
        constraint: *c,
        module_index,
        module: ModuleId(module),
        detail: String::new(),
    })
}

impl PlanHeader {
    /// A header for `genes` with the current protocol version.
    pub fn new(
        kind: MessageKind,
        run: u64,
        island: u32,
        generation: u64,
        fitness: f64,
        executed: u32,
        genes: &[u16],
    ) -> Self {
        PlanHeader {
            version: PROTOCOL_VERSION,
            kind: kind as u16,
            island,
            run,
            generation,
            fitness,
            executed,
            len: u32::try_from(genes.len()).unwrap_or(u32::MAX),
            plan_hash: plan_hash(genes),
            ..PlanHeader::default()
        }
    }
}

/// A stable name for a plan in logs and the islands' affinity table: the ids taken four to a
/// 64-bit word, each word mixed in by a rotate, xor and multiply (FxHash's step), the length
/// first and a final avalanche (MurmurHash3's `fmix64`). Order-sensitive; about a cycle per id
/// (a byte-wise FNV-1a, what this was, cost some 2 us for a long plan, and an island hashed each
/// plan five times a generation).
pub fn plan_hash(genes: &[u16]) -> u64 {
    hash_ids(genes, |g| *g)
}

/// [`plan_hash`] of a plan's ids, without copying them.
pub fn plan_hash_ids(ids: &[ModuleId]) -> u64 {
    hash_ids(ids, |g| g.get())
}

fn hash_ids<T>(genes: &[T], id: impl Fn(&T) -> u16) -> u64 {
    const K: u64 = 0x517c_c1b7_2722_0a95;
    let mix = |h: u64, w: u64| (h.rotate_left(5) ^ w).wrapping_mul(K);
    let word = |c: &[T]| c.iter().fold(0u64, |w, g| (w << 16) | u64::from(id(g)));
    let mut h = mix(0xcbf2_9ce4_8422_2325, genes.len() as u64);
    let chunks = genes.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        h = mix(h, word(c));
    }
    if !rest.is_empty() {
        h = mix(h, word(rest));
    }
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^= h >> 33;
    h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    h ^ (h >> 33)
}

/// What a receiver accepts.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(from = "RulesFields", into = "RulesFields")]
pub struct PlanRules {
    pub run: u64,
    /// Islands of the run: a plan's `island` is below this.
    pub islands: u32,
    /// The reduced inventory, sorted ascending.
    genes: Vec<ModuleId>,
    pub min_len: usize,
    pub max_len: usize,
    /// `genes` as one bit per id (a worker checks every gene of every plan it is sent).
    known: Vec<u64>,
}

/// [`PlanRules`] as written: the lookup table is rebuilt on reading.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RulesFields {
    run: u64,
    islands: u32,
    genes: Vec<ModuleId>,
    min_len: usize,
    max_len: usize,
}

impl From<RulesFields> for PlanRules {
    fn from(f: RulesFields) -> Self {
        PlanRules::new(f.run, f.islands, f.genes, f.min_len, f.max_len)
    }
}

impl From<PlanRules> for RulesFields {
    fn from(r: PlanRules) -> Self {
        RulesFields {
            run: r.run,
            islands: r.islands,
            genes: r.genes,
            min_len: r.min_len,
            max_len: r.max_len,
        }
    }
}

impl PlanRules {
    /// Rules for `run` of `islands` islands with `genes` (sorted here) and length bounds.
    pub fn new(
        run: u64,
        islands: u32,
        mut genes: Vec<ModuleId>,
        min_len: usize,
        max_len: usize,
    ) -> Self {
        genes.sort_unstable();
        genes.dedup();
        let words = genes.last().map_or(0, |g| usize::from(g.get()) / 64 + 1);
        let mut known = vec![0u64; words];
        for g in &genes {
            known[usize::from(g.get()) / 64] |= 1 << (g.get() % 64);
        }
        PlanRules {
            run,
            islands,
            genes,
            min_len,
            max_len,
            known,
        }
    }

    /// The reduced inventory, sorted ascending.
    pub fn genes(&self) -> &[ModuleId] {
        &self.genes
    }

    /// Whether `id` is in the reduced inventory.
    pub fn knows(&self, id: u16) -> bool {
        self.known
            .get(usize::from(id) / 64)
            .is_some_and(|w| w & (1 << (id % 64)) != 0)
    }
}

/// Why a received plan was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum Refusal {
    Version { got: u16, want: u16 },
    Kind { got: u16, want: u16 },
    Run { got: u64, want: u64 },
    Island { island: u32, islands: u32 },
    DeclaredLength { declared: u32, actual: usize },
    Length { len: usize, min: usize, max: usize },
    UnknownModule { index: usize, id: u16 },
    NonFiniteFitness(f64),
    Executed { executed: u32, len: usize },
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Refusal::Version { got, want } => write!(f, "protocol version {got}, expected {want}"),
            Refusal::Kind { got, want } => write!(f, "message kind {got}, expected {want}"),
            Refusal::Run { got, want } => write!(f, "run {got:#x}, expected {want:#x}"),
            Refusal::Island { island, islands } => {
                write!(f, "island {island} of a run of {islands} islands")
            }
            Refusal::DeclaredLength { declared, actual } => {
                write!(f, "header declares {declared} modules, {actual} arrived")
            }
            Refusal::Length { len, min, max } => write!(f, "length {len} outside [{min}, {max}]"),
            Refusal::UnknownModule { index, id } => {
                write!(
                    f,
                    "module {id:03} at position {index} is not in the reduced inventory"
                )
            }
            Refusal::NonFiniteFitness(x) => write!(f, "fitness {x} is not finite"),
            Refusal::Executed { executed, len } => {
                write!(f, "executed {executed} of a plan of {len}")
            }
        }
    }
}

impl Refusal {
    /// A short stable name, for counters and logs.
    pub const fn name(&self) -> &'static str {
        match self {
            Refusal::Version { .. } => "version",
            Refusal::Kind { .. } => "kind",
            Refusal::Run { .. } => "run",
            Refusal::Island { .. } => "island",
            Refusal::DeclaredLength { .. } => "declared_length",
            Refusal::Length { .. } => "length",
            Refusal::UnknownModule { .. } => "unknown_module",
            Refusal::NonFiniteFitness(_) => "non_finite_fitness",
            Refusal::Executed { .. } => "executed",
        }
    }
}

/// Checks a received plan of `kind` against `rules`: version, kind, run, declared and actual
/// length, ids, fitness, executed count, then the sending island.
pub fn check_plan(
    header: &PlanHeader,
    genes: &[u16],
    kind: MessageKind,
    rules: &PlanRules,
) -> Result<(), Refusal> {
    if header.version != PROTOCOL_VERSION {
        return Err(Refusal::Version {
            got: header.version,
            want: PROTOCOL_VERSION,
        });
    }
    if header.kind != kind as u16 {
        return Err(Refusal::Kind {
            got: header.kind,
            want: kind as u16,
        });
    }
    if header.run != rules.run {
        return Err(Refusal::Run {
            got: header.run,
            want: rules.run,
        });
    }
    if header.len as usize != genes.len() {
        return Err(Refusal::DeclaredLength {
            declared: header.len,
            actual: genes.len(),
        });
    }
    if genes.len() < rules.min_len || genes.len() > rules.max_len {
        return Err(Refusal::Length {
            len: genes.len(),
            min: rules.min_len,
            max: rules.max_len,
        });
    }
    if let Some((index, &id)) = genes.iter().enumerate().find(|(_, g)| !rules.knows(**g)) {
        return Err(Refusal::UnknownModule { index, id });
    }
    if !header.fitness.is_finite() {
        return Err(Refusal::NonFiniteFitness(header.fitness));
    }
    if header.executed as usize > genes.len() {
        return Err(Refusal::Executed {
            executed: header.executed,
            len: genes.len(),
        });
    }
    if header.island >= rules.islands {
        return Err(Refusal::Island {
            island: header.island,
            islands: rules.islands,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const GENES: [u16; 6] = [1, 2, 101, 201, 301, 410];

    fn rules() -> PlanRules {
        PlanRules::new(
            0xfeed,
            8,
            GENES.iter().copied().map(ModuleId).collect(),
            1,
            50,
        )
    }

    fn good(genes: &[u16]) -> PlanHeader {
        PlanHeader::new(
            MessageKind::Migrant,
            0xfeed,
            3,
            40,
            12.5,
            genes.len() as u32 / 2,
            genes,
        )
    }

    #[test]
    fn malformed_migrants_are_refused_with_a_reason() {
        let genes = [1u16, 101, 2, 410];
        let r = rules();
        assert_eq!(
            check_plan(&good(&genes), &genes, MessageKind::Migrant, &r),
            Ok(())
        );
        let cases: Vec<(PlanHeader, Vec<u16>, &str)> = vec![
            (
                PlanHeader {
                    version: 9,
                    ..good(&genes)
                },
                genes.to_vec(),
                "version",
            ),
            (
                PlanHeader {
                    kind: MessageKind::Best as u16,
                    ..good(&genes)
                },
                genes.to_vec(),
                "kind",
            ),
            (
                PlanHeader {
                    run: 1,
                    ..good(&genes)
                },
                genes.to_vec(),
                "run",
            ),
            (
                PlanHeader {
                    len: 7,
                    ..good(&genes)
                },
                genes.to_vec(),
                "declared_length",
            ),
            (good(&[]), vec![], "length"),
            (good(&[1; 51]), vec![1; 51], "length"),
            (good(&[1, 999]), vec![1, 999], "unknown_module"),
            (
                PlanHeader {
                    fitness: f64::NAN,
                    ..good(&genes)
                },
                genes.to_vec(),
                "non_finite_fitness",
            ),
            (
                PlanHeader {
                    fitness: f64::INFINITY,
                    ..good(&genes)
                },
                genes.to_vec(),
                "non_finite_fitness",
            ),
            (
                PlanHeader {
                    executed: 5,
                    ..good(&genes)
                },
                genes.to_vec(),
                "executed",
            ),
        ];
        for (h, g, want) in cases {
            let err = check_plan(&h, &g, MessageKind::Migrant, &r).expect_err(want);
            assert_eq!(err.name(), want, "{err}");
            assert!(!err.to_string().is_empty());
        }
    }

    #[test]
    fn the_plan_hash_is_stable_and_order_sensitive() {
        // Pinned: logs of one version name plans as another's do.
        assert_eq!(plan_hash(&[]), 0x8c32_3f58_1a10_6ab4);
        assert_eq!(plan_hash(&[1, 2]), plan_hash(&[1, 2]));
        assert_ne!(plan_hash(&[1, 2]), plan_hash(&[2, 1]));
        // The length is part of it: a leading zero id is not lost in the word.
        assert_ne!(plan_hash(&[1]), plan_hash(&[0, 1]));
        assert_ne!(plan_hash(&[1, 2, 3, 4]), plan_hash(&[1, 2, 3, 4, 0]));
        let ids: Vec<ModuleId> = [3u16, 401, 210, 1, 5].into_iter().map(ModuleId).collect();
        assert_eq!(plan_hash_ids(&ids), plan_hash(&[3, 401, 210, 1, 5]));
    }

    proptest! {
        #[test]
        fn valid_plans_pass(idx in proptest::collection::vec(0usize..GENES.len(), 1..50), fitness in -1e6f64..1e6) {
            let genes: Vec<u16> = idx.iter().map(|&i| GENES[i]).collect();
            let h = PlanHeader { fitness, ..good(&genes) };
            prop_assert_eq!(check_plan(&h, &genes, MessageKind::Migrant, &rules()), Ok(()));
        }

        #[test]
        fn one_foreign_id_is_always_refused(
            idx in proptest::collection::vec(0usize..GENES.len(), 1..50), at in any::<prop::sample::Index>(), id in 0u16..1000,
        ) {
            prop_assume!(!GENES.contains(&id));
            let mut genes: Vec<u16> = idx.iter().map(|&i| GENES[i]).collect();
            let at = at.index(genes.len());
            genes[at] = id;
            let h = good(&genes);
            prop_assert_eq!(check_plan(&h, &genes, MessageKind::Migrant, &rules()), Err(Refusal::UnknownModule { index: at, id }));
        }

        #[test]
        fn the_lookup_table_knows_the_inventory_and_survives_encoding(
            ids in proptest::collection::vec(any::<u16>(), 0..80),
            probes in proptest::collection::vec(any::<u16>(), 0..80),
        ) {
            let genes: Vec<ModuleId> = ids.iter().copied().map(ModuleId).collect();
            let r = PlanRules::new(7, 3, genes.clone(), 1, 100);
            for p in probes.iter().chain(&ids).copied().chain([0, u16::MAX]) {
                prop_assert_eq!(r.knows(p), ids.contains(&p), "id {}", p);
            }
            let back: PlanRules = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
            prop_assert_eq!(back, r);
        }
    }
}
