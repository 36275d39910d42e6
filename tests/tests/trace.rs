//! `verify --trace` as an operator runs it before uplinking a plan: on every shipped plan
//! (`plans/<scenario>.json`, each found by `selfplan plan` on the scenario of the same name) the
//! trace is complete, every pose sound, and the last line says the goal was reached with every
//! foot on the top tread; on a failed lift-off the last line carries the three-legged stance's
//! figures. `show` draws the overview and the frame sheet.

use selfplan_e2e::{binary, read_jsonl, root, run, scratch};
use std::path::Path;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(120);
const FIELDS: [&str; 10] = [
    "index",
    "module",
    "phase",
    "body",
    "feet",
    "joints",
    "com_margin_m",
    "min_contact_force_n",
    "max_torque_ratio",
    "body_clearance_m",
];

fn trace(dir: &Path, scenario: &Path, plan: &Path) -> (Option<i32>, Vec<serde_json::Value>) {
    let out = dir.join("trace.jsonl");
    let _ = std::fs::remove_file(&out);
    let r = run(
        &binary("selfplan"),
        &[
            "verify",
            scenario.to_str().expect("utf-8"),
            plan.to_str().expect("utf-8"),
            "--trace",
            out.to_str().expect("utf-8"),
        ],
        dir,
        LIMIT,
    );
    assert!(out.exists(), "no trace: {}", r.stderr);
    (r.code, read_jsonl(&out))
}

/// The level of the top tread and the x of the last riser, from the scenario's steps.
fn top_of(scenario: &Path) -> Option<(f64, f64)> {
    let text = std::fs::read_to_string(scenario).expect("scenario");
    let doc: toml::Value = toml::from_str(&text).expect("toml");
    // A goal that does not ask for the feet on the top tread (the gap's ditch is its last).
    let on_top = doc.get("task").and_then(|t| t.get("feet_on_top_tread"));
    if on_top.and_then(toml::Value::as_bool) == Some(false) {
        return None;
    }
    let steps = doc.get("terrain")?.get("step")?.as_array()?;
    let rise: f64 = steps
        .iter()
        .map(|s| s["rise"].as_float().expect("rise"))
        .sum();
    let at = steps.last()?["at"].as_float()?;
    Some((rise, at))
}

#[test]
fn every_shipped_plan_is_traced_sound_to_its_goal() {
    let dir = scratch("trace-shipped");
    let plans = root().join("plans");
    let mut checked = 0;
    for entry in std::fs::read_dir(&plans).expect("plans/") {
        let plan = entry.expect("entry").path();
        if plan.extension().and_then(|e| e.to_str()) != Some("json") {
            continue;
        }
        let stem = plan.file_stem().and_then(|s| s.to_str()).expect("name");
        let scenario = root().join("scenarios").join(format!("{stem}.toml"));
        assert!(scenario.exists(), "{} has no scenario", plan.display());
        let (code, lines) = trace(&dir, &scenario, &plan);
        assert_eq!(code, Some(0), "{stem}: verify exits 0 for a reached plan");
        for (n, l) in lines.iter().enumerate() {
            for k in FIELDS {
                assert!(l.get(k).is_some(), "{stem} line {n}: no {k}");
            }
            assert!(
                l["min_contact_force_n"].as_f64().expect("force") >= 0.0,
                "{stem} {l}"
            );
            assert!(
                l["max_torque_ratio"].as_f64().expect("ratio") <= 1.0,
                "{stem} {l}"
            );
            assert!(
                l["com_margin_m"].as_f64().expect("margin") >= 0.0,
                "{stem} {l}"
            );
            assert_eq!(l["body"].as_object().expect("body").len(), 6);
        }
        let last = lines.last().expect("lines");
        assert_eq!(last["stop"], "reached", "{stem}");
        let feet: Vec<&serde_json::Value> = last["feet"]
            .as_array()
            .expect("feet")
            .iter()
            .filter(|f| f["contact"] == true)
            .collect();
        assert_eq!(feet.len(), 4, "{stem}: every leg stands");
        if let Some((top, at)) = top_of(&scenario) {
            for f in feet {
                let (x, z) = (f["x"].as_f64().expect("x"), f["z"].as_f64().expect("z"));
                assert!(
                    (z - top).abs() < 1e-9,
                    "{stem}: {f} not on the top tread {top}"
                );
                assert!(
                    x >= at + 0.008 - 1e-9,
                    "{stem}: {f} not past the last riser {at}"
                );
            }
        }
        checked += 1;
    }
    assert!(checked >= 4, "only {checked} shipped plans");
}

#[test]
fn a_failed_lift_off_ends_the_trace_with_the_three_legged_stance() {
    let dir = scratch("trace-lift");
    let plan = dir.join("plan.json");
    std::fs::write(&plan, r#"{"plan": [2, 4, 6, 14, 14, 202]}"#).expect("write");
    let (code, lines) = trace(&dir, &root().join("scenarios/walk-24in.toml"), &plan);
    assert_eq!(code, Some(1), "not reached");
    let last = lines.last().expect("lines");
    assert_eq!(last["index"], 6);
    assert_eq!(last["stop"]["constraint"], "static_stability", "{last}");
    assert!(
        last["com_margin_m"].as_f64().expect("margin") < 0.005,
        "{last}"
    );
    let phases: Vec<&str> = lines
        .iter()
        .map(|l| l["phase"].as_str().expect("phase"))
        .collect();
    assert!(
        phases
            .iter()
            .all(|p| ["lift", "swing", "place", "end"].contains(p))
    );
}

#[test]
fn show_draws_the_overview_and_the_frame_sheet() {
    let dir = scratch("trace-show");
    let plan = root().join("plans/step-5in.json");
    let r = run(
        &binary("selfplan"),
        &[
            "show",
            root()
                .join("scenarios/step-5in.toml")
                .to_str()
                .expect("utf-8"),
            plan.to_str().expect("utf-8"),
            "--out",
            "pics",
        ],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    for f in ["side-view.svg", "side-view.png", "frames.svg", "frames.png"] {
        let p = dir.join("pics").join(f);
        assert!(
            std::fs::metadata(&p)
                .map(|m| m.len() > 1000)
                .unwrap_or(false),
            "{}",
            p.display()
        );
    }
}

#[test]
fn the_solar_walk_needs_its_recharges() {
    let dir = scratch("trace-solar");
    let shipped = root().join("plans/walk-48in-solar.json");
    let text = std::fs::read_to_string(&shipped).expect("shipped plan");
    let doc: serde_json::Value = serde_json::from_str(&text).expect("json");
    let plan: Vec<u64> = doc["plan"]
        .as_array()
        .expect("plan")
        .iter()
        .map(|v| v.as_u64().expect("id"))
        .collect();
    assert!(plan.contains(&921), "the plan recharges");
    let without: Vec<u64> = plan.into_iter().filter(|&id| id != 921).collect();
    let p = dir.join("without.json");
    std::fs::write(&p, serde_json::json!({ "plan": without }).to_string()).expect("write");
    let (code, lines) = trace(&dir, &root().join("scenarios/walk-48in-solar.toml"), &p);
    assert_eq!(code, Some(1), "not reached without recharging");
    let last = lines.last().expect("lines");
    assert_eq!(last["stop"]["constraint"], "power", "{last}");
}
