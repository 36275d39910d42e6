//! The six constraints of the simulation, one function each, in the order every checked pose
//! runs them (power at the end of each module): kinematic limits, terrain interference, limb
//! interference, static stability, actuator saturation, power. The module semantics that
//! produce the poses are `apply` in the parent module; [`Simulator::check`] calls these.

use super::{Figures, POSITION_EPS, Scope, Simulator, State, Violation, violation};
use super::{INLINE_LIMBS, PerLimb};
use crate::geometry::{Hull, Obb, V2, convex_hull, segment_obb_within, segment_segment_distance};
use crate::kinematics::{V3, solve_limb};
use crate::robot::JOINT_NAMES;
use crate::support::{Foot, distribute, hull_margin, support_hull};
use selfplan_proto::Constraint;
use smallvec::SmallVec;

/// A limb's two segments as limb interference tests them: the thigh from
/// [`HIP_CLEARANCE_RADII`] radii past the hip (where it leaves the body), the shank; with their
/// bounding box, which most pairs of limbs are told apart by.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct LimbSegments {
    pub(super) segs: [(V3, V3); 2],
    lo: [f64; 3],
    hi: [f64; 3],
}

/// The segments limb interference tests of a limb in pose `p`, its thigh's segment starting
/// `start` of the thigh from the hip ([`Simulator::thigh_start`]: the knee is a thigh's length
/// from the hip, so the fraction needs no square root or division per pose).
pub(super) fn interference_segments(p: &crate::kinematics::LimbPose, start: f64) -> LimbSegments {
    let start = p.hip + (p.knee - p.hip) * start;
    let (mut lo, mut hi) = ([0.0; 3], [0.0; 3]);
    for k in 0..3 {
        // Plain comparisons: nalgebra's componentwise `inf`/`sup` cost several times more.
        lo[k] = start[k].min(p.knee[k]).min(p.tip[k]);
        hi[k] = start[k].max(p.knee[k]).max(p.tip[k]);
    }
    LimbSegments {
        segs: [(start, p.knee), (p.knee, p.tip)],
        lo,
        hi,
    }
}

/// Whether two limbs' segments are more than `gap` apart along some world axis (their bounding
/// boxes): then no two of their points are within `gap`.
pub(super) fn segments_apart(a: &LimbSegments, b: &LimbSegments, gap: f64) -> bool {
    (0..3).any(|k| a.lo[k] > b.hi[k] + gap || b.lo[k] > a.hi[k] + gap)
}

/// The body's outline in the x-z plane (the convex hull of its corners there), which the
/// profile's clearance is measured to.
pub(super) fn body_outline(body: &Obb) -> crate::geometry::Hull {
    let mut pts: [V2; 8] = body.corners().map(|c| V2::new(c.x, c.z));
    convex_hull(&mut pts)
}

/// Where a shank's stretch that keeps `limb_clearance` ends: `spare` short of its tip (the
/// knee when the shank is shorter).
pub(super) fn clearance_end(p: &crate::kinematics::LimbPose, spare: f64) -> V3 {
    let shank = p.tip - p.knee;
    let len = shank.norm();
    if len > spare {
        p.knee + shank * ((len - spare) / len)
    } else {
        p.knee
    }
}

/// Whether limb `k` moved in `scope` (its posture must be solved and checked again).
fn moved(scope: Scope, k: usize) -> bool {
    match scope {
        Scope::Support => false,
        Scope::Limb(i) => i == k,
        Scope::All => true,
    }
}

/// What the checks of a run reuse from pose to pose and module to module, each entry keyed by
/// the bits of what it was computed from (so a reuse is the same bits as computing it again):
/// the support polygon, which changes only when a foot lifts or lands, and each limb's load map
/// (how its joint torques depend on its contact force), which changes only when it moves.
#[derive(Debug, Default)]
pub(super) struct Memo {
    support: Option<(SmallVec<[V3; INLINE_LIMBS]>, Option<Hull>)>,
    loads: SmallVec<[Option<(LoadKey, LoadMap)>; INLINE_LIMBS]>,
}

/// What a load map is computed from: the limb's points and joint axes, and where it is loaded.
type LoadKey = [V3; 6];
/// A load map: torque `j` is `w[j] . F + g[j]`.
type LoadMap = ([V3; 3], [f64; 3]);

