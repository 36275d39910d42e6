//! `selfplan serve` driven by the example client of Zenoh's Python API
//! (`examples/plan_client.py`, eclipse-zenoh 1.10): a plan and a re-plan round trip, bad
//! requests answered with the reason, two jobs at once with one runner (the second queued), a
//! cancel, SIGTERM answering the running job with its best plan, two jobs at once on two runners,
//! and plain TCP refused off loopback; the viewer pages of `selfplan/view`. The client's virtual
//! environment is `target/py-venv`; it is made (pip, from PyPI) when missing.

use selfplan_e2e::{
    binary, fixed_walk, python_venv, root, scenario, scenario_from, scene_in, scratch, serial,
    signal, start, wait_for, wait_until,
};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(300);

/// The Python with eclipse-zenoh: `target/py-venv`, made if missing.
fn python() -> PathBuf {
    python_venv("py-venv", "zenoh", &["eclipse-zenoh==1.10.2"])
}

struct Service {
    child: std::process::Child,
    endpoint: String,
}

impl Drop for Service {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(dir: &Path, port: u16, extra: &[&str]) -> Service {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut args = vec!["serve", "--listen", &endpoint, "--allow-dir", "."];
    args.extend_from_slice(extra);
    let child = start(&binary("selfplan"), &args, dir, &format!("serve-{port}"));
    let err = dir.join(format!("serve-{port}.err"));
    assert!(
        wait_until(Duration::from_secs(30), || std::fs::read_to_string(&err)
            .is_ok_and(|t| t.contains("listening on"))),
        "the service did not start: {}",
        std::fs::read_to_string(&err).unwrap_or_default()
    );
    Service { child, endpoint }
}

fn port(offset: u16) -> u16 {
    20_000 + (std::process::id() % 20_000) as u16 + offset
}

/// The example client's command in `dir`, talking to `s`.
fn client_command(dir: &Path, s: &Service, args: &[&str]) -> Command {
    let mut c = Command::new(python());
    c.arg(root().join("examples/plan_client.py"))
        .args(["--endpoint", &s.endpoint, "--timeout", "240"])
        .args(args)
        .current_dir(dir);
    c
}

/// Runs the example client in `dir`; (exit code, stderr).
fn client(dir: &Path, s: &Service, args: &[&str]) -> (Option<i32>, String) {
    let out = client_command(dir, s, args)
        .output()
        .expect("run the client");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Starts the example client in `dir` without waiting; its stderr goes to `dir/<log>.err`.
fn client_started(dir: &Path, s: &Service, args: &[&str], log: &str) -> std::process::Child {
    let err = std::fs::File::create(dir.join(format!("{log}.err"))).expect("log");
    client_command(dir, s, args)
        .stderr(err)
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("start the client")
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("plan file")).expect("JSON")
}

/// The job id a client printed (`job ID: running|queued ...`).
fn job_of(err: &Path) -> Option<String> {
    let text = std::fs::read_to_string(err).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix("job ").and_then(|r| r.split(':').next()))
        .map(str::to_string)
}

/// A short walk: 3 in forward, 2 islands.
fn short_walk(s: String) -> String {
    s.replace("goal_x = 0.6096            # 24 in", "goal_x = 0.0762")
        .replace("max_generations = 2000", "max_generations = 400")
        .replace("count = 4", "count = 2")
}

