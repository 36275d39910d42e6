//! Pictures a reader would rather look at than read: the look-ahead horizon histogram, the
//! convergence curves of `learn`, and a side view of the robot going through a plan (the paper's
//! Figure 5). Drawn with plotters, each as SVG and PNG, text in the DejaVu Sans font shipped in
//! `assets/` (so no system font is needed).

use plotters::coord::Shift;
use plotters::prelude::*;
use selfplan_proto::ModuleId;
use selfplan_sim::{Simulator, State};
use std::path::{Path, PathBuf};

/// A picture could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    #[error("cannot draw {path}: {detail}")]
    Draw { path: PathBuf, detail: String },
    #[error(transparent)]
    Write(#[from] crate::formats::files::OutputError),
}

const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const SIZE: (u32, u32) = (1000, 600);

/// Registers the bundled font as plotters' `sans-serif` (once; drawing text needs it).
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is part of this build; should it be refused, text is left out.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Draws `draw` into `stem.svg` and `stem.png`; returns both paths.
fn both(
    stem: &Path,
    draw: &dyn Fn(Backend) -> Result<(), String>,
) -> Result<Vec<PathBuf>, PictureError> {
    register_font();
    let mut out = Vec::new();
    for ext in ["svg", "png"] {
        let path = stem.with_extension(ext);
        let fail = |detail: String| PictureError::Draw {
            path: path.clone(),
            detail,
        };
        // Drawn into a fresh temporary file beside it, then renamed: the one way outputs are
        // written (plotters opens the temporary path itself).
        let mut drawn = Ok(());
        crate::formats::files::write_with(&path, |tmp, _| {
            let tmp = tmp.to_path_buf();
            drawn = draw(if ext == "svg" {
                Backend::Svg(tmp)
            } else {
                Backend::Png(tmp)
            });
            // A drawing that failed leaves the old picture in place.
            drawn
                .clone()
                .map_err(|detail| crate::formats::files::OutputError::Write {
                    path: path.clone(),
                    source: std::io::Error::other(detail),
                })
        })
        .map_err(|e| match drawn.clone() {
            Err(detail) => fail(detail),
            Ok(()) => PictureError::Write(e),
        })?;
        out.push(path);
    }
    Ok(out)
}

/// Which file a picture goes to.
#[derive(Debug)]
enum Backend {
    Svg(PathBuf),
    Png(PathBuf),
}

macro_rules! on_backend {
    ($backend:expr, $root:ident => $body:expr) => {
        match $backend {
            Backend::Svg(p) => {
                let $root = SVGBackend::new(&p, SIZE).into_drawing_area();
                $body?;
                $root.present().map_err(|e| e.to_string())
            }
            Backend::Png(p) => {
                let $root = BitMapBackend::new(&p, SIZE).into_drawing_area();
                $body?;
                $root.present().map_err(|e| e.to_string())
            }
        }
    };
}

/// A histogram of `values` in bins of `bin`, as `stem.svg` and `stem.png`.
pub fn histogram(
    stem: &Path,
    title: &str,
    x_label: &str,
    values: &[usize],
    bin: usize,
) -> Result<Vec<PathBuf>, PictureError> {
    let bin = bin.max(1);
    let top = values.iter().copied().max().unwrap_or(0) / bin + 1;
    let mut counts = vec![0usize; top];
    for v in values {
        counts[v / bin] += 1;
    }
    let ymax = counts.iter().copied().max().unwrap_or(1).max(1);
    both(
        stem,
        &|backend| on_backend!(backend, root => draw_histogram(&root, title, x_label, &counts, bin, ymax)),
    )
}

fn draw_histogram<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    x_label: &str,
    counts: &[usize],
    bin: usize,
    ymax: usize,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let xmax = counts.len() * bin;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 24))
        .margin(20)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0usize..xmax, 0usize..ymax + ymax / 10 + 1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("improvements")
        .draw()
        .map_err(e)?;
    chart
        .draw_series(counts.iter().enumerate().map(|(i, &c)| {
            Rectangle::new([(i * bin, 0), ((i + 1) * bin, c)], BLUE.mix(0.6).filled())
        }))
        .map_err(e)?;
    Ok(())
}

