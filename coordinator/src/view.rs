//! The live view on the terminal: one line per island for island processes (generation, best
//! fitness, evaluations per second over the last seconds, migrants), one line for the lockstep
//! search in process, and operator notes above them. `--quiet` leaves the notes only; with
//! stderr not a terminal, one plain line every few seconds instead (no escape codes).
//! [`EventView`] adds the `--progress` events, made from the same reports. And the text every
//! command prints of a plan: its figures and the paper's Table 2.

use crate::decide::progress::{Best, Event, Progressor, Rates, Summary};
use crate::formats::files::{self, OutputError};
use crate::run::flags::SearchFlags;
use crate::run::prepared::Prepared;
use crate::run::view::RunView;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use selfplan_island::Progress;
use selfplan_proto::wire::Report;
use std::io::{IsTerminal as _, Write};
use std::time::{Duration, Instant};

/// How often the lines are redrawn.
const REDRAW: Duration = Duration::from_millis(250);
/// How often a plain line is written when stderr is not a terminal.
const PLAIN_EVERY: Duration = Duration::from_secs(5);
/// Islands shown one line each; more fold into a min / median / max summary.
const FOLD_OVER: usize = 8;

/// What the view knows of the search before it starts.
#[derive(Clone, Copy, Debug, Default)]
pub struct ViewOf {
    pub quiet: bool,
    /// The generation limit, shown as each island line's length.
    pub generations: Option<u64>,
    /// The evaluation budget: the overall bar's length.
    pub budget: Option<u64>,
    /// Sim-worker processes (0 in process).
    pub workers: u32,
    /// One line per island however many there are (`--islands-view`).
    pub every_island: bool,
}

impl ViewOf {
    /// What the live view of a search on `p` with `flags` shows beside its reports.
    pub fn of(flags: &SearchFlags, p: &Prepared) -> ViewOf {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get() as u32);
        ViewOf {
            quiet: flags.quiet,
            generations: p.sc.stop.max_generations,
            budget: flags.max_evaluations.or(p.sc.stop.max_evaluations),
            workers: if flags.in_process {
                0
            } else {
                flags.workers.unwrap_or(cores)
            },
            every_island: flags.islands_view,
        }
    }
}

/// The terminal view of one search: an overall line (the budget spent as a bar, elapsed time,
/// ETA, the best plan), then a line per island (or a folded summary of many).
pub struct TerminalView {
    multi: MultiProgress,
    of: ViewOf,
    top: Option<ProgressBar>,
    bars: Vec<ProgressBar>,
    /// Evaluations per second of each island over the last seconds.
    rates: Rates,
    started: Instant,
    shown: Instant,
    /// stderr is not a terminal: plain lines every few seconds, no escape codes.
    plain: bool,
    plain_shown: Option<Instant>,
    color: bool,
}

impl std::fmt::Debug for TerminalView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TerminalView")
            .field("of", &self.of)
            .field("plain", &self.plain)
            .finish_non_exhaustive()
    }
}

