//! Migrants an island receives from other processes: each is checked on arrival (its header,
//! its genes, and its fitness, which the receiver simulates again: a migrant competes with what
//! this island's simulation says of it, never with what its sender claims), kept until its
//! generation's barrier, and handed over in a fixed order (source, then rank), so the island's
//! population does not depend on the order messages arrived. Pure.

use crate::island::Member;
use selfplan_proto::{
    Evaluation, MessageKind, ModuleId, PlanHeader, PlanRules, Refusal, check_plan,
};
use std::collections::{BTreeMap, BTreeSet};

/// Why a received migrant was not kept.
#[derive(Clone, Debug, PartialEq)]
pub enum MigrantRefusal {
    /// Failed [`check_plan`].
    Invalid(Refusal),
    /// The sender does not send to this island in the topology.
    NotNeighbour { from: u32 },
    /// This (source, generation, rank) arrived before.
    Duplicate,
    /// Its generation's barrier has passed.
    Late { generation: u64 },
    /// `rank` is not below `of`.
    Rank { rank: u16, of: u16 },
    /// The genes do not hash to the header's `plan_hash`: altered on the way.
    Hash { declared: u64, actual: u64 },
    /// Simulated here, the plan does not give the evaluation its header claims.
    Fitness {
        declared: f64,
        actual: f64,
        executed: (u32, u32),
    },
}

impl MigrantRefusal {
    /// A short stable name, for counters and logs.
    pub fn name(&self) -> &'static str {
        match self {
            MigrantRefusal::Invalid(r) => r.name(),
            MigrantRefusal::NotNeighbour { .. } => "not_neighbour",
            MigrantRefusal::Duplicate => "duplicate",
            MigrantRefusal::Late { .. } => "late",
            MigrantRefusal::Rank { .. } => "rank",
            MigrantRefusal::Hash { .. } => "hash",
            MigrantRefusal::Fitness { .. } => "fitness",
        }
    }
}

impl std::fmt::Display for MigrantRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MigrantRefusal::Invalid(r) => write!(f, "{r}"),
            MigrantRefusal::NotNeighbour { from } => {
                write!(f, "island {from} does not send to this island")
            }
            MigrantRefusal::Duplicate => write!(f, "already received"),
            MigrantRefusal::Late { generation } => {
                write!(f, "generation {generation} has passed its barrier")
            }
            MigrantRefusal::Rank { rank, of } => write!(f, "rank {rank} of {of}"),
            MigrantRefusal::Hash { declared, actual } => {
                write!(f, "genes hash to {actual:#x}, header says {declared:#x}")
            }
            MigrantRefusal::Fitness {
                declared,
                actual,
                executed,
            } => write!(
                f,
                "claims fitness {declared} ({} modules executed); simulated here it is {actual} ({} executed)",
                executed.0, executed.1
            ),
        }
    }
}

/// Received migrants of one island, by generation.
#[derive(Clone, Debug)]
pub struct Arrivals {
    rules: PlanRules,
    senders: BTreeSet<u32>,
    lost: BTreeSet<u32>,
    /// (generation, from, rank) -> migrant; a refused slot from a true sender holds `None`.
    slots: BTreeMap<(u64, u32, u16), Option<Member>>,
    /// (generation, from) -> how many the sender said it sends.
    expected: BTreeMap<(u64, u32), u16>,
    /// Barriers passed: nothing for a generation at or below this is taken any more.
    passed: Option<u64>,
}

impl Arrivals {
    /// Arrivals checked against `rules`, from the islands in `senders` (this island's
    /// in-neighbours).
    pub fn new(rules: PlanRules, senders: impl IntoIterator<Item = u32>) -> Arrivals {
        Arrivals {
            rules,
            senders: senders.into_iter().collect(),
            lost: BTreeSet::new(),
            slots: BTreeMap::new(),
            expected: BTreeMap::new(),
            passed: None,
        }
    }