/// One curve with its spread: (generation, median, low, high) points.
#[derive(Clone, Debug)]
pub struct Band {
    pub label: String,
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// Best fitness against generation, a median line and a min-max band per variant.
pub fn convergence(stem: &Path, title: &str, bands: &[Band]) -> Result<Vec<PathBuf>, PictureError> {
    both(
        stem,
        &|backend| on_backend!(backend, root => draw_convergence(&root, title, bands)),
    )
}

fn draw_convergence<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    bands: &[Band],
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let pts = bands.iter().flat_map(|b| b.points.iter());
    let (mut x1, mut y0, mut y1) = (1.0f64, f64::INFINITY, f64::NEG_INFINITY);
    for &(g, _, lo, hi) in pts {
        x1 = x1.max(g);
        y0 = y0.min(lo);
        y1 = y1.max(hi);
    }
    if !y0.is_finite() || !y1.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    let pad = ((y1 - y0) * 0.05).max(1e-3);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 24))
        .margin(20)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..x1, (y0 - pad)..(y1 + pad))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("generation")
        .y_desc("best fitness")
        .draw()
        .map_err(e)?;
    let colours = [BLUE, RED, GREEN, MAGENTA, CYAN];
    for (k, b) in bands.iter().enumerate() {
        let c = colours[k % colours.len()];
        let mut poly: Vec<(f64, f64)> = b.points.iter().map(|p| (p.0, p.3)).collect();
        poly.extend(b.points.iter().rev().map(|p| (p.0, p.2)));
        chart
            .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.15).filled())))
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                b.points.iter().map(|p| (p.0, p.1)),
                c.stroke_width(2),
            ))
            .map_err(e)?
            .label(b.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(e)?;
    Ok(())
}

/// One planner's results for [`comparison`].
#[derive(Clone, Debug)]
pub struct MethodResult {
    pub name: String,
    /// Success rate and its 95% interval.
    pub rate: f64,
    pub low: f64,
    pub high: f64,
    /// Modules applied to the first success of each successful run (the simulator's work).
    pub to_success: Vec<f64>,
    /// Runs in all (the ECDF's denominator).
    pub runs: usize,
}

/// The comparison of planners: success rates with their intervals (left) and the empirical
/// distribution of modules applied to success on a log axis (right), as `stem.svg` and `stem.png`.
pub fn comparison(
    stem: &Path,
    title: &str,
    methods: &[MethodResult],
) -> Result<Vec<PathBuf>, PictureError> {
    both(
        stem,
        &|backend| on_backend!(backend, root => draw_comparison(&root, title, methods)),
    )
}

