//! What the viewer page draws, as data: the terrain (the profile's steps, the boxes, the
//! elevation map), the robot's dimensions, and every traced pose of a plan with what the
//! trace line says (exactly as `verify --trace` writes it) and what the page draws beside it
//! (each limb's hip, knee and tip, its contact force and joint torque ratios, the centre of mass,
//! the support polygon, the energy spent). Pure: built from a simulator and a plan.

use crate::formats::trace::{TraceLine, TraceStop, trace_plan_observed};
use selfplan_proto::{Inventory, ModuleId};
use selfplan_sim::robot::JOINT_NAMES;
use selfplan_sim::support::support_hull;
use selfplan_sim::{LimbRole, Probe, Simulator};
use serde::Serialize;

/// How far the drawn ground reaches beyond the robot's path and the goal, metres.
const MARGIN: f64 = 0.5;
/// How deep the drawn steps go below the lowest one, metres.
const DEPTH: f64 = 0.05;

/// A whole page's data.
#[derive(Clone, Debug, Serialize)]
pub struct Scene {
    /// The page's heading: the scenario's name and where the plan came from.
    pub title: String,
    pub scenario: String,
    /// The plan's source: its file, or the service's job.
    pub source: String,
    /// The plan's figures as `verify` prints them.
    pub summary: String,
    pub robot: RobotView,
    pub terrain: TerrainView,
    pub goal: GoalView,
    /// Joules a plan may spend.
    pub energy_budget: f64,
    /// The least centre-of-mass margin the simulator accepts, metres.
    pub stability_margin: f64,
    /// The plan in the form of the paper's Table 2: script # (1-based), action # (module id).
    pub plan: Vec<Gene>,
    /// Modules executed before the plan stopped or ran out.
    pub executed: u32,
    pub stop: StopView,
    /// One per trace line, in `verify --trace` order.
    pub poses: Vec<Pose>,
}

