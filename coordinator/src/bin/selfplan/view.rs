//! The live view on the terminal: one line per island for island processes (generation, best
//! fitness, evaluations per second over the last seconds, migrants), one line for the lockstep
//! search in process, and operator notes above them. `--quiet` leaves the notes only; with
//! stderr not a terminal, one plain line every few seconds instead (no escape codes).
//! [`EventView`] adds the `--progress` events, made from the same reports.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use selfplan_coordinator::RunView;
use selfplan_coordinator::progress::{Event, Progressor, Rates, Summary};
use selfplan_island::Progress;
use selfplan_proto::wire::Report;
use std::io::{IsTerminal as _, Write};
use std::time::{Duration, Instant};

/// How often the lines are redrawn.
const REDRAW: Duration = Duration::from_millis(250);
/// How often a plain line is written when stderr is not a terminal.
const PLAIN_EVERY: Duration = Duration::from_secs(5);

/// The terminal view of one search.
pub struct TerminalView {
    multi: MultiProgress,
    quiet: bool,
    bars: Vec<ProgressBar>,
    /// The generation limit, shown as each line's length.
    generations: Option<u64>,
    /// Evaluations per second of each line over the last seconds.
    rates: Rates,
    started: Instant,
    shown: Instant,
    /// stderr is not a terminal: plain lines every few seconds.
    plain: bool,
    plain_shown: Option<Instant>,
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
            rates: Rates::new(3.0),
            started: Instant::now(),
            shown: Instant::now(),
            plain: !std::io::stderr().is_terminal(),
            plain_shown: None,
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
        }
    }

    /// Evaluations per second of line `i` over the last seconds (never 0 while it works).
    fn rate(&mut self, i: usize, now: Instant, evaluations: u64) -> f64 {
        let t = now.duration_since(self.started).as_secs_f64();
        self.rates.add(i, t, evaluations);
        self.rates.rate(i, t)
    }

    /// With stderr not a terminal: whether a plain line is due now.
    fn plain_due(&mut self) -> bool {
        if !self.plain || self.quiet {
            return false;
        }
        if self.plain_shown.is_some_and(|t| t.elapsed() < PLAIN_EVERY) {
            return false;
        }
        self.plain_shown = Some(Instant::now());
        true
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

    fn islands(&mut self, latest: &[Option<Report>], summary: &Summary) {
        let Some(now) = self.due() else { return };
        if self.plain_due() {
            let best = summary.best.as_ref().map(|(i, m)| (*i, m.eval.fitness));
            eprintln!(
                "selfplan: {:.1} s: generation {} of every island, {} evaluations, best {}",
                self.started.elapsed().as_secs_f64(),
                summary.generation,
                summary.evaluations,
                best.map_or("-".to_string(), |(i, f)| format!("{f:.3} (island {i})"))
            );
        }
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
        if self.plain_due() {
            eprintln!(
                "selfplan: {:.1} s: generation {}, {} evaluations, best {:.3}",
                self.started.elapsed().as_secs_f64(),
                p.generation,
                p.evaluations,
                p.best_fitness
            );
        }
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

/// The terminal view and the `--progress` events of one search, from the same reports.
pub struct EventView<'a> {
    term: &'a mut TerminalView,
    progress: Progressor,
    out: Option<Box<dyn Write>>,
    started: Instant,
}

impl<'a> EventView<'a> {
    /// Events to `out` (none: the terminal view alone), timed from `started`.
    pub fn new(term: &'a mut TerminalView, out: Option<Box<dyn Write>>, started: Instant) -> Self {
        EventView {
            term,
            progress: Progressor::new(1.0),
            out,
            started,
        }
    }

    /// Writes one event as a JSON line; a write that fails is said once and events stop.
    pub fn emit(&mut self, e: &Event) {
        let Some(out) = &mut self.out else { return };
        let line = serde_json::to_string(e).unwrap_or_default();
        if let Err(err) = writeln!(out, "{line}").and_then(|()| out.flush()) {
            self.out = None;
            self.term
                .note(&format!("--progress: cannot write events any more: {err}"));
        }
    }

    fn now(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
}

impl RunView for EventView<'_> {
    fn note(&mut self, msg: &str) {
        self.term.note(msg);
        let e = self.progress.fault(msg);
        self.emit(&e);
    }

    fn islands(&mut self, latest: &[Option<Report>], summary: &Summary) {
        self.term.islands(latest, summary);
        let t = self.now();
        for e in self.progress.on_reports(t, latest, summary) {
            self.emit(&e);
        }
    }

    fn lockstep(&mut self, p: &Progress) {
        self.term.lockstep(p);
        let t = self.now();
        for e in self.progress.on_lockstep(t, p) {
            self.emit(&e);
        }
    }

    fn finish(&mut self) {
        self.term.finish();
    }
}
