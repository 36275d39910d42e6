//! The robot and its terrain as a MuJoCo model (MJCF, `selfplan export mjcf`): generated from
//! the robot and scenario files, never hand-written. Pure: builds the XML text.
//!
//! The model's joint angles are the trace's: each limb's hip body is turned about z to the limb's
//! outward direction, so `hip_yaw` (axis z), `hip_pitch` (axis -y: the thigh rises from the
//! horizontal) and `knee` (axis +y: the shank bends down from the thigh) are the robot file's
//! conventions, and the key frame `start` is the simulator's start pose. Masses are the robot
//! file's, placed as the simulator places them (body at its centre, each segment at its middle,
//! the feet massless). The shank's capsule stops one radius short of the tip, where the foot
//! sphere (the same radius) takes over, so a contact of the shank geom is the shank's own, not
//! its foot's. Robot geoms collide with the terrain only (the simulator checks limb
//! interference itself).
//!
//! A leg's foot follows the robot file's `ankle`. `ball` (the default): the sphere is a body of
//! its own on a passive ball joint at its centre ([`FOOT_MASS`], taken from the shank's mass so
//! the limb's mass is the file's), and its contact resists rolling and spinning (MuJoCo's
//! `condim` 6, [`FOOT_GRIP`]): the sphere grips the ground and the shank pivots about its centre,
//! the simulator's model of a standing foot. `rigid`: the sphere is a geom of the shank, and
//! rolls as the shank turns. The key frame gives each ball joint the identity.

use crate::formats::physics::{SettingError, check_ranges};
use crate::formats::scenario::Scenario;
use selfplan_sim::{Ankle, LimbRole, Simulator};
use std::fmt::Write;

/// The position servos and the integration step of the exported model; the first two are the
/// commands' flags, the defaults written once, in the clap attributes.
#[derive(clap::Args, Clone, Copy, Debug, PartialEq)]
pub struct MjcfServos {
    /// Servo stiffness, newton metres per radian.
    #[arg(long, default_value_t = 1000.0)]
    pub kp: f64,
    /// Servo damping, newton metre seconds per radian.
    #[arg(long, default_value_t = 2.0)]
    pub kv: f64,
    /// Joint armature (reflected rotor inertia), kilogram square metres.
    #[arg(skip = 0.002)]
    pub armature: f64,
    /// Integration step, seconds.
    #[arg(skip = 0.0005)]
    pub timestep: f64,
}

impl Default for MjcfServos {
    /// The command line's defaults: an empty command line parsed.
    fn default() -> Self {
        #[derive(clap::Parser)]
        struct Empty {
            #[command(flatten)]
            servos: MjcfServos,
        }
        <Empty as clap::Parser>::parse_from(["selfplan"]).servos
    }
}

impl MjcfServos {
    /// Every setting within its range (the flags' names in the error).
    pub fn check(&self) -> Result<(), SettingError> {
        check_ranges(&[
            ("--kp", self.kp, 1e-3, 1e6),
            ("--kv", self.kv, 0.0, 1e4),
            ("armature", self.armature, 0.0, 1.0),
            ("timestep", self.timestep, 1e-5, 0.01),
        ])
    }
}

/// The mass of a foot sphere on a ball ankle, kilograms: MuJoCo moves no body without mass; so
/// small that the limb's centre of mass moves 0.04 mm on the paper's robot.
pub const FOOT_MASS: f64 = 1e-4;
/// The rolling and torsional friction of a foot on a ball ankle, metres (MuJoCo's units: the
/// torque a contact resists per newton of normal force); any value well above the torque the
/// frictionless ball joint passes (none but its armature's) holds the sphere.
pub const FOOT_GRIP: f64 = 0.02;
/// The armature of a ball ankle, kilogram square metres: a little, for the integrator.
const FOOT_ARMATURE: f64 = 1e-5;

/// How far the terrain's boxes reach behind the start and past the last change of level or the
/// goal, metres, and their half width in y.
const TERRAIN_MARGIN: f64 = 2.0;
const TERRAIN_HALF_WIDTH: f64 = 2.0;
/// How far the terrain's boxes reach below its lowest level, metres.
const TERRAIN_DEPTH: f64 = 0.2;

