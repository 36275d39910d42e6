//! The island node as a state machine: event sequences in, actions checked. The same node runs
//! in the island process and in the in-process search, so these sequences are the contract of
//! both: the dispatch of a batch, the barrier, the stop, lost workers and islands, migrants
//! judged on arrival, and results in any order giving the same island.

use selfplan_island::{
    Action, Event, GaParams, IslandNode, IslandSpec, MigrationPolicy, Note, Phase, SearchSpec,
    StopRules, Topology,
};
use selfplan_proto::wire::{ControlKind, ReportKind};
use selfplan_proto::{Evaluation, Layout, ModuleId, Plan, PlanHeader};
use std::time::Duration;

/// Fitness: the length of the plan's ascending head (a cheap stand-in for the simulator).
fn ascending(p: &[ModuleId]) -> Evaluation {
    let mut n = 0;
    while n + 1 < p.len() && p[n + 1] > p[n] {
        n += 1;
    }
    let executed = (n + usize::from(!p.is_empty())).min(p.len());
    Evaluation {
        fitness: executed as f64,
        executed: executed as u32,
        reached: false,
        energy: 0.0,
        distance: 1.0,
        stop: None,
    }
}

fn spec(islands: u32, workers: u32, interval: u64, migrants: usize) -> IslandSpec {
    let search = SearchSpec {
        seed: 11,
        islands,
        ga: GaParams {
            population: 8,
            init_min_length: 4,
            init_max_length: 12,
            ..GaParams::default()
        },
        stop: StopRules {
            max_generations: Some(50),
            ..StopRules::default()
        },
        migration: MigrationPolicy {
            topology: Topology::Ring,
            interval,
            count: migrants,
        },
        genes: (1..=20).map(ModuleId).collect(),
        warm: Vec::new(),
        strategies: Vec::new(),
    };
    IslandSpec {
        layout: Layout {
            run: "node-test".into(),
            run_id: selfplan_proto::run_id("node-test"),
            islands,
            workers,
            batch: 8,
            max_len: u32::try_from(search.ga.max_length).expect("small"),
            migrants: u32::try_from(migrants).expect("small"),
        },
        search,
        deterministic: true,
        worker_deadline_ms: 1000,
        max_tries: 3,
        log_dir: None,
        parent: 0,
        checkpoint_every: None,
        resume: false,
        state_dir: None,
    }
}

fn tick(node: &mut IslandNode, ms: u64) -> Vec<Action> {
    node.on(Event::Tick {
        now: Duration::from_millis(ms),
    })
    .expect("tick")
}

/// (generation, index, attempt, worker) of every evaluation asked for.
fn asked(actions: &[Action]) -> Vec<Ask> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Evaluate {
                generation,
                assignment,
            } => Some((
                *generation,
                assignment.index,
                assignment.attempt,
                assignment.worker,
            )),
            _ => None,
        })
        .collect()
}

fn reports(actions: &[Action], kind: ReportKind) -> Vec<u64> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Report(r) if r.kind == kind as u16 => Some(r.generation),
            _ => None,
        })
        .collect()
}

fn migrants(actions: &[Action]) -> Vec<(PlanHeader, Vec<u16>)> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Migrate { header, genes } => Some((*header, genes.clone())),
            _ => None,
        })
        .collect()
}

/// Answers every asked evaluation (in the order given) and returns the node's actions.
fn answer(node: &mut IslandNode, asks: &[Ask]) -> Vec<Action> {
    let mut out = Vec::new();
    for &(generation, index, attempt, worker) in asks {
        let plan: Plan = node
            .batch_plan(generation, index)
            .expect("a plan of the current batch")
            .clone();
        out.extend(
            node.on(Event::Result {
                generation,
                index,
                attempt,
                worker,
                eval: ascending(&plan),
                applied: 0,
                resumed: false,
            })
            .expect("result"),
        );
    }
    out
}

fn offer(node: &mut IslandNode, m: &(PlanHeader, Vec<u16>)) -> Vec<Action> {
    node.on(Event::Migrant {
        header: &m.0,
        genes: &m.1,
        simulate: &mut ascending,
    })
    .expect("migrant")
}

