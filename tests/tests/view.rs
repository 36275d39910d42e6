//! `selfplan view` as a user runs it: one page in `--out`, which names no other file and no
//! address, with a pose per line of `verify --trace` (each the trace's line); `show` writes the
//! same page beside its pictures; bad input exits 2 naming it and writes nothing. And the page in
//! a real browser: headless Chromium driven by playwright-core (`tools/viewer/test/`), which
//! loads it from file:// with the network refused, checks what it draws against the trace,
//! its slider, keys, address, cameras, and that a plan of 1,000 modules plays at 30 frames a
//! second or more.

use selfplan_e2e::{binary, root, run, scene_in, scratch};
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const LIMIT: Duration = Duration::from_secs(300);

#[test]
fn view_writes_one_page_of_every_traced_pose_and_show_writes_it_too() {
    let dir = scratch("view");
    let sc = root().join("scenarios/step-5in.toml");
    let plan = root().join("plans/step-5in.json");
    let (sc, plan) = (sc.to_str().expect("path"), plan.to_str().expect("path"));
    let r = run(
        &binary("selfplan"),
        &["view", sc, plan, "--out", "v"],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(r.stdout.contains("index.html"), "{}", r.stdout);
    let files: Vec<_> = std::fs::read_dir(dir.join("v"))
        .expect("out")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert_eq!(files, ["index.html"], "one file");
    let html = std::fs::read_to_string(dir.join("v/index.html")).expect("page");
    for bad in ["src=\"http", "href=\"http", "src=\"/", "import("] {
        assert!(!html.contains(bad), "the page loads something: {bad}");
    }
    let r = run(
        &binary("selfplan"),
        &["verify", sc, plan, "--trace", "t.jsonl"],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let trace: Vec<Value> = std::fs::read_to_string(dir.join("t.jsonl"))
        .expect("trace")
        .lines()
        .map(|l| serde_json::from_str(l).expect("line"))
        .collect();
    let scene = scene_in(&dir.join("v/index.html"));
    let poses = scene["poses"].as_array().expect("poses");
    assert_eq!(poses.len(), trace.len());
    for (n, (p, l)) in poses.iter().zip(&trace).enumerate() {
        assert_eq!(&p["line"], l, "pose {n}");
    }
    assert_eq!(scene["stop"]["kind"], "reached");
    let r = run(
        &binary("selfplan"),
        &["show", sc, plan, "--out", "s"],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert_eq!(
        scene_in(&dir.join("s/index.html"))["poses"],
        scene["poses"],
        "show's page is view's"
    );
}

#[test]
fn bad_input_to_view_is_named_and_writes_nothing() {
    let dir = scratch("view-bad");
    let sc = root().join("scenarios/step-5in.toml");
    let plan = root().join("plans/step-5in.json");
    let (sc, plan) = (sc.to_str().expect("path"), plan.to_str().expect("path"));
    std::fs::write(dir.join("odd.json"), r#"{"plan": [1, 7, 1]}"#).expect("write");
    std::fs::write(dir.join("torn.json"), r#"{"plan": [1, "#).expect("write");
    for (args, said) in [
        (
            vec!["view", sc, "missing.json", "--out", "a"],
            "missing.json",
        ),
        (vec!["view", sc, "odd.json", "--out", "b"], "7"),
        (vec!["view", sc, "torn.json", "--out", "c"], "torn.json"),
        (vec!["view", "no.toml", "odd.json", "--out", "d"], "no.toml"),
        (vec!["view", sc, plan, "--out", "no/such/dir"], "--out"),
    ] {
        let r = run(&binary("selfplan"), &args, &dir, LIMIT);
        assert_eq!(r.code, Some(2), "{args:?}: {}", r.stderr);
        assert!(r.stderr.contains(said), "{args:?}: {}", r.stderr);
        assert!(!r.stderr.contains("panicked"), "{args:?}: {}", r.stderr);
    }
    for out in ["a", "b", "c", "d"] {
        assert!(!dir.join(out).join("index.html").exists(), "{out}");
    }
}

/// Runs `cmd` to its end within `limit`; its exit success and its output.
fn run_bounded(cmd: &mut Command, limit: Duration) -> (bool, String) {
    let out = tempfile_in_target("view-browser.log");
    let log = std::fs::File::create(&out).expect("log");
    let mut child = cmd
        .stdout(log.try_clone().expect("log"))
        .stderr(log)
        .stdin(Stdio::null())
        .spawn()
        .expect("start");
    let start = Instant::now();
    let ok = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s.success();
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break false;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    (ok, std::fs::read_to_string(&out).unwrap_or_default())
}

fn tempfile_in_target(name: &str) -> std::path::PathBuf {
    let dir = root().join("target");
    let _ = std::fs::create_dir_all(&dir);
    dir.join(name)
}

#[test]
#[ignore = "needs Debian's chromium and npm (.ci/run installs chromium as root)"]
fn the_page_works_in_headless_chromium() {
    let tools = root().join("tools/viewer");
    if !tools.join("node_modules/playwright-core").is_dir() {
        let (ok, log) = run_bounded(
            Command::new("npm")
                .args(["ci", "--ignore-scripts", "--no-audit", "--no-fund"])
                .current_dir(&tools),
            Duration::from_secs(600),
        );
        assert!(ok, "npm ci in tools/viewer (the npm registry): {log}");
    }
    let (ok, log) = run_bounded(
        Command::new("node")
            .args(["--test", "--test-reporter=spec", "test/"])
            .env("SELFPLAN_BIN", binary("selfplan"))
            .current_dir(&tools),
        Duration::from_secs(900),
    );
    println!("{log}");
    assert!(ok, "the browser tests failed:\n{log}");
}
