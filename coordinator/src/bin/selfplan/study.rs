//! The paper's sections V and VI as commands: `horizon` (the look-ahead horizon histogram),
//! `learn` (search, mine the best plan for a repeated pattern with Rabin-Karp, make it a macro
//! module, search again with the augmented inventory, compare), `show` (a side view of a
//! plan) and `view` (its 3D viewer page). Each runs its searches on the island system with the
//! flags of `plan` and writes its files under `--out DIR`.

use crate::commands::{
    Failure, bad_input, build_sim, check_output, internal, interrupt, load, load_plan, prepare,
    search,
};
use anyhow::Context as _;
use selfplan_coordinator::Scenario;
use selfplan_coordinator::formats::library::{EntryKind, Library, Origin};
use selfplan_coordinator::page;
use selfplan_coordinator::pictures::{self, Band};
use selfplan_coordinator::study::learn;
use selfplan_coordinator::write_macros;
use selfplan_coordinator::{Outcome, Prepared, SearchFlags};
use selfplan_island::improvement_size;
use selfplan_proto::ModuleId;
use selfplan_proto::{Exit, Macro};
use selfplan_sim::Simulator;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

#[derive(clap::Args, Debug)]
pub struct HorizonArgs {
    scenario: PathBuf,
    /// Seeds 1..=K.
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    /// Directory for horizon.csv and the histogram (horizon.svg, horizon.png).
    #[arg(long, default_value = "horizon")]
    out: PathBuf,
    #[command(flatten)]
    flags: SearchFlags,
}

#[derive(clap::Args, Debug)]
pub struct LearnArgs {
    scenario: PathBuf,
    /// Seeds 1..=K of each search.
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    /// Directory for the augmented inventory, the CSV files and the convergence plot.
    #[arg(long, default_value = "learn")]
    out: PathBuf,
    /// Macros to learn from the best plan.
    #[arg(long, default_value_t = 1)]
    macros: usize,
    /// Shortest and longest pattern considered, in modules.
    #[arg(long, default_value_t = 4)]
    min_len: usize,
    #[arg(long, default_value_t = 40)]
    max_len: usize,
    /// Other scenarios to try the learned macros on (with and without them).
    #[arg(long)]
    transfer: Vec<PathBuf>,
    /// A library of learned gaits and macros to grow (created if absent): each learned macro
    /// joins it (or counts as found again) with where it came from, a gait cycle or a macro,
    /// and how often the searches with it reached the goal executing it.
    #[arg(long, value_name = "FILE")]
    library: Option<PathBuf>,
    #[command(flatten)]
    flags: SearchFlags,
}

#[derive(clap::Args, Debug)]
pub struct ShowArgs {
    scenario: PathBuf,
    plan: PathBuf,
    /// Directory for side-view, top-view and frames (.svg, .png) and the viewer (index.html).
    #[arg(long, default_value = "show")]
    out: PathBuf,
    /// Draw the robot every N modules in the overview; default: about 12 poses over the plan.
    #[arg(long, value_parser = at_least_one)]
    every: Option<usize>,
    /// One panel every N modules in the frame sheet; default: about 24 panels over the plan.
    #[arg(long, value_parser = at_least_one)]
    frame_every: Option<usize>,
}

/// A count of modules that must be at least 1 (`--every 0` would draw nothing, or loop).
fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

/// Makes the output directory `--out DIR`: used if it exists, made if its parent exists (as
/// `mkdir`, not `mkdir -p`), else refused (exit 2); then checked for writing.
pub fn make_dir(dir: &Path) -> Result<(), Failure> {
    selfplan_coordinator::formats::files::make_out_dir(dir)
        .context("--out")
        .map_err(bad_input)
}

fn check_seeds(seeds: u64) -> Result<(), Failure> {
    if seeds == 0 {
        return Err(bad_input(anyhow::anyhow!(
            "--seeds 0: at least one seed is needed"
        )));
    }
    Ok(())
}

fn write(path: &Path, text: &str) -> Result<(), Failure> {
    crate::commands::write_output("--out", path, text.as_bytes())
}

fn picture_failure(e: pictures::PictureError) -> Failure {
    internal(e)
}

/// The exit of a study: 0, or 1 when SIGINT/SIGTERM cut it short (said, with what its files
/// cover), as `compare` does.
fn study_exit(what: &str, interrupted: &AtomicBool, covers: &str) -> Exit {
    if interrupted.load(std::sync::atomic::Ordering::SeqCst) {
        selfplan_coordinator::errln!("selfplan: {what} interrupted: {covers}");
        Exit::NotReached
    } else {
        Exit::Success
    }
}