#[test]
fn plans_and_replans_round_trip_and_bad_requests_get_the_reason() {
    let _s = serial();
    let dir = scratch("serve-plan");
    scenario(&dir, short_walk);
    // Plain TCP elsewhere than on loopback, or an unknown protocol: refused before serving.
    for listen in [
        "tcp/0.0.0.0:7447",
        "tcp/192.0.2.1:7447",
        "ws/127.0.0.1:7447",
    ] {
        let r = selfplan_e2e::run(
            &binary("selfplan"),
            &["serve", "--listen", listen],
            &dir,
            LIMIT,
        );
        assert_eq!(r.code, Some(2), "{listen}: {}", r.stderr);
        assert!(r.stderr.contains("--listen"), "{listen}: {}", r.stderr);
    }
    let svc = serve(&dir, port(0), &["--max-jobs", "2"]);
    let (code, err) = client(
        &dir,
        &svc,
        &[
            "plan",
            "scenario.toml",
            "--seed",
            "2",
            "--out",
            "served.json",
        ],
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("running (place 0)"), "{err}");
    std::fs::write(dir.join("served.err"), &err).expect("write");
    let served_job = job_of(&dir.join("served.err")).expect("the job's id");
    let served = json(&dir.join("served.json"));
    assert_eq!(served["reached"], true);
    assert_eq!(served["verified"], true);
    // The same document as `plan` writes, the same plan for the same seed.
    let r = selfplan_e2e::run(
        &binary("selfplan"),
        &[
            "plan",
            "scenario.toml",
            "--seed",
            "2",
            "--quiet",
            "--out",
            "cli.json",
        ],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let cli = json(&dir.join("cli.json"));
    for key in ["plan", "evaluations", "generations", "fitness"] {
        assert_eq!(served[key], cli[key], "{key}");
    }
    // A re-plan after half the plan, the goal 1 in further.
    let text = std::fs::read_to_string(dir.join("scenario.toml")).expect("scenario");
    std::fs::write(
        dir.join("further.toml"),
        text.replace("goal_x = 0.0762", "goal_x = 0.1016"),
    )
    .expect("write");
    let k = served["executed"].as_u64().expect("executed") / 2;
    let ks = k.to_string();
    let (code, err) = client(
        &dir,
        &svc,
        &[
            "replan",
            "further.toml",
            "served.json",
            "--executed",
            &ks,
            "--out",
            "re.json",
        ],
    );
    assert_eq!(code, Some(0), "{err}");
    let re = json(&dir.join("re.json"));
    assert_eq!(re["reached"], true);
    assert_eq!(re["verified"], true);
    assert_eq!(re["replanned_from"]["executed"], k);
    let (a, b) = (
        served["plan"].as_array().expect("plan"),
        re["plan"].as_array().expect("plan"),
    );
    assert_eq!(a[..k as usize], b[..k as usize]);
    // The viewer page of the plan the service made (by its job) and of the same plan sent in:
    // the poses `selfplan view` draws of the plan file.
    let (code, err) = client(
        &dir,
        &svc,
        &["view", "--job", &served_job, "--out", "job.html"],
    );
    assert_eq!(code, Some(0), "{err}");
    let (code, err) = client(
        &dir,
        &svc,
        &["view", "scenario.toml", "served.json", "--out", "sent.html"],
    );
    assert_eq!(code, Some(0), "{err}");
    let r = selfplan_e2e::run(
        &binary("selfplan"),
        &["view", "scenario.toml", "served.json", "--out", "cli-view"],
        &dir,
        LIMIT,
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let cli = scene_in(&dir.join("cli-view/index.html"));
    for page in ["job.html", "sent.html"] {
        let s = scene_in(&dir.join(page));
        assert_eq!(s["poses"], cli["poses"], "{page}");
        assert_eq!(s["plan"], cli["plan"], "{page}");
    }
    assert_eq!(
        scene_in(&dir.join("job.html"))["source"],
        format!("job {served_job}")
    );
    for (args, said) in [
        (vec!["view", "--job", "no-such-job"], "no such job"),
        (
            vec!["view", "outside.toml", "served.json"],
            "inside the allowed directory",
        ),
    ] {
        std::fs::write(
            dir.join("outside.toml"),
            text.replace("robot = \"robot.toml\"", "robot = \"/etc/passwd\""),
        )
        .expect("write");
        let mut args = args;
        args.extend(["--out", "bad.html"]);
        let (code, err) = client(&dir, &svc, &args);
        assert_eq!(code, Some(1), "{args:?}: {err}");
        assert!(err.contains(said), "{args:?}: {err}");
    }
    // Bad requests: the reason, and the service goes on.
    std::fs::write(
        dir.join("outside.toml"),
        text.replace("robot = \"robot.toml\"", "robot = \"/etc/passwd\""),
    )
    .expect("write");
    let (code, err) = client(&dir, &svc, &["plan", "outside.toml"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("inside the allowed directory"), "{err}");
    // A secret inside the allowed directory is not quoted; a file that does not exist gets the
    // answer a file outside gets; a FIFO there holds nobody (issue 24, 2 and 5).
    let secret = "c0ffee5ec2e7c0ffee5ec2e7c0ffee5ec2e7c0ffee5ec2e7c0ffee5ec2e7abcd";
    std::fs::write(dir.join("run.key"), format!("{secret}\n")).expect("write");
    assert!(
        Command::new("mkfifo")
            .arg(dir.join("pipe.toml"))
            .status()
            .is_ok_and(|s| s.success())
    );
    for (robot, said) in [
        ("run.key", "line 1"),
        ("no-such.toml", "inside the allowed directory"),
        ("pipe.toml", "inside the allowed directory"),
    ] {
        std::fs::write(
            dir.join("named.toml"),
            text.replace("robot = \"robot.toml\"", &format!("robot = \"{robot}\"")),
        )
        .expect("write");
        let (code, err) = client(&dir, &svc, &["plan", "named.toml"]);
        assert_eq!(code, Some(1), "{robot}: {err}");
        assert!(
            !err.contains(secret) && !err.contains("c0ffee"),
            "{robot}: {err}"
        );
        assert!(err.contains(said), "{robot}: {err}");
    }
    // Values that do not fit name their key and range (9).
    for (opt, said) in [
        ("islands=0", "islands = 0: must be within [1, 1024]"),
        ("seed=-1", "seed: invalid value"),
        (
            "workers=100000",
            "workers = 100000: must be within [1, 256]",
        ),
        (
            "migrants=99999999",
            "migrants = 99999999: must be within [0, 1024]",
        ),
    ] {
        let (code, err) = client(&dir, &svc, &["plan", "scenario.toml", "--option", opt]);
        assert_eq!(code, Some(1), "{opt}: {err}");
        assert!(err.contains(said), "{opt}: {err}");
        assert!(!err.contains("column"), "{opt}: {err}");
    }
    let (code, err) = client(
        &dir,
        &svc,
        &["plan", "scenario.toml", "--option", "bogus=1"],
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("unknown field `bogus`"), "{err}");
    let many = (a.len() + 5).to_string();
    let (code, err) = client(
        &dir,
        &svc,
        &["replan", "further.toml", "served.json", "--executed", &many],
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("executed = "), "{err}");
    let (code, err) = client(
        &dir,
        &svc,
        &[
            "plan",
            "scenario.toml",
            "--seed",
            "3",
            "--out",
            "after.json",
        ],
    );
    assert_eq!(code, Some(0), "still serving after bad requests: {err}");
    // Two jobs at once on two runners: both run, both answer with their plans.
    let mut both: Vec<_> = ["4", "5"]
        .iter()
        .map(|seed| {
            let out = format!("both-{seed}.json");
            let args = ["plan", "scenario.toml", "--seed", seed, "--out", &out];
            (
                seed,
                client_started(&dir, &svc, &args, &format!("both-{seed}")),
            )
        })
        .collect();
    for (seed, child) in &mut both {
        assert_eq!(
            wait_for(child, LIMIT).and_then(|s| s.code()),
            Some(0),
            "seed {seed}"
        );
        let err = std::fs::read_to_string(dir.join(format!("both-{seed}.err"))).unwrap_or_default();
        assert!(err.contains("running (place 0)"), "seed {seed}: {err}");
        let v = json(&dir.join(format!("both-{seed}.json")));
        assert_eq!(v["seed"].as_u64(), seed.parse::<u64>().ok());
    }
}

#[test]
fn a_second_job_waits_its_turn_a_cancel_stops_one_and_sigterm_answers_the_running_one() {
    let _s = serial();
    let dir = scratch("serve-jobs");
    // Long searches: no goal to stop at.
    scenario(&dir, fixed_walk(3000, 2));
    std::fs::rename(dir.join("scenario.toml"), dir.join("long.toml")).expect("rename");
    scenario_from(&dir, "scenarios/walk-24in.toml", short_walk);
    let mut svc = serve(&dir, port(1), &["--max-jobs", "1"]);
    let mut long = client_started(
        &dir,
        &svc,
        &[
            "plan",
            "long.toml",
            "--out",
            "long.json",
            "--option",
            "in_process=true",
        ],
        "long",
    );
    assert!(
        wait_until(Duration::from_secs(60), || job_of(&dir.join("long.err"))
            .is_some()),
        "no job status for the long job"
    );
    // One runner: the short job waits behind the long one.
    let mut short = client_started(
        &dir,
        &svc,
        &["plan", "scenario.toml", "--out", "short.json"],
        "short",
    );
    assert!(
        wait_until(Duration::from_secs(60), || std::fs::read_to_string(
            dir.join("short.err")
        )
        .is_ok_and(|t| t.contains("queued (place 1)"))),
        "the second job was not queued: {}",
        std::fs::read_to_string(dir.join("short.err")).unwrap_or_default()
    );
    // Cancel the long one: it answers with its best plan so far, and the short one runs.
    let id = job_of(&dir.join("long.err")).expect("job id");
    let (code, err) = client(&dir, &svc, &["cancel", &id]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(wait_for(&mut long, LIMIT).and_then(|s| s.code()), Some(0));
    let cancelled = json(&dir.join("long.json"));
    assert_eq!(cancelled["finished"], false);
    assert_eq!(cancelled["verified"], true);
    assert_eq!(wait_for(&mut short, LIMIT).and_then(|s| s.code()), Some(0));
    assert_eq!(json(&dir.join("short.json"))["reached"], true);
    // SIGTERM with a job running: it is answered with its best plan; the service exits 0.
    let mut again = client_started(
        &dir,
        &svc,
        &[
            "plan",
            "long.toml",
            "--out",
            "term.json",
            "--option",
            "in_process=true",
        ],
        "term",
    );
    assert!(
        wait_until(Duration::from_secs(60), || std::fs::read_to_string(
            dir.join("term.err")
        )
        .is_ok_and(|t| t.contains("\"generation\""))),
        "no progress from the job"
    );
    signal(svc.child.id(), "-TERM");
    assert_eq!(wait_for(&mut again, LIMIT).and_then(|s| s.code()), Some(0));
    assert_eq!(json(&dir.join("term.json"))["finished"], false);
    let status = wait_for(&mut svc.child, Duration::from_secs(60));
    assert_eq!(status.and_then(|s| s.code()), Some(0));
}