/// The MJCF text of scenario `sc` with simulator `sim` (built from `sc`).
pub fn mjcf_model(sc: &Scenario, sim: &Simulator, servos: &MjcfServos) -> String {
    let robot = sim.robot();
    let cfg = sim.config();
    let lm = &robot.limb_model;
    let start = sim.start();
    let mu = cfg.friction;
    let mut x = String::new();
    let w = &mut x;
    let _ = writeln!(
        w,
        "<!-- selfplan export mjcf: scenario {} (SHA-256 {}), robot {}. Generated; do not edit. -->",
        xml_text(&sc.name),
        sc.sha256,
        xml_text(&robot.name)
    );
    let _ = writeln!(w, "<mujoco model=\"{}\">", xml_text(&sc.name));
    let _ = writeln!(w, "  <compiler angle=\"radian\" autolimits=\"true\"/>");
    let _ = writeln!(
        w,
        "  <option timestep=\"{}\" gravity=\"0 0 {}\" integrator=\"implicitfast\" cone=\"elliptic\"/>",
        f(servos.timestep),
        f(-cfg.gravity)
    );
    let _ = writeln!(w, "  <size memory=\"8M\"/>");
    let _ = writeln!(
        w,
        "  <visual><global offwidth=\"1280\" offheight=\"720\"/></visual>"
    );
    let _ = writeln!(w, "  <default>");
    let _ = writeln!(
        w,
        "    <geom contype=\"0\" conaffinity=\"0\" friction=\"{} 0.005 0.0001\"/>",
        f(mu)
    );
    let _ = writeln!(
        w,
        "    <joint armature=\"{}\" damping=\"0\"/>",
        f(servos.armature)
    );
    let _ = writeln!(
        w,
        "    <default class=\"terrain\"><geom contype=\"1\" conaffinity=\"1\" rgba=\"0.62 0.55 0.45 1\"/></default>"
    );
    let _ = writeln!(
        w,
        "    <default class=\"robot\"><geom contype=\"2\" conaffinity=\"1\" rgba=\"0.25 0.4 0.7 1\"/></default>"
    );
    let _ = writeln!(w, "  </default>");
    if let Some(g) = sim.terrain().grid() {
        hfield_asset(w, &g.spec);
    }
    let _ = writeln!(w, "  <worldbody>");
    let _ = writeln!(
        w,
        "    <light name=\"sun\" pos=\"0 -1 3\" dir=\"0 0.3 -1\" directional=\"true\"/>"
    );
    terrain_boxes(w, sim);
    // The body: a box on a free joint, its inertia the solid box's.
    let b = &robot.body;
    let (bx, by, bz) = (b.length, b.width, b.height);
    let inertia = [
        b.mass * (by * by + bz * bz) / 12.0,
        b.mass * (bx * bx + bz * bz) / 12.0,
        b.mass * (bx * bx + by * by) / 12.0,
    ];
    let q = start.body_rot.quaternion();
    let p = start.body_pos;
    let _ = writeln!(
        w,
        "    <body name=\"body\" pos=\"{} {} {}\" quat=\"{} {} {} {}\">",
        f(p.x),
        f(p.y),
        f(p.z),
        f(q.w),
        f(q.i),
        f(q.j),
        f(q.k)
    );
    let _ = writeln!(w, "      <freejoint name=\"root\"/>");
    let _ = writeln!(
        w,
        "      <inertial pos=\"0 0 0\" mass=\"{}\" diaginertia=\"{} {} {}\"/>",
        f(b.mass),
        f(inertia[0]),
        f(inertia[1]),
        f(inertia[2])
    );
    let _ = writeln!(
        w,
        "      <geom name=\"body\" class=\"robot\" type=\"box\" size=\"{} {} {}\" mass=\"0\"/>",
        f(bx / 2.0),
        f(by / 2.0),
        f(bz / 2.0)
    );
    let _ = writeln!(w, "      <site name=\"body\" pos=\"0 0 0\"/>");
    for m in &robot.limbs {
        let n = m.id;
        let [ox, oy] = m.outward_dir();
        let turn = oy.atan2(ox);
        let (s, c) = (turn / 2.0).sin_cos();
        let _ = writeln!(
            w,
            "      <body name=\"limb{n}_thigh\" pos=\"{} {} {}\" quat=\"{} 0 0 {}\">",
            f(m.mount[0]),
            f(m.mount[1]),
            f(m.mount[2]),
            f(c),
            f(s)
        );
        let joint = |w: &mut String, name: &str, axis: &str, j: &selfplan_sim::JointModel| {
            let _ = writeln!(
                w,
                "{}<joint name=\"limb{n}_{name}\" type=\"hinge\" axis=\"{axis}\" range=\"{} {}\"/>",
                if name == "knee" {
                    "          "
                } else {
                    "        "
                },
                f(j.min),
                f(j.max)
            );
        };
        joint(w, "hip_yaw", "0 0 1", &lm.hip_yaw);
        joint(w, "hip_pitch", "0 -1 0", &lm.hip_pitch);
        let _ = writeln!(
            w,
            "        <geom name=\"limb{n}_thigh\" class=\"robot\" type=\"capsule\" fromto=\"0 0 0 {} 0 0\" size=\"{}\" mass=\"{}\"/>",
            f(lm.thigh),
            f(lm.radius),
            f(lm.thigh_mass)
        );
        let _ = writeln!(
            w,
            "        <body name=\"limb{n}_shank\" pos=\"{} 0 0\">",
            f(lm.thigh)
        );
        joint(w, "knee", "0 1 0", &lm.knee);
        let _ = writeln!(
            w,
            "          <geom name=\"limb{n}_shank\" class=\"robot\" type=\"capsule\" fromto=\"0 0 0 {} 0 0\" size=\"{}\" mass=\"{}\"/>",
            f(lm.shank - lm.radius),
            f(lm.radius),
            0.0
        );
        let ball = ball_ankle(m, lm);
        // The shank's mass at its middle (the geoms above are massless), a solid cylinder's
        // inertia; a ball ankle's foot takes its small mass from it.
        let foot_mass = if ball { FOOT_MASS } else { 0.0 };
        let (l2, r, ms) = (lm.shank, lm.radius, lm.shank_mass - foot_mass);
        let _ = writeln!(
            w,
            "          <inertial pos=\"{} 0 0\" mass=\"{}\" diaginertia=\"{} {} {}\"/>",
            f(l2 / 2.0),
            f(ms),
            f(ms * r * r / 2.0),
            f(ms * (3.0 * r * r + l2 * l2) / 12.0),
            f(ms * (3.0 * r * r + l2 * l2) / 12.0)
        );
        let tip = if m.role == LimbRole::Leg {
            "foot"
        } else {
            "tip"
        };
        if ball {
            let _ = writeln!(
                w,
                "          <body name=\"limb{n}_foot\" pos=\"{} 0 0\">",
                f(lm.shank)
            );
            let _ = writeln!(
                w,
                "            <joint name=\"limb{n}_ankle\" type=\"ball\" armature=\"{}\" damping=\"0\"/>",
                f(FOOT_ARMATURE)
            );
            let _ = writeln!(
                w,
                "            <geom name=\"limb{n}_foot\" class=\"robot\" type=\"sphere\" size=\"{}\" mass=\"{}\" condim=\"6\" friction=\"{} {} {}\" rgba=\"0.15 0.15 0.15 1\"/>",
                f(lm.radius),
                f(FOOT_MASS),
                f(mu),
                f(FOOT_GRIP),
                f(FOOT_GRIP)
            );
            let _ = writeln!(w, "          </body>");
        } else {
            let _ = writeln!(
                w,
                "          <geom name=\"limb{n}_{tip}\" class=\"robot\" type=\"sphere\" pos=\"{} 0 0\" size=\"{}\" mass=\"0\" rgba=\"0.15 0.15 0.15 1\"/>",
                f(lm.shank),
                f(lm.radius)
            );
        }
        let _ = writeln!(
            w,
            "          <site name=\"limb{n}_tip\" pos=\"{} 0 0\"/>",
            f(lm.shank)
        );
        let _ = writeln!(w, "        </body>");
        let _ = writeln!(w, "      </body>");
    }
    let _ = writeln!(w, "    </body>");
    let _ = writeln!(w, "  </worldbody>");
    let _ = writeln!(w, "  <actuator>");
    for m in &robot.limbs {
        for (name, j) in ["hip_yaw", "hip_pitch", "knee"].iter().zip(lm.joints()) {
            let _ = writeln!(
                w,
                "    <position name=\"limb{0}_{name}\" joint=\"limb{0}_{name}\" kp=\"{1}\" kv=\"{2}\" forcelimited=\"true\" forcerange=\"{3} {4}\"/>",
                m.id,
                f(servos.kp),
                f(servos.kv),
                f(-j.torque),
                f(j.torque)
            );
        }
    }
    let _ = writeln!(w, "  </actuator>");
    // The start pose: the free joint (position, quaternion w x y z), then every limb's three
    // angles (and a ball ankle's identity quaternion); the servos' targets the same angles.
    let mut qpos = vec![p.x, p.y, p.z, q.w, q.i, q.j, q.k];
    let mut ctrl = Vec::new();
    for (l, m) in start.limbs.iter().zip(&robot.limbs) {
        qpos.extend(l.pose.q);
        if ball_ankle(m, lm) {
            qpos.extend([1.0, 0.0, 0.0, 0.0]);
        }
        ctrl.extend(l.pose.q);
    }
    let join = |v: &[f64]| v.iter().map(|&v| f(v)).collect::<Vec<_>>().join(" ");
    let _ = writeln!(w, "  <keyframe>");
    let _ = writeln!(
        w,
        "    <key name=\"start\" qpos=\"{}\" ctrl=\"{}\"/>",
        join(&qpos),
        join(&ctrl)
    );
    let _ = writeln!(w, "  </keyframe>");
    let _ = writeln!(w, "</mujoco>");
    x
}

