//! Helpers for the end-to-end tests: find the built binaries, run them with a timeout, and make
//! scratch scenarios. Every wait is bounded.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A binary of the workspace, built by `cargo test --workspace` (the coordinator's own
/// integration tests make Cargo build it) into the same target directory as this test.
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target profile directory");
    let bin = dir.join(name);
    assert!(
        bin.exists(),
        "{} is not built: run `cargo test --workspace` (or `cargo build --bins`)",
        bin.display()
    );
    bin
}

/// The result of a bounded run.
#[derive(Debug)]
pub struct Run {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

/// Runs `bin args` in `cwd`, killing it after `limit`.
pub fn run(bin: &Path, args: &[&str], cwd: &Path, limit: Duration) -> Run {
    let mut child = Command::new(bin)
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let start = Instant::now();
    loop {
        match child.try_wait().expect("wait") {
            Some(_) => break,
            None if start.elapsed() > limit => {
                let _ = child.kill();
                break;
            }
            None => std::thread::sleep(Duration::from_millis(20)),
        }
    }
    let Output {
        status,
        stdout,
        stderr,
    } = child.wait_with_output().expect("output");
    Run {
        code: status.code(),
        stdout: String::from_utf8_lossy(&stdout).into_owned(),
        stderr: String::from_utf8_lossy(&stderr).into_owned(),
    }
}

/// A fresh scratch directory for one test.
pub fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("selfplan-e2e-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// Writes the walk scenario with `edit` applied into `dir`, robot file alongside.
pub fn scenario(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let sc = std::fs::read_to_string(root().join("scenarios/walk-24in.toml")).expect("scenario");
    let robot = std::fs::read_to_string(root().join("robots/paper-robot.toml")).expect("robot");
    std::fs::write(dir.join("robot.toml"), robot).expect("write robot");
    let path = dir.join("scenario.toml");
    std::fs::write(
        &path,
        edit(sc.replace("../robots/paper-robot.toml", "robot.toml")),
    )
    .expect("write");
    path
}
