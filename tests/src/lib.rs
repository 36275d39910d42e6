//! Helpers for the end-to-end tests: find the built binaries, run them with a timeout, and make
//! scratch scenarios. Every wait is bounded.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

/// The scene data a viewer page (`selfplan view`, `selfplan/view`) holds.
pub fn scene_in(page: &Path) -> serde_json::Value {
    let html = std::fs::read_to_string(page).expect("page");
    let tag = "id=\"scene-data\">";
    let start = html.find(tag).expect("the scene's element") + tag.len();
    let end = start + html[start..].find("</script>").expect("its end");
    serde_json::from_str(&html[start..end]).expect("the scene's JSON")
}

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A binary of the workspace, in the same target directory as this test. `cargo test
/// --workspace` builds them (the coordinator's own integration tests make Cargo build its
/// binary); `cargo test -p selfplan-e2e` alone does not, so the first call of a test process
/// has the Cargo that built this test build them, in its profile, when one is missing or older
/// than a source file of the crates it is made of.
pub fn binary(name: &str) -> PathBuf {
    static BUILT: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target profile directory");
    let bin = dir.join(name);
    if stale(&bin) {
        let built = BUILT.get_or_init(|| {
            let mut cargo = Command::new(env!("CARGO"));
            cargo
                .current_dir(root())
                .args(["build", "--bins", "-p", "selfplan-coordinator"]);
            if dir.file_name().is_some_and(|p| p == "release") {
                cargo.arg("--release");
            }
            if let Some(target) = dir.parent() {
                cargo.env("CARGO_TARGET_DIR", target);
            }
            match cargo.status() {
                Ok(s) if s.success() => Ok(()),
                other => Err(format!("cargo build --bins: {other:?}")),
            }
        });
        if let Err(e) = built {
            panic!("{} is not built and could not be: {e}", bin.display());
        }
    }
    assert!(
        bin.exists(),
        "{} is not built: run `cargo test --workspace` (or `cargo build --bins`)",
        bin.display()
    );
    bin
}

/// Whether `bin` is missing or older than a source file of the crates it is built from.
fn stale(bin: &Path) -> bool {
    fn newest(dir: &Path, t: &mut std::time::SystemTime) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                newest(&p, t);
            } else if let Ok(m) = e.metadata().and_then(|m| m.modified()) {
                *t = (*t).max(m);
            }
        }
    }
    let Ok(built) = std::fs::metadata(bin).and_then(|m| m.modified()) else {
        return true;
    };
    let mut t = std::time::SystemTime::UNIX_EPOCH;
    for c in ["proto", "island", "sim-worker", "coordinator"] {
        newest(&root().join(c).join("src"), &mut t);
        if let Ok(m) =
            std::fs::metadata(root().join(c).join("Cargo.toml")).and_then(|m| m.modified())
        {
            t = t.max(m);
        }
    }
    t > built
}