fn run_seeds(
    p: &Prepared,
    flags: &SearchFlags,
    seeds: u64,
    what: &str,
    interrupted: &Arc<AtomicBool>,
) -> Result<Vec<Outcome>, Failure> {
    let mut out = Vec::new();
    for seed in 1..=seeds {
        let o = search(flags, p, seed, interrupted)?;
        let best = o.best.as_ref().map_or(f64::NAN, |b| b.eval.fitness);
        selfplan_coordinator::outln!(
            "{what} seed {seed}: {:?} after {} generations, {} evaluations; best fitness {best:.3}{}",
            o.reason,
            o.generations,
            o.evaluations,
            if o.first_success.is_some() {
                " (goal reached)"
            } else {
                ""
            }
        );
        out.push(o);
        if interrupted.load(std::sync::atomic::Ordering::SeqCst) {
            break;
        }
    }
    Ok(out)
}

pub fn horizon(args: &HorizonArgs) -> Result<Exit, Failure> {
    check_seeds(args.seeds)?;
    let p = prepare(load(&args.scenario)?)?;
    make_dir(&args.out)?;
    let interrupted = interrupt();
    let outcomes = run_seeds(&p, &args.flags, args.seeds, "horizon", &interrupted)?;
    let mut csv = String::from(
        "seed,island,generation,old_fitness,new_fitness,first_difference,executed,size\n",
    );
    let mut sizes = Vec::new();
    for (k, o) in outcomes.iter().enumerate() {
        for (island, generation, old, new) in &o.improvements {
            let Some(old) = old else { continue };
            let (first, size) = improvement_size(old, new);
            sizes.push(size);
            let _ = writeln!(
                csv,
                "{},{island},{generation},{},{},{first},{},{size}",
                k + 1,
                old.eval.fitness,
                new.eval.fitness,
                new.eval.executed
            );
        }
    }
    write(&args.out.join("horizon.csv"), &csv)?;
    let n = sizes.len().max(1) as f64;
    let under5 = sizes.iter().filter(|&&s| s < 5).count() as f64 / n;
    let over20 = sizes.iter().filter(|&&s| s > 20).count() as f64 / n;
    let mut sorted = sizes.clone();
    sorted.sort_unstable();
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0);
    let title = format!(
        "{}: improvement sizes over {} seeds ({} improvements)",
        p.sc.name,
        outcomes.len(),
        sizes.len()
    );
    let files = pictures::histogram(
        &args.out.join("horizon"),
        &title,
        "modules from the first change to the end of the executed prefix",
        &sizes,
        1,
    )
    .map_err(picture_failure)?;
    selfplan_coordinator::outln!(
        "{} improvements over {} seeds: {:.0}% under 5 modules, {:.0}% over 20 (the paper: most under 5, some over 20); median {median}",
        sizes.len(),
        outcomes.len(),
        100.0 * under5,
        100.0 * over20
    );
    selfplan_coordinator::outln!("wrote {}", args.out.join("horizon.csv").display());
    for f in files {
        selfplan_coordinator::outln!("wrote {}", f.display());
    }
    Ok(study_exit(
        "horizon",
        &interrupted,
        "the CSV and the histogram cover the seeds searched so far (the last one cut short)",
    ))
}

/// `terrain`: a synthetic map written as an ESRI ASCII grid.
pub fn terrain(a: &selfplan_coordinator::study::worlds::TerrainArgs) -> Result<Exit, Failure> {
    selfplan_coordinator::study::worlds::write_world(a).map_err(bad_input)?;
    selfplan_coordinator::outln!("wrote {}", a.out.display());
    Ok(Exit::Success)
}

/// Writes the viewer page of `plan` (read from `path`) run on `sim` as `out/index.html`.
fn write_page(
    sc: &Scenario,
    sim: &Simulator,
    plan: &[ModuleId],
    path: &Path,
    out: &Path,
) -> Result<PathBuf, Failure> {
    let file = out.join("index.html");
    write(
        &file,
        &page::page_of(sc, sim, plan, &path.display().to_string()),
    )
    .map(|()| file)
}

pub fn view(a: &page::ViewArgs) -> Result<Exit, Failure> {
    let (sc, read) = load_plan(&a.scenario, &a.plan)?;
    make_dir(&a.out)?;
    let file = write_page(&sc, &build_sim(&sc)?, &read.ids, &a.plan, &a.out)?;
    selfplan_coordinator::outln!("wrote {}", file.display());
    Ok(Exit::Success)
}