impl TerminalView {
    pub fn new(of: ViewOf) -> TerminalView {
        let plain = !std::io::stderr().is_terminal();
        let multi = MultiProgress::with_draw_target(if of.quiet || plain {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        });
        TerminalView {
            multi,
            of,
            top: None,
            bars: Vec::new(),
            rates: Rates::new(3.0),
            started: Instant::now(),
            shown: Instant::now(),
            plain,
            plain_shown: None,
            color: std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty()),
        }
    }

    fn style(&self, template: &str) -> ProgressStyle {
        let t = if self.color {
            template.replace("{bar:30}", "{bar:30.cyan/blue}")
        } else {
            template.to_string()
        };
        ProgressStyle::with_template(&t).unwrap_or_else(|_| ProgressStyle::default_bar())
    }

    /// The overall line, then `n` lines below it.
    fn lines(&mut self, n: usize, len: u64) {
        if self.top.is_none() {
            let b = self
                .multi
                .add(ProgressBar::new(self.of.budget.unwrap_or(0)));
            b.set_style(self.style("{bar:30} {percent:>3}% {wide_msg}"));
            self.top = Some(b);
        }
        let style = self.style("{prefix} {pos:>6}/{len} {wide_msg}");
        while self.bars.len() < n {
            let b = self.multi.add(ProgressBar::new(len));
            b.set_style(style.clone());
            self.bars.push(b);
        }
    }

    fn due(&mut self) -> Option<f64> {
        let now = Instant::now();
        if now.duration_since(self.shown) < REDRAW {
            return None;
        }
        self.shown = now;
        Some(now.duration_since(self.started).as_secs_f64())
    }

    /// With stderr not a terminal: whether a plain line is due now.
    fn plain_due(&mut self) -> bool {
        if !self.plain || self.of.quiet {
            return false;
        }
        if self.plain_shown.is_some_and(|t| t.elapsed() < PLAIN_EVERY) {
            return false;
        }
        self.plain_shown = Some(Instant::now());
        true
    }

    /// The overall line's text: elapsed, ETA from the budget, the best plan, busy workers.
    /// With `at` the best is that of generation `at`, the latest every island has reported (an
    /// island's own line may be ahead, and its best higher): the line says so.
    fn overall(
        &self,
        t: f64,
        evaluations: u64,
        rate: f64,
        (best, at): (Option<Best>, Option<u64>),
        busy: Option<u32>,
    ) -> String {
        let reached = best.is_some_and(|b| b.reached);
        let eta = match (reached, self.of.budget) {
            (true, _) => "goal reached".to_string(),
            (false, Some(b)) if rate > 0.0 => {
                format!(
                    "ETA {:.0} s (budget)",
                    b.saturating_sub(evaluations) as f64 / rate
                )
            }
            _ => "ETA -".to_string(),
        };
        let of = at
            .map(|g| format!(" of generation {g}"))
            .unwrap_or_default();
        let best = best.map_or(format!("best{of} -"), |b| {
            format!(
                "best{of} {:.3} (island {}), {} modules, {:.3} m to go",
                b.fitness, b.island, b.executed, b.distance
            )
        });
        let workers = match (self.of.workers, busy) {
            (0, _) => "in process".to_string(),
            (w, Some(b)) => format!("{b}/{w} workers busy"),
            (w, None) => format!("{w} sim-workers"),
        };
        format!("{evaluations} evaluations | {t:.1} s | {eta} | {best} | {workers}")
    }
}

/// min / median / max of a column.
fn spread(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return (0.0, 0.0, 0.0);
    }
    (v[0], v[n / 2], v[n - 1])
}

impl RunView for TerminalView {
    fn note(&mut self, msg: &str) {
        if self.of.quiet || self.plain {
            crate::errln!("selfplan: {msg}");
        } else {
            let _ = self.multi.println(format!("selfplan: {msg}"));
        }
    }

