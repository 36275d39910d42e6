//! Bad scenario, robot and plan files give errors naming the file, key and value; the shipped
//! scenarios load; in-process evaluation does not depend on the number of threads.

use selfplan_coordinator::{
    PlanFileError, Scenario, ScenarioError, ThreadedEvaluator, read_plan_ids,
};
use selfplan_island::{
    BatchEvaluator, Control, MigrationPolicy, SearchSpec, StopRules, run_search,
};
use selfplan_proto::Inventory;
use selfplan_sim::{IncrementalSpec, RobotModel, Simulator};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A scratch directory of this test process. The directories of earlier, finished test
/// processes are removed here, so runs do not pile them up in the temporary directory.
fn scratch(name: &str) -> PathBuf {
    static SWEPT: std::sync::Once = std::sync::Once::new();
    SWEPT.call_once(|| {
        let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
            return;
        };
        for e in entries.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            let pid = n
                .strip_prefix("selfplan-inputs-")
                .and_then(|r| r.split('-').next())
                .and_then(|p| p.parse::<u32>().ok());
            if let Some(pid) = pid
                && pid != std::process::id()
                && !Path::new(&format!("/proc/{pid}")).exists()
            {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    });
    let dir = std::env::temp_dir().join(format!("selfplan-inputs-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Writes a copy of the step scenario with `edit` applied and its robot file beside it.
fn variant(
    name: &str,
    edit: impl Fn(String) -> String,
    robot_edit: impl Fn(String) -> String,
) -> PathBuf {
    let dir = scratch(name);
    let sc = std::fs::read_to_string(root().join("scenarios/step-5in.toml")).expect("scenario");
    let robot = std::fs::read_to_string(root().join("robots/paper-robot.toml")).expect("robot");
    std::fs::write(dir.join("robot.toml"), robot_edit(robot)).expect("write");
    let sc = sc.replace("../robots/paper-robot.toml", "robot.toml");
    let path = dir.join("scenario.toml");
    std::fs::write(&path, edit(sc)).expect("write");
    path
}

fn load_err(path: &Path) -> String {
    Scenario::load(path)
        .map(|_| ())
        .expect_err("must be refused")
        .to_string()
}

#[test]
fn shipped_scenarios_load_and_start() {
    for name in [
        "step-5in",
        "step-5in-paper-ga",
        "walk-24in",
        "stairs-4x4in",
        "stairs-4x4in-paper",
        "stairs-3x5in",
        "stairs-4x4in-macro",
        "stairs-8x4in",
        "step-6in-28in",
        "step-down-4in",
        "step-3in-12in",
        "walk-48in-solar",
    ] {
        let sc = Scenario::load(&root().join(format!("scenarios/{name}.toml"))).expect(name);
        assert_eq!(sc.name, name);
        assert_eq!(sc.sha256.len(), 64);
        Simulator::with_terrain(sc.robot.clone(), sc.sim, &sc.terrain(), &Inventory::paper())
            .expect("valid start");
    }
}

#[test]
fn the_robot_file_is_the_paper_robot() {
    let sc = Scenario::load(&root().join("scenarios/step-5in.toml")).expect("loads");
    let paper = RobotModel::paper();
    assert_eq!(sc.robot.limbs.len(), paper.limbs.len());
    assert_eq!(sc.robot.body, paper.body);
    assert_eq!(sc.robot.limb_model, paper.limb_model);
    for (a, b) in sc.robot.limbs.iter().zip(&paper.limbs) {
        assert_eq!(a.id, b.id);
        assert_eq!(a.role, b.role);
        for k in 0..3 {
            assert!((a.mount[k] - b.mount[k]).abs() < 1e-9 && (a.home[k] - b.home[k]).abs() < 1e-9);
        }
    }
}

#[test]
fn an_unknown_key_is_named() {
    let p = variant(
        "unknown",
        |s| s + "\n[bogus_table]\nwibble_key = 3\n",
        |r| r,
    );
    let e = load_err(&p);
    assert!(
        e.contains("bogus_table") && e.contains("scenario.toml"),
        "{e}"
    );
    let p = variant(
        "unknown-task",
        |s| s.replace("[task]\n", "[task]\ngoal_z = 1.0\n"),
        |r| r,
    );
    assert!(load_err(&p).contains("goal_z"));
}

#[test]
fn a_nan_or_zero_rise_is_refused_with_key_and_value() {
    let p = variant("nan", |s| s.replace("rise = 0.127", "rise = nan"), |r| r);
    let e = load_err(&p);
    assert!(
        e.contains("terrain.step[0].rise") && e.contains("NaN"),
        "{e}"
    );
    let p = variant("zero", |s| s.replace("rise = 0.127", "rise = 0.0"), |r| r);
    assert!(load_err(&p).contains("terrain.step[0].rise"));
}

#[test]
fn out_of_range_values_are_refused() {
    let cases: [(&str, &str, &str); 4] = [
        ("goal_x = 0.65", "goal_x = inf", "task.goal_x"),
        ("population = 40", "population = 1", "ga.population"),
        (
            "stability_margin = 0.005",
            "stability_margin = -0.1",
            "sim.stability_margin",
        ),
        ("count = 4", "count = 0", "islands.count"),
    ];
    for (from, to, key) in cases {
        let p = variant(key, |s| s.replace(from, to), |r| r);
        let e = load_err(&p);
        assert!(e.contains(key), "{key}: {e}");
    }
}

#[test]
fn robot_errors_name_the_robot_file() {
    let p = variant("mass", |s| s, |r| r.replace("mass = 3.0", "mass = -3.0"));
    let e = load_err(&p);
    assert!(
        e.contains("robot.toml") && e.contains("body.mass") && e.contains("-3"),
        "{e}"
    );
    let p = variant(
        "joint",
        |s| s,
        |r| {
            r.replace(
                "knee = { min = 0.1, max = 2.8",
                "knee = { min = 2.9, max = 2.8",
            )
        },
    );
    let e = load_err(&p);
    assert!(e.contains("limb_model.knee.min"), "{e}");
    let p = variant("limb", |s| s, |r| r.replace("id = 6", "id = 5"));
    assert!(load_err(&p).contains("appears twice"));
}

#[test]
fn a_missing_file_is_named() {
    let p = scratch("missing").join("nope.toml");
    let err = Scenario::load(&p).expect_err("missing");
    assert!(matches!(err, ScenarioError::Read { .. }));
    assert!(err.to_string().contains("nope.toml"));
    // The chain a binary prints (`{:#}`) says the I/O error once.
    let chain = format!("{:#}", anyhow::Error::new(err));
    assert_eq!(chain.matches("No such file").count(), 1, "{chain}");
}

#[test]
fn plan_files_with_unknown_ids_are_refused() {
    let dir = scratch("plans");
    let inv = Inventory::paper();
    let cases = [
        (r#"{"plan":[1,5,77777]}"#, "plan[2] = 77777"),
        (r#"{"plan":[1,5,7]}"#, "plan[2] = 7"),
        (r#"{"plan":[1,"x"]}"#, "plan[1]"),
        (r#"{"plan":[1,-3]}"#, "plan[1]"),
        (r#"{"plans":[1]}"#, "`plan`"),
        (r#"{"plan":[1,101],"plan":[1]}"#, "duplicate field `plan`"),
        ("[1, 2", "not JSON"),
    ];
    for (i, (text, expect)) in cases.iter().enumerate() {
        let p = dir.join(format!("p{i}.json"));
        std::fs::write(&p, text).expect("write");
        let e = read_plan_ids(&p, &inv).expect_err(text);
        assert!(e.to_string().contains(expect), "{text}: {e}");
    }
    let p = dir.join("ok.json");
    std::fs::write(&p, r#"{"plan":[1,101,410,923]}"#).expect("write");
    assert_eq!(read_plan_ids(&p, &inv).expect("valid").len(), 4);
    assert!(matches!(
        read_plan_ids(&dir.join("none.json"), &inv),
        Err(PlanFileError::Read { .. })
    ));
}

fn small_search(sc: &Scenario) -> SearchSpec {
    let report = selfplan_coordinator::apply_filters(&Inventory::paper(), &sc.task, &sc.robot);
    SearchSpec {
        seed: 11,
        islands: 2,
        ga: sc.ga,
        stop: StopRules {
            max_generations: Some(40),
            ..sc.stop
        },
        migration: MigrationPolicy {
            interval: 10,
            ..MigrationPolicy::default()
        },
        genes: report.reduced.ids(),
        warm: Vec::new(),
        strategies: Vec::new(),
    }
}

#[test]
fn results_do_not_depend_on_threads_or_incremental_evaluation_and_known_results_are_exact() {
    let sc = Scenario::load(&root().join("scenarios/walk-24in.toml")).expect("loads");
    let sim = Simulator::with_terrain(sc.robot.clone(), sc.sim, &sc.terrain(), &Inventory::paper())
        .expect("sim");
    let spec = small_search(&sc);
    let full = IncrementalSpec {
        enabled: false,
        ..IncrementalSpec::default()
    };
    let checked = IncrementalSpec {
        check: true,
        ..IncrementalSpec::default()
    };
    let mut e1 = ThreadedEvaluator::new(&sim, 1, checked);
    let one = run_search(&spec, &mut e1, &mut |_| Control::Continue).expect("runs");
    let mut e2 = ThreadedEvaluator::new(&sim, 2, IncrementalSpec::default());
    let two = run_search(&spec, &mut e2, &mut |_| Control::Continue).expect("runs");
    let mut e3 = ThreadedEvaluator::new(&sim, 2, full);
    let three = run_search(&spec, &mut e3, &mut |_| Control::Continue).expect("runs");
    assert!(e1.mismatches.is_empty(), "{:?}", e1.mismatches.first());
    let (a, b, c) = (
        one.best.expect("best"),
        two.best.expect("best"),
        three.best.expect("best"),
    );
    assert_eq!(a.plan, b.plan);
    assert_eq!(a.plan, c.plan);
    assert_eq!(a.eval.fitness.to_bits(), b.eval.fitness.to_bits());
    assert_eq!(a.eval.fitness.to_bits(), c.eval.fitness.to_bits());
    assert_eq!(
        (one.evaluations, e1.modules),
        (three.evaluations, e3.modules)
    );
    // Incremental evaluation applied fewer modules than simulating from the start.
    let (inc, fig) = (e2.figures(), e3.figures());
    assert!(inc.plans_resumed > 0, "{inc:?}");
    assert!(
        inc.modules_applied < fig.modules_applied,
        "{inc:?} against {fig:?}"
    );
    assert!(
        one.simulations < one.evaluations,
        "some results are known from parents"
    );
    // Every member's evaluation, simulated or known from a parent, is what the simulator says.
    let mut ev = ThreadedEvaluator::new(&sim, 2, full);
    for island in &one.islands {
        let plans: Vec<_> = island.members().iter().map(|m| m.plan.clone()).collect();
        let fresh = ev.evaluate_batch(&plans);
        for (m, e) in island.members().iter().zip(fresh) {
            assert_eq!(m.eval, e);
        }
    }
}

#[test]
fn an_augmented_inventory_is_loaded_checked_and_round_trips() {
    let with = |inv: &'static str| {
        move |s: String| {
            s.replacen(
                "robot = \"robot.toml\"",
                &format!("robot = \"robot.toml\"\ninventory = \"{inv}\""),
                1,
            )
        }
    };
    let good = variant("macros-good", with("aug.toml"), |r| r);
    let dir = good.parent().expect("dir").to_path_buf();
    let m = selfplan_proto::Macro {
        id: selfplan_proto::ModuleId(1001),
        name: "two-sways".into(),
        modules: vec![selfplan_proto::ModuleId(3), selfplan_proto::ModuleId(4)],
    };
    selfplan_coordinator::write_macros(&dir.join("aug.toml"), std::slice::from_ref(&m))
        .expect("write");
    let sc = Scenario::load(&good).expect("loads");
    assert_eq!(sc.macros(), [m].as_slice());
    assert!(sc.inventory().contains(selfplan_proto::ModuleId(1001)));
    let report = selfplan_coordinator::apply_filters(sc.inventory(), &sc.task, &sc.robot);
    assert!(
        report.reduced.contains(selfplan_proto::ModuleId(1001)),
        "its modules all stay"
    );
    // Bad macros are refused with the file, the entry and why.
    for (name, text, want) in [
        (
            "macros-range",
            "[[macro]]\nid = 5\nname = \"x\"\nmodules = [1]\n",
            "ids of macros start at 1000",
        ),
        (
            "macros-unknown",
            "[[macro]]\nid = 1001\nname = \"x\"\nmodules = [1, 777]\n",
            "not a primitive module",
        ),
        (
            "macros-key",
            "[[macro]]\nid = 1001\nname = \"x\"\nmodules = [1]\nspeed = 2\n",
            "unknown field",
        ),
    ] {
        let path = variant(name, with("aug.toml"), |r| r);
        std::fs::write(path.parent().expect("dir").join("aug.toml"), text).expect("write");
        let err = load_err(&path);
        assert!(
            err.contains("aug.toml") && err.contains(want),
            "{name}: {err}"
        );
    }
    let missing = variant("macros-missing", with("nope.toml"), |r| r);
    assert!(load_err(&missing).contains("nope.toml"));
}

#[test]
fn an_inline_scenario_reads_files_only_inside_its_allowed_directory() {
    let dir = scratch("within");
    let allowed = dir.join("allowed");
    std::fs::create_dir_all(allowed.join("scenarios")).expect("dir");
    std::fs::create_dir_all(allowed.join("robots")).expect("dir");
    std::fs::copy(
        root().join("robots/paper-robot.toml"),
        allowed.join("robots/paper-robot.toml"),
    )
    .expect("robot");
    std::fs::copy(
        root().join("robots/paper-robot.toml"),
        dir.join("secret.toml"),
    )
    .expect("copy");
    let text = std::fs::read_to_string(root().join("scenarios/step-5in.toml")).expect("scenario");
    // As shipped: `../robots/...` from `scenarios/`, inside.
    let sc = Scenario::from_text_within(&text, &allowed, "scenarios/step-5in.toml").expect("loads");
    assert_eq!(sc.name, "step-5in");
    // Read as if at the top, the same `..` leaves the directory: refused, naming the key.
    let e = Scenario::from_text_within(&text, &allowed, "request.toml").expect_err("outside");
    assert!(
        matches!(e, ScenarioError::Outside { key: "robot", .. }),
        "{e}"
    );
    // Absolute paths, `..` to an existing file and a link out are refused alike.
    std::os::unix::fs::symlink(dir.join("secret.toml"), allowed.join("link.toml")).expect("link");
    for robot in [
        dir.join("secret.toml").display().to_string(),
        "../secret.toml".to_string(),
        "link.toml".to_string(),
        "../../../../../../etc/passwd".to_string(),
    ] {
        let t = text.replace("../robots/paper-robot.toml", &robot);
        let e = Scenario::from_text_within(&t, &allowed, "request.toml").expect_err(&robot);
        assert!(
            e.to_string()
                .contains("no readable regular file of that name inside the allowed directory"),
            "{robot}: {e}"
        );
    }
    let t = text.replace("robot = ", "inventory = \"../../x.toml\"\nrobot = ");
    let e = Scenario::from_text_within(&t, &allowed, "scenarios/a.toml").expect_err("inventory");
    assert!(
        matches!(
            e,
            ScenarioError::Outside {
                key: "inventory",
                ..
            }
        ),
        "{e}"
    );
    for name in ["../x.toml", "/etc/x.toml", ""] {
        let e = Scenario::from_text_within(&text, &allowed, name).expect_err(name);
        assert!(
            matches!(e, ScenarioError::Outside { key: "path", .. }),
            "{name}: {e}"
        );
    }
}