pub fn show(args: &ShowArgs) -> Result<Exit, Failure> {
    let (sc, plan) = load_plan(&args.scenario, &args.plan)?;
    let plan = plan.ids;
    let sim = build_sim(&sc)?;
    make_dir(&args.out)?;
    let mut files = vec![write_page(&sc, &sim, &plan, &args.plan, &args.out)?];
    let e = sim.evaluate(&plan);
    let every = args
        .every
        .unwrap_or_else(|| (e.executed as usize).div_ceil(12).max(1));
    let view = pictures::side_view_of(&sim, &plan, every);
    let title = format!(
        "{}: {} of {} modules executed{}, every {every} shown",
        sc.name,
        e.executed,
        plan.len(),
        if e.reached { ", goal reached" } else { "" }
    );
    files.extend(
        pictures::side_view(&args.out.join("side-view"), &title, &view).map_err(picture_failure)?,
    );
    let top = pictures::top_view_of(&sim, &plan);
    files.extend(
        pictures::top_view(&args.out.join("top-view"), &title, &top).map_err(picture_failure)?,
    );
    let frame_every = args
        .frame_every
        .unwrap_or_else(|| (e.executed as usize).div_ceil(24).max(1));
    let sheet = pictures::side_view_of(&sim, &plan, frame_every);
    let sheet_title = format!("{}: one frame every {frame_every} modules", sc.name);
    files.extend(
        pictures::frame_sheet(&args.out.join("frames"), &sheet_title, &sheet)
            .map_err(picture_failure)?,
    );
    for f in files {
        selfplan_coordinator::outln!("wrote {}", f.display());
    }
    Ok(Exit::Success)
}

fn band(label: &str, outcomes: &[Outcome]) -> Band {
    Band {
        label: label.to_string(),
        points: learn::band_points(outcomes),
    }
}

/// The library `learn --library` grows: the file's, or a new one where there is none yet.
fn open_library(path: &Path) -> Result<Library, Failure> {
    check_output("--library", path)?;
    if std::fs::symlink_metadata(path).is_err() {
        return Ok(Library::new());
    }
    Library::load(path).map_err(bad_input)
}

/// Counts, for each learned macro of `learned`, the searches `outs` made with it and those it
/// helped (see [`learn::helped_by`]).
fn record_uses(library: &mut Library, learned: &[Macro], outs: &[Outcome]) {
    for m in learned {
        let helped = outs.iter().filter(|o| learn::helped_by(o, m.id)).count();
        library.record_use(&m.modules, outs.len() as u64, helped as u64);
    }
}