fn draw_comparison<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    methods: &[MethodResult],
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(title, ("sans-serif", 24)).map_err(e)?;
    let (left, right) = root.split_horizontally(380);
    let colours = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
    let n = methods.len().max(1);
    let mut bars = ChartBuilder::on(&left)
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0f64..n as f64, 0f64..1.05)
        .map_err(e)?;
    let names: Vec<String> = methods.iter().map(|m| m.name.clone()).collect();
    bars.configure_mesh()
        .disable_x_mesh()
        .x_labels(n * 2 + 1)
        .x_label_formatter(&|x| {
            let k = x.floor() as usize;
            if (x - k as f64 - 0.5).abs() < 0.26 {
                names.get(k).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_desc("success rate (95% Wilson interval)")
        .draw()
        .map_err(e)?;
    for (k, m) in methods.iter().enumerate() {
        let c = colours[k % colours.len()];
        let x = k as f64;
        bars.draw_series(std::iter::once(Rectangle::new(
            [(x + 0.15, 0.0), (x + 0.85, m.rate)],
            c.mix(0.5).filled(),
        )))
        .map_err(e)?;
        bars.draw_series(std::iter::once(PathElement::new(
            vec![(x + 0.5, m.low), (x + 0.5, m.high)],
            BLACK.stroke_width(2),
        )))
        .map_err(e)?;
    }
    let all: Vec<f64> = methods
        .iter()
        .flat_map(|m| m.to_success.iter().copied())
        .filter(|v| *v > 0.0)
        .collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() && hi.is_finite() {
        (lo / 1.5, hi * 1.5)
    } else {
        (1.0, 10.0)
    };
    let mut ecdf = ChartBuilder::on(&right)
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d((lo..hi).log_scale(), 0f64..1.05)
        .map_err(e)?;
    ecdf.configure_mesh()
        .x_labels(8)
        .x_label_formatter(&|x| {
            if *x >= 1e6 {
                format!("{:.3}M", x / 1e6)
            } else if *x >= 1e3 {
                format!("{:.0}k", x / 1e3)
            } else {
                format!("{x:.0}")
            }
        })
        .x_desc("modules applied to the first success (log)")
        .y_desc("fraction of runs that succeeded by then")
        .draw()
        .map_err(e)?;
    for (k, m) in methods.iter().enumerate() {
        let c = colours[k % colours.len()];
        let mut v = m.to_success.clone();
        v.sort_by(f64::total_cmp);
        let runs = m.runs.max(1) as f64;
        let mut pts = vec![(lo, 0.0)];
        for (i, x) in v.iter().enumerate() {
            pts.push((*x, i as f64 / runs));
            pts.push((*x, (i + 1) as f64 / runs));
        }
        pts.push((hi, v.len() as f64 / runs));
        ecdf.draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(e)?
            .label(m.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    ecdf.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(e)?;
    Ok(())
}

/// The robot at one moment, in the x-z plane, as the simulator computed it: the body's outline
/// and each limb's hip, knee and tip from its solved 3D pose.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Modules executed so far.
    pub module: usize,
    /// What the last module was and which limb it moved, for labels.
    pub label: String,
    pub body: Vec<(f64, f64)>,
    pub legs: Vec<[(f64, f64); 3]>,
    /// Whether each limb's tip stands on the terrain.
    pub standing: Vec<bool>,
}

/// A side view of a plan: terrain, the robot every few modules, where it stopped and why.
#[derive(Clone, Debug)]
pub struct SideView {
    pub terrain: Vec<(f64, f64)>,
    pub frames: Vec<Frame>,
    pub goal_x: f64,
    /// Where the plan stopped (x, z) and the constraint, when it failed.
    pub stop: Option<(f64, f64, String)>,
    /// The limbs' capsule radius (feet are drawn as circles of it).
    pub radius: f64,
}

fn frame_of(sim: &Simulator, module: usize, id: Option<ModuleId>, st: &State) -> Frame {
    let robot = sim.robot();
    let b = &robot.body;
    let (hl, hw, hh) = (b.length / 2.0, b.width / 2.0, b.height / 2.0);
    let mut corners: Vec<selfplan_sim::geometry::V2> = Vec::with_capacity(8);
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                let p =
                    st.body_pos + st.body_rot * nalgebra::Vector3::new(sx * hl, sy * hw, sz * hh);
                corners.push(selfplan_sim::geometry::V2::new(p.x, p.z));
            }
        }
    }
    let mut body: Vec<(f64, f64)> = selfplan_sim::geometry::convex_hull(&mut corners)
        .iter()
        .map(|p| (p.x, p.y))
        .collect();
    if let Some(&first) = body.first() {
        body.push(first);
    }
    let legs = st
        .limbs
        .iter()
        .map(|l| {
            let p = &l.pose;
            [(p.hip.x, p.hip.z), (p.knee.x, p.knee.z), (p.tip.x, p.tip.z)]
        })
        .collect();
    let label = match id {
        None => "start".to_string(),
        Some(id) => {
            let n = id.get();
            if (100..700).contains(&n) {
                format!("#{module} {id} limb {}", n / 100)
            } else {
                format!("#{module} {id}")
            }
        }
    };
    Frame {
        module,
        label,
        body,
        legs,
        standing: st.limbs.iter().map(|l| l.contact).collect(),
    }
}

