//! The coordinator's view of a run of island processes: every island's per-generation reports
//! and improvements, the stopping decision, and the result. Pure.
//!
//! Deterministic mode decides as the in-process lockstep search does: the run stops at the
//! first generation `g` at which a stopping rule holds over every island's state *at g*, and
//! the result is the best plan of all islands as of `g` (ties to the lowest island). Islands
//! run at their own pace, so some may be past `g` when the decision is made; their reports up to
//! `g` are what counts, which makes the result independent of scheduling. Asynchronous mode
//! decides on the latest reports.

use selfplan_island::{Member, StopReason, StopRules, StopState, best_of};

/// One island's report after a generation (and its migration).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reported {
    pub generation: u64,
    pub evaluations: u64,
    pub simulations: u64,
    /// Modules the workers simulated for the island's accepted results so far.
    pub modules: u64,
    pub best_fitness: f64,
    pub reached: bool,
    pub stall: u64,
}

#[derive(Clone, Debug, Default)]
struct Track {
    /// Reports in generation order (generation 1 first).
    reports: Vec<Reported>,
    /// Improvements of the best plan: (generation, member), in order.
    bests: Vec<(u64, Member)>,
    finished: bool,
    lost: bool,
}

impl Track {
    fn at(&self, g: u64) -> Option<&Reported> {
        // Reports come in order, one per generation, from generation 1.
        let i = usize::try_from(g.checked_sub(1)?).ok()?;
        match self.reports.get(i) {
            Some(r) if r.generation == g => Some(r),
            _ => self.reports.iter().rev().find(|r| r.generation <= g),
        }
    }

    fn latest(&self) -> Option<&Reported> {
        self.reports.last()
    }

    fn best_at(&self, g: Option<u64>) -> Option<&Member> {
        self.bests
            .iter()
            .rev()
            .find(|(bg, _)| g.is_none_or(|g| *bg <= g))
            .map(|(_, m)| m)
    }
}

/// Reports that do not fit the run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    #[error("island {island} is outside 0..{islands}")]
    Island { island: u32, islands: u32 },
    #[error("island {island} reported generation {got} after {last}")]
    OutOfOrder { island: u32, got: u64, last: u64 },
}

/// Everything the coordinator knows of the islands.
#[derive(Clone, Debug)]
pub struct RunTracker {
    tracks: Vec<Track>,
    rules: StopRules,
    deterministic: bool,
    checked: u64,
    decided: Option<(u64, StopReason)>,
    /// A resumed run: what the checkpoint knew of the generations before its own.
    before: Option<Before>,
}

/// What a checkpoint knew of a run up to its generation.
#[derive(Clone, Debug)]
struct Before {
    history: Vec<f64>,
    first_success: Option<(u64, u64)>,
}

impl RunTracker {
    pub fn new(islands: u32, rules: StopRules, deterministic: bool) -> RunTracker {
        RunTracker {
            tracks: vec![Track::default(); islands as usize],
            rules,
            deterministic,
            checked: 0,
            decided: None,
            before: None,
        }
    }

    /// A run resumed from a checkpoint of generation `g`: each island's state then (its report
    /// and best plan), the best-fitness history up to `g` and the first success before it. The
    /// rules are checked from generation `g + 1` on (the checkpoint was taken because none
    /// held at `g`).
    pub fn resume_from(
        &mut self,
        g: u64,
        islands: Vec<(Reported, Option<Member>)>,
        history: Vec<f64>,
        first_success: Option<(u64, u64)>,
    ) {
        for (t, (r, best)) in self.tracks.iter_mut().zip(islands) {
            t.reports.push(r);
            if let Some(m) = best {
                t.bests.push((g, m));
            }
        }
        self.checked = g;
        self.before = Some(Before {
            history,
            first_success,
        });
    }

    /// (generation, evaluations) when a plan first reached the goal, if one did.
    pub fn first_success(&self) -> Option<(u64, u64)> {
        if let Some(s) = self.before.as_ref().and_then(|b| b.first_success) {
            return Some(s);
        }
        self.first_reached().map(|g| (g, self.totals_at(Some(g)).0))
    }

    fn track(&mut self, island: u32) -> Result<&mut Track, TrackError> {
        let islands = self.tracks.len() as u32;
        self.tracks
            .get_mut(island as usize)
            .ok_or(TrackError::Island { island, islands })
    }

    /// Island `island` completed a generation.
    pub fn progress(&mut self, island: u32, r: Reported) -> Result<(), TrackError> {
        let t = self.track(island)?;
        if let Some(last) = t.latest()
            && r.generation <= last.generation
        {
            return Err(TrackError::OutOfOrder {
                island,
                got: r.generation,
                last: last.generation,
            });
        }
        t.reports.push(r);
        Ok(())
    }

    /// Island `island`'s best plan improved at `generation`.
    pub fn best(&mut self, island: u32, generation: u64, m: Member) -> Result<(), TrackError> {
        self.track(island)?.bests.push((generation, m));
        Ok(())
    }

