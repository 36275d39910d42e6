//! A search's progress as events, the one source of what a user or a program sees while it
//! plans: `--progress FILE` writes them as JSON lines, and the live view shows the same
//! figures. Pure: the caller gives the time (seconds since the start) and the reports.
//!
//! Evaluations in events are those of the generation every island has completed (all islands
//! together), so they never decrease and never pass the plan file's count (islands that run
//! ahead of a deterministic stop are not counted, as in the plan file).

use crate::formats::planfile::PlanFile;
use selfplan_island::{Member, Progress};
use selfplan_proto::wire::Report;
use serde::Serialize;
use std::collections::VecDeque;

/// One event; `event` names its kind in JSON.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// The search starts.
    Start {
        scenario: String,
        seed: u64,
        /// The evaluation budget (the scenario's `max_evaluations`), if any.
        budget: Option<u64>,
        max_generations: Option<u64>,
        islands: u32,
        /// Sim-worker processes (0 in process).
        workers: u32,
        evaluations: u64,
    },
    /// At a fixed interval, and at each improvement of the best plan.
    Progress {
        evaluations: u64,
        elapsed_s: f64,
        /// The generation every island has completed.
        generation: u64,
        best_fitness: Option<f64>,
        best_island: Option<u32>,
        reached: bool,
        /// The best plan's executed modules and distance to the goal, metres.
        executed: Option<u32>,
        distance: Option<f64>,
        islands: Vec<IslandLine>,
    },
    /// Migrants so far, when they changed.
    Migration {
        evaluations: u64,
        sent: u64,
        accepted: u64,
        refused: u64,
    },
    /// A fault or an operator's note (a worker restarted, an island lost, a host lost ...).
    Fault { evaluations: u64, message: String },
    /// The search is over: the plan file's figures.
    End {
        evaluations: u64,
        generations: u64,
        reached: bool,
        verified: bool,
        finished: bool,
        stop_reason: String,
        fitness: f64,
        executed: u32,
        distance: f64,
        wall_s: f64,
    },
}

/// One island's figures in a progress event.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IslandLine {
    pub island: u32,
    pub generation: u64,
    pub evaluations: u64,
    /// Evaluations per second over the last few seconds.
    pub rate: f64,
    pub best_fitness: Option<f64>,
    /// Generations since its best last improved.
    pub stall: u64,
    pub restarts: u64,
}

/// The figures of the best plan shown while a search runs (the plan itself is not copied).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Best {
    pub island: u32,
    pub fitness: f64,
    pub reached: bool,
    pub executed: u32,
    /// Distance to the goal, metres.
    pub distance: f64,
}

impl Best {
    /// The figures of `m`, the best plan of island `island`.
    pub fn of(island: u32, m: &Member) -> Best {
        Best {
            island,
            fitness: m.eval.fitness,
            reached: m.eval.reached,
            executed: m.eval.executed,
            distance: m.eval.distance,
        }
    }

    /// The best of the lockstep search's islands (ties to the lowest island).
    pub fn of_islands(islands: &[&selfplan_island::Island]) -> Option<Best> {
        selfplan_island::best_island_of(islands.iter().copied()).map(|(i, m)| Best::of(i, m))
    }
}

/// What the coordinator knows beside the latest reports: the generation every island has
/// completed, the evaluations as of it, and the best plan as of it.
#[derive(Clone, Debug, Default)]
pub struct Summary {
    pub generation: u64,
    pub evaluations: u64,
    pub best: Option<Best>,
    /// Whether the stop is decided (no progress is reported after it).
    pub decided: bool,
    /// This host's sim-workers that simulated plans since their previous heartbeat.
    pub workers_busy: Option<u32>,
}

/// Evaluations per second over a sliding window, per island: never 0 while an island works
/// (its reports within the window show its progress), whatever the redraw rate.
#[derive(Clone, Debug)]
pub struct Rates {
    window_s: f64,
    samples: Vec<VecDeque<(f64, u64)>>,
}

impl Rates {
    /// Rates over the last `window_s` seconds.
    pub fn new(window_s: f64) -> Rates {
        Rates {
            window_s,
            samples: Vec::new(),
        }
    }

    /// Island `i` had done `evaluations` at time `t` (seconds).
    pub fn add(&mut self, i: usize, t: f64, evaluations: u64) {
        if self.samples.len() <= i {
            self.samples.resize(i + 1, VecDeque::new());
        }
        let s = &mut self.samples[i];
        if s.back().is_some_and(|&(_, e)| e == evaluations) {
            return;
        }
        s.push_back((t, evaluations));
        // Keep one sample older than the window: the rate spans the whole window.
        while s.len() > 2 && s[1].0 < t - self.window_s {
            s.pop_front();
        }
    }

