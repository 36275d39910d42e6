//! Hostile use of the real binary, second round (issue 24): each test is the regression test of
//! a defect found then — special files replaced, an input overwritten by an output, a planted
//! link at the temporary name followed, FIFOs that hung, signals not heard, a file-size limit
//! that lost the plan, scenario keys not bounded as their flags, wrong exit codes, unbounded
//! reads, and the smaller ones. Every wait is bounded. (The service's: `serve.rs`.)

use selfplan_e2e::{binary, run, scratch, signal, start, wait_for};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A refusal comes before any search: well within this.
const QUICK: Duration = Duration::from_secs(30);

fn sha(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_default()
}

/// The 24 in walk as `dir/name`, its robot path absolute, cut to `gens` generations, with
/// `edit` applied.
fn walk_as(dir: &Path, name: &str, gens: u64, edit: impl Fn(String) -> String) -> PathBuf {
    let robots = selfplan_e2e::root().join("robots");
    let text = std::fs::read_to_string(selfplan_e2e::root().join("scenarios/walk-24in.toml"))
        .expect("the walk");
    let text = text
        .replace("\"../robots/", &format!("\"{}/", robots.display()))
        .replace(
            "max_generations = 2000",
            &format!("max_generations = {gens}"),
        );
    assert!(text.contains(&format!("max_generations = {gens}")));
    let path = dir.join(name);
    std::fs::write(&path, edit(text)).expect("written");
    path
}

fn walk(dir: &Path, gens: u64) -> PathBuf {
    walk_as(dir, "walk.toml", gens, |t| t)
}

fn expect(code: i32, dir: &Path, args: &[&str], mentions: &[&str]) -> String {
    let r = run(&binary("selfplan"), args, dir, QUICK);
    assert_eq!(
        r.code,
        Some(code),
        "{args:?}: want exit {code} within {QUICK:?}: {}\n{}",
        r.stdout,
        r.stderr
    );
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    for m in mentions {
        assert!(
            r.stderr.contains(m),
            "{args:?} should mention {m:?}: {}",
            r.stderr
        );
    }
    r.stderr
}

fn mkfifo(p: &Path) {
    let ok = Command::new("mkfifo")
        .arg(p)
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "mkfifo {}", p.display());
}

#[test]
fn an_output_on_an_input_or_a_special_file_is_refused_and_the_file_kept() {
    let dir = scratch("hostile-outputs");
    let sc = walk(&dir, 5);
    let s = sc.to_str().expect("utf-8");
    let before = sha(&sc);
    // 3: the scenario as any output.
    for flag in ["--out", "--checkpoint", "--progress"] {
        expect(2, &dir, &["plan", s, "--quiet", flag, s], &["input"]);
        assert_eq!(sha(&sc), before, "{flag} on the scenario destroyed it");
    }
    // The robot file it names, too.
    let robot = selfplan_e2e::root().join("robots/paper-robot.toml");
    let rb = sha(&robot);
    expect(
        2,
        &dir,
        &[
            "plan",
            s,
            "--quiet",
            "--out",
            robot.to_str().expect("utf-8"),
        ],
        &["input"],
    );
    assert_eq!(sha(&robot), rb);
    // Two outputs on one file.
    let same = dir.join("same.json");
    let sm = same.to_str().expect("utf-8");
    expect(
        2,
        &dir,
        &["plan", s, "--quiet", "--out", sm, "--checkpoint", sm],
        &["its own"],
    );
    // 1: a device, and a link to one (as /dev/stdout is), stay what they were.
    let link = dir.join("stdout");
    std::os::unix::fs::symlink("/dev/null", &link).expect("a link");
    for out in [Path::new("/dev/null"), link.as_path()] {
        let o = out.to_str().expect("utf-8");
        expect(
            2,
            &dir,
            &["plan", s, "--quiet", "--out", o],
            &["not a regular file"],
        );
    }
    assert!(std::fs::symlink_metadata(&link).is_ok_and(|m| m.file_type().is_symlink()));
    assert!(std::fs::metadata("/dev/null").is_ok_and(|m| !m.is_file()));
    // verify --trace names --trace (10), and refuses the link.
    let plan = dir.join("p.json");
    let r = run(
        &binary("selfplan"),
        &[
            "plan",
            s,
            "--quiet",
            "--in-process",
            "--out",
            plan.to_str().expect("utf-8"),
        ],
        &dir,
        Duration::from_secs(300),
    );
    assert!(matches!(r.code, Some(0 | 1)), "{}", r.stderr);
    let p = plan.to_str().expect("utf-8");
    let e = expect(
        2,
        &dir,
        &["verify", s, p, "--trace", link.to_str().expect("utf-8")],
        &["--trace"],
    );
    assert!(!e.contains("--out"), "{e}");
    let e = expect(
        2,
        &dir,
        &["verify", s, p, "--trace", dir.to_str().expect("utf-8")],
        &["--trace", "directory"],
    );
    assert!(!e.contains("--out"), "{e}");
}

