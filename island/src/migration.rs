//! The migration policy: topologies (ring, fully connected, an edge list), the schedule, and the
//! deterministic exchange of elite plans between islands at generation barriers. Pure.

use crate::island::{Island, Member};
use serde::{Deserialize, Serialize};

/// Who sends migrants to whom.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Topology {
    /// Island i sends to island (i + 1) mod n.
    Ring,
    /// Every island sends to every other.
    Full,
    /// Directed edges (from, to).
    Edges(Vec<(u32, u32)>),
}

/// Bad topology or schedule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MigrationError {
    #[error("edge ({from}, {to}) names an island outside 0..{islands}")]
    EdgeOutOfRange { from: u32, to: u32, islands: u32 },
    #[error("edge ({0}, {0}) is a self-loop")]
    SelfLoop(u32),
    #[error("migration.interval must be at least 1")]
    ZeroInterval,
    #[error("the edge list is empty: an edges topology needs at least one FROM-TO edge")]
    NoEdges,
}

impl Topology {
    /// The islands `from` sends to, in ascending order, among `islands` islands.
    pub fn neighbours(&self, from: u32, islands: u32) -> Vec<u32> {
        let mut out: Vec<u32> = match self {
            Topology::Ring if islands > 1 => vec![(from + 1) % islands],
            Topology::Ring => Vec::new(),
            Topology::Full => (0..islands).filter(|&i| i != from).collect(),
            Topology::Edges(e) => e
                .iter()
                .filter(|(f, _)| *f == from)
                .map(|(_, t)| *t)
                .collect(),
        };
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Checks the edges against the number of islands.
    pub fn validate(&self, islands: u32) -> Result<(), MigrationError> {
        if let Topology::Edges(e) = self {
            if e.is_empty() {
                return Err(MigrationError::NoEdges);
            }
            for &(from, to) in e {
                if from >= islands || to >= islands {
                    return Err(MigrationError::EdgeOutOfRange { from, to, islands });
                }
                if from == to {
                    return Err(MigrationError::SelfLoop(from));
                }
            }
        }
        Ok(())
    }
}

/// The schedule and the selection of migrants.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MigrationPolicy {
    pub topology: Topology,
    /// Generations between migrations.
    pub interval: u64,
    /// Migrants each island sends to each neighbour (its best).
    pub count: usize,
}

impl Default for MigrationPolicy {
    fn default() -> Self {
        MigrationPolicy {
            topology: Topology::Ring,
            interval: 20,
            count: 2,
        }
    }
}

impl MigrationPolicy {
    /// Whether islands migrate after completing `generation`. With `count` 0 they never do:
    /// no barrier waits for migrants nobody sends.
    pub fn due(&self, generation: u64) -> bool {
        self.count > 0
            && self.interval > 0
            && generation > 0
            && generation.is_multiple_of(self.interval)
    }
}

/// One delivered migrant, for the migration log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Delivery {
    pub from: u32,
    pub to: u32,
    pub generation: u64,
    pub fitness: f64,
    /// [`selfplan_proto::plan_hash`] of the migrant's genes.
    pub plan_hash: u64,
    pub accepted: bool,
    /// Why it was not accepted: a [`selfplan_proto::Refusal`]'s name, or `not_better` when it was
    /// valid but no fitter than the destination's worst member.
    pub reason: Option<String>,
}

/// Exchanges migrants among `islands` (index = island id) at a barrier: every island's emigrants
/// are taken first, then delivered in order of (destination, source, rank), so the result does
/// not depend on the order islands reached the barrier.
pub fn migrate(islands: &mut [Island], policy: &MigrationPolicy) -> Vec<Delivery> {
    let n = u32::try_from(islands.len()).unwrap_or(u32::MAX);
    let outgoing: Vec<Vec<Member>> = islands.iter().map(|i| i.emigrants(policy.count)).collect();
    let mut deliveries = Vec::new();
    for to in 0..n {
        for from in 0..n {
            if !policy.topology.neighbours(from, n).contains(&to) {
                continue;
            }
            for m in &outgoing[from as usize] {
                let island = &mut islands[to as usize];
                let generation = island.generation();
                let genes: Vec<u16> = m.plan.iter().map(|g| g.get()).collect();
                let (accepted, reason) = match island.check_migrant(m) {
                    Err(refusal) => (false, Some(refusal.name().to_string())),
                    Ok(()) if island.immigrate(m.clone()) => (true, None),
                    Ok(()) => (false, Some("not_better".to_string())),
                };
                deliveries.push(Delivery {
                    from,
                    to,
                    generation,
                    fitness: m.eval.fitness,
                    plan_hash: selfplan_proto::plan_hash(&genes),
                    accepted,
                    reason,
                });
            }
        }
    }
    deliveries
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_and_full_neighbours() {
        assert_eq!(Topology::Ring.neighbours(3, 4), vec![0]);
        assert_eq!(Topology::Ring.neighbours(0, 1), Vec::<u32>::new());
        assert_eq!(Topology::Full.neighbours(1, 4), vec![0, 2, 3]);
        let e = Topology::Edges(vec![(0, 2), (0, 1), (2, 0)]);
        assert_eq!(e.neighbours(0, 3), vec![1, 2]);
        assert!(e.validate(3).is_ok());
        assert!(Topology::Edges(vec![(0, 3)]).validate(3).is_err());
        assert!(Topology::Edges(vec![(1, 1)]).validate(3).is_err());
        assert_eq!(
            Topology::Edges(Vec::new()).validate(3),
            Err(MigrationError::NoEdges)
        );
    }

    #[test]
    fn no_migrants_means_no_barrier() {
        let none = MigrationPolicy {
            count: 0,
            ..MigrationPolicy::default()
        };
        assert!(!(1..100).any(|g| none.due(g)));
        assert!(MigrationPolicy::default().due(20));
    }
}
