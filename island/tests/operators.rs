//! Property tests of the GA operators and the search's determinism.

use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use selfplan_island::{
    BatchEvaluator, Control, GaError, GaParams, Island, LengthBounds, MigrationPolicy, SearchSpec,
    Start, StopRules, crossover, delete_gene, draw_site, insert_gene, mutate, run_search,
    run_search_from,
};
use selfplan_proto::{Evaluation, ModuleId, Plan};

fn ids(v: &[u16]) -> Vec<ModuleId> {
    v.iter().copied().map(ModuleId).collect()
}

fn plan_strategy() -> impl Strategy<Value = Vec<ModuleId>> {
    proptest::collection::vec(0u16..1000, 0..80).prop_map(|v| ids(&v))
}

proptest! {
    #[test]
    fn crossover_joins_a_head_of_a_to_a_tail_of_b(
        a in plan_strategy(), b in plan_strategy(), seed in any::<u64>(),
        min in 0usize..20, extra in 0usize..200, tail in 0.0f64..20.0,
    ) {
        let bounds = LengthBounds { min, max: min + extra };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x = crossover(&a, a.len(), &b, b.len(), tail, bounds, &mut rng);
        match x.cuts {
            Some((c1, c2)) => {
                prop_assert!(c1 <= a.len() && c2 <= b.len());
                prop_assert_eq!(&x.child_a[..c1], &a[..c1]);
                prop_assert_eq!(&x.child_a[c1..], &b[c2..]);
                prop_assert_eq!(&x.child_b[..c2], &b[..c2]);
                prop_assert_eq!(&x.child_b[c2..], &a[c1..]);
                prop_assert!(bounds.contains(x.child_a.len()));
                prop_assert!(bounds.contains(x.child_b.len()));
                // Genes are conserved between the two children.
                prop_assert_eq!(x.child_a.len() + x.child_b.len(), a.len() + b.len());
            }
            None => {
                prop_assert_eq!(&x.child_a, &a);
                prop_assert_eq!(&x.child_b, &b);
            }
        }
    }

    #[test]
    fn crossover_cuts_stay_within_the_given_ranges(
        a in plan_strategy(), b in plan_strategy(), seed in any::<u64>(), ra in 0usize..80, rb in 0usize..80,
    ) {
        let bounds = LengthBounds { min: 0, max: 1000 };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x = crossover(&a, ra, &b, rb, 8.0, bounds, &mut rng);
        let (c1, c2) = x.cuts.expect("wide bounds always succeed");
        prop_assert!(c1 <= ra.min(a.len()));
        prop_assert!(c2 <= rb.min(b.len()));
    }

    #[test]
    fn mutation_draws_only_from_the_reduced_inventory(
        mut plan in plan_strategy(), genes in proptest::collection::vec(0u16..1000, 1..30), seed in any::<u64>(),
        last in 0usize..100,
    ) {
        let genes = ids(&genes);
        let before = plan.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let at = mutate(&mut plan, last, 8.0, &genes, &mut rng);
        prop_assert_eq!(plan.len(), before.len());
        match at {
            Some(at) => {
                prop_assert!(at <= last);
                prop_assert!(genes.contains(&plan[at]));
                for i in (0..plan.len()).filter(|&i| i != at) {
                    prop_assert_eq!(plan[i], before[i]);
                }
            }
            None => prop_assert!(before.is_empty()),
        }
    }

    #[test]
    fn insertion_and_deletion_respect_bounds_and_genes(
        plan in plan_strategy(), genes in proptest::collection::vec(0u16..1000, 1..30), seed in any::<u64>(),
        min in 0usize..10, max in 10usize..100,
    ) {
        let genes = ids(&genes);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut p = plan.clone();
        if let Some(at) = insert_gene(&mut p, usize::MAX, 4.0, &genes, max, &mut rng) {
            prop_assert!(plan.len() < max);
            prop_assert_eq!(p.len(), plan.len() + 1);
            prop_assert!(genes.contains(&p[at]));
            prop_assert_eq!(&p[..at], &plan[..at]);
            prop_assert_eq!(&p[at + 1..], &plan[at..]);
        } else {
            prop_assert!(plan.len() >= max);
        }
        let mut q = plan.clone();
        if let Some(at) = delete_gene(&mut q, usize::MAX, 4.0, min, &mut rng) {
            prop_assert!(plan.len() > min);
            prop_assert_eq!(&q[..at], &plan[..at]);
            prop_assert_eq!(&q[at..], &plan[at + 1..]);
        } else {
            prop_assert!(plan.len() <= min);
        }
    }

    #[test]
    fn sites_stay_in_range(last in 0usize..500, tail in 0.0f64..100.0, seed in any::<u64>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..20 {
            prop_assert!(draw_site(last, tail, &mut rng) <= last);
        }
    }
}