/// Whether limb `m`'s foot is a body of its own on a ball ankle (a leg, the robot file's
/// `ankle = "ball"`).
fn ball_ankle(m: &selfplan_sim::LimbMount, lm: &selfplan_sim::LimbModel) -> bool {
    m.role == LimbRole::Leg && lm.ankle == Ankle::Ball
}

/// The elevation map as an `hfield` asset: MuJoCo's heightfield has the grid's samples at its
/// vertices (its `elevation` listed from the highest y down, as an image; checked against
/// `mj_ray` on `maps/dem.asc`) and two triangles per cell; its heights are given
/// normalised to [0, 1] over the map's range (a hole at the lowest).
fn hfield_asset(w: &mut String, g: &selfplan_sim::GridSpec) {
    let (lo, hi) = g.range();
    let span = (hi - lo).max(1e-6);
    let mut elevation = String::new();
    // MuJoCo reads `elevation` as an image: its first row at the highest y.
    for row in (0..g.rows).rev() {
        for col in 0..g.cols {
            if !elevation.is_empty() {
                elevation.push(' ');
            }
            let h = g.at(col, row);
            let v = if h.is_nan() { 0.0 } else { (h - lo) / span };
            let _ = write!(elevation, "{}", f(v));
        }
    }
    let _ = writeln!(w, "  <asset>");
    let _ = writeln!(
        w,
        "    <hfield name=\"map\" nrow=\"{}\" ncol=\"{}\" size=\"{} {} {} {}\" elevation=\"{elevation}\"/>",
        g.rows,
        g.cols,
        f((g.cols - 1) as f64 * g.cell / 2.0),
        f((g.rows - 1) as f64 * g.cell / 2.0),
        f(span),
        f(TERRAIN_DEPTH)
    );
    let _ = writeln!(w, "  </asset>");
}

