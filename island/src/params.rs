//! The GA's settings (scenario `[ga]`) and its one stopping rule: [`GaParams`] with their
//! ranges, [`StopRules`] and [`StopRules::reason`], which the lockstep search, the coordinator's
//! tracker of island processes and every other caller use, so the rules are tried in one order everywhere.

use crate::ops::LengthBounds;
use serde::{Deserialize, Serialize};

/// The largest population [`GaParams::validate`] accepts.
pub const MAX_POPULATION: usize = 100_000;
/// The longest plan [`GaParams::validate`] accepts (`max_length`).
pub const MAX_PLAN_LENGTH: usize = 20_000;

/// GA settings (scenario `[ga]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaParams {
    /// Plans per generation.
    pub population: usize,
    /// Members drawn per tournament.
    pub tournament: usize,
    /// Probability that a pair of parents is crossed (else copied).
    pub crossover_rate: f64,
    /// Probability that a child gets one mutation (a gene swapped for a module of the reduced
    /// inventory, the paper's operator).
    pub mutation_rate: f64,
    /// Probability that a child gets a module inserted (beyond the paper; 0 turns it off).
    pub insert_rate: f64,
    /// Probability that a child loses a module (beyond the paper; 0 turns it off).
    pub delete_rate: f64,
    /// The best plans copied unchanged into the next generation.
    pub elitism: usize,
    pub min_length: usize,
    pub max_length: usize,
    /// Length range of the random initial plans.
    pub init_min_length: usize,
    pub init_max_length: usize,
    /// Draw crossover cuts and mutation sites only where they can change the outcome: in the
    /// executed prefix and at the module that stopped the simulation (genes after it are never
    /// looked at). `false` draws them anywhere in the plan, as the paper does.
    pub focus: bool,
    /// Mean distance (modules) before the active end at which half of the cuts and mutations
    /// fall (see [`crate::ops::draw_site`]); 0 draws every site uniformly, as the paper does.
    pub tail_mean: f64,
    /// Generations without improvement after which the island starts again from random plans
    /// (its best so far is kept as the record); 0 never restarts.
    pub restart_after: u64,
    /// The gain in fitness that counts as progress for `restart_after` (smaller gains, such as
    /// saving a little energy on the same moves, do not).
    pub restart_min_gain: f64,
    /// Climbing strategies (`rmhc`, `gait`): a climber's steps without a strict gain after which
    /// it starts again from a fresh plan; 0 never restarts.
    pub climb_restart_after: u64,
}

impl Default for GaParams {
    fn default() -> Self {
        GaParams {
            population: 40,
            tournament: 5,
            crossover_rate: 0.9,
            mutation_rate: 0.5,
            insert_rate: 0.2,
            delete_rate: 0.2,
            elitism: 2,
            min_length: 1,
            max_length: 800,
            init_min_length: 20,
            init_max_length: 200,
            focus: true,
            tail_mean: 3.0,
            restart_after: 150,
            restart_min_gain: 0.1,
            climb_restart_after: 500,
        }
    }
}

/// When a search stops (scenario `[ga]` too). Wall time is the caller's: the library reads no
/// clock.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StopRules {
    pub max_generations: Option<u64>,
    pub max_evaluations: Option<u64>,
    pub stop_on_goal: bool,
    /// Generations without improvement of the best fitness.
    pub stall_generations: Option<u64>,
    pub max_wall_seconds: Option<f64>,
}

impl Default for StopRules {
    fn default() -> Self {
        StopRules {
            max_generations: Some(8000),
            max_evaluations: Some(320_000),
            stop_on_goal: true,
            stall_generations: None,
            max_wall_seconds: None,
        }
    }
}

/// Why a search stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    Goal,
    Generations,
    Evaluations,
    Stall,
    WallTime,
    Interrupted,
}

/// Bad GA settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GaError {
    #[error("ga.{key} = {value}: {reason}")]
    Param {
        key: &'static str,
        value: String,
        reason: String,
    },
    #[error("the reduced inventory is empty: no module to build plans from")]
    NoGenes,
    #[error("{got} evaluations for a batch of {expected} plans")]
    BatchSize { expected: usize, got: usize },
    /// Saved islands that do not belong to this search (a checkpoint of another run).
    #[error("saved islands do not fit the search: {0}")]
    Saved(String),
    /// The islands wait for something that will not come (a defect, never bad input).
    #[error("{0}")]
    Stalled(String),
}