/// A pure stand-in for the simulator: a plan "executes" while its genes keep ascending; fitness
/// is the executed length.
#[derive(Debug)]
struct Ascending;

impl BatchEvaluator for Ascending {
    fn evaluate_batch(&mut self, plans: &[Plan]) -> Vec<Evaluation> {
        plans
            .iter()
            .map(|p| {
                let mut n = 0;
                while n + 1 < p.len() && p[n + 1] > p[n] {
                    n += 1;
                }
                let executed = (n + usize::from(!p.is_empty())).min(p.len());
                let stop = (executed < p.len()).then(|| selfplan_proto::Stop {
                    constraint: selfplan_proto::Constraint::Inapplicable,
                    module_index: executed as u32,
                    module: p[executed],
                    detail: String::new(),
                });
                Evaluation {
                    fitness: executed as f64,
                    executed: executed as u32,
                    reached: executed >= 8,
                    energy: 0.0,
                    distance: 0.0,
                    stop,
                }
            })
            .collect()
    }
}

/// An island after its first generation, evaluated by `evaluator`.
fn evaluated(
    id: u32,
    seed: u64,
    ga: GaParams,
    genes: Vec<ModuleId>,
    evaluator: &mut dyn BatchEvaluator,
) -> Island {
    let mut island = Island::new(id, seed, ga, genes).expect("island");
    let batch = island.batch();
    island
        .complete(evaluator.evaluate_batch(&batch))
        .expect("sizes match");
    island
}

fn spec(seed: u64, islands: u32) -> SearchSpec {
    SearchSpec {
        seed,
        islands,
        ga: GaParams {
            population: 20,
            init_max_length: 30,
            ..GaParams::default()
        },
        stop: StopRules {
            max_generations: Some(60),
            ..StopRules::default()
        },
        migration: MigrationPolicy::default(),
        genes: ids(&(1..=20).collect::<Vec<_>>()),
        warm: Vec::new(),
        strategies: Vec::new(),
    }
}

/// Levenshtein distance: swaps, insertions and deletions from `a` to `b`.
fn edits(a: &[ModuleId], b: &[ModuleId]) -> usize {
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, x) in a.iter().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, y) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(x != y)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

#[test]
fn a_warm_start_seeds_a_quarter_of_the_first_population_with_the_plan_and_its_mutants() {
    let sp = spec(3, 1);
    let warm: Plan = ids(&[5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 999, 17]);
    let mut island = Island::new(0, 3, sp.ga, sp.genes.clone()).expect("island");
    let random = island.batch();
    island.warm_start(3, std::slice::from_ref(&warm));
    let batch = island.batch();
    assert_eq!(batch.len(), random.len());
    // The plan itself, its unknown gene 999 swapped for a known one.
    let first = &batch[0];
    assert_eq!(first.len(), warm.len());
    assert_eq!(first[..12], warm[..12]);
    assert_eq!(first[13], warm[13]);
    assert!(sp.genes.contains(&first[12]));
    // Mutants of it: a quarter of the population, each one to three changes away.
    let quarter = sp.ga.population / 4;
    for m in &batch[1..quarter] {
        assert_ne!(m, first);
        assert!(m.len().abs_diff(first.len()) <= 3, "{m:?}");
        assert!(edits(m, first) <= 3, "{m:?} is not near {first:?}");
    }
    // The rest is the random population, untouched.
    assert_eq!(batch[quarter..], random[quarter..]);
    for p in &batch {
        assert!((sp.ga.min_length..=sp.ga.max_length).contains(&p.len()));
        assert!(p.iter().all(|g| sp.genes.contains(g)));
    }
    // Repeatable from the seed; a different island draws other mutants.
    let mut again = Island::new(0, 3, sp.ga, sp.genes.clone()).expect("island");
    again.warm_start(3, std::slice::from_ref(&warm));
    assert_eq!(again.batch(), batch);
    let mut other = Island::new(1, 3, sp.ga, sp.genes.clone()).expect("island");
    other.warm_start(3, std::slice::from_ref(&warm));
    assert_eq!(other.batch()[0][..12], batch[0][..12]);
    assert_ne!(other.batch()[1..quarter], batch[1..quarter]);
    // No warm plans (or only empty ones): the random population stays.
    let mut cold = Island::new(0, 3, sp.ga, sp.genes.clone()).expect("island");
    cold.warm_start(3, &[Vec::new()]);
    assert_eq!(cold.batch(), random);
}