/// Runs `plan` on `sim`, keeping the robot every `every` modules (and the first and last).
pub fn side_view_of(sim: &Simulator, plan: &[ModuleId], every: usize) -> SideView {
    let every = every.max(1);
    let mut frames = vec![frame_of(sim, 0, None, sim.start())];
    let mut last: Option<(usize, State)> = None;
    let outcome = sim.run(plan, |i, st| {
        if (i + 1) % every == 0 {
            frames.push(frame_of(sim, i + 1, plan.get(i).copied(), st));
        }
        last = Some((i + 1, st.clone()));
    });
    if let Some((i, st)) = last
        && frames.last().is_none_or(|f| f.module != i)
    {
        frames.push(frame_of(sim, i, plan.get(i - 1).copied(), &st));
    }
    let end = &outcome.state;
    let stop = outcome.evaluation.stop.as_ref().map(|s| {
        (
            end.body_pos.x,
            end.body_pos.z,
            format!(
                "module #{} ({}): {}",
                s.module_index + 1,
                s.module,
                s.constraint
            ),
        )
    });
    let mut terrain = Vec::new();
    let t = sim.terrain();
    match t.profile() {
        Some(p) if !t.has_solids() => {
            for s in p.segments() {
                let x0 = s.x0.max(-0.5);
                let x1 = s.x1.min(sim.config().goal_x + 0.5);
                if x1 > x0 {
                    terrain.push((x0, s.z));
                    terrain.push((x1, s.z));
                }
            }
        }
        _ => {
            // A section through the start's centre line, every 5 mm.
            let y = sim.start().body_pos.y;
            let (x0, x1) = (sim.start().body_pos.x - 0.5, sim.config().goal_x + 0.5);
            let n = ((x1 - x0) / 0.005).ceil().clamp(1.0, 20_000.0) as usize;
            for k in 0..=n {
                let x = x0 + (x1 - x0) * k as f64 / n as f64;
                if let Some(z) = t.surface_at(x, y) {
                    terrain.push((x, z));
                }
            }
        }
    }
    SideView {
        terrain,
        frames,
        goal_x: sim.config().goal_x,
        stop,
        radius: sim.robot().limb_model.radius,
    }
}

/// Draws a frame sheet: small multiples of `view`'s frames (a grid, each panel zoomed on the
/// robot, labelled with its module and the limb that moved), as `stem.svg` and `stem.png`.
pub fn frame_sheet(
    stem: &Path,
    title: &str,
    view: &SideView,
) -> Result<Vec<PathBuf>, PictureError> {
    both(
        stem,
        &|backend| on_backend!(backend, root => draw_frame_sheet(&root, title, view)),
    )
}

fn draw_frame_sheet<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    view: &SideView,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(e)?;
    let n = view.frames.len().max(1);
    let cols = (n as f64 * 1.6).sqrt().ceil().max(1.0) as usize;
    let rows = n.div_ceil(cols);
    let panels = root.split_evenly((rows, cols));
    for (f, panel) in view.frames.iter().zip(panels.iter()) {
        let (mut x0, mut x1, mut z0, mut z1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in f.body.iter().chain(f.legs.iter().flatten()) {
            x0 = x0.min(p.0);
            x1 = x1.max(p.0);
            z0 = z0.min(p.1);
            z1 = z1.max(p.1);
        }
        let (w, h) = panel.dim_in_pixel();
        let aspect = f64::from(w.max(1)) / f64::from(h.max(1));
        let pad = 0.02;
        let span_x = (x1 - x0 + 2.0 * pad).max((z1 - z0 + 2.0 * pad) * aspect);
        let span_z = span_x / aspect;
        let (cx, cz) = (0.5 * (x0 + x1), 0.5 * (z0 + z1));
        let mut chart = ChartBuilder::on(panel)
            .caption(&f.label, ("sans-serif", 13))
            .margin(4)
            .build_cartesian_2d(
                (cx - span_x / 2.0)..(cx + span_x / 2.0),
                (cz - span_z / 2.0)..(cz + span_z / 2.0),
            )
            .map_err(e)?;
        let floor = cz - span_z;
        let ground = ground_polygon(&view.terrain, floor);
        chart
            .draw_series(std::iter::once(Polygon::new(
                ground,
                RGBColor(190, 160, 120).filled(),
            )))
            .map_err(e)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                f.body.clone(),
                BLUE.stroke_width(2),
            )))
            .map_err(e)?;
        for (leg, &standing) in f.legs.iter().zip(&f.standing) {
            let c = if standing { BLACK } else { RED };
            chart
                .draw_series(std::iter::once(PathElement::new(
                    leg.to_vec(),
                    c.stroke_width(2),
                )))
                .map_err(e)?;
            let px = f64::from(w.max(1)) / span_x;
            let radius = ((view.radius * px).round() as i32).max(2);
            chart
                .draw_series(std::iter::once(Circle::new(
                    leg[2],
                    radius,
                    c.stroke_width(1),
                )))
                .map_err(e)?;
        }
    }
    Ok(())
}