    /// Checks a received migrant and keeps it for its barrier, or says why not. `simulate`
    /// evaluates a plan with this run's simulator; it is called only for a migrant that passed
    /// every other check, and the migrant is kept with its result.
    pub fn offer(
        &mut self,
        header: &PlanHeader,
        genes: &[u16],
        simulate: &mut dyn FnMut(&[ModuleId]) -> Evaluation,
    ) -> Result<(), MigrantRefusal> {
        let actual = selfplan_proto::plan_hash(genes);
        let valid = check_plan(header, genes, MessageKind::Migrant, &self.rules);
        if valid.is_ok() && actual != header.plan_hash {
            return Err(MigrantRefusal::Hash {
                declared: header.plan_hash,
                actual,
            });
        }
        let from = header.island;
        if !self.senders.contains(&from) {
            return Err(valid.err().map_or(
                MigrantRefusal::NotNeighbour { from },
                MigrantRefusal::Invalid,
            ));
        }
        if let Err(r) = &valid
            && matches!(
                r,
                Refusal::Version { .. } | Refusal::Kind { .. } | Refusal::Run { .. }
            )
        {
            // Not a message of this run's protocol: nothing in it can be trusted, not even
            // the slot it claims.
            return Err(MigrantRefusal::Invalid(r.clone()));
        }
        if header.rank >= header.of {
            return Err(MigrantRefusal::Rank {
                rank: header.rank,
                of: header.of,
            });
        }
        if self.passed.is_some_and(|p| header.generation <= p) {
            return Err(MigrantRefusal::Late {
                generation: header.generation,
            });
        }
        let key = (header.generation, from, header.rank);
        if self.slots.contains_key(&key) {
            return Err(MigrantRefusal::Duplicate);
        }
        self.expected
            .entry((header.generation, from))
            .or_insert(header.of);
        // A true sender's slot is filled even by a refused plan, so a barrier never waits for
        // a migrant that will not come.
        match valid {
            Ok(()) => {
                let plan: Vec<ModuleId> = genes.iter().copied().map(ModuleId).collect();
                let declared = header.evaluation();
                let actual = simulate(&plan);
                if !declared.same_bits(&actual) {
                    self.slots.insert(key, None);
                    return Err(MigrantRefusal::Fitness {
                        declared: declared.fitness,
                        actual: actual.fitness,
                        executed: (declared.executed, actual.executed),
                    });
                }
                self.slots.insert(key, Some(Member { plan, eval: actual }));
                Ok(())
            }
            Err(r) => {
                self.slots.insert(key, None);
                Err(MigrantRefusal::Invalid(r))
            }
        }
    }

    /// A sender died: barriers no longer wait for it.
    pub fn sender_lost(&mut self, from: u32) {
        self.lost.insert(from);
    }

    /// Senders still waited for at `generation`'s barrier.
    pub fn missing(&self, generation: u64) -> Vec<u32> {
        self.senders
            .iter()
            .copied()
            .filter(|s| !self.lost.contains(s))
            .filter(|&s| {
                let Some(&of) = self.expected.get(&(generation, s)) else {
                    return true;
                };
                let got = self
                    .slots
                    .range((generation, s, 0)..=(generation, s, u16::MAX))
                    .count();
                got < of as usize
            })
            .collect()
    }

    /// Passes `generation`'s barrier: its migrants in (source, rank) order. Deterministic mode
    /// calls this once [`Arrivals::missing`] is empty.
    pub fn take(&mut self, generation: u64) -> Vec<(u32, Member)> {
        self.take_through(generation, generation)
    }

    /// Everything that arrived for generations up to `generation`, in (generation, source,
    /// rank) order: asynchronous mode, which waits for nothing.
    pub fn take_up_to(&mut self, generation: u64) -> Vec<(u32, Member)> {
        self.take_through(0, generation)
    }