    fn islands(&mut self, latest: &[Option<Report>], summary: &Summary) {
        let Some(t) = self.due() else { return };
        for (i, r) in latest.iter().enumerate() {
            if let Some(r) = r {
                self.rates.add(i, t, r.evaluations);
            }
        }
        let rate: f64 = (0..latest.len()).map(|i| self.rates.rate(i, t)).sum();
        let best = summary.best;
        if self.plain_due() {
            crate::errln!(
                "selfplan: {}",
                self.overall(
                    t,
                    summary.evaluations,
                    rate,
                    (best, Some(summary.generation)),
                    summary.workers_busy,
                )
            );
        }
        if self.plain || self.of.quiet {
            return;
        }
        let fold = latest.len() > FOLD_OVER && !self.of.every_island;
        let shown = if fold { 3 } else { latest.len() };
        self.lines(shown, self.of.generations.unwrap_or(0));
        let text = self.overall(
            t,
            summary.evaluations,
            rate,
            (best, Some(summary.generation)),
            summary.workers_busy,
        );
        if let Some(top) = &self.top {
            top.set_position(summary.evaluations);
            top.set_message(text);
        }
        if fold {
            let col = |f: &dyn Fn(usize, &Report) -> f64| -> Vec<f64> {
                latest
                    .iter()
                    .enumerate()
                    .filter_map(|(i, r)| r.as_ref().map(|r| f(i, r)))
                    .collect()
            };
            let columns: [(&str, Vec<f64>); 3] = [
                ("generation", col(&|_, r| r.generation as f64)),
                ("best", col(&|_, r| r.best_fitness)),
                ("evals/s", col(&|i, _| self.rates.rate(i, t))),
            ];
            let style = self.style("{prefix} {wide_msg}");
            for (b, (name, v)) in self.bars.iter().zip(columns) {
                let (lo, mid, hi) = spread(v);
                b.set_style(style.clone());
                b.set_prefix(format!("{} islands, {name:>10}:", latest.len()));
                b.set_message(format!("min {lo:>9.1}  median {mid:>9.1}  max {hi:>9.1}"));
            }
            return;
        }
        for (i, r) in latest.iter().enumerate() {
            let Some(r) = r else { continue };
            let b = &self.bars[i];
            b.set_prefix(format!("island {i:>2} generation"));
            b.set_position(r.generation);
            b.set_message(format!(
                "best {:>9.3}{}  {:>6.0} evals/s  {} since better  {} restarts  migrants sent {} accepted {} refused {}",
                r.best_fitness,
                if r.reached != 0 { " (goal)" } else { "" },
                self.rates.rate(i, t),
                r.stall,
                r.restarts,
                r.migrants_sent,
                r.migrants_accepted,
                r.migrants_refused
            ));
        }
    }

    fn lockstep(&mut self, p: &Progress) {
        let Some(t) = self.due() else { return };
        for i in &p.islands {
            self.rates.add(i.id() as usize, t, i.evaluations());
        }
        let rate: f64 = (0..p.islands.len()).map(|i| self.rates.rate(i, t)).sum();
        let best = Best::of_islands(&p.islands);
        if self.plain_due() {
            crate::errln!(
                "selfplan: generation {}: {}",
                p.generation,
                self.overall(t, p.evaluations, rate, (best, None), None)
            );
        }
        if self.plain || self.of.quiet {
            return;
        }
        self.lines(1, self.of.generations.unwrap_or(0));
        let text = self.overall(t, p.evaluations, rate, (best, None), None);
        if let Some(top) = &self.top {
            top.set_position(p.evaluations);
            top.set_message(text);
        }
        let b = &self.bars[0];
        b.set_prefix(format!(
            "{} islands in process, generation",
            p.islands.len()
        ));
        b.set_position(p.generation);
        b.set_message(format!("{rate:.0} evals/s"));
    }

    fn finish(&mut self) {
        if let Some(top) = &self.top {
            top.finish_and_clear();
        }
        for b in &self.bars {
            b.finish_and_clear();
        }
    }
}

/// The `start` event of a search on `p` with `seed` as `flags` say, on `workers` sim-workers
/// (0 in process): the one every `--progress` stream and Python's `progress` callable begin with.
pub fn start_event(flags: &SearchFlags, p: &Prepared, seed: u64, workers: u32) -> Event {
    Event::Start {
        scenario: p.sc.name.clone(),
        seed,
        budget: flags.max_evaluations.or(p.sc.stop.max_evaluations),
        max_generations: p.sc.stop.max_generations,
        islands: flags.islands.unwrap_or(p.sc.islands.count),
        workers,
        evaluations: 0,
    }
}

/// The terminal view and the `--progress` events of one search, from the same reports.
pub struct EventView {
    term: TerminalView,
    progress: Progressor,
    out: Option<Box<dyn Write>>,
    started: Instant,
}

impl std::fmt::Debug for EventView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EventView")
            .field("term", &self.term)
            .field("events", &self.out.is_some())
            .finish_non_exhaustive()
    }
}

impl EventView {
    /// Events to `out` (none: the terminal view alone), timed from `started`.
    pub fn new(term: TerminalView, out: Option<Box<dyn Write>>, started: Instant) -> Self {
        EventView {
            term,
            progress: Progressor::new(1.0),
            out,
            started,
        }
    }