impl Memo {
    /// Limb `k`'s load map at `pose`, loaded at `at` (see [`LimbPose::load_map`]).
    fn load_map(
        &mut self,
        k: usize,
        pose: &crate::kinematics::LimbPose,
        at: &V3,
        model: &crate::robot::LimbModel,
        g: f64,
    ) -> &LoadMap {
        let key = [
            pose.hip,
            pose.knee,
            pose.tip,
            pose.yaw_axis,
            pose.pitch_axis,
            *at,
        ];
        let same = |a: &LoadKey| {
            a.iter()
                .zip(&key)
                .all(|(p, q)| (0..3).all(|i| p[i].to_bits() == q[i].to_bits()))
        };
        // The entry is read in place (a map returned by value is copied twice on its way to
        // the feet, and the second copy stalls on the first's stores).
        if k >= self.loads.len() {
            self.loads.resize(k + 1, None);
        }
        let slot = &mut self.loads[k];
        if !slot.as_ref().is_some_and(|(kept, _)| same(kept)) {
            *slot = None;
        }
        &slot
            .get_or_insert_with(|| (key, pose.load_map(model, at, g)))
            .1
    }

    /// The support polygon of these footholds (see [`support_hull`]).
    fn support_hull(&mut self, support: &[V3]) -> Option<&Hull> {
        let same = |a: &[V3], b: &[V3]| {
            a.len() == b.len()
                && a.iter()
                    .zip(b)
                    .all(|(p, q)| (0..3).all(|k| p[k].to_bits() == q[k].to_bits()))
        };
        if !self
            .support
            .as_ref()
            .is_some_and(|(key, _)| same(key, support))
        {
            self.support = Some((SmallVec::from_slice(support), support_hull(support)));
        }
        self.support.as_ref().and_then(|(_, hull)| hull.as_ref())
    }
}

impl Simulator {
    /// Kinematic limits: every moved limb reaches its tip within its joints' ranges (solving
    /// the limb's posture).
    pub(super) fn kinematic_limits(
        &self,
        next: &mut State,
        scope: Scope,
        body: &Obb,
    ) -> Result<(), Violation> {
        let model = &self.robot.limb_model;
        let rot = &body.rot;
        for (k, (m, l)) in self
            .robot
            .limbs
            .iter()
            .zip(next.limbs.iter_mut())
            .enumerate()
        {
            if !moved(scope, k) {
                continue;
            }
            l.pose = solve_limb(model, m, &next.body_pos, rot, &l.tip).map_err(|e| {
                violation(Constraint::KinematicLimit, format!("limb {}: {e}", m.id))
            })?;
        }
        Ok(())
    }

    /// The body's box as an oriented box (its rotation matrix is the one every check of the
    /// pose turns vectors with).
    pub(super) fn body_box(&self, next: &State) -> Obb {
        let b = &self.robot.body;
        Obb {
            centre: next.body_pos,
            rot: next.body_rot.to_rotation_matrix(),
            half: V3::new(b.length / 2.0, b.width / 2.0, b.height / 2.0),
        }
    }

    /// Terrain interference: the body `body_clearance` from the terrain (when it moved, see
    /// [`Simulator::body_interference`]), each moved limb's segments at least their radius less
    /// the contact tolerance from it.
    pub(super) fn terrain_interference(
        &self,
        next: &State,
        scope: Scope,
        body: &Obb,
        fig: &mut Figures,
    ) -> Result<(), Violation> {
        self.body_interference(scope, body, fig)?;
        self.limbs_terrain_interference(next, scope)
    }

