//! [`RunView`], what the user sees while a search runs (the binary draws it on the terminal,
//! the service publishes it), and [`QuietView`], which shows only notes.

use selfplan_island::Progress;
use selfplan_proto::wire::Report;

/// What the user sees while a search runs; the binary draws it on the terminal.
pub trait RunView {
    /// A line for the operator (a fault, a host lost, a start-up step).
    fn note(&mut self, msg: &str);
    /// Island processes: each island's latest report, and what the coordinator knows as of the
    /// generation every island has completed.
    fn islands(&mut self, latest: &[Option<Report>], summary: &crate::decide::progress::Summary);
    /// In process: the lockstep search finished a generation.
    fn lockstep(&mut self, progress: &Progress);
    /// The search is over: clear what was drawn.
    fn finish(&mut self);
}

/// A view that shows nothing but notes, on stderr.
#[derive(Debug, Default)]
pub struct QuietView;

impl RunView for QuietView {
    fn note(&mut self, msg: &str) {
        crate::errln!("selfplan: {msg}");
    }
    fn islands(&mut self, _: &[Option<Report>], _: &crate::decide::progress::Summary) {}
    fn lockstep(&mut self, _: &Progress) {}
    fn finish(&mut self) {}
}