/// The terrain's profile closed down to `floor`, as a polygon to fill.
fn ground_polygon(profile: &[(f64, f64)], floor: f64) -> Vec<(f64, f64)> {
    let mut ground = profile.to_vec();
    if let (Some(first), Some(last)) = (ground.first().copied(), ground.last().copied()) {
        ground.push((last.0, floor));
        ground.push((first.0, floor));
    }
    ground
}

/// Draws a [`SideView`] as `stem.svg` and `stem.png`.
pub fn side_view(stem: &Path, title: &str, view: &SideView) -> Result<Vec<PathBuf>, PictureError> {
    both(
        stem,
        &|backend| on_backend!(backend, root => draw_side_view(&root, title, view)),
    )
}

fn draw_side_view<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    view: &SideView,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let xs = view
        .terrain
        .iter()
        .map(|p| p.0)
        .chain(view.frames.iter().flat_map(|f| f.body.iter().map(|p| p.0)));
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in xs {
        x0 = x0.min(x);
        x1 = x1.max(x);
    }
    x1 = x1.max(view.goal_x);
    let zs = view
        .terrain
        .iter()
        .map(|p| p.1)
        .chain(view.frames.iter().flat_map(|f| f.body.iter().map(|p| p.1)));
    let (mut z0, mut z1) = (0.0f64, 0.0f64);
    for z in zs {
        z0 = z0.min(z);
        z1 = z1.max(z);
    }
    // Equal scales in x and z, so the robot keeps its shape.
    let span = (x1 - x0 + 0.1).max((z1 - z0 + 0.1) * f64::from(SIZE.0) / f64::from(SIZE.1));
    let zspan = span * f64::from(SIZE.1) / f64::from(SIZE.0);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(20)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (x0 - 0.05)..(x0 - 0.05 + span),
            (z0 - 0.05)..(z0 - 0.05 + zspan),
        )
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("z (m)")
        .disable_mesh()
        .draw()
        .map_err(e)?;
    let ground = ground_polygon(&view.terrain, z0 - 0.05);
    chart
        .draw_series(std::iter::once(Polygon::new(
            ground,
            RGBColor(190, 160, 120).filled(),
        )))
        .map_err(e)?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(view.goal_x, z0 - 0.05), (view.goal_x, z1 + 0.1)],
            GREEN.stroke_width(2),
        )))
        .map_err(e)?;
    let n = view.frames.len().max(1);
    for (k, f) in view.frames.iter().enumerate() {
        // Early frames pale, late ones dark.
        let shade = 0.25 + 0.75 * (k as f64 + 1.0) / n as f64;
        let c = BLUE.mix(shade);
        chart
            .draw_series(std::iter::once(PathElement::new(
                f.body.clone(),
                c.stroke_width(2),
            )))
            .map_err(e)?;
        for leg in &f.legs {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    leg.to_vec(),
                    c.stroke_width(1),
                )))
                .map_err(e)?;
        }
        if let Some(&(x, z)) = f.body.first() {
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("{}", f.module),
                    (x, z - 0.02),
                    ("sans-serif", 12).into_font().color(&BLACK),
                )))
                .map_err(e)?;
        }
    }
    if let Some((x, z, why)) = &view.stop {
        chart
            .draw_series(std::iter::once(Cross::new(
                (*x, *z),
                10,
                RED.stroke_width(3),
            )))
            .map_err(e)?;
        chart
            .draw_series(std::iter::once(Text::new(
                format!("stopped: {why}"),
                (*x, *z + 0.06),
                ("sans-serif", 16).into_font().color(&RED),
            )))
            .map_err(e)?;
    }
    Ok(())
}