/// Where this user's runs keep their private directories, as the `selfplan` binary says.
pub fn run_root() -> PathBuf {
    let out = Command::new(binary("selfplan"))
        .args(["probe", "run-root"])
        .output()
        .expect("selfplan probe run-root");
    assert!(out.status.success(), "selfplan probe run-root: {out:?}");
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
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

/// A scratch directory for one test, removed when the test passes (kept when it fails, to look
/// at).
#[derive(Debug)]
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A fresh scratch directory for one test.
pub fn scratch(test: &str) -> Scratch {
    let dir = std::env::temp_dir().join(format!("selfplan-e2e-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    Scratch(dir)
}

/// Starts `bin args` in `cwd` without waiting; output goes to `cwd/<log>.out` and `.err`.
pub fn start(bin: &Path, args: &[&str], cwd: &Path, log: &str) -> Child {
    let out = std::fs::File::create(cwd.join(format!("{log}.out"))).expect("log file");
    let err = std::fs::File::create(cwd.join(format!("{log}.err"))).expect("log file");
    Command::new(bin)
        .args(args)
        .current_dir(cwd)
        .stdout(out)
        .stderr(err)
        .spawn()
        .expect("spawn")
}

/// Waits for `child` up to `limit`; kills it (and returns `None`) past that.
pub fn wait_for(child: &mut Child, limit: Duration) -> Option<ExitStatus> {
    let start = Instant::now();
    loop {
        match child.try_wait().expect("wait") {
            Some(s) => return Some(s),
            None if start.elapsed() > limit => {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
            None => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// Polls `cond` every 20 ms up to `limit`; whether it came true.
pub fn wait_until(limit: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    cond()
}

/// The processes whose parent is `pid`, with their command lines.
pub fn children(pid: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in entries.flatten() {
        let Some(p) = e.file_name().to_str().and_then(|n| n.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else {
            continue;
        };
        // pid (comm) state ppid ...: comm may hold spaces, so split after the last ')'.
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().nth(1))
            .and_then(|x| x.parse::<u32>().ok());
        if ppid == Some(pid) {
            let cmd = std::fs::read(format!("/proc/{p}/cmdline"))
                .map(|b| String::from_utf8_lossy(&b).replace('\0', " "))
                .unwrap_or_default();
            out.push((p, cmd));
        }
    }
    out
}

/// Whether process `pid` exists (and is not a zombie).
pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit_once(')')
                .and_then(|(_, r)| r.split_whitespace().next().map(|st| st != "Z"))
        })
        .unwrap_or(false)
}

/// Sends `signal` (e.g. "-KILL") to `pid` with kill(1).
pub fn signal(pid: u32, signal: &str) {
    let ok = Command::new("kill")
        .args([signal, &pid.to_string()])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(ok, "kill {signal} {pid} failed");
}

/// Every JSON line of a file (none if it does not exist).
pub fn read_jsonl(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect()
}

/// iceoryx2's files of nodes and services (its one global management file is kept by design).
pub fn ipc_files() -> std::collections::BTreeSet<PathBuf> {
    fn walk(dir: &Path, out: &mut std::collections::BTreeSet<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if !p.to_string_lossy().contains("global_mgmt") {
                out.insert(p);
            }
        }
    }
    let mut out = std::collections::BTreeSet::new();
    walk(Path::new("/dev/shm"), &mut out);
    walk(Path::new("/tmp/iceoryx2"), &mut out);
    out.retain(|p| {
        !p.starts_with("/dev/shm")
            || p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("iox2"))
    });
    out
}

/// Serialises the tests that start process trees: they compete for 2 cores, count iceoryx2
/// files and send signals, so they run one at a time.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Writes the walk scenario with `edit` applied into `dir`, robot file alongside.
pub fn scenario(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    scenario_from(dir, "scenarios/walk-24in.toml", edit)
}

/// Writes the shipped scenario `base` (relative to the workspace root) with `edit` applied into
/// `dir/scenario.toml`, the paper robot's file alongside.
pub fn scenario_from(dir: &Path, base: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let sc = std::fs::read_to_string(root().join(base)).expect("scenario");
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

/// Simulated hosts on this machine (network namespaces made by `deploy/sim-hosts.sh`), removed
/// when dropped.
#[derive(Debug)]
pub struct SimHosts {
    tag: String,
    prefix: String,
    n: usize,
}

fn sim_hosts_script() -> PathBuf {
    root().join("deploy/sim-hosts.sh")
}

impl SimHosts {
    /// Makes `n` hosts, or says why it cannot (not root, no namespaces) and returns `None`:
    /// the caller skips with that reason printed.
    pub fn new(test: &str, n: usize) -> Option<SimHosts> {
        if !Command::new("id")
            .arg("-u")
            .output()
            .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        {
            eprintln!("SKIPPED {test}: simulated hosts need root (network namespaces, mounts)");
            return None;
        }
        // A tag of at most 8 characters, unique to this process and test.
        let h = test
            .bytes()
            .fold(0u32, |a, b| a.wrapping_mul(31).wrapping_add(u32::from(b)));
        let tag = format!("t{:04x}{:03x}", std::process::id() & 0xffff, h & 0xfff);
        let out = Command::new("bash")
            .arg(sim_hosts_script())
            .args(["up", &tag, &n.to_string()])
            .output()
            .expect("run sim-hosts.sh");
        if !out.status.success() {
            eprintln!(
                "SKIPPED {test}: cannot make network namespaces here: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            );
            let _ = Command::new("bash")
                .arg(sim_hosts_script())
                .args(["down", &tag])
                .status();
            return None;
        }
        let prefix = String::from_utf8_lossy(&out.stdout).trim().to_string();
        Some(SimHosts { tag, prefix, n })
    }

    /// Host `k`'s address.
    pub fn addr(&self, k: usize) -> String {
        assert!(k < self.n);
        format!("{}.{}", self.prefix, k + 1)
    }

    /// `bin args` to run on host `k` (its namespace, its own iceoryx2 world), in `cwd`.
    pub fn command(&self, k: usize, bin: &Path, args: &[&str], cwd: &Path) -> Command {
        let mut c = Command::new("bash");
        c.arg(sim_hosts_script())
            .args(["run", &self.tag, &k.to_string()])
            .arg(bin)
            .args(args)
            .current_dir(cwd);
        c
    }

    /// Starts `bin args` on host `k`; output to `cwd/<log>.out` and `.err`.
    pub fn start(&self, k: usize, bin: &Path, args: &[&str], cwd: &Path, log: &str) -> Child {
        let out = std::fs::File::create(cwd.join(format!("{log}.out"))).expect("log file");
        let err = std::fs::File::create(cwd.join(format!("{log}.err"))).expect("log file");
        self.command(k, bin, args, cwd)
            .stdout(out)
            .stderr(err)
            .spawn()
            .expect("spawn on a simulated host")
    }

    fn act(&self, what: &str, k: usize) {
        let ok = Command::new("bash")
            .arg(sim_hosts_script())
            .args([what, &self.tag, &k.to_string()])
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "sim-hosts.sh {what} {} {k} failed", self.tag);
    }

    /// Takes host `k`'s link down (it keeps running, unreachable).
    pub fn cut(&self, k: usize) {
        self.act("cut", k);
    }

    /// Brings host `k`'s link back.
    pub fn mend(&self, k: usize) {
        self.act("mend", k);
    }

    /// Kills every process of host `k`.
    pub fn kill(&self, k: usize) {
        self.act("kill", k);
    }

    /// How many processes run on host `k`.
    pub fn processes(&self, k: usize) -> usize {
        Command::new("ip")
            .args(["netns", "pids", &format!("{}-h{k}", self.tag)])
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).lines().count())
            .unwrap_or(0)
    }

    /// The names of the network namespaces this set made that still exist.
    pub fn namespaces(&self) -> Vec<String> {
        namespaces_with(&self.tag)
    }

    pub fn tag(&self) -> &str {
        &self.tag
    }
}

/// Network namespaces whose name starts with `tag-`.
pub fn namespaces_with(tag: &str) -> Vec<String> {
    Command::new("ip")
        .args(["netns", "list"])
        .output()
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .filter_map(|l| l.split_whitespace().next())
                .filter(|n| n.starts_with(&format!("{tag}-")))
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default()
}

impl Drop for SimHosts {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(sim_hosts_script())
            .args(["down", &self.tag])
            .status();
    }
}