#[test]
fn the_same_seed_gives_the_same_bits() {
    for islands in [1, 3] {
        let a = run_search(&spec(7, islands), &mut Ascending, &mut |_| {
            Control::Continue
        })
        .expect("runs");
        let b = run_search(&spec(7, islands), &mut Ascending, &mut |_| {
            Control::Continue
        })
        .expect("runs");
        let (pa, pb) = (a.best.expect("best"), b.best.expect("best"));
        assert_eq!(pa.plan, pb.plan);
        assert_eq!(pa.eval.fitness.to_bits(), pb.eval.fitness.to_bits());
        assert_eq!(a.evaluations, b.evaluations);
        let c = run_search(&spec(8, islands), &mut Ascending, &mut |_| {
            Control::Continue
        })
        .expect("runs");
        assert!(c.best.is_some());
    }
}

#[test]
fn a_search_resumed_from_saved_islands_ends_as_the_uninterrupted_one() {
    for islands in [1, 3] {
        let mut s = spec(5, islands);
        s.stop.stop_on_goal = false;
        s.stop.max_generations = Some(70);
        let whole = run_search(&s, &mut Ascending, &mut |_| Control::Continue).expect("runs");
        // The islands as a checkpoint keeps them at generation 30, through their encoding.
        let mut at30: Option<Vec<u8>> = None;
        let mut stop_at_40 = |p: &selfplan_island::Progress| {
            if p.generation >= 40 {
                Control::Stop(selfplan_island::StopReason::Interrupted)
            } else {
                Control::Continue
            }
        };
        run_search_from(
            &s,
            Start::Fresh,
            &mut Ascending,
            &mut stop_at_40,
            Some(selfplan_island::Saving {
                every: 1,
                save: &mut |g, isl| {
                    if g == 30 {
                        at30 = Some(postcard::to_stdvec(isl).expect("encodes"));
                    }
                },
            }),
        )
        .expect("runs");
        let saved: Vec<Island> =
            postcard::from_bytes(&at30.expect("saved at 30")).expect("decodes");
        let resumed = run_search_from(
            &s,
            Start::Saved(saved),
            &mut Ascending,
            &mut |_| Control::Continue,
            None,
        )
        .expect("resumes");
        assert_eq!(resumed.generations, whole.generations);
        assert_eq!(resumed.evaluations, whole.evaluations);
        assert_eq!(resumed.simulations, whole.simulations);
        assert_eq!(resumed.best, whole.best);
        assert_eq!(resumed.best_island, whole.best_island);
        assert_eq!(
            resumed.islands, whole.islands,
            "every island's state, streams included"
        );
    }
}

#[test]
fn saved_islands_of_another_search_are_refused() {
    let s = spec(5, 2);
    let mut at: Option<Vec<Island>> = None;
    run_search_from(
        &s,
        Start::Fresh,
        &mut Ascending,
        &mut |_| Control::Continue,
        Some(selfplan_island::Saving {
            every: 1,
            save: &mut |g, isl| {
                if g == 3 {
                    at = Some(isl.to_vec());
                }
            },
        }),
    )
    .expect("runs");
    let saved = at.expect("saved");
    let three = spec(5, 3);
    assert!(matches!(
        run_search_from(
            &three,
            Start::Saved(saved.clone()),
            &mut Ascending,
            &mut |_| Control::Continue,
            None
        ),
        Err(GaError::Saved(_))
    ));
    let mut other = s.clone();
    other.ga.population += 2;
    assert!(matches!(
        run_search_from(
            &other,
            Start::Saved(saved),
            &mut Ascending,
            &mut |_| Control::Continue,
            None
        ),
        Err(GaError::Saved(_))
    ));
}

#[test]
fn the_search_climbs_the_toy_landscape() {
    let mut s = spec(3, 2);
    s.stop.max_generations = Some(500);
    let r = run_search(&s, &mut Ascending, &mut |_| Control::Continue).expect("runs");
    assert!(
        r.best.expect("best").eval.reached,
        "8 ascending genes out of 20 are easy to find"
    );
}

#[test]
fn the_best_fitness_of_an_island_never_decreases() {
    let mut island = Island::new(0, 5, spec(5, 1).ga, spec(5, 1).genes).expect("island");
    let mut last = f64::NEG_INFINITY;
    for _ in 0..40 {
        let batch = island.batch();
        let results = Ascending.evaluate_batch(&batch);
        island.complete(results).expect("sizes match");
        let best = island.best().expect("best").eval.fitness;
        assert!(best >= last);
        last = best;
        island.breed();
    }
}

#[test]
fn a_batch_of_the_wrong_size_is_refused() {
    let mut island = Island::new(0, 5, spec(5, 1).ga, spec(5, 1).genes).expect("island");
    assert!(island.complete(Vec::new()).is_err());
}

#[test]
fn bad_parameters_name_the_key() {
    let ga = GaParams {
        elitism: 50,
        population: 40,
        ..GaParams::default()
    };
    let err = Island::new(0, 1, ga, ids(&[1])).expect_err("refused");
    assert!(err.to_string().contains("elitism"), "{err}");
    assert!(Island::new(0, 1, GaParams::default(), Vec::new()).is_err());
}