#[test]
fn a_batch_goes_to_the_workers_and_its_results_complete_the_generation() {
    let mut node = IslandNode::new(spec(1, 2, 10, 0), 0, None).expect("node");
    let first = tick(&mut node, 0);
    let asks = asked(&first);
    assert_eq!(asks.len(), 8, "every plan of the first batch is sent");
    assert!(asks.iter().all(|a| a.0 == 0 && a.2 == 1));
    assert!(asks.iter().any(|a| a.3 == 0) && asks.iter().any(|a| a.3 == 1));
    // Nothing more to send before the results.
    assert!(asked(&tick(&mut node, 1)).is_empty());
    let (last, rest) = asks.split_last().expect("plans");
    answer(&mut node, rest);
    assert!(reports(&tick(&mut node, 2), ReportKind::Progress).is_empty());
    answer(&mut node, &[*last]);
    let after = tick(&mut node, 3);
    assert_eq!(reports(&after, ReportKind::Progress), vec![1]);
    assert!(
        after.iter().any(|a| matches!(a, Action::Best { .. })),
        "the first best plan is told"
    );
    assert!(
        asked(&after).iter().all(|a| a.0 == 1),
        "the next batch goes out"
    );
    assert_eq!(node.island().generation(), 1);
}

#[test]
fn results_in_any_order_give_the_same_island() {
    let run = |reverse: bool| {
        let mut node = IslandNode::new(spec(1, 3, 10, 0), 0, None).expect("node");
        let mut actions = tick(&mut node, 0);
        for _ in 0..5 {
            let mut asks = asked(&actions);
            if reverse {
                asks.reverse();
            }
            answer(&mut node, &asks);
            actions = tick(&mut node, 0);
        }
        node.into_island()
    };
    assert_eq!(run(false), run(true));
}

#[test]
fn the_barrier_waits_for_every_senders_migrants_then_passes() {
    // Two islands in a ring, migrating every generation: each waits for the other's two.
    let mut a = IslandNode::new(spec(2, 1, 1, 2), 0, None).expect("node 0");
    let mut b = IslandNode::new(spec(2, 1, 1, 2), 1, None).expect("node 1");
    let asks_a = asked(&tick(&mut a, 0));
    let asks_b = asked(&tick(&mut b, 0));
    answer(&mut a, &asks_a);
    let done_a = tick(&mut a, 1);
    let from_a = migrants(&done_a);
    assert_eq!(from_a.len(), 2);
    assert!(
        from_a
            .iter()
            .all(|(h, _)| h.to == 1 && h.island == 0 && h.of == 2)
    );
    assert_eq!(a.phase(), Phase::Barrier(1));
    assert!(
        reports(&done_a, ReportKind::Progress).is_empty(),
        "no report before the barrier"
    );
    // Island 0 waits while island 1's migrants have not come.
    assert!(reports(&tick(&mut a, 2), ReportKind::Progress).is_empty());
    answer(&mut b, &asks_b);
    let from_b = migrants(&tick(&mut b, 1));
    offer(&mut a, &from_b[0]);
    assert!(reports(&tick(&mut a, 3), ReportKind::Progress).is_empty());
    let mut got = offer(&mut a, &from_b[1]);
    got.extend(tick(&mut a, 4));
    assert_eq!(reports(&got, ReportKind::Progress), vec![1]);
    let received = got
        .iter()
        .filter(|x| matches!(x, Action::Note(Note::Received { from: 1, .. })))
        .count();
    assert_eq!(received, 2, "both migrants competed, in rank order");
    assert_eq!(a.phase(), Phase::Evaluating);
}

#[test]
fn a_lying_migrant_is_refused_and_the_barrier_does_not_wait_for_it() {
    let mut a = IslandNode::new(spec(2, 1, 1, 1), 0, None).expect("node 0");
    let mut b = IslandNode::new(spec(2, 1, 1, 1), 1, None).expect("node 1");
    let asks = asked(&tick(&mut a, 0));
    answer(&mut a, &asks);
    tick(&mut a, 1);
    let asks = asked(&tick(&mut b, 0));
    answer(&mut b, &asks);
    let mut lie = migrants(&tick(&mut b, 1)).remove(0);
    lie.0.fitness += 1.0;
    let refused = offer(&mut a, &lie);
    assert!(
        refused.iter().any(|x| matches!(
            x,
            Action::Note(Note::Refused { why, .. }) if why.name() == "fitness"
        )),
        "{refused:?}"
    );
    let passed = tick(&mut a, 2);
    assert_eq!(reports(&passed, ReportKind::Progress), vec![1]);
    assert_eq!(a.report(ReportKind::Progress, 1).migrants_refused, 1);
}