/// One host of a run file.
#[derive(Debug, Clone)]
pub struct HostLine {
    pub name: String,
    pub endpoint: String,
    pub islands: u32,
    pub workers: u32,
}

/// Makes (or adds to) a CA and certificates for `names` in `out` (deploy/make-certs.sh).
pub fn make_certs(out: &Path, names: &[&str]) {
    let ok = Command::new("bash")
        .arg(root().join("deploy/make-certs.sh"))
        .arg(out)
        .args(names)
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "make-certs.sh failed");
}

/// Makes the run's certificates in `dir/certs` and writes `dir/run.toml`.
pub fn run_file(dir: &Path, hosts: &[HostLine], lease_ms: u64, grace_s: f64) -> PathBuf {
    let names: Vec<&str> = hosts.iter().map(|h| h.name.as_str()).collect();
    make_certs(&dir.join("certs"), &names);
    let mut text = format!(
        "lease_ms = {lease_ms}\ngrace_s = {grace_s}\n[tls]\nca = \"certs/ca.pem\"\nrun_key = \"certs/run.key\"\n"
    );
    for h in hosts {
        text.push_str(&format!(
            "[[host]]\nname = \"{}\"\nendpoint = \"{}\"\nislands = {}\nworkers = {}\ncert = \"certs/{}.pem\"\nkey = \"certs/{}.key\"\n",
            h.name, h.endpoint, h.islands, h.workers, h.name, h.name
        ));
    }
    let path = dir.join("run.toml");
    std::fs::write(&path, text).expect("write run file");
    path
}

/// Edits of the walk scenario (`scenario`): no goal to stop at, exactly `gens` generations of
/// `islands` islands migrating every 5.
pub fn fixed_walk(gens: u64, islands: u32) -> impl Fn(String) -> String {
    move |s| {
        s.replace(
            "max_generations = 2000",
            &format!("max_generations = {gens}"),
        )
        .replace("stop_on_goal = true", "stop_on_goal = false")
        .replace("count = 4", &format!("count = {islands}"))
        .replace("interval = 20", "interval = 5")
    }
}

/// The Python of the virtual environment `target/<name>`, made (`python3 -m venv`, then `pip
/// install` of `install`) when `python -c "import <imports>"` fails there; panics saying so when
/// it cannot be made (`.ci/run` makes them).
pub fn python_venv(name: &str, imports: &str, install: &[&str]) -> PathBuf {
    let venv = root().join("target").join(name);
    let py = venv.join("bin/python");
    let has = |py: &Path| {
        Command::new(py)
            .args(["-c", &format!("import {imports}")])
            .status()
            .is_ok_and(|s| s.success())
    };
    if !has(&py) {
        let made = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .is_ok_and(|s| s.success())
            && Command::new(&py)
                .args(["-m", "pip", "install", "-q"])
                .args(install)
                .status()
                .is_ok_and(|s| s.success());
        assert!(
            made && has(&py),
            "cannot make {} with {} (python3 -m venv, pip from PyPI): .ci/run makes it",
            venv.display(),
            install.join(" ")
        );
    }
    py
}