    /// The body's part of terrain interference: its clearance measured (a figure) when it
    /// moved, at least `body_clearance`.
    pub(super) fn body_interference(
        &self,
        scope: Scope,
        body: &Obb,
        fig: &mut Figures,
    ) -> Result<(), Violation> {
        if scope == Scope::All {
            let hull = body_outline(body);
            // Boxes and maps are measured up to 2 mm past the clearance asked for (a body further
            // from them passes whatever its distance: cells out of that reach are not measured).
            let reach = self.cfg.body_clearance + 0.002;
            fig.body_clearance_m = self.terrain.body_clearance(body, &hull, reach);
            if fig.body_clearance_m < self.cfg.body_clearance {
                return Err(violation(
                    Constraint::TerrainInterference,
                    format!(
                        "the body is {:.4} m from the terrain, needs {:.4} m",
                        fig.body_clearance_m, self.cfg.body_clearance
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The limbs' part of terrain interference: each moved limb's segments at least their
    /// radius less the contact tolerance from the terrain, and `limb_clearance` but for the
    /// foot.
    fn limbs_terrain_interference(&self, next: &State, scope: Scope) -> Result<(), Violation> {
        let r = self.robot.limb_model.radius;
        let least = r - self.cfg.contact_tolerance - POSITION_EPS;
        let clearance = self.cfg.limb_clearance;
        let want = r + clearance - POSITION_EPS;
        for (k, (m, l)) in self.robot.limbs.iter().zip(&next.limbs).enumerate() {
            if !moved(scope, k) {
                continue;
            }
            let p = &l.pose;
            // A thigh clear by `limb_clearance` is clear by the contact tolerance's lesser
            // threshold: its first test decides both (the violations reported stay in order).
            let thigh_clear = clearance > 0.0
                && want >= least
                && !self.terrain.segment_within(&p.hip, &p.knee, want);
            let thigh = !thigh_clear;
            for (name, a, c, test) in [
                ("thigh", p.hip, p.knee, thigh),
                ("shank", p.knee, p.tip, true),
            ] {
                if test && self.terrain.segment_within(&a, &c, least) {
                    let d = self.terrain.segment_distance(&a, &c);
                    return Err(violation(
                        Constraint::TerrainInterference,
                        format!("limb {} {name} {:.4} m into the terrain", m.id, r - d),
                    ));
                }
            }
            if clearance > 0.0 {
                // The segments keep `limb_clearance` but for the shank's last `r +
                // limb_clearance` (the foot, which rests on the terrain, and what is next to it).
                let short = clearance_end(p, r + clearance);
                for (name, a, c, test) in [
                    ("thigh", p.hip, p.knee, thigh),
                    ("shank", p.knee, short, true),
                ] {
                    if test && self.terrain.segment_within(&a, &c, want) {
                        let d = self.terrain.segment_distance(&a, &c) - r;
                        return Err(violation(
                            Constraint::TerrainInterference,
                            format!(
                                "limb {} {name} {d:.4} m from the terrain, needs {clearance:.4} m",
                                m.id
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Limb interference: moved limbs against the body and against every other limb.
    pub(super) fn limb_interference(
        &self,
        next: &State,
        scope: Scope,
        body: &Obb,
    ) -> Result<(), Violation> {
        if scope == Scope::Support {
            return Ok(());
        }
        let r = self.robot.limb_model.radius;
        let segs = PerLimb::of(&next.limbs, |l| {
            interference_segments(&l.pose, self.thigh_start)
        });
        for (k, (m, s)) in self.robot.limbs.iter().zip(segs.iter()).enumerate() {
            if !moved(scope, k) {
                continue;
            }
            for (name, (a, c)) in [("thigh", s.segs[0]), ("shank", s.segs[1])] {
                if segment_obb_within(&a, &c, body, r) {
                    return Err(violation(
                        Constraint::LimbInterference,
                        format!("limb {} {name} hits the body", m.id),
                    ));
                }
            }
        }
        for i in 0..segs.len() {
            for j in (i + 1)..segs.len() {
                if !(moved(scope, i) || moved(scope, j)) {
                    continue;
                }
                if let Some(detail) = self.limbs_collide(i, j, &segs[i], &segs[j], r) {
                    return Err(violation(Constraint::LimbInterference, detail));
                }
            }
        }
        Ok(())
    }

    fn limbs_collide(
        &self,
        i: usize,
        j: usize,
        a: &LimbSegments,
        b: &LimbSegments,
        r: f64,
    ) -> Option<String> {
        let gap = 2.0 * r;
        if segments_apart(a, b, gap) {
            return None;
        }
        for (sa, na) in a.segs.iter().zip(["thigh", "shank"]) {
            for (sb, nb) in b.segs.iter().zip(["thigh", "shank"]) {
                if segment_segment_distance(&sa.0, &sa.1, &sb.0, &sb.1) < gap {
                    return Some(format!(
                        "limb {} {na} hits limb {} {nb}",
                        self.robot.limbs[i].id, self.robot.limbs[j].id
                    ));
                }
            }
        }
        None
    }

    /// Static stability: the centre of mass (limbs included, stored in `next`) at least
    /// `stability_margin` inside the polygon of the standing feet. Returns the robot's mass.
    pub(super) fn static_stability(
        &self,
        next: &mut State,
        fig: &mut Figures,
        memo: &mut Memo,
    ) -> Result<f64, Violation> {
        let (com, mass) = self.centre_of_mass(next);
        next.com = com;
        let support: SmallVec<[V3; INLINE_LIMBS]> = next
            .limbs
            .iter()
            .filter(|l| l.contact)
            .map(|l| l.foothold)
            .collect();
        fig.com_margin_m = memo
            .support_hull(&support)
            .map_or(f64::NEG_INFINITY, |hull| hull_margin(hull, &com));
        if fig.com_margin_m < self.cfg.stability_margin {
            return Err(violation(
                Constraint::StaticStability,
                if support.len() < 3 {
                    format!("{} feet support the robot", support.len())
                } else {
                    format!(
                        "centre of mass {:.4} m inside the support polygon, margin {:.4} m",
                        fig.com_margin_m, self.cfg.stability_margin
                    )
                },
            ));
        }
        Ok(mass)
    }

    /// Actuator saturation: some distribution of pushing contact forces within the friction
    /// cone holds the robot with every joint within its torque limit (the joint torques, stored
    /// in `next`, are those of the distribution that minimises the largest torque ratio).
    pub(super) fn actuator_saturation(
        &self,
        next: &mut State,
        mass: f64,
        fig: &mut Figures,
        memo: &mut Memo,
    ) -> Result<(), Violation> {
        let model = &self.robot.limb_model;
        let com = next.com;
        let g = self.cfg.gravity;
        let mut feet: SmallVec<[Foot; INLINE_LIMBS]> = SmallVec::new();
        let mut owners: SmallVec<[usize; INLINE_LIMBS]> = SmallVec::new();
        let mut free_ratio = (0.0f64, 0usize, 0usize);
        let limits = [
            model.hip_yaw.torque,
            model.hip_pitch.torque,
            model.knee.torque,
        ];
        for (k, l) in next.limbs.iter_mut().enumerate() {
            let (w, gt) = memo.load_map(k, &l.pose, &l.foothold, model, g);
            if l.contact {
                feet.push(Foot {
                    at: l.foothold,
                    w: *w,
                    g: *gt,
                    normal: l.normal,
                });
                owners.push(k);
            } else {
                let gt = *gt;
                l.tau = gt;
                l.force = V3::zeros();
                for j in 0..3 {
                    let ratio = gt[j].abs() / limits[j];
                    if ratio > free_ratio.0 {
                        free_ratio = (ratio, k, j);
                    }
                }
            }
        }
        let loads = distribute(&feet, &com, mass * g, limits, self.cfg.friction);
        let mut worst = free_ratio;
        for (n, (&k, f)) in owners.iter().zip(&feet).enumerate() {
            let force = loads.forces[n];
            let mut tau = [0.0; 3];
            for j in 0..3 {
                tau[j] = f.w[j].dot(&force) + f.g[j];
                let ratio = tau[j].abs() / limits[j];
                if ratio > worst.0 {
                    worst = (ratio, k, j);
                }
            }
            next.limbs[k].tau = tau;
            next.limbs[k].force = force;
        }
        fig.max_torque_ratio = worst.0.max(loads.max_torque_ratio);
        fig.min_contact_force_n = loads.min_force;
        if !loads.feasible || fig.max_torque_ratio > 1.0 {
            let (ratio, k, j) = worst;
            return Err(violation(
                Constraint::ActuatorSaturation,
                format!(
                    "no pushing contact forces hold the robot within the torque limits: \
                     limb {} {} at {:.3} of its limit {:.3} N m",
                    self.robot.limbs[k].id,
                    JOINT_NAMES[j],
                    ratio.max(loads.max_torque_ratio),
                    limits[j]
                ),
            ));
        }
        Ok(())
    }

    /// Power: the energy spent so far within the budget (checked at the end of each module).
    pub(super) fn power(&self, next: &State) -> Result<(), Violation> {
        if next.energy > self.cfg.energy.budget {
            return Err(violation(
                Constraint::Power,
                format!(
                    "energy {:.2} J beyond the budget {:.2} J",
                    next.energy, self.cfg.energy.budget
                ),
            ));
        }
        Ok(())
    }
}