#[test]
fn a_planted_link_at_the_temporary_name_is_not_followed() {
    let dir = scratch("hostile-link");
    let sc = walk(&dir, 5);
    let victim = dir.join("victim");
    std::fs::write(&victim, "precious\n").expect("written");
    std::os::unix::fs::symlink(&victim, dir.join("p.json.tmp")).expect("a link");
    std::os::unix::fs::symlink(&victim, dir.join("ck.bin.tmp")).expect("a link");
    let r = run(
        &binary("selfplan"),
        &[
            "plan",
            sc.to_str().expect("utf-8"),
            "--quiet",
            "--in-process",
            "--islands",
            "1",
            "--out",
            dir.join("p.json").to_str().expect("utf-8"),
            "--checkpoint",
            dir.join("ck.bin").to_str().expect("utf-8"),
            "--checkpoint-every",
            "1",
        ],
        &dir,
        Duration::from_secs(300),
    );
    assert!(matches!(r.code, Some(0 | 1)), "{}", r.stderr);
    assert_eq!(
        std::fs::read_to_string(&victim).ok().as_deref(),
        Some("precious\n")
    );
    for f in ["p.json", "ck.bin"] {
        let m = std::fs::symlink_metadata(dir.join(f)).expect("written");
        assert!(
            m.file_type().is_file(),
            "{f} is a regular file, not the link"
        );
    }
}

#[test]
fn fifos_and_endless_files_are_refused_at_once() {
    let dir = scratch("hostile-fifo");
    let sc = walk(&dir, 5);
    let s = sc.to_str().expect("utf-8");
    let fifo = dir.join("fifo");
    mkfifo(&fifo);
    let f = fifo.to_str().expect("utf-8");
    let out = dir.join("o.json");
    let o = out.to_str().expect("utf-8");
    // 5: as an input, an output, and a stream output's file.
    for args in [
        vec!["plan", f, "--quiet", "--out", o],
        vec!["filters", f],
        vec!["resume", f],
        vec!["plan", s, "--quiet", "--progress", f, "--out", o],
        vec!["plan", s, "--quiet", "--checkpoint", f, "--out", o],
        vec!["plan", s, "--quiet", "--out", f],
        vec!["replan", s, f, "--executed", "0", "--out", o],
        vec!["verify", s, f],
    ] {
        expect(2, &dir, &args, &["FIFO"]);
    }
    // 11: a device that never ends is not read to the end.
    for args in [vec!["plan", "/dev/zero"], vec!["resume", "/dev/zero"]] {
        expect(2, &dir, &args, &["not a regular file"]);
    }
    // A large regular file is refused naming its bound.
    let big = dir.join("big.toml");
    let file = std::fs::File::create(&big).expect("created");
    file.set_len(2 << 20).expect("sparse");
    expect(
        2,
        &dir,
        &["plan", big.to_str().expect("utf-8")],
        &["bound for a scenario file"],
    );
}