/// Every plan scores the same: the island can only stall.
#[derive(Debug)]
struct Flat;

impl BatchEvaluator for Flat {
    fn evaluate_batch(&mut self, plans: &[Plan]) -> Vec<Evaluation> {
        plans
            .iter()
            .map(|_| Evaluation {
                fitness: 1.0,
                executed: 0,
                reached: false,
                energy: 0.0,
                distance: 1.0,
                stop: None,
            })
            .collect()
    }
}

#[test]
fn a_stalled_island_restarts_and_takes_no_migrants_meanwhile() {
    let ga = GaParams {
        population: 10,
        restart_after: 5,
        ..GaParams::default()
    };
    let mut island = Island::new(0, 1, ga, ids(&[1, 2, 3])).expect("island");
    let mut generations = 0;
    while island.restarts() == 0 && generations < 50 {
        let batch = island.batch();
        island
            .complete(Flat.evaluate_batch(&batch))
            .expect("sizes match");
        island.breed();
        generations += 1;
    }
    assert_eq!(island.restarts(), 1);
    assert_eq!(
        generations, 6,
        "first generation sets the lineage's best, five more stall"
    );
    // A restart draws a whole new population: every plan needs simulating.
    assert_eq!(island.batch().len(), 10);
    let batch = island.batch();
    island
        .complete(Flat.evaluate_batch(&batch))
        .expect("sizes match");
    let migrant = selfplan_island::Member {
        plan: ids(&[1]),
        eval: Evaluation {
            fitness: 9.0,
            ..Flat.evaluate_batch(&[ids(&[1])])[0].clone()
        },
    };
    assert!(
        !island.immigrate(migrant.clone()),
        "quarantined after a restart"
    );
    let never = GaParams {
        population: 10,
        restart_after: 0,
        ..GaParams::default()
    };
    let mut other = evaluated(1, 1, never, ids(&[1, 2, 3]), &mut Flat);
    assert!(
        other.immigrate(migrant),
        "a better migrant replaces the worst"
    );
    assert_eq!(other.best().map(|b| b.eval.fitness), Some(9.0));
}

#[test]
fn ring_migration_delivers_each_migrant_to_the_successor_once() {
    let ga = GaParams {
        population: 10,
        init_max_length: 30,
        ..GaParams::default()
    };
    let genes = ids(&(1..=20).collect::<Vec<_>>());
    let mut islands: Vec<Island> = (0..3)
        .map(|i| evaluated(i, 4, ga, genes.clone(), &mut Ascending))
        .collect();
    let before: Vec<f64> = islands
        .iter()
        .map(|i| i.best().map_or(0.0, |b| b.eval.fitness))
        .collect();
    let policy = MigrationPolicy {
        count: 2,
        ..MigrationPolicy::default()
    };
    let log = selfplan_island::migrate(&mut islands, &policy);
    assert_eq!(log.len(), 6);
    for from in 0..3u32 {
        let sent: Vec<_> = log.iter().filter(|d| d.from == from).collect();
        assert_eq!(sent.len(), 2);
        assert!(sent.iter().all(|d| d.to == (from + 1) % 3));
    }
    for d in &log {
        assert_eq!(d.accepted, d.reason.is_none());
    }
    for (i, island) in islands.iter().enumerate() {
        assert!(
            island.best().map_or(0.0, |b| b.eval.fitness) >= before[i],
            "best never decreases"
        );
    }
}

#[test]
fn malformed_migrants_are_refused_with_a_reason() {
    let ga = GaParams {
        population: 10,
        max_length: 40,
        init_max_length: 30,
        ..GaParams::default()
    };
    let island = evaluated(0, 4, ga, ids(&[1, 2, 3]), &mut Ascending);
    let ok = Ascending.evaluate_batch(&[ids(&[1, 2, 3])]).remove(0);
    let member = |plan: Vec<ModuleId>, fitness: f64| selfplan_island::Member {
        plan,
        eval: Evaluation {
            fitness,
            ..ok.clone()
        },
    };
    assert_eq!(island.check_migrant(&member(ids(&[1, 2, 3]), 3.0)), Ok(()));
    let refused = |m| island.check_migrant(&m).map_err(|r| r.name());
    assert_eq!(refused(member(ids(&[1, 2, 9]), 3.0)), Err("unknown_module"));
    assert_eq!(
        refused(member(ids(&[1, 2, 3]), f64::NAN)),
        Err("non_finite_fitness")
    );
    assert_eq!(refused(member(ids(&[1; 41]), 3.0)), Err("length"));
    assert_eq!(refused(member(Vec::new(), 3.0)), Err("length"));
}
