//! `selfplan compare` run as a user runs it: every planner on a short walk, the files it
//! writes, and its refusals.

use selfplan_e2e::{binary, run, scenario, scratch};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(300);

/// A short walk: 3 in forward, which every planner but the random one reaches in a few
/// thousand evaluations.
fn short_walk(s: String) -> String {
    s.replace("goal_x = 0.6096            # 24 in", "goal_x = 0.0762")
}

/// A CSV file's rows after its header, split into fields.
fn fields(csv: &str) -> Vec<Vec<&str>> {
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect()
}

#[test]
fn compare_runs_every_planner_and_writes_the_runs_the_summary_and_a_plot() {
    let dir = scratch("compare-ok");
    let sc = scenario(&dir, short_walk);
    let r = run(
        &binary("selfplan"),
        &[
            "compare",
            sc.to_str().unwrap_or_default(),
            "--seeds",
            "2",
            "--budget",
            "4000",
            "--threads",
            "2",
            "--out",
            "c",
        ],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(0), "{}\n{}", r.stdout, r.stderr);
    let csv = std::fs::read_to_string(dir.join("c/compare.csv")).expect("compare.csv");
    let rows = fields(csv.as_str());
    assert_eq!(rows.len(), 14, "{csv}");
    for m in [
        "random",
        "rmhc",
        "beam",
        "paper-ga",
        "islands",
        "gait",
        "best-first",
    ] {
        let mine: Vec<&Vec<&str>> = rows.iter().filter(|r| r[1] == m).collect();
        assert_eq!(mine.len(), 2, "{m}: {csv}");
        for r in mine {
            let evaluations: u64 = r[6].parse().expect("evaluations");
            // The GAs stop at the first generation at or past the budget; the others never pass it.
            let slack = if m == "islands" || m == "paper-ga" || m == "gait" {
                200
            } else {
                0
            };
            assert!(
                evaluations <= 4000 + slack,
                "{m} spent {evaluations}: {csv}"
            );
            if r[3] == "true" {
                let to: u64 = r[4].parse().expect("evaluations to success");
                assert!(to <= evaluations, "{csv}");
                // Children that inherit a parent's evaluation count as evaluations without
                // applying a module (the GAs), so only a positive count is certain.
                let modules: u64 = r[5].parse().expect("modules applied to success");
                assert!(modules > 0, "{csv}");
            }
            assert!(!r[11].is_empty(), "{m} names its settings: {csv}");
        }
    }
    // The default climbs the short walk.
    assert!(
        rows.iter()
            .filter(|r| r[1] == "islands")
            .all(|r| r[3] == "true"),
        "{csv}"
    );
    let summary = std::fs::read_to_string(dir.join("c/summary.csv")).expect("summary.csv");
    assert_eq!(summary.lines().count(), 8, "{summary}");
    assert!(
        summary
            .lines()
            .next()
            .unwrap_or_default()
            .contains("wilson_low")
    );
    for ext in ["svg", "png"] {
        let f = dir.join("c/compare").with_extension(ext);
        assert!(
            std::fs::metadata(&f).is_ok_and(|m| m.len() > 1000),
            "{}",
            f.display()
        );
    }
}

#[test]
fn compare_refuses_an_unknown_planner_and_a_zero_budget() {
    let dir = scratch("compare-bad");
    let sc = scenario(&dir, short_walk);
    let s = sc.to_str().unwrap_or_default();
    let r = run(
        &binary("selfplan"),
        &["compare", s, "--methods", "random,astar", "--out", "c"],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr.contains("unknown planner \"astar\""),
        "{}",
        r.stderr
    );
    let r = run(
        &binary("selfplan"),
        &["compare", s, "--budget", "0", "--out", "c"],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("--budget 0"), "{}", r.stderr);
    assert!(
        !dir.join("c/compare.csv").exists(),
        "nothing run, nothing written"
    );
}

#[test]
fn tuning_tries_each_planner_on_tuning_seeds_and_says_what_it_chose() {
    let dir = scratch("compare-tune");
    let sc = scenario(&dir, short_walk);
    let r = run(
        &binary("selfplan"),
        &[
            "compare",
            sc.to_str().unwrap_or_default(),
            "--methods",
            "rmhc,best-first",
            "--tune",
            "--tune-seeds",
            "1",
            "--seeds",
            "2",
            "--budget",
            "3000",
            "--threads",
            "2",
            "--out",
            "c",
        ],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(0), "{}\n{}", r.stdout, r.stderr);
    let tune = std::fs::read_to_string(dir.join("c/tune.csv")).expect("tune.csv");
    let rows = fields(tune.as_str());
    for m in ["rmhc", "best-first"] {
        let mine: Vec<&Vec<&str>> = rows.iter().filter(|r| r[1] == m).collect();
        assert_eq!(mine.len(), 4, "four settings on one tuning seed: {tune}");
        let settings: std::collections::HashSet<&str> = mine.iter().map(|r| r[11]).collect();
        assert_eq!(settings.len(), 4, "each a different setting: {tune}");
    }
    assert!(
        rows.iter()
            .all(|r| r[2].parse::<u64>().is_ok_and(|s| s > 1_000_000)),
        "tuning seeds are never test seeds: {tune}"
    );
    let summary = std::fs::read_to_string(dir.join("c/summary.csv")).expect("summary.csv");
    let head: Vec<&str> = summary
        .lines()
        .next()
        .unwrap_or_default()
        .split(',')
        .collect();
    let at = head
        .iter()
        .position(|h| *h == "settings")
        .expect("a settings column");
    for line in summary.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        assert!(
            tune.contains(f[at]),
            "the chosen setting was one tried: {}\n{tune}",
            f[at]
        );
    }
    let csv = std::fs::read_to_string(dir.join("c/compare.csv")).expect("compare.csv");
    assert!(
        csv.lines()
            .skip(1)
            .all(|l| l.split(',').nth(2).is_some_and(|s| s == "1" || s == "2")),
        "test seeds 1 and 2: {csv}"
    );
}
