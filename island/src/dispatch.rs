//! Which worker holds which plan of an island's batch: assignment by load, one accepted result
//! per plan, resending what a dead or hung worker held, and quarantine of a plan that keeps
//! killing workers. Pure: the caller passes the time (`now`, from any fixed origin) and does the
//! sending.
//!
//! Every send is an *attempt*; a result answers one attempt and only the plan's current attempt
//! is accepted, so a late answer from a worker that was given up on is dropped, and a plan never
//! gets two results.

use selfplan_proto::{Evaluation, Plan};
use std::time::Duration;

/// How a worker slot stands, from this island's view.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WorkerStatus {
    Ready,
    /// Died (the coordinator said so); back on [`Dispatch::worker_up`].
    Down,
    /// Held plans past the deadline without answering, or took no delivery; back when it
    /// answers anything, and tried again after another deadline (so an island never waits
    /// forever on workers it gave up on too early).
    Hung,
}

/// One send to make.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Assignment {
    pub index: u32,
    pub worker: u32,
    pub attempt: u32,
}

/// What became of a received result.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    Accepted,
    /// Answers an attempt that was given up (a hung or dead worker's) or a plan already done.
    Late,
    /// Of another generation or an index outside the batch.
    Foreign,
}

#[derive(Clone, Debug)]
struct Slot {
    cost: u64,
    attempt: u32,
    /// Attempts lost with a dead or hung worker.
    tries: u32,
    /// Where and when it was last sent.
    at: Option<(u32, Duration)>,
    /// The order of its last send among all sends of this island: a worker answers its queue
    /// in that order, which is not the slot order (longest plans go first).
    sent: u64,
    /// The worker it should go to, if it can (see [`Dispatch::prefer`]).
    prefer: Option<u32>,
    result: Option<Evaluation>,
}

#[derive(Clone, Debug)]
struct Worker {
    status: WorkerStatus,
    last_heard: Duration,
    /// When it was last marked hung.
    hung_since: Duration,
}

/// The dispatch state of one island.
#[derive(Clone, Debug)]
pub struct Dispatch {
    generation: u64,
    slots: Vec<Slot>,
    workers: Vec<Worker>,
    max_tries: u32,
    deadline: Duration,
    retried: u64,
    quarantined: u64,
    late: u64,
    /// Sends made so far (the next send's order).
    sends: u64,
}

/// The evaluation a quarantined plan gets: the worst finite fitness, nothing executed.
pub fn quarantine_evaluation() -> Evaluation {
    Evaluation {
        fitness: f64::MIN,
        executed: 0,
        reached: false,
        energy: 0.0,
        distance: f64::MAX,
        stop: None,
    }
}

impl Dispatch {
    /// `workers` slots, all ready; a plan is quarantined after `max_tries` lost attempts; a
    /// worker silent for `deadline` while it holds plans is hung.
    pub fn new(workers: u32, max_tries: u32, deadline: Duration) -> Dispatch {
        Dispatch {
            generation: 0,
            slots: Vec::new(),
            workers: (0..workers)
                .map(|_| Worker {
                    status: WorkerStatus::Ready,
                    last_heard: Duration::ZERO,
                    hung_since: Duration::ZERO,
                })
                .collect(),
            max_tries: max_tries.max(1),
            deadline,
            retried: 0,
            quarantined: 0,
            late: 0,
            sends: 0,
        }
    }