impl GaParams {
    /// Checks the settings' ranges.
    pub fn validate(&self) -> Result<(), GaError> {
        let bad = |key, value: String, reason: &str| {
            Err(GaError::Param {
                key,
                value,
                reason: reason.to_string(),
            })
        };
        if !(2..=MAX_POPULATION).contains(&self.population) {
            return bad(
                "population",
                self.population.to_string(),
                &format!("must be within [2, {MAX_POPULATION}]"),
            );
        }
        if !(1..=self.population).contains(&self.tournament) {
            return bad(
                "tournament",
                self.tournament.to_string(),
                "must be within [1, population]",
            );
        }
        if !(self.restart_min_gain.is_finite() && self.restart_min_gain >= 0.0) {
            return bad(
                "restart_min_gain",
                self.restart_min_gain.to_string(),
                "must be a finite number >= 0",
            );
        }
        if !(self.tail_mean.is_finite() && self.tail_mean >= 0.0) {
            return bad(
                "tail_mean",
                self.tail_mean.to_string(),
                "must be a finite number >= 0",
            );
        }
        if !(0.0..=1.0).contains(&self.crossover_rate) {
            return bad(
                "crossover_rate",
                self.crossover_rate.to_string(),
                "must be within [0, 1]",
            );
        }
        for (key, rate) in [
            ("mutation_rate", self.mutation_rate),
            ("insert_rate", self.insert_rate),
            ("delete_rate", self.delete_rate),
        ] {
            if !(0.0..=1.0).contains(&rate) {
                return bad(key, rate.to_string(), "must be within [0, 1]");
            }
        }
        if self.elitism >= self.population {
            return bad(
                "elitism",
                self.elitism.to_string(),
                "must be below the population",
            );
        }
        if !(1..=MAX_PLAN_LENGTH).contains(&self.max_length) {
            return bad(
                "max_length",
                self.max_length.to_string(),
                "must be within [1, 20000]",
            );
        }
        if self.min_length < 1 || self.min_length > self.max_length {
            return bad(
                "min_length",
                self.min_length.to_string(),
                "must be within [1, max_length]",
            );
        }
        if self.init_min_length < self.min_length || self.init_min_length > self.init_max_length {
            return bad(
                "init_min_length",
                self.init_min_length.to_string(),
                "must be within [min_length, init_max_length]",
            );
        }
        if self.init_max_length > self.max_length {
            return bad(
                "init_max_length",
                self.init_max_length.to_string(),
                "must not exceed max_length",
            );
        }
        Ok(())
    }

    pub(crate) fn bounds(&self) -> LengthBounds {
        LengthBounds {
            min: self.min_length,
            max: self.max_length,
        }
    }
}

/// What a stopping rule looks at in one island: its figures at the generation in question.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct StopState {
    pub evaluations: u64,
    pub reached: bool,
    /// Generations since its best fitness last improved.
    pub stall: u64,
}

impl StopRules {
    /// The rule that holds at generation `generation` over the islands' `states` (one per
    /// island still in the run), if any, tried in this order: goal, evaluations (summed over
    /// islands), generations, stall (every island). Wall time is the caller's.
    pub fn reason(&self, generation: u64, states: &[StopState]) -> Option<StopReason> {
        if self.stop_on_goal && states.iter().any(|s| s.reached) {
            return Some(StopReason::Goal);
        }
        let evaluations: u64 = states.iter().map(|s| s.evaluations).sum();
        if self.max_evaluations.is_some_and(|e| evaluations >= e) {
            return Some(StopReason::Evaluations);
        }
        if self.max_generations.is_some_and(|m| generation >= m) {
            return Some(StopReason::Generations);
        }
        if self
            .stall_generations
            .is_some_and(|s| !states.is_empty() && states.iter().all(|x| x.stall >= s))
        {
            return Some(StopReason::Stall);
        }
        None
    }

    /// The stop clock, the one rule for the stops that do not wait for a generation: an
    /// interrupt (SIGINT/SIGTERM) first, then the wall-time limit, after `elapsed` seconds.
    /// Both kinds of search ask it (the coordinator's supervisor at every tick, the in-process
    /// search after every generation); the clock itself is the caller's.
    pub fn clock_reason(&self, elapsed: f64, interrupted: bool) -> Option<StopReason> {
        if interrupted {
            Some(StopReason::Interrupted)
        } else if self.max_wall_seconds.is_some_and(|w| elapsed >= w) {
            Some(StopReason::WallTime)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stop_clock_hears_an_interrupt_first_then_the_wall_time() {
        let rules = StopRules {
            max_wall_seconds: Some(2.0),
            ..StopRules::default()
        };
        assert_eq!(rules.clock_reason(1.0, false), None);
        assert_eq!(rules.clock_reason(2.0, false), Some(StopReason::WallTime));
        assert_eq!(rules.clock_reason(0.0, true), Some(StopReason::Interrupted));
        assert_eq!(rules.clock_reason(9.0, true), Some(StopReason::Interrupted));
        assert_eq!(StopRules::default().clock_reason(1e9, false), None);
    }
}