/// What a top view draws: the terrain's heights, its boxes, the body's path, every foothold and
/// the goal.
#[derive(Clone, Debug)]
pub struct TopView {
    /// Map cells (x0, y0, x1, y1, height) and boxes' outlines in x-y with their top heights.
    pub cells: Vec<(f64, f64, f64, f64, f64)>,
    pub boxes: Vec<(Vec<(f64, f64)>, f64)>,
    /// The profile's changes of level (x), drawn across.
    pub edges: Vec<f64>,
    pub body_path: Vec<(f64, f64)>,
    pub footholds: Vec<(f64, f64)>,
    /// A goal region (x, y, radius), or the goal line's x.
    pub goal_disk: Option<(f64, f64, f64)>,
    pub goal_x: f64,
    /// The heights' range, for the shading.
    pub heights: (f64, f64),
}

/// The top view of `plan` run on `sim`: the body's centre and the standing feet after every
/// module.
pub fn top_view_of(sim: &Simulator, plan: &[ModuleId]) -> TopView {
    let mut body_path = vec![(sim.start().body_pos.x, sim.start().body_pos.y)];
    let mut footholds: Vec<(f64, f64)> = sim
        .start()
        .limbs
        .iter()
        .filter(|l| l.contact)
        .map(|l| (l.foothold.x, l.foothold.y))
        .collect();
    sim.run(plan, |_, st| {
        body_path.push((st.body_pos.x, st.body_pos.y));
        for l in st.limbs.iter().filter(|l| l.contact) {
            let p = (l.foothold.x, l.foothold.y);
            if !footholds.contains(&p) {
                footholds.push(p);
            }
        }
    });
    let t = sim.terrain();
    let mut cells = Vec::new();
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    if let Some(g) = t.grid() {
        let s = &g.spec;
        for j in 0..s.rows {
            for i in 0..s.cols {
                let h = s.at(i, j);
                if h.is_nan() {
                    continue;
                }
                let x = s.origin[0] + i as f64 * s.cell;
                let y = s.origin[1] + j as f64 * s.cell;
                cells.push((x, y, x + s.cell, y + s.cell, h));
                lo = lo.min(h);
                hi = hi.max(h);
            }
        }
    }
    let boxes = t
        .blocks()
        .iter()
        .map(|b| {
            let mut c: Vec<selfplan_sim::geometry::V2> = b
                .obb
                .corners()
                .iter()
                .map(|p| selfplan_sim::geometry::V2::new(p.x, p.y))
                .collect();
            let hull = selfplan_sim::geometry::convex_hull(&mut c);
            hi = hi.max(b.bounds.hi.z);
            (hull.iter().map(|p| (p.x, p.y)).collect(), b.bounds.hi.z)
        })
        .collect();
    let edges = t
        .profile()
        .map(|p| p.segments().iter().skip(1).map(|s| s.x0).collect())
        .unwrap_or_default();
    if let Some(p) = t.profile() {
        for s in p.segments() {
            lo = lo.min(s.z);
            hi = hi.max(s.z);
        }
    }
    TopView {
        cells,
        boxes,
        edges,
        body_path,
        footholds,
        goal_disk: sim.config().goal_disk.map(|g| (g.x, g.y, g.radius)),
        goal_x: sim.config().goal_x,
        heights: (lo, hi),
    }
}