#[test]
fn under_a_file_size_limit_the_plan_is_saved_and_the_message_says_where() {
    let dir = scratch("hostile-fsize");
    let sc = walk(&dir, 5);
    let out = dir.join("p.json");
    // 7: ulimit -f 2 (2 KiB): the plan file (several KiB) cannot be written whole.
    let script = format!(
        "ulimit -f 2 && exec {} plan {} --quiet --in-process --islands 1 --out {}",
        binary("selfplan").display(),
        sc.display(),
        out.display()
    );
    let child = Command::new("bash")
        .args(["-c", &script])
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let done = child.wait_with_output().expect("waited");
    let (stdout, stderr) = (
        String::from_utf8_lossy(&done.stdout),
        String::from_utf8_lossy(&done.stderr),
    );
    assert_eq!(done.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("file-size limit")
            && (stderr.contains("saved in") || stdout.contains("\"plan\"")),
        "the message says where the plan went: {stderr}"
    );
    // No temporary file is left beside it.
    let left: Vec<_> = std::fs::read_dir(&dir)
        .expect("listed")
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".selfplan-"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    // On processes, iceoryx2's segments (files in /dev/shm) cannot be made under the limit:
    // refused before anything starts, saying so (the children died of SIGXFSZ, unsaid).
    let script = format!(
        "ulimit -f 4 && exec {} plan {} --quiet --out {}",
        binary("selfplan").display(),
        sc.display(),
        dir.join("q.json").display()
    );
    let done = Command::new("bash")
        .args(["-c", &script])
        .current_dir(&dir)
        .output()
        .expect("ran");
    let stderr = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("ulimit -f"), "{stderr}");
}

/// Starts `args`, sends SIGTERM after `after`, and returns the seconds it took to end then and
/// its exit code.
fn stop_time(dir: &Path, args: &[&str], after: Duration) -> (f64, Option<i32>) {
    let mut child = start(&binary("selfplan"), args, dir, "stopped.log");
    std::thread::sleep(after);
    signal(child.id(), "-TERM");
    let t = Instant::now();
    let status = wait_for(&mut child, Duration::from_secs(60));
    let code = status.and_then(|s| s.code());
    assert!(
        status.is_some(),
        "{args:?} still running 60 s after SIGTERM"
    );
    (t.elapsed().as_secs_f64(), code)
}

#[test]
fn every_long_command_hears_sigterm() {
    let dir = scratch("hostile-signals");
    let long = walk_as(&dir, "long.toml", 100_000, |t| {
        t.replace("max_evaluations = 320000", "max_evaluations = 1000000000")
            .replace("stop_on_goal = true", "stop_on_goal = false")
    });
    let l = long.to_str().expect("utf-8");
    // 6: compare's random and rmhc planners looked at no stop flag.
    for m in ["random", "rmhc", "beam"] {
        let out = dir.join(format!("cmp-{m}"));
        let (t, code) = stop_time(
            &dir,
            &[
                "compare",
                l,
                "--methods",
                m,
                // Beam search's tree is finite (357,756 evaluations on this walk, about 1 s a
                // seed in a debug build): enough seeds that no method ends before the signal.
                "--seeds",
                "1000",
                "--budget",
                "1000000000",
                "--out",
                out.to_str().expect("utf-8"),
            ],
            Duration::from_secs(3),
        );
        assert!(t < 10.0, "compare {m}: {t:.1} s after SIGTERM");
        assert_eq!(code, Some(1), "compare {m} interrupted exits 1");
    }
    // horizon exited 0 when interrupted.
    let out = dir.join("hz");
    let (_, code) = stop_time(
        &dir,
        &[
            "horizon",
            l,
            "--seeds",
            "2",
            "--in-process",
            "--out",
            out.to_str().expect("utf-8"),
        ],
        Duration::from_secs(3),
    );
    assert_eq!(code, Some(1), "horizon interrupted exits 1");
}