    fn take_through(&mut self, first: u64, last: u64) -> Vec<(u32, Member)> {
        let keys: Vec<(u64, u32, u16)> = self
            .slots
            .range((first, 0, 0)..=(last, u32::MAX, u16::MAX))
            .map(|(k, _)| *k)
            .collect();
        let mut out = Vec::new();
        for k in keys {
            if let Some(Some(m)) = self.slots.remove(&k) {
                out.push((k.1, m));
            }
        }
        self.expected.retain(|&(g, _), _| g > last);
        self.passed = Some(self.passed.map_or(last, |p| p.max(last)));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use selfplan_proto::{ModuleId, PROTOCOL_VERSION};

    fn rules() -> PlanRules {
        PlanRules::new(9, 8, vec![ModuleId(1), ModuleId(2)], 1, 10)
    }

    /// Offers a migrant to an honest receiver: its simulation agrees with the header.
    fn offer(a: &mut Arrivals, h: PlanHeader, genes: &[u16]) -> Result<(), MigrantRefusal> {
        a.offer(&h, genes, &mut |_| h.evaluation())
    }

    #[test]
    fn a_migrant_whose_fitness_the_receiver_cannot_reproduce_is_refused() {
        let mut a = Arrivals::new(rules(), [0]);
        let forged = header(0, 20, 0, 1, 1.0e9);
        let mut simulated = 0;
        let err = a
            .offer(&forged, &[1, 2], &mut |plan| {
                simulated += 1;
                assert_eq!(plan, &[ModuleId(1), ModuleId(2)]);
                Evaluation {
                    fitness: 3.0,
                    ..forged.evaluation()
                }
            })
            .expect_err("a forged fitness");
        assert_eq!(err.name(), "fitness", "{err}");
        assert!(err.to_string().contains("1000000000"), "{err}");
        assert_eq!(simulated, 1);
        // Its slot is filled: the barrier does not wait for it, and nothing is handed over.
        assert!(a.missing(20).is_empty());
        assert!(a.take(20).is_empty());
        // A malformed migrant is never simulated.
        let err = a
            .offer(&header(0, 40, 0, 1, 1.0), &[1, 77], &mut |_| {
                unreachable!("simulated a malformed plan")
            })
            .expect_err("an unknown module");
        assert_eq!(err.name(), "unknown_module");
    }

    fn header(from: u32, generation: u64, rank: u16, of: u16, fitness: f64) -> PlanHeader {
        let mut h = PlanHeader::new(
            MessageKind::Migrant,
            9,
            from,
            generation,
            fitness,
            1,
            &[1, 2],
        );
        h.rank = rank;
        h.of = of;
        h
    }

    #[test]
    fn a_barrier_waits_for_every_sender_and_hands_over_in_order() {
        let mut a = Arrivals::new(rules(), [3, 1]);
        assert_eq!(a.missing(20), vec![1, 3]);
        offer(&mut a, header(3, 20, 1, 2, 5.0), &[1, 2]).unwrap();
        offer(&mut a, header(3, 20, 0, 2, 6.0), &[1, 2]).unwrap();
        assert_eq!(a.missing(20), vec![1]);
        offer(&mut a, header(1, 20, 0, 1, 7.0), &[1, 2]).unwrap();
        assert!(a.missing(20).is_empty());
        let got: Vec<(u32, f64)> = a
            .take(20)
            .into_iter()
            .map(|(f, m)| (f, m.eval.fitness))
            .collect();
        assert_eq!(got, vec![(1, 7.0), (3, 6.0), (3, 5.0)]);
        assert_eq!(
            offer(&mut a, header(1, 20, 0, 1, 7.0), &[1, 2]),
            Err(MigrantRefusal::Late { generation: 20 })
        );
    }

    #[test]
    fn malformed_migrants_are_refused_and_a_lost_sender_is_not_waited_for() {
        let mut a = Arrivals::new(rules(), [0, 2]);
        let cases: Vec<(PlanHeader, Vec<u16>, &str)> = vec![
            (header(5, 20, 0, 1, 1.0), vec![1, 2], "not_neighbour"),
            (header(5, 20, 0, 1, 1.0), vec![1, 77], "unknown_module"),
            (
                header(0, 20, 0, 1, f64::NAN),
                vec![1, 2],
                "non_finite_fitness",
            ),
            (
                PlanHeader {
                    version: PROTOCOL_VERSION + 1,
                    ..header(0, 20, 0, 1, 1.0)
                },
                vec![1, 2],
                "version",
            ),
            (header(5, 20, 0, 1, 1.0), vec![1], "declared_length"),
            (header(0, 20, 3, 1, 1.0), vec![1, 2], "rank"),
        ];
        for (h, g, want) in cases {
            let err = offer(&mut a, h, &g).expect_err(want);
            assert_eq!(err.name(), want, "{err}");
        }
        // The NaN migrant of island 0 filled its slot: the barrier does not wait for it.
        assert_eq!(a.missing(20), vec![2]);
        a.sender_lost(2);
        assert!(a.missing(20).is_empty());
        assert!(a.take(20).is_empty());
        assert_eq!(
            offer(&mut a, header(0, 20, 0, 1, 1.0), &[1, 2]),
            Err(MigrantRefusal::Late { generation: 20 })
        );
    }

    #[test]
    fn asynchronous_mode_takes_whatever_arrived() {
        let mut a = Arrivals::new(rules(), [0]);
        offer(&mut a, header(0, 40, 0, 1, 2.0), &[1, 2]).unwrap();
        offer(&mut a, header(0, 20, 0, 1, 1.0), &[1, 2]).unwrap();
        offer(&mut a, header(0, 60, 0, 1, 3.0), &[1, 2]).unwrap();
        let got: Vec<f64> = a
            .take_up_to(45)
            .into_iter()
            .map(|(_, m)| m.eval.fitness)
            .collect();
        assert_eq!(got, vec![1.0, 2.0]);
        assert_eq!(a.take_up_to(60).len(), 1);
    }
}
