//! `selfplan export mjcf` and `selfplan physics` as a robotics team runs them: the model MuJoCo
//! loads has our kinematics (every traced pose of the shipped plans put into it puts each foot
//! where our trace says, within 1e-6 m); the shipped step plan, replayed in MuJoCo, holds (the
//! verdict and its figures written); the closed loop re-plans from where MuJoCo's robot stands
//! and goes on from MuJoCo's state; a leg lifted with the centre of mass outside the
//! other three is reported as tipping; bad input exits 2. The replay's Python (with `mujoco`
//! pinned) is `target/physics-venv`, made from PyPI when missing (`.ci/run` makes it).

use selfplan_e2e::{binary, python_venv, root, run, scratch};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(600);

/// The Python with the replay's pinned packages: `target/physics-venv`, made if missing (once
/// per test binary).
fn python() -> PathBuf {
    static MADE: OnceLock<PathBuf> = OnceLock::new();
    MADE.get_or_init(|| {
        let req = root().join("tools/physics/requirements.txt");
        python_venv(
            "physics-venv",
            "mujoco, numpy, PIL, OpenGL",
            &["-r", path(&req)],
        )
    })
    .clone()
}

/// A JSON file the replay wrote.
fn read_json(p: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .expect("json")
}

fn path(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn physics(dir: &Path, scenario: &str, plan: &Path, extra: &[&str]) -> selfplan_e2e::Run {
    let py = python();
    let sc = root().join(scenario);
    let mut args = vec!["physics", path(&sc), path(plan), "--python", path(&py)];
    args.extend_from_slice(extra);
    run(&binary("selfplan"), &args, dir, LIMIT)
}

#[test]
fn the_exported_model_has_our_kinematics_on_every_traced_pose() {
    let dir = scratch("physics-kinematics");
    let r = run(
        &binary("selfplan"),
        &[
            "export",
            "mjcf",
            path(&root().join("scenarios/step-5in.toml")),
            "--out",
            path(&dir.join("m")),
        ],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let xml = std::fs::read_to_string(dir.join("m/model.xml")).expect("model.xml");
    assert_eq!(xml.matches("type=\"hinge\"").count(), 18);
    assert!(xml.contains("<freejoint"));
    for stem in ["step-5in", "stairs-4x4in", "walk-24in"] {
        let out = dir.join(stem);
        let r = physics(
            &dir,
            &format!("scenarios/{stem}.toml"),
            &root().join(format!("plans/{stem}.json")),
            &["--check-kinematics", "--out", path(&out)],
        );
        assert_eq!(r.code, Some(0), "{stem}: {}{}", r.stdout, r.stderr);
        let line = r
            .stdout
            .lines()
            .find(|l| l.contains("worst distance"))
            .unwrap_or_else(|| panic!("{stem}: no figure in {}", r.stdout));
        let worst: f64 = line
            .split_whitespace()
            .rev()
            .nth(1)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{stem}: {line}"));
        assert!(worst <= 1e-6, "{stem}: {line}");
    }
}

#[test]
fn the_shipped_step_plan_climbs_the_step_in_mujoco() {
    let dir = scratch("physics-step");
    let out = dir.join("out");
    let r = physics(
        &dir,
        "scenarios/step-5in.toml",
        &root().join("plans/step-5in.json"),
        &["--out", path(&out)],
    );
    // The shipped plan holds: planned on our model, it climbs the step in MuJoCo with nothing
    // of the verdict's list leaving the plan.
    assert_eq!(r.code, Some(0), "held: {}{}", r.stdout, r.stderr);
    let report: Value = read_json(&out.join("physics.json"));
    assert_eq!(report["verdict"], "held", "{}", r.stdout);
    let poses = report["poses"].as_u64().expect("poses");
    assert!(poses > 400, "{poses}");
    assert_eq!(report["poses_replayed"].as_u64(), Some(poses), "no fall");
    assert_eq!(report["goal_reached"], Value::Bool(true), "{}", r.stdout);
    let verdict = report["verdict"].as_str().expect("verdict");
    assert_eq!(r.code == Some(0), verdict == "held", "{verdict}");
    assert!(r.stdout.contains("verdict: "), "{}", r.stdout);
    let per = report["per_pose"].as_array().expect("per_pose");
    assert_eq!(per.len() as u64, poses);
    for k in [
        "body_error_m",
        "tilt_error_deg",
        "slip_m",
        "max_torque_ratio",
        "touched",
    ] {
        assert!(per[0].get(k).is_some(), "no {k}");
    }
    assert!(report["max_torque_ratio"].as_f64().expect("ratio") <= 1.0 + 1e-9);
}

#[test]
fn a_leg_lifted_with_the_centre_of_mass_outside_the_other_three_tips() {
    // The body moved 3 in to the right over four standing feet (our model accepts it), then the
    // front right leg lifted 6 cm: the centre of mass is 4.5 cm outside the other three feet
    // (our model refuses the lift, so the replay is handed the pose by hand).
    let dir = scratch("physics-tip");
    let plan = dir.join("shift.json");
    std::fs::write(&plan, r#"{"plan": [4, 4, 4]}"#).expect("plan");
    let out = dir.join("out");
    let r = physics(
        &dir,
        "scenarios/walk-24in.toml",
        &plan,
        &["--out", path(&out), "--check-kinematics"],
    );
    assert_eq!(r.code, Some(0), "{}{}", r.stdout, r.stderr);
    let input_path = out.join("replay-input.json");
    let mut input: Value = read_json(&input_path);
    let poses = input["poses"].as_array_mut().expect("poses");
    let last = poses.last().expect("a pose").clone();
    assert_eq!(
        last["body"][1].as_f64().map(|y| (y + 0.0762).abs() < 1e-9),
        Some(true),
        "the body 3 in to the right: {}",
        last["body"]
    );
    let mut lifted = last.clone();
    // Limb 2 (index 1): its hip pitch raised 0.6 rad lifts the foot about 6 cm.
    let pitch = lifted["joints"][1][1].as_f64().expect("pitch");
    lifted["joints"][1][1] = Value::from(pitch + 0.6);
    lifted["contact"][1] = Value::Bool(false);
    lifted["grounded"][1] = Value::Bool(false);
    lifted["targets"] = Value::Array(vec![lifted["joints"].clone()]);
    lifted["phase"] = Value::from("swing");
    poses.push(lifted);
    std::fs::write(&input_path, serde_json::to_vec(&input).expect("json")).expect("write");
    let report_path = out.join("physics.json");
    let r = Command::new(python())
        .arg(out.join("replay.py"))
        .arg(&input_path)
        .arg(&report_path)
        .output()
        .expect("replay");
    assert_eq!(r.status.code(), Some(1), "not held: {r:?}");
    let report: Value = read_json(&report_path);
    let first = &report["first"];
    assert_eq!(
        first["pose"].as_u64(),
        Some(poses_len(&input) - 1),
        "the lift is where physics leaves the plan: {first}"
    );
    let cause = first["cause"].as_str().expect("cause");
    assert!(matches!(cause, "tipped" | "fell"), "{first}");
}

fn poses_len(input: &Value) -> u64 {
    input["poses"].as_array().expect("poses").len() as u64
}

#[test]
fn bad_input_exits_2_with_the_reason() {
    let dir = scratch("physics-bad");
    let step = root().join("scenarios/step-5in.toml");
    let plan = root().join("plans/step-5in.json");
    let bin = binary("selfplan");
    let r = run(
        &bin,
        &[
            "physics",
            path(&step),
            path(&plan),
            "--seconds-per-pose",
            "0",
        ],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr.contains("--seconds-per-pose 0: must be within"),
        "{}",
        r.stderr
    );
    let r = run(&bin, &["physics", "nowhere.toml", path(&plan)], &dir, LIMIT);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("nowhere.toml"), "{}", r.stderr);
    let r = run(
        &bin,
        &["export", "mjcf", path(&step), "--kp=-1"],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("--kp -1"), "{}", r.stderr);
    let r = run(&bin, &["export", "mjcf", "nowhere.toml"], &dir, LIMIT);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
}

#[test]
fn render_draws_the_replay() {
    // Three body moves forward on the walk: a short replay, drawn at every pose.
    let dir = scratch("physics-render");
    let plan = dir.join("three.json");
    std::fs::write(&plan, r#"{"plan": [1, 1, 1]}"#).expect("plan");
    let out = dir.join("out");
    let r = physics(
        &dir,
        "scenarios/walk-24in.toml",
        &plan,
        &[
            "--out",
            path(&out),
            "--render",
            "--render-every",
            "1",
            "--seconds-per-pose",
            "0.5",
        ],
    );
    assert!(matches!(r.code, Some(0 | 1)), "{}{}", r.stdout, r.stderr);
    let report: Value = read_json(&out.join("physics.json"));
    assert_eq!(
        report["render"]["frames"].as_u64(),
        Some(4),
        "the start and three poses"
    );
    let first = std::fs::read(out.join("frames/0000.png")).expect("frame");
    let last = std::fs::read(out.join("frames/0003.png")).expect("frame");
    assert!(first.len() > 2000 && last.len() > 2000, "not blank");
    assert_ne!(first, last, "the robot moved between the frames");
    assert!(
        std::fs::metadata(out.join("replay.gif"))
            .expect("gif")
            .len()
            > 2000
    );
    assert!(
        std::fs::metadata(out.join("sheet.png"))
            .expect("sheet")
            .len()
            > 2000
    );
}

#[test]
fn the_closed_loop_replans_from_where_the_robot_stands_and_goes_on_from_there() {
    let dir = scratch("physics-closed-loop");
    let out = dir.join("out");
    let r = physics(
        &dir,
        "scenarios/step-5in.toml",
        &root().join("plans/step-5in.json"),
        &[
            "--replan-every",
            "25",
            "--seconds-per-pose",
            "0.5",
            "--out",
            path(&out),
        ],
    );
    assert!(matches!(r.code, Some(0 | 1)), "{}{}", r.stdout, r.stderr);
    let report = read_json(&out.join("closed-loop.json"));
    assert_eq!(r.code == Some(0), report["verdict"] == "held", "{report}");
    let segments = report["segments"].as_array().expect("segments");
    assert!(segments.len() >= 2, "{}", r.stdout);
    // After each segment but the last, the rest of the plan was kept or a search ran.
    assert_eq!(
        report["replans"].as_u64().expect("replans")
            + report["kept"].as_u64().expect("kept")
            + report["open_loop"].as_u64().expect("open_loop"),
        segments.len() as u64 - 1
    );
    assert!(segments[0]["start"].is_null());
    assert_eq!(segments[0]["modules"].as_u64(), Some(25));
    // Each later segment starts where MuJoCo's robot stood at the end of the one before (the
    // feet put on the terrain: MuJoCo's contacts are soft), and the replay went on from there.
    for (k, segment) in segments.iter().enumerate().skip(1) {
        let saved = read_json(&out.join(format!("segment-{:03}/state.json", k - 1)));
        if segment["after_modules"].as_u64() != Some(0) {
            continue; // going on open loop: the plan started before
        }
        let start = &segment["start"];
        assert_eq!(
            start["body_position"], saved["body_position"],
            "segment {k}"
        );
        assert_eq!(start["body_rpy"], saved["body_rpy"], "segment {k}");
        for (given, measured) in start["feet"]
            .as_array()
            .expect("feet")
            .iter()
            .zip(saved["feet"].as_array().expect("feet"))
        {
            assert_eq!(given[0], measured[0]);
            assert_eq!(given[1], measured[1]);
            let dz = given[2].as_f64().expect("z") - measured[2].as_f64().expect("z");
            assert!(
                (0.0..0.003).contains(&dz),
                "a foot lifted {dz} m onto the terrain"
            );
        }
        assert!(start["energy"].as_f64().expect("energy") > 0.0);
        let input = read_json(&out.join(format!("segment-{k:03}/replay-input.json")));
        assert_eq!(
            input["resume_state"],
            format!("../segment-{:03}/state.json", k - 1)
        );
    }
    assert!(r.stdout.contains("re-plans"), "{}", r.stdout);
}

#[test]
fn a_plan_from_a_start_state_is_verified_from_it_and_a_bad_state_exits_2() {
    let dir = scratch("physics-start-state");
    let sc = root().join("scenarios/step-5in.toml");
    // The scenario's start 1 in further on: body and feet.
    let state = serde_json::json!({
        "body_position": [0.0254, 0.0, 0.1524],
        "body_rpy": [0.0, 0.0, 0.0],
        "feet": [[0.127, 0.127, 0.0], [0.127, -0.127, 0.0], [-0.0762, 0.127, 0.0], [-0.0762, -0.127, 0.0]],
        "energy": 2.0
    });
    std::fs::write(dir.join("state.json"), state.to_string()).expect("written");
    let plan = dir.join("plan.json");
    let r = run(
        &binary("selfplan"),
        &[
            "plan",
            path(&sc),
            "--start-state",
            path(&dir.join("state.json")),
            "--in-process",
            "--quiet",
            "--out",
            path(&plan),
        ],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(0), "{}{}", r.stdout, r.stderr);
    let file = read_json(&plan);
    assert_eq!(file["start_state"], state);
    assert_eq!(file["verified"], true);
    let v = run(
        &binary("selfplan"),
        &["verify", path(&sc), path(&plan)],
        &dir,
        LIMIT,
    );
    assert_eq!(v.code, Some(0), "{}{}", v.stdout, v.stderr);
    assert!(
        v.stderr.contains("starts where its start_state says"),
        "{}",
        v.stderr
    );
    let fitness = file["fitness"].as_f64().expect("fitness");
    assert!(
        v.stdout.contains(&format!("fitness {fitness:.4}")),
        "{fitness}: {}",
        v.stdout
    );
    // The open-loop replay starts at the scenario's start: such a plan is refused.
    let r = physics(
        &dir,
        "scenarios/step-5in.toml",
        &plan,
        &["--out", path(&dir.join("replay"))],
    );
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr.contains("planned from a measured start"),
        "{}",
        r.stderr
    );
    // Bad states: a foot in the air, a missing key, not JSON.
    for (text, says) in [
        (
            state
                .to_string()
                .replace("[0.127,0.127,0.0]", "[0.127,0.127,0.05]"),
            "limb 1's foot at z = 0.0500",
        ),
        (
            r#"{"body_position": [0, 0, 0.15], "body_rpy": [0, 0, 0]}"#.to_string(),
            "missing field `feet`",
        ),
        ("not json".to_string(), "not a start state"),
    ] {
        std::fs::write(dir.join("bad.json"), &text).expect("written");
        let r = run(
            &binary("selfplan"),
            &[
                "plan",
                path(&sc),
                "--start-state",
                path(&dir.join("bad.json")),
                "--in-process",
                "--quiet",
                "--out",
                path(&dir.join("bad-plan.json")),
            ],
            &dir,
            LIMIT,
        );
        assert_eq!(r.code, Some(2), "{text}: {}", r.stderr);
        assert!(r.stderr.contains(says), "{text}: {}", r.stderr);
        assert!(!dir.join("bad-plan.json").exists());
    }
}