    /// Island `island` stopped evolving.
    pub fn finished(&mut self, island: u32) -> Result<(), TrackError> {
        self.track(island)?.finished = true;
        Ok(())
    }

    /// Island `island` died: it is frozen at its last report.
    pub fn lost(&mut self, island: u32) -> Result<(), TrackError> {
        self.track(island)?.lost = true;
        Ok(())
    }

    pub fn is_lost(&self, island: u32) -> bool {
        self.tracks.get(island as usize).is_some_and(|t| t.lost)
    }

    /// Whether every island finished or died.
    pub fn all_done(&self) -> bool {
        self.tracks.iter().all(|t| t.finished || t.lost)
    }

    /// The latest report of `island`.
    pub fn latest(&self, island: u32) -> Option<Reported> {
        self.tracks.get(island as usize)?.latest().copied()
    }

    /// Deterministic mode: the generation the run stops at, once known. Checks every
    /// generation that all live islands have reported.
    pub fn stop_generation(&mut self) -> Option<(u64, StopReason)> {
        if self.decided.is_some() {
            return self.decided;
        }
        let live_min = self
            .tracks
            .iter()
            .filter(|t| !t.lost)
            .map(|t| t.latest().map_or(0, |r| r.generation))
            .min();
        let Some(reported) = live_min else {
            // Every island died: stop at the last generation anyone reached.
            let last = self
                .tracks
                .iter()
                .filter_map(|t| t.latest().map(|r| r.generation))
                .max()?;
            self.decided = Some((last, StopReason::Interrupted));
            return self.decided;
        };
        while self.checked < reported {
            let g = self.checked + 1;
            if let Some(reason) = self.rule_at(g) {
                self.decided = Some((g, reason));
                return self.decided;
            }
            self.checked = g;
        }
        None
    }

    fn rule_at(&self, g: u64) -> Option<StopReason> {
        let states: Vec<Reported> = self
            .tracks
            .iter()
            .filter_map(|t| t.at(g).copied())
            .collect();
        self.rule_over(&states, g)
    }

    fn rule_over(&self, states: &[Reported], g: u64) -> Option<StopReason> {
        let states: Vec<StopState> = states
            .iter()
            .map(|s| StopState {
                evaluations: s.evaluations,
                reached: s.reached,
                stall: s.stall,
            })
            .collect();
        self.rules.reason(g, &states)
    }

    /// Asynchronous mode: whether a rule holds on the latest reports.
    pub fn stop_now(&self) -> Option<StopReason> {
        let states: Vec<Reported> = self
            .tracks
            .iter()
            .filter_map(|t| t.latest().copied())
            .collect();
        let g = self
            .tracks
            .iter()
            .filter(|t| !t.lost)
            .filter_map(|t| t.latest().map(|r| r.generation))
            .min()
            .unwrap_or(0);
        self.rule_over(&states, g)
    }

    /// The best plan as of generation `g` (`None`: the latest), ties to the lowest island.
    pub fn best_at(&self, g: Option<u64>) -> Option<(u32, &Member)> {
        best_of(
            self.tracks
                .iter()
                .enumerate()
                .filter_map(|(i, t)| t.best_at(g).map(|m| (i as u32, m))),
        )
    }

    /// (evaluations, simulations) summed over islands as of generation `g` (`None`: latest).
    pub fn totals_at(&self, g: Option<u64>) -> (u64, u64) {
        self.tracks
            .iter()
            .filter_map(|t| match g {
                Some(g) => t.at(g),
                None => t.latest(),
            })
            .fold((0, 0), |(e, s), r| (e + r.evaluations, s + r.simulations))
    }

    /// Modules simulated, summed over islands as of generation `g` (`None`: latest): as of the
    /// stopping generation, the same for every run of a seed.
    pub fn modules_at(&self, g: Option<u64>) -> u64 {
        self.tracks
            .iter()
            .filter_map(|t| match g {
                Some(g) => t.at(g),
                None => t.latest(),
            })
            .map(|r| r.modules)
            .sum()
    }

    /// Island `island`'s improvements: (generation, best plan from then on), in order.
    pub fn bests(&self, island: u32) -> &[(u64, Member)] {
        self.tracks
            .get(island as usize)
            .map_or(&[][..], |t| &t.bests[..])
    }

    /// The best fitness over all islands after each generation 1..=`last`.
    pub fn best_history(&self, last: u64) -> Vec<f64> {
        let kept = self.before.as_ref().map_or(&[][..], |b| &b.history[..]);
        let from = (kept.len() as u64).min(last);
        kept.iter()
            .take(from as usize)
            .copied()
            .chain((from + 1..=last).map(|g| {
                self.best_at(Some(g))
                    .map_or(f64::NEG_INFINITY, |(_, m)| m.eval.fitness)
            }))
            .collect()
    }

    /// The first generation at which some island's best plan reached the goal.
    pub fn first_reached(&self) -> Option<u64> {
        self.tracks
            .iter()
            .filter_map(|t| {
                t.bests
                    .iter()
                    .find(|(_, m)| m.eval.reached)
                    .map(|(g, _)| *g)
            })
            .min()
    }

