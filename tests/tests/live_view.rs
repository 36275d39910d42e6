//! The live view as a user sees it: `selfplan plan` under a pseudo-terminal, its screen read
//! with a VT100 model while it runs: the overall line's evaluations advance, the islands' rates
//! are positive while they work, and the summary (the plan's table and figures, where it was
//! written) appears at the end.

use portable_pty::{CommandBuilder, PtySize, native_pty_system};
use selfplan_e2e::{binary, scenario, scratch, serial};
use std::io::Read;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Evaluations on the overall line (`N evaluations | ...`), if it is on the screen.
fn evaluations(screen: &str) -> Option<u64> {
    screen.lines().find_map(|l| {
        let (n, _) = l.split_once(" evaluations |")?;
        n.split_whitespace().last()?.parse().ok()
    })
}

/// The rates on island lines (`... 123 evals/s ...`).
fn rates(screen: &str) -> Vec<f64> {
    screen
        .lines()
        .filter(|l| l.contains("island ") && l.contains("generation"))
        .filter_map(|l| {
            let (before, _) = l.split_once(" evals/s")?;
            before.split_whitespace().last()?.parse().ok()
        })
        .collect()
}

#[test]
fn the_live_view_advances_shows_working_rates_and_ends_with_the_summary() {
    let _s = serial();
    let dir = scratch("live-view");
    // A long enough walk to watch: 48 in, by the GA alone (the gait search walks it in a few
    // generations, before a screen has been drawn twice).
    scenario(&dir, |s| {
        s.replace("goal_x = 0.6096            # 24 in", "goal_x = 1.2192")
            .replace("count = 4", "count = 2\nstrategies = [\"ga\"]")
    });
    let pty = native_pty_system()
        .openpty(PtySize {
            rows: 40,
            cols: 200,
            pixel_width: 0,
            pixel_height: 0,
        })
        .expect("a pseudo-terminal");
    let mut cmd = CommandBuilder::new(binary("selfplan"));
    cmd.args(["plan", "scenario.toml", "--seed", "1", "--out", "plan.json"]);
    cmd.cwd(&*dir);
    cmd.env("NO_COLOR", "1");
    let mut child = pty.slave.spawn_command(cmd).expect("spawn under the pty");
    drop(pty.slave);
    let size = |n: u16| std::num::NonZeroU16::new(n).expect("a size");
    let parser = Arc::new(Mutex::new(vt100::Parser::new(size(40), size(200), 0)));
    // Everything written, as text: the summary at the end scrolls past the screen.
    let raw = Arc::new(Mutex::new(Vec::<u8>::new()));
    let mut reader = pty.master.try_clone_reader().expect("reader");
    let (feed, keep) = (Arc::clone(&parser), Arc::clone(&raw));
    let pump = std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        while let Ok(n) = reader.read(&mut buf) {
            if n == 0 {
                break;
            }
            feed.lock().expect("parser").process(&buf[..n]);
            keep.lock().expect("raw").extend_from_slice(&buf[..n]);
        }
    });
    let screen = || parser.lock().expect("parser").screen().contents();
    let (mut seen, mut positive) = (Vec::new(), false);
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(240) {
        if child.try_wait().expect("wait").is_some() {
            break;
        }
        let s = screen();
        if let Some(n) = evaluations(&s)
            && seen.last() != Some(&n)
        {
            seen.push(n);
        }
        let r = rates(&s);
        positive |= !r.is_empty() && r.iter().all(|&x| x > 0.0);
        std::thread::sleep(Duration::from_millis(100));
    }
    let status = child.wait().expect("exit");
    drop(pty.master);
    let _ = pump.join();
    assert!(
        status.success(),
        "selfplan plan under a pty: {status:?}\n{}",
        screen()
    );
    assert!(
        seen.len() >= 2 && seen.windows(2).all(|w| w[0] < w[1]),
        "the overall line's evaluations did not advance: {seen:?}"
    );
    assert!(positive, "no screen with every island's rate positive");
    let end = String::from_utf8_lossy(&raw.lock().expect("raw")).into_owned();
    assert!(end.contains("script #"), "no plan table at the end:\n{end}");
    assert!(
        end.contains("wrote plan.json"),
        "no summary at the end:\n{end}"
    );
}