pub fn learn(args: &LearnArgs) -> Result<Exit, Failure> {
    check_seeds(args.seeds)?;
    let base = prepare(load(&args.scenario)?)?;
    let mut library = match &args.library {
        Some(path) => Some((path, open_library(path)?)),
        None => None,
    };
    make_dir(&args.out)?;
    let interrupted = interrupt();
    // 1. Search with the scenario's inventory.
    let before = run_seeds(&base, &args.flags, args.seeds, "before", &interrupted)?;
    if interrupted.load(std::sync::atomic::Ordering::SeqCst) {
        return Ok(study_exit(
            "learn",
            &interrupted,
            "during the first searches; nothing was mined or written, the library unchanged",
        ));
    }
    // 2. Mine the best plan of all seeds (ties to the lower seed).
    let mined = learn::mine(&base, &before, (args.min_len, args.max_len), args.macros);
    let mined = mined.map_err(|e| Failure {
        exit: e.exit(),
        error: e.into(),
    })?;
    selfplan_coordinator::outln!(
        "best plan: {} modules executed (fitness {:.3}); {} repeated patterns of {}..={} modules",
        mined.executed.len(),
        mined.fitness,
        mined.ranked.len(),
        args.min_len,
        args.max_len
    );
    for r in mined.ranked.iter().take(5) {
        let ids: Vec<String> = r.pattern.genes.iter().map(ToString::to_string).collect();
        selfplan_coordinator::outln!(
            "  {} modules x {} at {:?} (steps {}), score {:.0}: {}",
            r.pattern.genes.len(),
            r.pattern.positions.len(),
            r.pattern.positions,
            r.features,
            r.score,
            ids.join(" ")
        );
    }
    let (macros, learned) = (mined.macros, mined.learned);
    if let Some((_, lib)) = &mut library {
        for (m, r) in learned.iter().zip(&mined.ranked) {
            let kind = learn::classify_pattern(&base.sim, &mined.executed, r);
            let origin = Origin {
                scenario: base.sc.name.clone(),
                sha256: base.sc.sha256.clone(),
                seed: mined.seed,
                fitness: mined.fitness,
            };
            let name = m.name.trim_start_matches("learned-");
            if lib.add_found(name, kind, &m.modules, origin).is_none() {
                selfplan_coordinator::outln!(
                    "the library is full ({} entries): {} is not added",
                    selfplan_coordinator::formats::library::MAX_ENTRIES,
                    m.name
                );
            }
        }
    }
    let inv_path = args.out.join("augmented-inventory.toml");
    write_macros(&inv_path, &macros).map_err(bad_input)?;
    selfplan_coordinator::outln!(
        "wrote {} ({} macro module(s))",
        inv_path.display(),
        learned.len()
    );
    // 3. Search again with the augmented inventory.
    let mut sc2 = base.sc.clone();
    sc2.set_macros(macros.clone()).map_err(bad_input)?;
    let aug = prepare(sc2)?;
    let after = run_seeds(&aug, &args.flags, args.seeds, "after", &interrupted)?;
    if interrupted.load(std::sync::atomic::Ordering::SeqCst) {
        return Ok(study_exit(
            "learn",
            &interrupted,
            &format!(
                "during the searches with the macro; {} is written, no comparison, the library unchanged",
                inv_path.display()
            ),
        ));
    }
    if let Some((_, lib)) = &mut library {
        record_uses(lib, &learned, &after);
    }
    // 4. Compare.
    let mut conv = String::from("variant,seed,generation,best_fitness\n");
    let mut summary = format!("{}\n", learn::SUMMARY_HEADER);
    for (variant, outs, inv) in [("before", &before, &base.inv), ("after", &after, &aug.inv)] {
        for (k, o) in outs.iter().enumerate() {
            for (g, f) in o.history.iter().enumerate() {
                let _ = writeln!(conv, "{variant},{},{},{f}", k + 1, g + 1);
            }
            learn::summary_row(&mut summary, variant, k + 1, o, inv);
        }
    }
    write(&args.out.join("convergence.csv"), &conv)?;
    write(&args.out.join("summary.csv"), &summary)?;
    let bands = [
        band("paper inventory", &before),
        band("with the learned macro", &after),
    ];
    let files = pictures::convergence(
        &args.out.join("convergence"),
        &format!(
            "{}: best fitness over {} seeds (median, min-max)",
            base.sc.name, args.seeds
        ),
        &bands,
    )
    .map_err(picture_failure)?;
    selfplan_coordinator::outln!("{}", learn::report("before", &before));
    selfplan_coordinator::outln!("{}", learn::report("after", &after));
    // 5. Transfer to other terrain.
    for t in &args.transfer {
        if interrupted.load(std::sync::atomic::Ordering::SeqCst) {
            break;
        }
        let tb = prepare(load(t)?)?;
        let mut with = tb.sc.clone();
        with.set_macros(macros.clone()).map_err(bad_input)?;
        let ta = prepare(with)?;
        let name = tb.sc.name.clone();
        let b = run_seeds(
            &tb,
            &args.flags,
            args.seeds,
            &format!("{name} before"),
            &interrupted,
        )?;
        let a = run_seeds(
            &ta,
            &args.flags,
            args.seeds,
            &format!("{name} after"),
            &interrupted,
        )?;
        let mut s = format!("{}\n", learn::SUMMARY_HEADER);
        for (k, o) in b.iter().enumerate() {
            learn::summary_row(&mut s, "before", k + 1, o, &tb.inv);
        }
        for (k, o) in a.iter().enumerate() {
            learn::summary_row(&mut s, "after", k + 1, o, &ta.inv);
        }
        if !interrupted.load(std::sync::atomic::Ordering::SeqCst)
            && let Some((_, lib)) = &mut library
        {
            record_uses(lib, &learned, &a);
        }
        write(&args.out.join(format!("transfer-{name}.csv")), &s)?;
        selfplan_coordinator::outln!("transfer to {name}:");
        selfplan_coordinator::outln!("  {}", learn::report("before", &b));
        selfplan_coordinator::outln!("  {}", learn::report("after", &a));
    }
    for f in ["convergence.csv", "summary.csv"] {
        selfplan_coordinator::outln!("wrote {}", args.out.join(f).display());
    }
    for f in files {
        selfplan_coordinator::outln!("wrote {}", f.display());
    }
    if let Some((path, lib)) = &library {
        lib.write(path).map_err(internal)?;
        let gaits = lib
            .entries
            .iter()
            .filter(|e| e.kind == EntryKind::Gait)
            .count();
        selfplan_coordinator::outln!(
            "wrote {} ({} entries, {gaits} gait cycles)",
            path.display(),
            lib.entries.len()
        );
    }
    Ok(study_exit(
        "learn",
        &interrupted,
        "the comparison is written; the transfers after the interruption are not",
    ))
}