    /// Island `i`'s evaluations per second at time `t`: from the oldest sample of the window
    /// to `t` (so an island that stopped reporting slows down to 0 as the window passes).
    pub fn rate(&self, i: usize, t: f64) -> f64 {
        let Some(s) = self.samples.get(i) else {
            return 0.0;
        };
        let (Some(&(t0, e0)), Some(&(t1, e1))) = (s.front(), s.back()) else {
            return 0.0;
        };
        if t1 < t - self.window_s {
            return 0.0;
        }
        let dt = (t - t0).max(t1 - t0);
        if dt > 0.0 {
            e1.saturating_sub(e0) as f64 / dt
        } else {
            0.0
        }
    }
}

/// Turns reports into events: progress every `interval_s` and at each improvement, migration
/// counts when they change.
#[derive(Clone, Debug)]
pub struct Progressor {
    interval_s: f64,
    last: Option<f64>,
    best: Option<f64>,
    migrants: (u64, u64, u64),
    evaluations: u64,
    pub rates: Rates,
}

impl Progressor {
    pub fn new(interval_s: f64) -> Progressor {
        Progressor {
            interval_s,
            last: None,
            best: None,
            migrants: (0, 0, 0),
            evaluations: 0,
            rates: Rates::new(3.0),
        }
    }

    /// The evaluations of the latest event (never decreasing).
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    fn due(&mut self, t: f64, best: Option<f64>) -> bool {
        let improved = best.is_some_and(|b| self.best.is_none_or(|o| b > o));
        let due = improved || self.last.is_none_or(|l| t - l >= self.interval_s);
        if due {
            self.last = Some(t);
            if improved {
                self.best = best;
            }
        }
        due
    }

    /// Events from island processes' latest reports at time `t`.
    pub fn on_reports(&mut self, t: f64, latest: &[Option<Report>], s: &Summary) -> Vec<Event> {
        for (i, r) in latest.iter().enumerate() {
            if let Some(r) = r {
                self.rates.add(i, t, r.evaluations);
            }
        }
        if s.decided {
            return Vec::new();
        }
        if !self.due(t, s.best.map(|b| b.fitness)) {
            return Vec::new();
        }
        let islands = latest
            .iter()
            .enumerate()
            .filter_map(|(i, r)| {
                r.as_ref().map(|r| IslandLine {
                    island: i as u32,
                    generation: r.generation,
                    evaluations: r.evaluations,
                    rate: self.rates.rate(i, t),
                    best_fitness: r.best_fitness.is_finite().then_some(r.best_fitness),
                    stall: r.stall,
                    restarts: r.restarts,
                })
            })
            .collect();
        let mut out = vec![self.progress(t, s.evaluations, s.generation, s.best, islands)];
        let m = latest.iter().flatten().fold((0, 0, 0), |(a, b, c), r| {
            (
                a + r.migrants_sent,
                b + r.migrants_accepted,
                c + r.migrants_refused,
            )
        });
        if m != self.migrants {
            self.migrants = m;
            out.push(Event::Migration {
                evaluations: self.evaluations,
                sent: m.0,
                accepted: m.1,
                refused: m.2,
            });
        }
        out
    }

    /// Events from the lockstep search in process at time `t`.
    pub fn on_lockstep(&mut self, t: f64, p: &Progress) -> Vec<Event> {
        for i in &p.islands {
            self.rates.add(i.id() as usize, t, i.evaluations());
        }
        let best = Best::of_islands(&p.islands);
        if !self.due(t, best.map(|b| b.fitness)) {
            return Vec::new();
        }
        let islands = p
            .islands
            .iter()
            .map(|i| IslandLine {
                island: i.id(),
                generation: i.generation(),
                evaluations: i.evaluations(),
                rate: self.rates.rate(i.id() as usize, t),
                best_fitness: i.best().map(|b| b.eval.fitness),
                stall: i.stall(),
                restarts: i.restarts(),
            })
            .collect();
        vec![self.progress(t, p.evaluations, p.generation, best, islands)]
    }