    /// Whether decisions follow the deterministic rule.
    pub fn deterministic(&self) -> bool {
        self.deterministic
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use selfplan_island::{GaParams, Island};
    use selfplan_proto::{Evaluation, ModuleId, Plan};

    fn fake_eval(p: &Plan) -> Evaluation {
        // A cheap deterministic stand-in for the simulator: reward plans that start with many
        // module 1s; "reach" at 6 in a row.
        let run = p.iter().take_while(|g| g.get() == 1).count();
        Evaluation {
            fitness: run as f64 + p.len() as f64 * 1e-3,
            executed: run as u32,
            reached: run >= 6,
            energy: 0.0,
            distance: 1.0,
            stop: None,
        }
    }

    fn report(i: &Island) -> Reported {
        Reported {
            generation: i.generation(),
            evaluations: i.evaluations(),
            simulations: i.simulations(),
            modules: 0,
            best_fitness: i.best().map_or(f64::NEG_INFINITY, |b| b.eval.fitness),
            reached: i.best().is_some_and(|b| b.eval.reached),
            stall: i.stall(),
        }
    }

    /// Islands advanced unevenly (as processes would be) give the decision and the best plan
    /// of the lockstep search.
    #[test]
    fn uneven_progress_gives_the_lockstep_decision() {
        let ga = GaParams {
            population: 12,
            init_min_length: 3,
            init_max_length: 10,
            restart_after: 0,
            ..GaParams::default()
        };
        let genes = vec![ModuleId(1), ModuleId(2), ModuleId(3)];
        let rules = StopRules {
            max_generations: Some(300),
            max_evaluations: None,
            ..StopRules::default()
        };
        // Lockstep reference.
        let mut lock: Vec<Island> = (0..3)
            .map(|i| Island::new(i, 7, ga, genes.clone()).unwrap())
            .collect();
        let mut reference = None;
        for g in 1..=300u64 {
            for i in &mut lock {
                let b: Vec<Evaluation> = i.batch().iter().map(fake_eval).collect();
                i.complete(b).unwrap();
            }
            if lock
                .iter()
                .any(|i| i.best().is_some_and(|b| b.eval.reached))
            {
                reference = Some(g);
                break;
            }
            for i in &mut lock {
                i.breed();
            }
        }
        let g_ref = reference.expect("the fake problem is solved");
        // Uneven: island 2 runs 40 generations ahead, island 0 trails.
        let mut t = RunTracker::new(3, rules, true);
        let mut islands: Vec<Island> = (0..3)
            .map(|i| Island::new(i, 7, ga, genes.clone()).unwrap())
            .collect();
        let lead = [0u64, 10, 40];
        let mut decided = None;
        for round in 1..=400u64 {
            for (k, i) in islands.iter_mut().enumerate() {
                if i.generation() >= round + lead[k] {
                    continue;
                }
                while i.generation() < round + lead[k] {
                    let b: Vec<Evaluation> = i.batch().iter().map(fake_eval).collect();
                    let before = i.best().map(|b| b.eval.fitness);
                    i.complete(b).unwrap();
                    if i.best().map(|b| b.eval.fitness) != before {
                        t.best(k as u32, i.generation(), i.best().unwrap().clone())
                            .unwrap();
                    }
                    t.progress(k as u32, report(i)).unwrap();
                    i.breed();
                }
            }
            if let Some(d) = t.stop_generation() {
                decided = Some(d);
                break;
            }
        }
        let (g, reason) = decided.expect("a decision");
        assert_eq!((g, reason), (g_ref, StopReason::Goal));
        let (_, want) = selfplan_island::best_island(&lock).unwrap();
        let (_, got) = t.best_at(Some(g)).unwrap();
        assert_eq!(got.plan, want.plan);
        assert_eq!(got.eval.fitness.to_bits(), want.eval.fitness.to_bits());
        let want_evals: u64 = lock.iter().map(Island::evaluations).sum();
        assert_eq!(t.totals_at(Some(g)).0, want_evals);
    }

    #[test]
    fn a_lost_island_is_not_waited_for_and_bad_reports_are_refused() {
        let rules = StopRules {
            max_generations: Some(3),
            max_evaluations: None,
            ..StopRules::default()
        };
        let mut t = RunTracker::new(2, rules, true);
        let r = |g| Reported {
            generation: g,
            evaluations: 10 * g,
            simulations: 10 * g,
            modules: 0,
            best_fitness: 1.0,
            reached: false,
            stall: 0,
        };
        for g in 1..=3 {
            t.progress(0, r(g)).unwrap();
        }
        t.progress(1, r(1)).unwrap();
        assert_eq!(t.stop_generation(), None);
        t.lost(1).unwrap();
        assert_eq!(t.stop_generation(), Some((3, StopReason::Generations)));
        assert_eq!(t.totals_at(Some(3)).0, 30 + 10);
        assert!(t.progress(0, r(2)).is_err());
        assert!(t.progress(5, r(1)).is_err());
    }
}