#[test]
fn a_lost_sender_is_not_waited_for() {
    let mut a = IslandNode::new(spec(2, 1, 1, 1), 0, None).expect("node 0");
    let asks = asked(&tick(&mut a, 0));
    answer(&mut a, &asks);
    tick(&mut a, 1);
    assert_eq!(a.phase(), Phase::Barrier(1));
    let lost = a
        .on(Event::Control {
            kind: ControlKind::IslandLost,
            target: 1,
            value: 0,
        })
        .expect("control");
    assert!(matches!(lost[..], [Action::Note(Note::IslandLost(1))]));
    assert!(
        a.destinations().is_empty(),
        "no more migrants to a lost island"
    );
    assert_eq!(reports(&tick(&mut a, 2), ReportKind::Progress), vec![1]);
}

#[test]
fn told_to_stop_at_a_generation_the_node_finishes_there() {
    let mut node = IslandNode::new(spec(1, 1, 10, 0), 0, None).expect("node");
    node.on(Event::Control {
        kind: ControlKind::StopAt,
        target: 0,
        value: 2,
    })
    .expect("control");
    let mut actions = tick(&mut node, 0);
    let mut finished = Vec::new();
    for _ in 0..4 {
        let asks = asked(&actions);
        answer(&mut node, &asks);
        actions = tick(&mut node, 0);
        finished.extend(reports(&actions, ReportKind::Finished));
    }
    assert_eq!(finished, vec![2]);
    assert_eq!(node.phase(), Phase::Finished);
    assert_eq!(node.island().generation(), 2);
    assert!(
        asked(&tick(&mut node, 5)).is_empty(),
        "nothing more is sent"
    );
}

#[test]
fn a_lost_workers_plans_go_to_the_others_and_late_answers_are_dropped() {
    let mut node = IslandNode::new(spec(1, 2, 10, 0), 0, None).expect("node");
    let asks = asked(&tick(&mut node, 0));
    let on_0: Vec<_> = asks.iter().filter(|a| a.3 == 0).copied().collect();
    let on_1: Vec<_> = asks.iter().filter(|a| a.3 == 1).copied().collect();
    answer(&mut node, &on_1);
    let lost = node
        .on(Event::Control {
            kind: ControlKind::WorkerLost,
            target: 0,
            value: 1,
        })
        .expect("control");
    assert!(lost.iter().any(|a| matches!(
        a,
        Action::Note(Note::WorkerLost { worker: 0, taken_back }) if *taken_back == on_0.len()
    )));
    let again = asked(&tick(&mut node, 1));
    assert_eq!(again.len(), on_0.len());
    assert!(
        again.iter().all(|a| a.3 == 1 && a.2 == 2),
        "second attempts on worker 1"
    );
    // The dead worker's answer arrives after all: it counts for nothing.
    answer(&mut node, &on_0);
    assert!(reports(&tick(&mut node, 2), ReportKind::Progress).is_empty());
    answer(&mut node, &again);
    assert_eq!(reports(&tick(&mut node, 3), ReportKind::Progress), vec![1]);
    assert!(node.report(ReportKind::Progress, 1).late_results >= on_0.len() as u64);
}

#[test]
fn a_node_saves_its_state_before_it_breeds() {
    let mut s = spec(1, 1, 10, 0);
    s.checkpoint_every = Some(2);
    let mut node = IslandNode::new(s.clone(), 0, None).expect("node");
    let mut actions = tick(&mut node, 0);
    let mut saved = None;
    for _ in 0..3 {
        let asks = asked(&actions);
        answer(&mut node, &asks);
        actions = tick(&mut node, 0);
        for a in &actions {
            if let Action::Save { generation, island } = a {
                saved = Some((*generation, island.clone()));
            }
        }
    }
    let (g, island) = saved.expect("saved at generation 2");
    assert_eq!((g, island.generation()), (2, 2));
    // Resumed from the state, a node breeds the same next batch as the one that went on.
    let resumed = IslandNode::new(s, 0, Some(*island)).expect("resumed");
    let mut went_on = IslandNode::new(spec(1, 1, 10, 0), 0, None).expect("again");
    let mut actions = tick(&mut went_on, 0);
    for _ in 0..2 {
        let asks = asked(&actions);
        answer(&mut went_on, &asks);
        actions = tick(&mut went_on, 0);
    }
    let batch = |n: &IslandNode| -> Vec<Plan> {
        (0..8).filter_map(|i| n.batch_plan(2, i).cloned()).collect()
    };
    assert_eq!(batch(&resumed), batch(&went_on));
}