    /// A progress event at time `t` (evaluations never below those said before).
    fn progress(
        &mut self,
        t: f64,
        evaluations: u64,
        generation: u64,
        best: Option<Best>,
        islands: Vec<IslandLine>,
    ) -> Event {
        self.evaluations = self.evaluations.max(evaluations);
        Event::Progress {
            evaluations: self.evaluations,
            elapsed_s: t,
            generation,
            best_fitness: best.map(|b| b.fitness),
            best_island: best.map(|b| b.island),
            reached: best.is_some_and(|b| b.reached),
            executed: best.map(|b| b.executed),
            distance: best.map(|b| b.distance),
            islands,
        }
    }

    /// A fault or note.
    pub fn fault(&self, message: &str) -> Event {
        Event::Fault {
            evaluations: self.evaluations,
            message: message.to_string(),
        }
    }
}

/// The end event of a plan file.
pub fn end_of(file: &PlanFile) -> Event {
    Event::End {
        evaluations: file.evaluations,
        generations: file.generations,
        reached: file.reached,
        verified: file.verified,
        finished: file.finished,
        stop_reason: file.stop_reason.clone(),
        fitness: file.fitness,
        executed: file.executed,
        distance: file.distance,
        wall_s: file.wall_seconds,
    }
}

/// The end event of a search that writes no plan file (a study's): its own figures, `verified`
/// false.
pub fn end_of_outcome(out: &crate::Outcome, wall_s: f64) -> Event {
    let best = out.best.as_ref().map(|b| &b.eval);
    Event::End {
        evaluations: out.evaluations,
        generations: out.generations,
        reached: best.is_some_and(|e| e.reached),
        verified: false,
        finished: out.reason != selfplan_island::StopReason::Interrupted,
        stop_reason: format!("{:?}", out.reason).to_lowercase(),
        fitness: best.map_or(f64::NEG_INFINITY, |e| e.fitness),
        executed: best.map_or(0, |e| e.executed),
        distance: best.map_or(f64::NAN, |e| e.distance),
        wall_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_working_island_has_a_positive_rate_between_its_reports() {
        let mut r = Rates::new(3.0);
        r.add(0, 0.0, 0);
        r.add(0, 1.0, 100);
        // Redrawn several times before its next report: never 0 while within the window.
        for t in [1.1, 1.5, 2.0, 2.9] {
            assert!(r.rate(0, t) > 0.0, "at {t}");
        }
        r.add(0, 3.0, 300);
        assert!((r.rate(0, 3.0) - 100.0).abs() < 1e-9);
        // An island that stops reporting slows to 0 once its last report leaves the window.
        assert_eq!(r.rate(0, 7.0), 0.0);
        assert_eq!(r.rate(5, 1.0), 0.0);
    }

    #[test]
    fn the_window_slides() {
        let mut r = Rates::new(3.0);
        for k in 0..100u64 {
            r.add(0, k as f64, k * 10);
        }
        let rate = r.rate(0, 99.0);
        assert!((rate - 10.0).abs() < 1e-9, "{rate}");
        assert!(r.samples[0].len() <= 5, "old samples dropped");
    }

    #[test]
    fn progress_comes_at_the_interval_and_at_improvements_and_never_goes_back() {
        let mut p = Progressor::new(1.0);
        let report = |g: u64, e: u64, best: f64| Report {
            generation: g,
            evaluations: e,
            best_fitness: best,
            ..Report::default()
        };
        let summary = |e: u64, best: f64| Summary {
            generation: 1,
            evaluations: e,
            best: Some(Best {
                island: 0,
                fitness: best,
                reached: false,
                executed: 3,
                distance: 0.5,
            }),
            decided: false,
            workers_busy: None,
        };
        let latest = [Some(report(1, 40, 1.0))];
        assert_eq!(p.on_reports(0.0, &latest, &summary(40, 1.0)).len(), 1);
        // Nothing new within the interval,
        assert!(p.on_reports(0.5, &latest, &summary(40, 1.0)).is_empty());
        // but an improvement is said at once,
        assert_eq!(p.on_reports(0.6, &latest, &summary(80, 2.0)).len(), 1);
        // and a smaller count than said before is not said again.
        let ev = p.on_reports(2.0, &latest, &summary(60, 2.0));
        assert!(
            matches!(
                ev[0],
                Event::Progress {
                    evaluations: 80,
                    ..
                }
            ),
            "{ev:?}"
        );
        let decided = Summary {
            decided: true,
            ..summary(90, 3.0)
        };
        assert!(p.on_reports(5.0, &latest, &decided).is_empty());
    }
}