/// Draws a top view as `stem.svg` and `stem.png`.
pub fn top_view(stem: &Path, title: &str, view: &TopView) -> Result<Vec<PathBuf>, PictureError> {
    both(
        stem,
        &|backend| on_backend!(backend, root => draw_top_view(&root, title, view)),
    )
}

fn draw_top_view<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    view: &TopView,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let pts = view.body_path.iter().chain(&view.footholds);
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in pts.chain(view.boxes.iter().flat_map(|b| b.0.iter())) {
        x0 = x0.min(p.0);
        x1 = x1.max(p.0);
        y0 = y0.min(p.1);
        y1 = y1.max(p.1);
    }
    if let Some((gx, gy, r)) = view.goal_disk {
        x0 = x0.min(gx - r);
        x1 = x1.max(gx + r);
        y0 = y0.min(gy - r);
        y1 = y1.max(gy + r);
    } else {
        x1 = x1.max(view.goal_x);
    }
    let (x0, x1, y0, y1) = (x0 - 0.1, x1 + 0.1, y0 - 0.1, y1 + 0.1);
    // Equal scales in x and y.
    let aspect = f64::from(SIZE.0) / f64::from(SIZE.1);
    let span = (x1 - x0).max((y1 - y0) * aspect);
    let yspan = span / aspect;
    let ym = (y0 + y1) / 2.0;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(20)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..(x0 + span), (ym - yspan / 2.0)..(ym + yspan / 2.0))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .disable_mesh()
        .draw()
        .map_err(e)?;
    let (lo, hi) = view.heights;
    let shade = |h: f64| {
        let t = if hi > lo { (h - lo) / (hi - lo) } else { 0.5 };
        let v = |a: f64, b: f64| (a + (b - a) * t) as u8;
        RGBColor(v(120.0, 235.0), v(95.0, 215.0), v(70.0, 180.0))
    };
    chart
        .draw_series(
            view.cells
                .iter()
                .map(|&(a, b, c, d, h)| Rectangle::new([(a, b), (c, d)], shade(h).filled())),
        )
        .map_err(e)?;
    chart
        .draw_series(
            view.boxes
                .iter()
                .map(|(outline, h)| Polygon::new(outline.clone(), shade(*h).mix(0.9).filled())),
        )
        .map_err(e)?;
    chart
        .draw_series(view.boxes.iter().map(|(outline, _)| {
            let mut o = outline.clone();
            o.extend(outline.first().copied());
            PathElement::new(o, BLACK.stroke_width(1))
        }))
        .map_err(e)?;
    let (ylo, yhi) = (ym - yspan / 2.0, ym + yspan / 2.0);
    chart
        .draw_series(view.edges.iter().map(|&x| {
            PathElement::new(
                vec![(x, ylo), (x, yhi)],
                RGBColor(110, 80, 50).stroke_width(2),
            )
        }))
        .map_err(e)?;
    match view.goal_disk {
        Some((gx, gy, r)) => {
            let ring: Vec<(f64, f64)> = (0..=72)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::TAU / 72.0;
                    (gx + r * a.cos(), gy + r * a.sin())
                })
                .collect();
            chart
                .draw_series(std::iter::once(PathElement::new(
                    ring,
                    GREEN.stroke_width(2),
                )))
                .map_err(e)?;
        }
        None => {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(view.goal_x, ylo), (view.goal_x, yhi)],
                    GREEN.stroke_width(2),
                )))
                .map_err(e)?;
        }
    }
    chart
        .draw_series(std::iter::once(PathElement::new(
            view.body_path.clone(),
            BLUE.stroke_width(2),
        )))
        .map_err(e)?
        .label("body's centre")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    chart
        .draw_series(
            view.footholds
                .iter()
                .map(|&p| Circle::new(p, 3, RED.filled())),
        )
        .map_err(e)?
        .label("footholds")
        .legend(|(x, y)| Circle::new((x + 10, y), 3, RED.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    Ok(())
}
