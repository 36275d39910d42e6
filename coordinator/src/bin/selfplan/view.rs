//! The live view on the terminal: one line per island for island processes (generation, best
//! fitness, evaluations per second, migrants), one line for the lockstep search in process, and
//! operator notes above them. `--quiet` leaves the notes only.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use selfplan_coordinator::RunView;
use selfplan_island::Progress;
use selfplan_proto::wire::Report;
use std::time::{Duration, Instant};

/// How often the lines are redrawn.
const REDRAW: Duration = Duration::from_millis(250);

/// The terminal view of one search.
pub struct TerminalView {
    multi: MultiProgress,
    quiet: bool,
    bars: Vec<ProgressBar>,
    /// The generation limit, shown as each line's length.
    generations: Option<u64>,
    /// Per line: when its rate was last measured, and the evaluations then.
    last: Vec<(Instant, u64)>,
    shown: Instant,
}

impl TerminalView {
    /// A view of a search whose generations stop at `generations`.
    pub fn new(quiet: bool, generations: Option<u64>) -> TerminalView {
        let multi = MultiProgress::with_draw_target(if quiet {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        });
        TerminalView {
            multi,
            quiet,
            bars: Vec::new(),
            generations,
            last: Vec::new(),
            shown: Instant::now(),
        }
    }

    /// Makes sure there are `n` lines drawn with `template`, each with `prefix(i)`.
    fn lines(&mut self, n: usize, template: &str, prefix: impl Fn(usize) -> String) {
        let style =
            ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar());
        while self.bars.len() < n {
            let b = self
                .multi
                .add(ProgressBar::new(self.generations.unwrap_or(0)));
            b.set_style(style.clone());
            b.set_prefix(prefix(self.bars.len()));
            self.bars.push(b);
            self.last.push((Instant::now(), 0));
        }
    }

    /// Evaluations per second of line `i` since its last measurement.
    fn rate(&mut self, i: usize, now: Instant, evaluations: u64) -> f64 {
        let (t, e) = self.last[i];
        let dt = now.duration_since(t).as_secs_f64();
        self.last[i] = (now, evaluations);
        if dt > 0.0 {
            evaluations.saturating_sub(e) as f64 / dt
        } else {
            0.0
        }
    }

    fn due(&mut self) -> Option<Instant> {
        let now = Instant::now();
        if now.duration_since(self.shown) < REDRAW {
            return None;
        }
        self.shown = now;
        Some(now)
    }
}

impl RunView for TerminalView {
    fn note(&mut self, msg: &str) {
        if self.quiet {
            eprintln!("selfplan: {msg}");
        } else {
            let _ = self.multi.println(format!("selfplan: {msg}"));
        }
    }

    fn islands(&mut self, latest: &[Option<Report>]) {
        let Some(now) = self.due() else { return };
        self.lines(latest.len(), "{prefix} {pos:>6}/{len} {wide_msg}", |i| {
            format!("island {i:>2} generation")
        });
        for (i, r) in latest.iter().enumerate() {
            let Some(r) = r else { continue };
            let rate = self.rate(i, now, r.evaluations);
            let b = &self.bars[i];
            b.set_position(r.generation);
            b.set_message(format!(
                "best {:>9.3}{}  {:>6.0} evals/s  migrants sent {} accepted {} refused {}",
                r.best_fitness,
                if r.reached != 0 { " (goal)" } else { "" },
                rate,
                r.migrants_sent,
                r.migrants_accepted,
                r.migrants_refused
            ));
        }
    }

    fn lockstep(&mut self, p: &Progress) {
        let Some(now) = self.due() else { return };
        self.lines(
            1,
            "{elapsed_precise} generation {pos}/{len} {wide_msg}",
            |_| String::new(),
        );
        let rate = self.rate(0, now, p.evaluations);
        let b = &self.bars[0];
        b.set_position(p.generation);
        b.set_message(format!(
            "best {:.3}  evaluations {}  {:.0} evals/s",
            p.best_fitness, p.evaluations, rate
        ));
    }

    fn finish(&mut self) {
        for b in &self.bars {
            b.finish_and_clear();
        }
    }
}