#[test]
fn scenario_keys_are_bounded_as_their_flags_and_exit_codes_are_as_documented() {
    let dir = scratch("hostile-bounds");
    let sc = walk(&dir, 5);
    let s = sc.to_str().expect("utf-8");
    // 8: islands.migrants above the population, or huge, is refused as --migrants is.
    for m in ["41", "100000000"] {
        let edited = walk_as(&dir, "migrants.toml", 5, |t| {
            t.replace("migrants = 2", &format!("migrants = {m}"))
        });
        assert!(
            std::fs::read_to_string(&edited).is_ok_and(|t| t.contains(&format!("migrants = {m}")))
        );
        for mode in ["--in-process", "--async"] {
            expect(
                2,
                &dir,
                &["plan", edited.to_str().expect("utf-8"), "--quiet", mode],
                &["islands.migrants"],
            );
        }
    }
    // 10: --every 0, --frame-every 0.
    let plan = dir.join("none.json");
    std::fs::write(&plan, "{\"plan\": [1]}").expect("written");
    let p = plan.to_str().expect("utf-8");
    for flag in ["--every", "--frame-every"] {
        expect(2, &dir, &["show", s, p, flag, "0"], &[flag]);
    }
    // --log on a folder that takes no file; a TMPDIR that is not there.
    let ro = dir.join("ro");
    std::fs::create_dir_all(&ro).expect("made");
    let mut perm = std::fs::metadata(&ro).expect("meta").permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perm, 0o555);
    std::fs::set_permissions(&ro, perm).expect("read-only");
    // (Root writes in a read-only folder: /sys takes no file from anybody.)
    let log = if rustix_is_root() {
        Path::new("/sys")
    } else {
        ro.as_path()
    };
    expect(
        2,
        &dir,
        &["plan", s, "--quiet", "--log", log.to_str().expect("utf-8")],
        &["--log"],
    );
    // 12: a planted run directory (no lock, young) is not "in use by a running selfplan".
    let name = format!("planted-{}", std::process::id());
    let planted = selfplan_e2e::run_root().join(format!("run-{name}"));
    std::fs::create_dir_all(&planted).expect("planted");
    let e = expect(
        2,
        &dir,
        &["plan", s, "--quiet", "--run", &name],
        &["taken", "without the lock"],
    );
    assert!(!e.contains("in use by a running selfplan"), "{e}");
    std::fs::remove_dir_all(&planted).ok();
    let r = Command::new(binary("selfplan"))
        .args([
            "plan",
            s,
            "--quiet",
            "--out",
            dir.join("t.json").to_str().expect("utf-8"),
        ])
        .env("TMPDIR", dir.join("no-such-tmp"))
        .env_remove("XDG_RUNTIME_DIR")
        .current_dir(&dir)
        .output()
        .expect("ran");
    assert_eq!(
        r.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(String::from_utf8_lossy(&r.stderr).contains("TMPDIR"));
    // serve --listen: udp/, tls/, a tcp/ endpoint without its port.
    for ep in [
        "udp/127.0.0.1:7447",
        "tls/127.0.0.1:7447",
        "tcp/127.0.0.1",
        "tcp/127.0.0.1:port",
    ] {
        expect(2, &dir, &["serve", "--listen", ep], &["--listen"]);
    }
}

/// Whether the tests run as root (a read-only folder takes files for root).
fn rustix_is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

#[test]
#[ignore = "needs root"]
fn a_sixteen_island_run_fits_a_64_mib_dev_shm_as_its_use_says() {
    // 12: the estimate was 7.6 times the pages a run touches; it refused this run.
    let _s = selfplan_e2e::serial();
    let dir = scratch("hostile-shm");
    let sc = walk(&dir, 60);
    let script = format!(
        "mount -t tmpfs -o size=64m tmpfs /dev/shm && exec {} plan {} --islands 16 --workers 2 --quiet --out p.json",
        binary("selfplan").display(),
        sc.display()
    );
    let out = Command::new("unshare")
        .args(["-m", "sh", "-c", &script])
        .current_dir(&dir)
        .output()
        .expect("unshare");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(matches!(out.status.code(), Some(0 | 1)), "{err}");
    assert!(dir.join("p.json").exists(), "{err}");
}