/// The terrain: the profile as boxes, one per stretch of constant height, from behind the start
/// to past the last change of level and the goal; every box of the scenario; the map as the
/// heightfield of [`hfield_asset`].
fn terrain_boxes(w: &mut String, sim: &Simulator) {
    for (k, b) in sim.terrain().blocks().iter().enumerate() {
        let q = b.rotation;
        let _ = writeln!(
            w,
            "    <geom name=\"box{k}\" class=\"terrain\" type=\"box\" pos=\"{} {} {}\" quat=\"{} {} {} {}\" size=\"{} {} {}\"/>",
            f(b.obb.centre.x),
            f(b.obb.centre.y),
            f(b.obb.centre.z),
            f(q.w),
            f(q.i),
            f(q.j),
            f(q.k),
            f(b.obb.half.x),
            f(b.obb.half.y),
            f(b.obb.half.z)
        );
    }
    if let Some(g) = sim.terrain().grid() {
        let s = &g.spec;
        let (lo, _) = s.range();
        let _ = writeln!(
            w,
            "    <geom name=\"map\" class=\"terrain\" type=\"hfield\" hfield=\"map\" pos=\"{} {} {}\"/>",
            f(s.origin[0] + s.cols as f64 * s.cell / 2.0),
            f(s.origin[1] + s.rows as f64 * s.cell / 2.0),
            f(lo)
        );
    }
    let Some(profile) = sim.terrain().profile() else {
        return;
    };
    let segs = profile.segments();
    let lowest = segs.iter().map(|s| s.z).fold(f64::INFINITY, f64::min);
    let bottom = lowest.min(0.0) - TERRAIN_DEPTH;
    let last_edge = segs.iter().skip(1).map(|s| s.x0).fold(0.0, f64::max);
    let lo = sim.start().body_pos.x.min(0.0) - TERRAIN_MARGIN;
    let hi = last_edge.max(sim.config().goal_x) + TERRAIN_MARGIN;
    let mut k = 0;
    for s in segs {
        let (x0, x1) = (s.x0.max(lo), s.x1.min(hi));
        if x1 <= x0 {
            continue;
        }
        let _ = writeln!(
            w,
            "    <geom name=\"terrain{k}\" class=\"terrain\" type=\"box\" pos=\"{} 0 {}\" size=\"{} {} {}\"/>",
            f((x0 + x1) / 2.0),
            f((s.z + bottom) / 2.0),
            f((x1 - x0) / 2.0),
            f(TERRAIN_HALF_WIDTH),
            f((s.z - bottom) / 2.0)
        );
        k += 1;
    }
}