    /// The view of a search on `p` with `seed` as the commands show it, begun with its `start`
    /// event: the terminal view and `--progress` events (standard output for `-`; a file, after
    /// the events of earlier searches of the same command when `append`).
    pub fn start(
        flags: &SearchFlags,
        p: &Prepared,
        seed: u64,
        append: bool,
        started: Instant,
    ) -> Result<EventView, OutputError> {
        let out: Option<Box<dyn Write>> = match &flags.progress {
            None => None,
            Some(path) if path.as_os_str() == "-" => Some(Box::new(std::io::stdout())),
            Some(path) => Some(Box::new(files::open_stream(path, append)?)),
        };
        let of = ViewOf::of(flags, p);
        let mut view = EventView::new(TerminalView::new(of), out, started);
        view.emit(&start_event(flags, p, seed, of.workers));
        Ok(view)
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

impl RunView for EventView {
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

/// A plan's figures as `verify` and `plan` print them: executed, reached, fitness, energy,
/// distance, and where and why it stopped.
pub fn figures_text(e: &selfplan_proto::Evaluation) -> String {
    let mut s = format!(
        "executed {} modules; reached {}; fitness {:.4}; energy {:.2} J; distance to goal {:.4} m",
        e.executed, e.reached, e.fitness, e.energy, e.distance
    );
    if let Some(stop) = &e.stop {
        s.push_str(&format!(
            "\nstopped at module #{} ({}): {}: {}",
            stop.module_index + 1,
            stop.module,
            stop.constraint,
            stop.detail
        ));
    }
    s
}

/// The executed prefix in the form of the paper's Table 2: (script #, action #) pairs, four
/// pairs a row, numbered down the columns.
pub fn table_text(plan: &[selfplan_proto::ModuleId], executed: u32) -> String {
    let shown = &plan[..(executed as usize).min(plan.len())];
    let rows = shown.len().div_ceil(4);
    let mut s = "script #  action #   "
        .repeat(4.min(shown.len().max(1)))
        .to_string();
    for r in 0..rows {
        let mut line = String::new();
        for c in 0..4 {
            let i = c * rows + r;
            if let Some(id) = shown.get(i) {
                line.push_str(&format!("{:>8}  {:>8}   ", i + 1, id.get()));
            }
        }
        s.push('\n');
        s.push_str(line.trim_end());
    }
    s
}

/// The executed prefix of `plan` expanded to primitive modules, and every macro of `inv` with the
/// modules it stands for (`verify --expand`).
pub fn expanded_text(
    inv: &selfplan_proto::Inventory,
    plan: &[selfplan_proto::ModuleId],
    executed: u32,
) -> String {
    let shown = &plan[..(executed as usize).min(plan.len())];
    let primitive = inv.expand(shown);
    let ids: Vec<String> = primitive.iter().map(ToString::to_string).collect();
    let mut s = format!(
        "executed prefix expanded to {} primitive modules: {}",
        primitive.len(),
        ids.join(" ")
    );
    for m in inv.macros() {
        let parts: Vec<String> = m.modules.iter().map(ToString::to_string).collect();
        s.push_str(&format!(
            "\nmacro {} ({}): {}",
            m.id,
            m.name,
            parts.join(" ")
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_overall_best_says_the_generation_it_is_of() {
        let v = TerminalView::new(ViewOf {
            quiet: true,
            ..ViewOf::default()
        });
        let best = Best {
            island: 2,
            fitness: 3.5,
            reached: false,
            executed: 12,
            distance: 0.25,
        };
        // Of the reports of processes: the latest generation every island reported.
        let line = v.overall(1.0, 100, 10.0, (Some(best), Some(40)), None);
        assert!(
            line.contains("best of generation 40 3.500 (island 2)"),
            "{line}"
        );
        // In lockstep every island is at the generation shown: no qualifier.
        let line = v.overall(1.0, 100, 10.0, (Some(best), None), None);
        assert!(line.contains("| best 3.500 (island 2)"), "{line}");
    }
}