/// An evaluation asked for: (generation, index, attempt, worker).
type Ask = (u64, u32, u32, u32);

/// Takes node `i`'s actions into the pending results and migrants; whether it reported `until`.
fn absorb(
    i: usize,
    actions: &[Action],
    until: u64,
    asks: &mut Vec<(usize, Ask)>,
    mail: &mut Vec<(PlanHeader, Vec<u16>)>,
) -> bool {
    for a in asked(actions) {
        asks.push((i, a));
    }
    mail.extend(migrants(actions));
    reports(actions, ReportKind::Progress).contains(&until)
}

/// Two nodes in a ring run to generation `until` under a schedule: `pick(n)` chooses which of
/// `n` pending things happens next (a result answered, a migrant delivered, a node ticked). A
/// node that has reported `until` is left alone.
///
/// The schedule is made fair: a pick that changes nothing (a tick with nothing to do, or of a
/// node left alone) is followed by the next thing in turn, so a pending thing is taken within
/// `2n` picks whatever `pick` says (`pick` always 0 would otherwise tick one node for ever while
/// the other is never started). The loop's bound then only catches a real deadlock: both nodes
/// waiting with nothing pending that moves them.
fn run_pair(until: u64, pick: &mut dyn FnMut(usize) -> usize) -> (IslandNode, IslandNode) {
    let mut nodes = [
        IslandNode::new(spec(2, 2, 2, 2), 0, None).expect("node 0"),
        IslandNode::new(spec(2, 2, 2, 2), 1, None).expect("node 1"),
    ];
    let mut asks: Vec<(usize, Ask)> = Vec::new();
    let mut mail: Vec<(PlanHeader, Vec<u16>)> = Vec::new();
    let mut done = [false, false];
    let (mut idle, mut turn) = (false, 0usize);
    for _ in 0..100_000 {
        if done == [true, true] {
            break;
        }
        asks.retain(|(i, _)| !done[*i]);
        mail.retain(|(h, _)| !done[h.to as usize]);
        // Choices: every pending result, every migrant, a tick of either node.
        let n = asks.len() + mail.len() + 2;
        let k = if idle {
            turn += 1;
            turn % n
        } else {
            pick(n)
        };
        idle = false;
        let (i, actions) = if k < asks.len() {
            let (i, a) = asks.swap_remove(k);
            (i, answer(&mut nodes[i], &[a]))
        } else if k < asks.len() + mail.len() {
            let m = mail.swap_remove(k - asks.len());
            let i = m.0.to as usize;
            (i, offer(&mut nodes[i], &m))
        } else {
            let i = k - asks.len() - mail.len();
            let actions = if done[i] {
                Vec::new()
            } else {
                tick(&mut nodes[i], 0)
            };
            idle = actions.is_empty();
            (i, actions)
        };
        done[i] |= absorb(i, &actions, until, &mut asks, &mut mail);
    }
    assert_eq!(done, [true, true], "both nodes reach generation {until}");
    let [a, b] = nodes;
    (a, b)
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(32))]

    /// Whatever the order results and migrants arrive in, the barrier makes the same islands:
    /// the one barrier implementation is deterministic.
    #[test]
    fn any_arrival_order_gives_the_same_islands(
        choices in proptest::collection::vec(proptest::prelude::any::<u32>(), 1..4000),
    ) {
        // The reference: the pending things taken round in turn.
        let mut c = 0;
        let (r0, r1) = run_pair(6, &mut |n| {
            c += 1;
            c % n
        });
        let mut k = 0;
        let (a0, a1) = run_pair(6, &mut |n| {
            k += 1;
            choices[k % choices.len()] as usize % n
        });
        proptest::prop_assert_eq!(r0.into_island(), a0.into_island());
        proptest::prop_assert_eq!(r1.into_island(), a1.into_island());
    }
}
