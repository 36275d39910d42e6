//! The trace of a plan: one record per checked phase of every executed module (`lift`, `swing`,
//! `place`, `end`), with the body's pose, every limb's contact point and the figures that show
//! why the pose is safe (or which limit it broke, on the last record). Pure: builds the records;
//! the binary writes them as JSON lines.

use selfplan_proto::{Evaluation, ModuleId};
use selfplan_sim::{LimbRole, Probe, Simulator, State};
use serde::Serialize;

/// The body's pose: position (metres) and roll, pitch, yaw (radians), REP 103.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BodyPose {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

/// One limb: its tip's contact point (the bottom of a leg's foot sphere, on the terrain's surface
/// when it stands; a manipulator's tip) and whether it stands.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FootPoint {
    pub limb: u8,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub contact: bool,
}

/// One limb's joint angles at the checked pose, radians, in the robot file's conventions (hip yaw
/// about body z from the limb's outward direction, hip pitch of the thigh above the body's
/// horizontal, knee flexion with 0 straight and the knee bending upwards).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct JointAngles {
    pub limb: u8,
    pub hip_yaw: f64,
    pub hip_pitch: f64,
    pub knee: f64,
}

/// A swing's path: the swinging limb and the points its tip travelled through in straight lines
/// from where the previous line had it (in `feet`'s convention: a leg's sphere bottom), the last
/// where this line has it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SwingPath {
    pub limb: u8,
    pub waypoints: Vec<[f64; 3]>,
}

/// Why the trace ends, on its last record.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum TraceStop {
    /// `"reached"` or `"end"` (the plan ran out first).
    Word(&'static str),
    /// The violated constraint and its account.
    Violated { constraint: String, detail: String },
}

/// One traced pose.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TraceLine {
    /// 1-based module number in the plan (0: the start pose, for an empty plan).
    pub index: usize,
    /// The primitive module this pose belongs to.
    pub module: u16,
    /// The macro gene it is a constituent of, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub within_macro: Option<u16>,
    pub phase: &'static str,
    pub body: BodyPose,
    pub feet: Vec<FootPoint>,
    pub joints: Vec<JointAngles>,
    pub com_margin_m: f64,
    pub min_contact_force_n: f64,
    pub max_torque_ratio: f64,
    pub body_clearance_m: f64,
    /// On a `swing` line: the swinging tip's path.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<SwingPath>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stop: Option<TraceStop>,
}

/// The trace of `plan` on `sim` as JSON lines (`verify --trace`) and its line count, checked to
/// be the run `e` evaluated (`None` when it is not: the traced run and the evaluation differ).
pub fn trace_text(sim: &Simulator, plan: &[ModuleId], e: &Evaluation) -> Option<(String, usize)> {
    let (lines, traced) = trace_plan(sim, plan);
    if !traced.same_bits(e) {
        return None;
    }
    let mut text = String::new();
    for l in &lines {
        // A line holds numbers and strings only (a NaN is written as null): this cannot fail.
        text.push_str(&serde_json::to_string(l).unwrap_or_default());
        text.push('\n');
    }
    Some((text, lines.len()))
}

/// Runs `plan` on `sim` and returns its trace and evaluation.
pub fn trace_plan(sim: &Simulator, plan: &[ModuleId]) -> (Vec<TraceLine>, Evaluation) {
    trace_plan_observed(sim, plan, &mut |_| {})
}

/// [`trace_plan`], showing `observe` the probe of every line as it is made (the start pose's
/// probe for the line of an empty plan), so a caller can keep more of each pose than a line says.
pub fn trace_plan_observed(
    sim: &Simulator,
    plan: &[ModuleId],
    observe: &mut dyn FnMut(&Probe),
) -> (Vec<TraceLine>, Evaluation) {
    let mut lines = Vec::new();
    let outcome = sim.run_traced(plan, &mut |i, p: &Probe| {
        let gene = plan.get(i).copied();
        lines.push(line_of(
            sim,
            i + 1,
            p.module,
            gene,
            p.phase.name(),
            p.state,
            p,
        ));
        observe(p);
    });
    let e = outcome.evaluation;
    if lines.is_empty() {
        let st = sim.start();
        let probe = Probe {
            phase: selfplan_sim::Phase::End,
            state: st,
            figures: st.figures,
            module: ModuleId(0),
            violated: false,
            path: None,
        };
        lines.push(line_of(sim, 0, ModuleId(0), None, "end", st, &probe));
        observe(&probe);
    }
    if let Some(last) = lines.last_mut() {
        last.stop = Some(match &e.stop {
            Some(s) => TraceStop::Violated {
                constraint: s.constraint.name().to_string(),
                detail: s.detail.clone(),
            },
            None if e.reached => TraceStop::Word("reached"),
            None => TraceStop::Word("end"),
        });
    }
    (lines, e)
}

fn line_of(
    sim: &Simulator,
    index: usize,
    module: ModuleId,
    gene: Option<ModuleId>,
    phase: &'static str,
    st: &State,
    p: &Probe,
) -> TraceLine {
    let (roll, pitch, yaw) = st.body_rot.euler_angles();
    let r = sim.robot().limb_model.radius;
    let feet = sim
        .robot()
        .limbs
        .iter()
        .zip(&st.limbs)
        .map(|(m, l)| {
            let drop = if m.role == LimbRole::Leg { r } else { 0.0 };
            FootPoint {
                limb: m.id,
                x: l.tip.x,
                y: l.tip.y,
                z: l.tip.z - drop,
                contact: l.contact,
            }
        })
        .collect();
    let joints = sim
        .robot()
        .limbs
        .iter()
        .zip(&st.limbs)
        .map(|(m, l)| {
            let [hip_yaw, hip_pitch, knee] = l.pose.q;
            JointAngles {
                limb: m.id,
                hip_yaw,
                hip_pitch,
                knee,
            }
        })
        .collect();
    TraceLine {
        index,
        module: module.get(),
        within_macro: gene.filter(|g| *g != module).map(|g| g.get()),
        phase,
        body: BodyPose {
            x: st.body_pos.x,
            y: st.body_pos.y,
            z: st.body_pos.z,
            roll,
            pitch,
            yaw,
        },
        feet,
        joints,
        com_margin_m: p.figures.com_margin_m,
        min_contact_force_n: p.figures.min_contact_force_n,
        max_torque_ratio: p.figures.max_torque_ratio,
        body_clearance_m: p.figures.body_clearance_m,
        path: p.path.map(|(i, w)| {
            let m = &sim.robot().limbs[i];
            let drop = if m.role == LimbRole::Leg { r } else { 0.0 };
            SwingPath {
                limb: m.id,
                waypoints: w.iter().map(|v| [v.x, v.y, v.z - drop]).collect(),
            }
        }),
        stop: None,
    }
}