    /// A new batch for `generation`; nothing is assigned yet.
    pub fn start(&mut self, generation: u64, plans: &[Plan]) {
        self.generation = generation;
        self.slots = plans
            .iter()
            .map(|p| Slot {
                cost: p.len() as u64 + 1,
                attempt: 0,
                tries: 0,
                at: None,
                sent: 0,
                prefer: None,
                result: None,
            })
            .collect();
    }

    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Prefers worker `prefer[i]` for plan `i` of the batch (the worker that holds its parent's
    /// states, so it resumes from them): taken when that worker's outstanding cost is within
    /// half the batch's cost per worker (at least one plan's cost) of the least loaded.
    pub fn prefer(&mut self, prefer: &[Option<u32>]) {
        for (s, p) in self.slots.iter_mut().zip(prefer) {
            s.prefer = *p;
        }
    }

    /// Sends to make now: every plan without a result or a worker goes to the ready worker with
    /// the least outstanding cost, or to its preferred worker within one plan's cost of that
    /// (longest plans first, ties to the lowest slot).
    pub fn assign(&mut self, now: Duration) -> Vec<Assignment> {
        let mut load: Vec<Option<u64>> = self
            .workers
            .iter()
            .map(|w| (w.status == WorkerStatus::Ready).then_some(0))
            .collect();
        for s in &self.slots {
            if let (Some((w, _)), None) = (s.at, &s.result)
                && let Some(Some(l)) = load.get_mut(w as usize)
            {
                *l += s.cost;
            }
        }
        let mut todo: Vec<usize> = (0..self.slots.len())
            .filter(|&i| self.slots[i].at.is_none() && self.slots[i].result.is_none())
            .collect();
        todo.sort_by(|&a, &b| self.slots[b].cost.cmp(&self.slots[a].cost).then(a.cmp(&b)));
        // A preferred worker may take up to half the batch more than the least loaded: its
        // plans resume from kept states there (cheap), and the other islands' batches fill the
        // gap on the other workers.
        let ready = load.iter().filter(|l| l.is_some()).count().max(1) as u64;
        let total: u64 = todo.iter().map(|&i| self.slots[i].cost).sum();
        let slack = (total / ready / 2).max(todo.first().map_or(0, |&i| self.slots[i].cost));
        let mut out = Vec::with_capacity(todo.len());
        for i in todo {
            let Some((least, least_load)) = load
                .iter()
                .enumerate()
                .filter_map(|(w, l)| l.map(|l| (w, l)))
                .min_by_key(|&(w, l)| (l, w))
            else {
                break;
            };
            let w = match self.slots[i].prefer.map(|p| p as usize) {
                Some(p)
                    if load
                        .get(p)
                        .copied()
                        .flatten()
                        .is_some_and(|l| l <= least_load + slack) =>
                {
                    p
                }
                _ => least,
            };
            let busy = self.has_outstanding_except(w, i);
            let slot = &mut self.slots[i];
            slot.attempt += 1;
            slot.at = Some((w as u32, now));
            slot.sent = self.sends;
            self.sends += 1;
            if let Some(l) = load[w].as_mut() {
                *l += slot.cost;
            }
            // A worker that gets its first plan in a while is measured from now.
            let worker = &mut self.workers[w];
            if worker.last_heard < now && !busy {
                worker.last_heard = now;
            }
            out.push(Assignment {
                index: i as u32,
                worker: w as u32,
                attempt: slot.attempt,
            });
        }
        out
    }

    fn has_outstanding_except(&self, w: usize, except: usize) -> bool {
        self.slots.iter().enumerate().any(|(i, s)| {
            i != except && s.result.is_none() && s.at.is_some_and(|(x, _)| x as usize == w)
        })
    }

    /// A send reached no subscriber (its buffer full, or it is gone): the plan waits for another
    /// worker and the slot is treated as hung.
    pub fn undelivered(&mut self, a: Assignment, now: Duration) {
        if let Some(s) = self.slots.get_mut(a.index as usize)
            && s.attempt == a.attempt
        {
            s.at = None;
        }
        self.mark_hung(a.worker, now);
    }

    fn mark_hung(&mut self, w: u32, now: Duration) {
        if let Some(x) = self.workers.get_mut(w as usize) {
            x.status = WorkerStatus::Hung;
            x.hung_since = now;
        }
    }

    fn set_status(&mut self, w: u32, status: WorkerStatus) {
        if let Some(x) = self.workers.get_mut(w as usize) {
            x.status = status;
        }
    }

    /// A result for (`generation`, `index`, `attempt`) from `worker`.
    pub fn accept(
        &mut self,
        generation: u64,
        index: u32,
        attempt: u32,
        worker: u32,
        eval: Evaluation,
        now: Duration,
    ) -> Verdict {
        if let Some(w) = self.workers.get_mut(worker as usize) {
            w.last_heard = now;
            if w.status == WorkerStatus::Hung {
                w.status = WorkerStatus::Ready;
            }
        }
        if generation != self.generation {
            // An answer to an earlier batch (given up, and answered since by another worker).
            self.late += 1;
            return Verdict::Late;
        }
        let Some(slot) = self.slots.get_mut(index as usize) else {
            return Verdict::Foreign;
        };
        let current = slot.at.is_some_and(|(w, _)| w == worker) && slot.attempt == attempt;
        if slot.result.is_some() || !current {
            self.late += 1;
            return Verdict::Late;
        }
        slot.result = Some(eval);
        Verdict::Accepted
    }

    /// Worker slot `w` died: what it held goes back to be sent again and it takes nothing until
    /// [`Dispatch::worker_up`]. With `blame` (it crashed, or hung and was killed), the plan it
    /// was on, the first sent of those it held (a worker answers in order), has lost an attempt:
    /// after `max_tries` such losses it is quarantined; the others are innocent. Returns how many
    /// plans were taken back.
    pub fn worker_lost(&mut self, w: u32, blame: bool) -> usize {
        self.set_status(w, WorkerStatus::Down);
        self.take_back(w, blame)
    }

    /// Worker slot `w` is ready again.
    pub fn worker_up(&mut self, w: u32, now: Duration) {
        if let Some(x) = self.workers.get_mut(w as usize) {
            x.status = WorkerStatus::Ready;
            x.last_heard = now;
        }
    }

    fn take_back(&mut self, w: u32, blame: bool) -> usize {
        let held = |s: &Slot| s.result.is_none() && s.at.is_some_and(|(x, _)| x == w);
        let first = self
            .slots
            .iter()
            .enumerate()
            .filter(|(_, s)| held(s))
            .min_by_key(|(_, s)| s.sent)
            .map(|(i, _)| i);
        let mut n = 0;
        for (i, s) in self.slots.iter_mut().enumerate() {
            if !held(s) {
                continue;
            }
            s.at = None;
            n += 1;
            if blame && Some(i) == first {
                s.tries += 1;
            }
            if s.tries >= self.max_tries {
                s.result = Some(quarantine_evaluation());
                self.quarantined += 1;
            } else {
                self.retried += 1;
            }
        }
        n
    }

    /// Workers that hold plans and have been silent past the deadline are marked hung and what
    /// they hold is taken back; workers hung for a deadline are tried again. Returns the workers
    /// newly marked hung.
    pub fn check_deadlines(&mut self, now: Duration) -> Vec<u32> {
        let deadline = self.deadline;
        for w in &mut self.workers {
            if w.status == WorkerStatus::Hung && now.saturating_sub(w.hung_since) > deadline {
                w.status = WorkerStatus::Ready;
                w.last_heard = now;
            }
        }
        let mut hung = Vec::new();
        for w in 0..self.workers.len() {
            let holds = self
                .slots
                .iter()
                .any(|s| s.result.is_none() && s.at.is_some_and(|(x, _)| x as usize == w));
            let worker = &self.workers[w];
            if holds
                && worker.status == WorkerStatus::Ready
                && now.saturating_sub(worker.last_heard) > self.deadline
            {
                hung.push(w as u32);
            }
        }
        for &w in &hung {
            self.mark_hung(w, now);
            // No strike: a hung worker is killed by its supervisor, whose report blames.
            self.take_back(w, false);
        }
        hung
    }

    /// Whether every plan of the batch has its result.
    pub fn is_complete(&self) -> bool {
        self.slots.iter().all(|s| s.result.is_some())
    }

    /// The batch's results in plan order, once complete.
    pub fn take_results(&mut self) -> Option<Vec<Evaluation>> {
        if !self.is_complete() {
            return None;
        }
        let slots = std::mem::take(&mut self.slots);
        Some(slots.into_iter().filter_map(|s| s.result).collect())
    }

    pub fn status(&self, w: u32) -> Option<WorkerStatus> {
        self.workers.get(w as usize).map(|x| x.status)
    }

    /// Whether some worker can take plans.
    pub fn any_ready(&self) -> bool {
        self.workers.iter().any(|w| w.status == WorkerStatus::Ready)
    }

    /// Plans sent again after a lost attempt.
    pub fn retried(&self) -> u64 {
        self.retried
    }

    /// Plans given the worst fitness after `max_tries` lost attempts.
    pub fn quarantined(&self) -> u64 {
        self.quarantined
    }

    /// Results dropped as late.
    pub fn late(&self) -> u64 {
        self.late
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use selfplan_proto::ModuleId;

    fn plans(lens: &[usize]) -> Vec<Plan> {
        lens.iter().map(|&n| vec![ModuleId(1); n]).collect()
    }

    fn eval(f: f64) -> Evaluation {
        Evaluation {
            fitness: f,
            executed: 1,
            reached: false,
            energy: 0.0,
            distance: 1.0,
            stop: None,
        }
    }

    const S: Duration = Duration::from_secs(1);

    #[test]
    fn a_dead_workers_plans_go_to_the_others_and_its_answers_are_dropped() {
        let mut d = Dispatch::new(2, 3, 10 * S);
        d.start(1, &plans(&[5, 5, 5, 5]));
        let first = d.assign(S);
        assert_eq!(first.len(), 4);
        assert_eq!(first.iter().filter(|a| a.worker == 0).count(), 2);
        let on1: Vec<Assignment> = first.iter().copied().filter(|a| a.worker == 1).collect();
        for a in first.iter().filter(|a| a.worker == 0) {
            assert_eq!(
                d.accept(1, a.index, a.attempt, 0, eval(1.0), S),
                Verdict::Accepted
            );
        }
        assert_eq!(d.worker_lost(1, true), 2);
        let again = d.assign(2 * S);
        assert_eq!(again.len(), 2);
        assert!(again.iter().all(|a| a.worker == 0 && a.attempt == 2));
        // The dead worker's answer, published before it died, is late.
        assert_eq!(
            d.accept(1, on1[0].index, on1[0].attempt, 1, eval(1.0), 2 * S),
            Verdict::Late
        );
        for a in &again {
            assert_eq!(
                d.accept(1, a.index, a.attempt, 0, eval(2.0), 2 * S),
                Verdict::Accepted
            );
            assert_eq!(
                d.accept(1, a.index, a.attempt, 0, eval(2.0), 2 * S),
                Verdict::Late
            );
        }
        assert_eq!(d.take_results().map(|r| r.len()), Some(4));
        assert_eq!((d.retried(), d.quarantined(), d.late()), (2, 0, 3));
    }

    #[test]
    fn a_silent_worker_is_hung_after_the_deadline_and_back_when_it_answers() {
        let mut d = Dispatch::new(2, 3, 10 * S);
        d.start(4, &plans(&[3, 3]));
        let a = d.assign(S);
        assert!(d.check_deadlines(5 * S).is_empty());
        let (on0, on1) = (a[0], a[1]);
        assert_eq!(
            d.accept(4, on0.index, on0.attempt, on0.worker, eval(1.0), 6 * S),
            Verdict::Accepted
        );
        assert_eq!(d.check_deadlines(12 * S), vec![on1.worker]);
        assert_eq!(d.status(on1.worker), Some(WorkerStatus::Hung));
        let b = d.assign(12 * S);
        assert_eq!(b.len(), 1);
        assert_eq!(b[0].worker, on0.worker);
        // The late answer is dropped and the worker is usable again.
        assert_eq!(
            d.accept(4, on1.index, on1.attempt, on1.worker, eval(1.0), 13 * S),
            Verdict::Late
        );
        assert_eq!(d.status(on1.worker), Some(WorkerStatus::Ready));
        assert_eq!(
            d.accept(4, b[0].index, b[0].attempt, b[0].worker, eval(1.0), 13 * S),
            Verdict::Accepted
        );
        assert!(d.is_complete());
    }

    #[test]
    fn a_plan_that_keeps_killing_workers_is_quarantined() {
        let mut d = Dispatch::new(1, 3, 10 * S);
        d.start(1, &plans(&[7]));
        for round in 0..3 {
            let a = d.assign(S);
            assert_eq!(a.len(), 1, "round {round}");
            d.worker_lost(0, true);
            d.worker_up(0, S);
        }
        assert!(d.assign(S).is_empty());
        let r = d.take_results().expect("complete");
        assert_eq!(r[0].fitness, f64::MIN);
        assert_eq!(d.quarantined(), 1);
    }

    #[test]
    fn only_the_plan_a_dying_worker_was_on_is_blamed() {
        let mut d = Dispatch::new(1, 3, 10 * S);
        d.start(1, &plans(&[5, 5, 5]));
        // Killed by someone else five times while holding all three: nobody is blamed.
        for _ in 0..5 {
            assert_eq!(d.assign(S).len(), 3);
            d.worker_lost(0, false);
            d.worker_up(0, S);
        }
        assert_eq!(d.quarantined(), 0);
        // Crashing three times: only the first plan it held is quarantined.
        for _ in 0..3 {
            assert!(!d.assign(S).is_empty());
            d.worker_lost(0, true);
            d.worker_up(0, S);
        }
        assert_eq!(d.quarantined(), 1);
        let rest = d.assign(S);
        assert_eq!(rest.len(), 2);
        assert!(rest.iter().all(|a| a.index != 0), "{rest:?}");
    }

    #[test]
    fn the_blamed_plan_is_the_first_sent_not_the_first_slot() {
        // Longest plans are sent first: slot 2 goes first, and a worker that answers slot 2
        // and then dies was on the next one sent (slot 1), not on slot 0.
        let mut d = Dispatch::new(1, 1, 10 * S);
        d.start(1, &plans(&[1, 4, 9]));
        let a = d.assign(S);
        assert_eq!(a.iter().map(|a| a.index).collect::<Vec<_>>(), [2, 1, 0]);
        assert_eq!(
            d.accept(1, 2, a[0].attempt, 0, eval(1.0), S),
            Verdict::Accepted
        );
        assert_eq!(d.worker_lost(0, true), 2);
        assert_eq!(d.quarantined(), 1);
        d.worker_up(0, S);
        let again = d.assign(S);
        assert_eq!(
            again.iter().map(|a| a.index).collect::<Vec<_>>(),
            [0],
            "slot 1 was the one it was on; slot 0 is innocent"
        );
    }

    #[test]
    fn plans_go_to_their_preferred_worker_while_the_load_stays_even() {
        let mut d = Dispatch::new(2, 3, 10 * S);
        d.start(1, &plans(&[5, 5, 5, 5]));
        d.prefer(&[Some(1), Some(1), Some(0), None]);
        let a = d.assign(S);
        let to: Vec<u32> = a.iter().map(|a| a.worker).collect();
        assert_eq!(to, [1, 1, 0, 0], "{a:?}");
        // Everything prefers worker 1: it gets half a worker's share more at most.
        let mut d = Dispatch::new(2, 3, 10 * S);
        d.start(1, &plans(&[5; 12]));
        d.prefer(&[Some(1); 12]);
        let on1 = d.assign(S).iter().filter(|a| a.worker == 1).count();
        assert_eq!(on1, 8);
    }

    #[test]
    fn undelivered_plans_wait_for_a_ready_worker() {
        let mut d = Dispatch::new(1, 3, 10 * S);
        d.start(1, &plans(&[2, 2]));
        let a = d.assign(S);
        for x in &a {
            d.undelivered(*x, S);
        }
        assert!(!d.any_ready());
        assert!(d.assign(S).is_empty());
        d.worker_up(0, 2 * S);
        assert_eq!(d.assign(2 * S).len(), 2);
    }

    #[test]
    fn a_worker_given_up_on_is_tried_again_after_a_deadline() {
        let mut d = Dispatch::new(1, 3, 10 * S);
        d.start(1, &plans(&[2]));
        let a = d.assign(S);
        assert_eq!(d.check_deadlines(12 * S), vec![0]);
        assert!(d.assign(12 * S).is_empty(), "hung: nothing sent");
        assert!(d.check_deadlines(20 * S).is_empty());
        assert!(!d.any_ready());
        // Silent for another deadline: tried again rather than waited on for ever.
        assert!(d.check_deadlines(23 * S).is_empty());
        let b = d.assign(23 * S);
        assert_eq!(b.len(), 1);
        assert_eq!(b[0].attempt, a[0].attempt + 1);
    }

    proptest! {
        /// Whatever workers die and however answers arrive, each plan gets exactly one
        /// accepted result, and the results come back in plan order.
        #[test]
        fn every_plan_gets_exactly_one_accepted_result(
            lens in proptest::collection::vec(1usize..50, 1..40),
            workers in 1u32..5,
            deaths in proptest::collection::vec((0u32..5, 0usize..40), 0..6),
        ) {
            let mut d = Dispatch::new(workers, 1000, 1000 * S);
            let ps = plans(&lens);
            d.start(3, &ps);
            let mut accepted = vec![0u32; ps.len()];
            let mut inflight: Vec<Assignment> = d.assign(S);
            let mut deaths = deaths.into_iter();
            let mut step = 0usize;
            while !d.is_complete() {
                step += 1;
                prop_assert!(step < 10_000);
                if let Some((w, at)) = deaths.next() && at <= inflight.len() && w < workers {
                    d.worker_lost(w, true);
                    d.worker_up(w, S);
                }
                if let Some(a) = inflight.pop() {
                    let v = d.accept(3, a.index, a.attempt, a.worker, eval(a.index as f64), S);
                    if v == Verdict::Accepted {
                        accepted[a.index as usize] += 1;
                    }
                }
                inflight.extend(d.assign(S));
            }
            prop_assert!(accepted.iter().all(|&n| n == 1));
            let r = d.take_results().expect("complete");
            for (i, e) in r.iter().enumerate() {
                prop_assert_eq!(e.fitness, i as f64);
            }
        }
    }
}