/// A number as MJCF reads it back exactly (Rust's shortest round-trip form).
fn f(v: f64) -> String {
    let v = if v == 0.0 { 0.0 } else { v };
    format!("{v}")
}

/// Text safe inside an XML attribute or comment.
fn xml_text(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace("--", "- -")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn model(name: &str) -> String {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .expect("root");
        let sc = Scenario::load(&root.join(format!("scenarios/{name}.toml"))).expect("scenario");
        let sim = crate::run::prepared::build_sim(&sc).expect("sim");
        mjcf_model(&sc, &sim, &MjcfServos::default())
    }

    #[test]
    fn boxes_and_the_map_are_in_the_model_the_map_north_first() {
        let x = model("block");
        assert_eq!(x.matches("name=\"box").count(), 1);
        let x = model("dem");
        assert!(x.contains("<hfield name=\"map\" nrow=\"100\" ncol=\"100\""));
        assert!(x.contains("type=\"hfield\" hfield=\"map\""));
        // The first elevation value is the north-west sample, normalised over the map's range.
        let root = Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .expect("root");
        let sc = Scenario::load(&root.join("scenarios/dem.toml")).expect("scenario");
        let g = sc.map.as_ref().expect("a map");
        let (lo, hi) = g.range();
        let first: f64 = x
            .split("elevation=\"")
            .nth(1)
            .and_then(|e| e.split(' ').next())
            .and_then(|v| v.parse().ok())
            .expect("elevation");
        assert!((first - (g.at(0, g.rows - 1) - lo) / (hi - lo)).abs() < 1e-12);
    }

    #[test]
    fn the_model_has_a_free_body_three_hinges_and_a_servo_per_joint_at_its_torque_limit() {
        let x = model("step-5in");
        assert_eq!(x.matches("<freejoint").count(), 1);
        assert_eq!(x.matches("type=\"hinge\"").count(), 18);
        assert_eq!(x.matches("<position ").count(), 18);
        assert_eq!(
            x.matches("forcerange=\"-4 4\"").count(),
            12,
            "hip pitch and knee"
        );
        assert_eq!(x.matches("forcerange=\"-3 3\"").count(), 6, "hip yaw");
        assert_eq!(
            x.matches("friction=\"0.5 ").count(),
            1 + 4,
            "the default and each foot's"
        );
        // The step: ground before it, the tread after (5 in = 0.127 m up).
        assert!(x.contains("class=\"terrain\""));
        let key = x
            .lines()
            .find(|l| l.contains("<key name=\"start\""))
            .expect("keyframe");
        let qpos: Vec<f64> = key
            .split("qpos=\"")
            .nth(1)
            .expect("qpos")
            .split('"')
            .next()
            .expect("qpos")
            .split(' ')
            .map(|v| v.parse().expect("number"))
            .collect();
        assert_eq!(
            qpos.len(),
            7 + 18 + 4 * 4,
            "a ball ankle's quaternion per leg"
        );
        assert_eq!(x.matches("type=\"ball\"").count(), 4);
        assert_eq!(x.matches("condim=\"6\"").count(), 4);
        assert!(
            (qpos[2] - 0.1524).abs() < 1e-12,
            "the start height: {}",
            qpos[2]
        );
    }

    #[test]
    fn a_rigid_ankle_puts_the_sphere_on_the_shank_and_the_limb_keeps_its_mass() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .expect("root");
        let dir = std::env::temp_dir().join(format!("selfplan-mjcf-rigid-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let robot = std::fs::read_to_string(root.join("robots/paper-robot.toml")).expect("robot");
        // The shipped robot leaves the ankle to its default (ball): add the key to its limb model.
        let knee = "knee = { min = 0.1, max = 2.8, torque = 4.0 }";
        assert!(robot.contains(knee) && !robot.contains("\nankle"));
        std::fs::write(
            dir.join("rigid.toml"),
            robot.replace(knee, &format!("{knee}\nankle = \"rigid\"")),
        )
        .expect("written");
        let sc = std::fs::read_to_string(root.join("scenarios/step-5in.toml")).expect("scenario");
        let sc = sc.replace("\"../robots/paper-robot.toml\"", "\"rigid.toml\"");
        std::fs::write(dir.join("step.toml"), sc).expect("written");
        let sc = Scenario::load(&dir.join("step.toml")).expect("scenario");
        let sim = crate::run::prepared::build_sim(&sc).expect("sim");
        let x = mjcf_model(&sc, &sim, &MjcfServos::default());
        assert_eq!(x.matches("type=\"ball\"").count(), 0);
        assert!(x.contains("<geom name=\"limb1_foot\" class=\"robot\" type=\"sphere\" pos="));
        // Every limb's shank carries the file's mass with a rigid foot, less the foot's with a
        // ball ankle.
        let shank_masses = |x: &str| -> Vec<f64> {
            x.lines()
                .filter(|l| l.contains("<inertial") && l.contains("diaginertia"))
                .skip(1)
                .map(|l| {
                    l.split("mass=\"")
                        .nth(1)
                        .expect("mass")
                        .split('"')
                        .next()
                        .expect("mass")
                        .parse()
                        .expect("number")
                })
                .collect()
        };
        assert!(shank_masses(&x).iter().all(|&m| m == 0.15));
        let ball = model("step-5in");
        let m = shank_masses(&ball);
        assert_eq!(m.len(), 6);
        assert!(m[..4].iter().all(|&v| (v + FOOT_MASS - 0.15).abs() < 1e-15));
        assert!(
            m[4..].iter().all(|&v| v == 0.15),
            "manipulators have no ankle"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn names_are_escaped_and_numbers_round_trip() {
        assert_eq!(xml_text("a<b>&\"--"), "a&lt;b&gt;&amp;&quot;- -");
        for v in [0.1143, -1.2, 1e-9, 0.0508, -0.0] {
            assert_eq!(f(v).parse::<f64>().expect("parses"), v);
        }
        assert_eq!(f(-0.0), "0");
    }
}
