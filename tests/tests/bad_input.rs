//! Bad input exits 2 with a message naming the file, key and value, and never panics.

use selfplan_e2e::{binary, run, scenario, scratch};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(60);

fn expect_2(args: &[&str], dir: &std::path::Path, mentions: &[&str]) {
    let r = run(&binary("selfplan"), args, dir, LIMIT);
    assert_eq!(r.code, Some(2), "{args:?}: {}\n{}", r.stdout, r.stderr);
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    for m in mentions {
        assert!(
            r.stderr.contains(m),
            "{args:?} should mention {m}: {}",
            r.stderr
        );
    }
}

#[test]
fn an_unknown_key_exits_2_naming_it() {
    let dir = scratch("bad-unknown");
    let sc = scenario(&dir, |s| s + "\n[bogus_table]\nwibble_key = 3\n");
    expect_2(
        &["plan", sc.to_str().unwrap_or_default(), "--out", "o.json"],
        &dir,
        &["bogus_table", "scenario.toml"],
    );
    assert!(!dir.join("o.json").exists(), "nothing written on bad input");
}

#[test]
fn a_nan_and_a_bad_joint_exit_2() {
    let dir = scratch("bad-values");
    let sc = scenario(&dir, |s| s.replace("height = 0.1524", "height = nan"));
    expect_2(
        &["plan", sc.to_str().unwrap_or_default()],
        &dir,
        &["start.height", "NaN"],
    );
    let sc = scenario(&dir, |s| s);
    let robot = dir.join("robot.toml");
    let text = std::fs::read_to_string(&robot).unwrap_or_default();
    std::fs::write(
        &robot,
        text.replace(
            "hip_pitch = { min = -1.2, max = 1.5",
            "hip_pitch = { min = 1.6, max = 1.5",
        ),
    )
    .expect("write");
    expect_2(
        &["filters", sc.to_str().unwrap_or_default()],
        &dir,
        &["limb_model.hip_pitch.min", "robot.toml"],
    );
}

#[test]
fn missing_files_and_bad_plans_exit_2() {
    let dir = scratch("bad-files");
    expect_2(&["plan", "nowhere.toml"], &dir, &["nowhere.toml"]);
    let sc = scenario(&dir, |s| s);
    std::fs::write(dir.join("bad.json"), r#"{"plan":[1,5,77777]}"#).expect("write");
    expect_2(
        &["verify", sc.to_str().unwrap_or_default(), "bad.json"],
        &dir,
        &["77777", "bad.json"],
    );
    expect_2(
        &["verify", sc.to_str().unwrap_or_default(), "none.json"],
        &dir,
        &["none.json"],
    );
    expect_2(
        &[
            "plan",
            sc.to_str().unwrap_or_default(),
            "--out",
            "no/such/dir/p.json",
        ],
        &dir,
        &["no/such/dir"],
    );
    expect_2(&["plan", "--seed", "x"], &dir, &["--seed"]);
}