/// The robot's dimensions, metres; torque limits, newton metres.
#[derive(Clone, Debug, Serialize)]
pub struct RobotView {
    pub name: String,
    /// Length (x), width (y), height (z) of the body box.
    pub body: [f64; 3],
    /// The limbs' capsule radius (a leg's foot sphere).
    pub radius: f64,
    pub limbs: Vec<LimbView>,
    pub joint_names: [&'static str; 3],
    pub torque_limits: [f64; 3],
}

/// One limb: the paper's number and whether it is a leg or a manipulator.
#[derive(Clone, Debug, Serialize)]
pub struct LimbView {
    pub id: u8,
    pub role: &'static str,
}

/// The terrain as the page draws it: the profile's steps as slabs across `extent`'s y, the boxes,
/// the map; `extent` is the ground drawn (x0, x1, y0, y1).
#[derive(Clone, Debug, Serialize)]
pub struct TerrainView {
    /// Steps of the profile within the extent: x0, x1, height.
    pub steps: Vec<[f64; 3]>,
    /// The bottom of the drawn steps.
    pub floor: f64,
    pub boxes: Vec<BoxView>,
    pub map: Option<MapView>,
    pub extent: [f64; 4],
}

/// A box: centre, size and orientation (quaternion w, x, y, z).
#[derive(Clone, Debug, Serialize)]
pub struct BoxView {
    pub center: [f64; 3],
    pub size: [f64; 3],
    pub quat: [f64; 4],
}

/// An elevation map: sample (col, row) at x = origin.0 + (col + 0.5) cell, y = origin.1 +
/// (row + 0.5) cell, `heights[row * cols + col]`, `None` where it has no data; two triangles per
/// cell of four samples with data, the diagonal from lower left to upper right (as the simulator
/// has it).
#[derive(Clone, Debug, Serialize)]
pub struct MapView {
    pub origin: [f64; 2],
    pub cell: f64,
    pub cols: usize,
    pub rows: usize,
    pub heights: Vec<Option<f64>>,
}

/// The goal: a line at `x` across the terrain, or a disk on it (x, y, radius, the terrain's
/// height at its centre).
#[derive(Clone, Debug, Serialize)]
pub struct GoalView {
    pub x: f64,
    pub disk: Option<[f64; 4]>,
}

/// One gene of the plan.
#[derive(Clone, Debug, Serialize)]
pub struct Gene {
    pub script: usize,
    pub action: u16,
    pub name: String,
    pub executed: bool,
}

/// Why the plan's trace ends: `reached`, `end` (the plan ran out) or `violated`, with the
/// constraint, its account and the 1-based module it stopped at.
#[derive(Clone, Debug, Serialize)]
pub struct StopView {
    pub kind: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub constraint: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub module: Option<usize>,
}

/// One traced pose.
#[derive(Clone, Debug, Serialize)]
pub struct Pose {
    /// The trace line, as `verify --trace` writes it.
    pub line: TraceLine,
    /// The primitive module's name (`start` before any).
    pub name: String,
    /// The body's orientation, quaternion w, x, y, z.
    pub quat: [f64; 4],
    pub limbs: Vec<LimbDraw>,
    /// The whole robot's centre of mass.
    pub com: [f64; 3],
    /// The standing feet's contact points on the convex hull of their x-y projection, counter-
    /// clockwise (fewer than three: no polygon).
    pub support: Vec<[f64; 3]>,
    /// Joules spent so far.
    pub energy: f64,
}

/// One limb at a pose: hip, knee and tip (a leg's foot sphere centre), world frame, metres; the
/// terrain's force on a standing foot (newtons, `None` in the air); each joint's |torque| over its
/// limit.
#[derive(Clone, Debug, Serialize)]
pub struct LimbDraw {
    pub hip: [f64; 3],
    pub knee: [f64; 3],
    pub tip: [f64; 3],
    pub force: Option<[f64; 3]>,
    pub ratio: [f64; 3],
}

/// Rounds drawn coordinates to a micrometre (or a millinewton): finer than the page can show,
/// and the page a third the size.
fn round(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

fn point(v: &selfplan_sim::kinematics::V3) -> [f64; 3] {
    [round(v.x), round(v.y), round(v.z)]
}

/// The name of module `id` in `inv` (a macro: its constituents' count).
fn name_of(inv: &Inventory, id: ModuleId) -> String {
    if let Some(m) = inv.get_macro(id) {
        return format!("{} (macro of {} modules)", m.name, m.modules.len());
    }
    inv.get(id)
        .map_or_else(|| format!("module {}", id.get()), |m| m.description.clone())
}

/// What the page draws of a pose beside its trace line (a [`Pose`]'s other fields).
struct Drawn {
    limbs: Vec<LimbDraw>,
    com: [f64; 3],
    support: Vec<[f64; 3]>,
    energy: f64,
    quat: [f64; 4],
}

/// What the page draws of `probe`'s pose beside its trace line.
fn pose_of(sim: &Simulator, probe: &Probe) -> Drawn {
    let st = probe.state;
    let model = &sim.robot().limb_model;
    let limits = [
        model.hip_yaw.torque,
        model.hip_pitch.torque,
        model.knee.torque,
    ];
    let limbs = st
        .limbs
        .iter()
        .map(|l| LimbDraw {
            hip: point(&l.pose.hip),
            knee: point(&l.pose.knee),
            tip: point(&l.tip),
            force: l.contact.then(|| point(&l.force)),
            ratio: [0, 1, 2].map(|j| (l.tau[j].abs() / limits[j] * 1e4).round() / 1e4),
        })
        .collect();
    // The simulator's own support polygon (the one its stability check measures), its corners
    // given back their heights.
    let footholds: Vec<_> = st
        .limbs
        .iter()
        .filter(|l| l.contact)
        .map(|l| l.foothold)
        .collect();
    let support = support_hull(&footholds).map_or_else(Vec::new, |hull| {
        hull.iter()
            .filter_map(|p| footholds.iter().find(|f| f.x == p.x && f.y == p.y))
            .map(point)
            .collect()
    });
    let q = st.body_rot.quaternion();
    let quat = [q.w, q.i, q.j, q.k].map(|c| (c * 1e9).round() / 1e9);
    Drawn {
        limbs,
        com: point(&st.com),
        support,
        energy: st.energy,
        quat,
    }
}

/// The ground the page draws: the robot's path (bodies and feet) and the goal, with a margin.
fn extent_of(sim: &Simulator, poses: &[Pose]) -> [f64; 4] {
    let cfg = sim.config();
    let mut e = [
        cfg.goal_x,
        cfg.goal_x,
        sim.start().body_pos.y,
        sim.start().body_pos.y,
    ];
    let mut grow = |x: f64, y: f64| {
        e[0] = e[0].min(x);
        e[1] = e[1].max(x);
        e[2] = e[2].min(y);
        e[3] = e[3].max(y);
    };
    if let Some(d) = cfg.goal_disk {
        grow(d.x - d.radius, d.y - d.radius);
        grow(d.x + d.radius, d.y + d.radius);
    }
    for p in poses {
        grow(p.line.body.x, p.line.body.y);
        for l in &p.limbs {
            grow(l.tip[0], l.tip[1]);
        }
    }
    [e[0] - MARGIN, e[1] + MARGIN, e[2] - MARGIN, e[3] + MARGIN]
}

fn terrain_of(sim: &Simulator, extent: [f64; 4]) -> TerrainView {
    let t = sim.terrain();
    let mut steps = Vec::new();
    let mut lowest = f64::INFINITY;
    if let Some(p) = t.profile() {
        for s in p.segments() {
            let (x0, x1) = (s.x0.max(extent[0]), s.x1.min(extent[1]));
            if x1 > x0 {
                steps.push([x0, x1, s.z]);
                lowest = lowest.min(s.z);
            }
        }
    }
    let boxes = t
        .blocks()
        .iter()
        .map(|b| {
            let q = b.rotation.quaternion();
            BoxView {
                center: [b.obb.centre.x, b.obb.centre.y, b.obb.centre.z],
                size: [2.0 * b.obb.half.x, 2.0 * b.obb.half.y, 2.0 * b.obb.half.z],
                quat: [q.w, q.i, q.j, q.k],
            }
        })
        .collect();
    let map = t.grid().map(|g| {
        let s = &g.spec;
        MapView {
            origin: s.origin,
            cell: s.cell,
            cols: s.cols,
            rows: s.rows,
            heights: s
                .heights
                .iter()
                .map(|h| (!h.is_nan()).then_some(*h))
                .collect(),
        }
    });
    TerrainView {
        steps,
        floor: if lowest.is_finite() {
            lowest - DEPTH
        } else {
            -DEPTH
        },
        boxes,
        map,
        extent,
    }
}

/// The page's data for `plan` run on `sim`, its modules named from `inv`.
pub fn scene_of(
    sim: &Simulator,
    inv: &Inventory,
    plan: &[ModuleId],
    scenario: &str,
    source: &str,
) -> Scene {
    let mut drawn = Vec::new();
    let (lines, e) = trace_plan_observed(sim, plan, &mut |p| drawn.push(pose_of(sim, p)));
    let poses: Vec<Pose> = lines
        .into_iter()
        .zip(drawn)
        .map(|(line, d)| Pose {
            name: if line.index == 0 {
                "start".into()
            } else {
                name_of(inv, ModuleId(line.module))
            },
            line,
            quat: d.quat,
            limbs: d.limbs,
            com: d.com,
            support: d.support,
            energy: d.energy,
        })
        .collect();
    let extent = extent_of(sim, &poses);
    let robot = sim.robot();
    let lm = &robot.limb_model;
    let cfg = sim.config();
    let stop = match poses.last().and_then(|p| p.line.stop.as_ref()) {
        Some(TraceStop::Violated { constraint, detail }) => StopView {
            kind: "violated",
            constraint: Some(constraint.clone()),
            detail: Some(detail.clone()),
            module: e.stop.as_ref().map(|s| s.module_index as usize + 1),
        },
        Some(TraceStop::Word(w)) if *w == "reached" => StopView {
            kind: "reached",
            constraint: None,
            detail: None,
            module: None,
        },
        _ => StopView {
            kind: "end",
            constraint: None,
            detail: None,
            module: None,
        },
    };
    Scene {
        title: format!("{scenario}: {source}"),
        scenario: scenario.to_string(),
        source: source.to_string(),
        summary: crate::view::figures_text(&e),
        robot: RobotView {
            name: robot.name.clone(),
            body: [robot.body.length, robot.body.width, robot.body.height],
            radius: lm.radius,
            limbs: robot
                .limbs
                .iter()
                .map(|m| LimbView {
                    id: m.id,
                    role: match m.role {
                        LimbRole::Leg => "leg",
                        LimbRole::Manipulator => "manipulator",
                    },
                })
                .collect(),
            joint_names: JOINT_NAMES,
            torque_limits: [lm.hip_yaw.torque, lm.hip_pitch.torque, lm.knee.torque],
        },
        terrain: terrain_of(sim, extent),
        goal: GoalView {
            x: cfg.goal_x,
            disk: cfg.goal_disk.map(|d| {
                let z = sim.terrain().surface_at(d.x, d.y).unwrap_or(0.0);
                [d.x, d.y, d.radius, z]
            }),
        },
        energy_budget: cfg.energy.budget,
        stability_margin: cfg.stability_margin,
        plan: plan
            .iter()
            .enumerate()
            .map(|(i, id)| Gene {
                script: i + 1,
                action: id.get(),
                name: name_of(inv, *id),
                executed: i < e.executed as usize,
            })
            .collect(),
        executed: e.executed,
        stop,
        poses,
    }
}
