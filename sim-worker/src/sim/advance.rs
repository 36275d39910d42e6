//! Conservative advancement: how far a motion may go from a checked pose before anything could
//! change, so the poses in between need no check. A motion (the body moving, or one tip
//! swinging) is laid on a grid of [`GRID_RADII`] limb radii; a fixed-step run checks every grid
//! pose. From a checked pose, [`Simulator::certified_steps`] bounds how far every point of every
//! limb and of the body can move over the next `m` grid steps, and the joint angles with them,
//! and skips the `m - 1` poses in between when every margin of the pose exceeds what that motion
//! could take away:
//!
//! - kinematic limits: along a straight hip-to-tip path, the joints' exact ranges (yaw monotone,
//!   reach between the nearest point and the far end, pitch as elevation plus the thigh's angle
//!   above the line, each at the ends of its own range); under a body turn the hip-to-tip
//!   vector moves at most `P`, the yaw's gradient is `1 / rho` and the pitch's `1 / d + |d^2 -
//!   l1^2 + l2^2| / (2 l1 l2 d sin k)`, each bounded over the ball of radius `P`. The ranges
//!   give how far the thigh's and the shank's directions can turn, and (along a straight path)
//!   a cone about the middle of the thigh's ranges, half as wide as the turn from its own;
//! - terrain, body and limb interference: the margins of the segments (tested with the
//!   thresholds raised by their endpoints' bounds; a standing shank pivots about its fixed foot
//!   by at most its turn and a thigh about its hip, so their pieces near the pivot move less; a
//!   thigh that leaves the body clears it by its distance past the box's faces, linear along
//!   it, each face's normal component of the thigh's direction bounded by the cosine of its
//!   angle plus the turn; on the profile a swinging shank's pieces are swept along the tip's
//!   straight path, a parallelogram each in the x-z plane) and of the body's clearance;
//! - static stability: the centre of mass moves horizontally at most the mass-weighted bound
//!   of its parts' horizontal motion (a straight path's level part; a knee's by its pitch's
//!   change of cosine and its yaw's change, its vertical motion by the body's tilt), and the
//!   margin is 1-Lipschitz in its projection (the feet do not move);
//! - actuator saturation: the one margin without a closed-form bound: the torque ratio's change
//!   over the last step, times [`TORQUE_RATE_FACTOR`], must fit in what is left below 1. A
//!   motion's first stretch has no last step: it is certified for everything else, its end
//!   checked, and its own change put to the same test; when that fails (or the end fails a
//!   check) the stretch is taken back and its first grid step checked alone. The property
//!   tests hold the whole against a run that checks every grid pose.
//!
//! A certificate is a function of the pose's bits alone, so runs stay deterministic and
//! incremental evaluation exact.

use super::constraints::{LimbSegments, body_outline, interference_segments, segments_apart};
use super::{HIP_CLEARANCE_RADII, POSITION_EPS, Proof, Simulator, State};
use crate::angle::{self, ANGLE_ERROR};
use crate::geometry::{Obb, V2, segment_segment_distance};
use crate::kinematics::V3;
use nalgebra::Rotation3;

/// Whether every point `s` in [`near`, `far`] along a thigh from `hip` in direction `dir`
/// stays `r` from the body's box however the direction turns by `turn` radians: in the box's
/// frame a point is as far from the box as it is past any face's plane, and past a face of
/// normal `n` it is at least `n . (hip - centre) - half + s min(n . u)`, linear in `s`. A unit
/// `u` within `turn` of `dir` is at most the angle `dir` makes with `n` plus `turn` from `n`
/// (the triangle inequality on the sphere), so `n . u` is at least the cosine of that sum (-1
/// past a half turn): `c cos(turn) - sqrt(1 - c^2) sin(turn)` with `c = n . dir`, at least
/// `c (1 - turn^2 / 2) - sqrt(1 - c^2) turn` (`c` when `c < 0`), which is at most -1 where the
/// sum passes a half turn while `turn < 1` (`cos b + b sin b >= 1` for `b` within a quarter
/// turn); for larger turns, `c - turn` (a unit vector's components move at most its turn).
/// Six dot products in place of the pieces' exact distances, when the thigh leaves the body.
fn thigh_beside(body: &Obb, hip: &V3, dir: &V3, near: f64, far: f64, turn: f64, r: f64) -> bool {
    let h = body.rot.inverse_transform_vector(&(hip - body.centre));
    let u = body.rot.inverse_transform_vector(dir);
    let small = turn < 1.0;
    let mut past = f64::NEG_INFINITY;
    for k in 0..3 {
        let across = (1.0 - u[k] * u[k]).max(0.0).sqrt();
        for sign in [1.0, -1.0] {
            let c = sign * u[k];
            let least = if !small {
                c - turn
            } else if c >= 0.0 {
                c * (1.0 - 0.5 * turn * turn) - across * turn
            } else {
                c - across * turn
            };
            let a = sign * h[k] - body.half[k];
            past = past.max((a + near * least).min(a + far * least));
        }
    }
    above(past, r + POSITION_EPS)
}

/// What a cone's radius is widened by for the rounding of its axis (whose angles are within
/// [`ANGLE_ERROR`] already).
const CONE_SLACK: f64 = 1e-12;

/// `a > b`: false when either is NaN (an unknown margin certifies nothing).
fn above(a: f64, b: f64) -> bool {
    a > b
}

/// The body's outline (x-z) swept along its translation by `delta` from `body`: the convex
/// hull of the outline and the outline moved (a convex shape swept straight is convex), whose
/// distance from the profile is the least over the path.
fn swept_outline(body: &Obb, delta: &V3) -> crate::geometry::Hull {
    let outline = body_outline(body);
    let d = V2::new(delta.x, delta.z);
    let mut pts: smallvec::SmallVec<[V2; 16]> = outline.iter().flat_map(|&p| [p, p + d]).collect();
    crate::geometry::convex_hull(&mut pts)
}

/// Whether the body translating by `delta` from `body` stays at least `least` from the
/// profile all along ([`swept_outline`]).
fn swept_clear(profile: &crate::terrain::Profile, body: &Obb, delta: &V3, least: f64) -> bool {
    !profile.polygon_within(&swept_outline(body, delta), least)
}

/// The least and the largest distance from the origin to the segment `a`-`b`.
fn segment_span(a: &V3, b: &V3) -> (f64, f64) {
    let d = b - a;
    let len2 = d.norm_squared();
    let t = if len2 > 0.0 {
        (-a.dot(&d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((a + d * t).norm(), a.norm().max(b.norm()))
}

/// The grid of a motion: its poses this many limb radii apart (a fixed-step run checks each).
pub(crate) const GRID_RADII: f64 = 0.125;
/// The most grid steps one certificate covers.
pub(crate) const MOST_STEPS: usize = 64;
/// Safety factor on the torque ratio's observed rate of change.
pub(crate) const TORQUE_RATE_FACTOR: f64 = 4.0;
/// The torque ratio a skipped stretch may start from, at most.
const TORQUE_RATIO_CEILING: f64 = 0.98;

/// What moves in a motion, per unit of its parameter s in [0, 1].
#[derive(Clone, Copy, Debug)]
pub(super) enum Motion {
    /// The body translates by `translation` metres and turns by `angle` radians about its
    /// centre; standing feet stay, raised limbs move with it.
    Body { delta: V3, angle: f64 },
    /// Limb `limb`'s tip moves by `delta` (world) in a straight line; nothing else moves.
    Swing { limb: usize, delta: V3 },
}

/// Bounds on one limb's motion over a stretch: world motion of its hip, knee and tip, and of
/// knee and tip relative to the body.
#[derive(Clone, Copy, Debug, Default)]
struct LimbMove {
    hip: f64,
    knee: f64,
    tip: f64,
    knee_rel: f64,
    tip_rel: f64,
    /// How far the shank's unit direction can turn (radians).
    shank_turn: f64,
    /// When the tip moves in a straight line: its displacement (world).
    sweep: Option<V3>,
    /// How far the thigh's unit direction can turn (radians, world).
    thigh_turn: f64,
    /// When the hip moves in a straight line (or stays): its displacement (world).
    hip_path: Option<V3>,
    /// When the body does not turn: a cone the thigh's directions stay in, tighter than
    /// `thigh_turn` about the thigh's own.
    thigh_cone: Option<Cone>,
    /// Bounds on the horizontal motion of hip, knee and tip (world x-y), what static
    /// stability sees: each at most the motion's bound, less where a straight path is level.
    level: [f64; 3],
}

impl LimbMove {
    /// How far its fastest point moves (world).
    fn most(&self) -> f64 {
        self.hip.max(self.knee).max(self.tip)
    }

    /// How far the points of its thigh and of its shank move: `[thigh, shank]` in the world,
    /// then in the body's frame (where the hip stays).
    fn segment_bounds(&self) -> [[f64; 2]; 2] {
        [
            [self.hip.max(self.knee), self.knee.max(self.tip)],
            [self.knee_rel, self.knee_rel.max(self.tip_rel)],
        ]
    }
}

/// How far a limb's thigh and shank directions can turn over a stretch (radians), and a cone
/// about the middle of the thigh's ranges that holds its directions.
#[derive(Clone, Copy, Debug)]
struct Turns {
    thigh: f64,
    shank: f64,
    cone: Cone,
    /// How far the knee can move horizontally (world x-y) relative to the hip.
    knee_level: f64,
}

/// The directions within `radius` radians of an axis whose elevation in the body's frame is
/// `el` and whose horizontal part points along `across` (a unit vector, body frame x-y).
///
/// A thigh's direction in the body's frame is `(cos p cos a, cos p sin a, sin p)` for its
/// pitch `p` (the elevation) and the azimuth `a` of its hip-to-tip vector. Over a stretch whose
/// azimuths and pitches lie within half-widths `wa` and `wp` of their middles, every direction
/// is within `wp + wa` of the middles' direction: along its meridian to the right pitch (an arc
/// of the pitch's change), then along that pitch's circle (the azimuth's change times `|cos
/// p|`, at most 1), a path no shorter than the arc between them. From the thigh's own direction,
/// at a corner of those ranges, the bound is twice that.
#[derive(Clone, Copy, Debug)]
struct Cone {
    across: [f64; 2],
    el: f64,
    radius: f64,
}

impl Cone {
    /// The axis in the world, the body turned by `rot`.
    fn axis(&self, rot: &Rotation3<f64>) -> V3 {
        let (se, ce) = self.el.sin_cos();
        rot * V3::new(ce * self.across[0], ce * self.across[1], se)
    }
}

/// What every certificate asked at one pose shares: the body's box (with the rotation matrix)
/// and the limbs' interference segments, computed once however many lengths are tried.
struct Frame<'s> {
    body: Obb,
    /// Borrowed from the caller's stack (moved into the frame, they would be copied).
    segs: &'s super::PerLimb<LimbSegments>,
}

/// What the stretches of one motion carry from step to step: the last step's length in grid
/// steps and the torque ratio's rate of change per unit of s.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Pace {
    last: usize,
    /// Whether the next stretch asks for the rest of the motion (at its start, and after its
    /// first stretch) rather than twice the last.
    fresh: bool,
    /// Steps to take one at a time before asking for a certificate again, and how many the
    /// last wait was (each certificate refused in a row doubles it, up to [`MOST_WAIT`]).
    wait: usize,
    waited: usize,
    torque_rate: Option<f64>,
    /// Whether the motion's first stretch, taken before any rate was known, has been tried.
    tried: bool,
    /// Whether the stretch just given awaits its torque verdict ([`Pace::verdict`]).
    pending: bool,
}

/// The most grid steps taken one at a time between two certificates asked for.
const MOST_WAIT: usize = 4;

impl Pace {
    /// Whether the stretch just given was certified before the torque ratio's rate was known:
    /// the caller keeps the pose it starts from, to take it back if [`Pace::verdict`] says so.
    pub(super) fn pending(&self) -> bool {
        self.pending
    }

    /// Records a checked step of `steps` of the motion's `n` grid steps, from ratio `before` to
    /// `after` (NaN when the pose failed before its torques were known). Returns false when
    /// the step must be taken back: it was certified before the rate was known, and its own
    /// change (or its failure) does not pass the test a known rate would have had to.
    pub(super) fn verdict(&mut self, steps: usize, n: usize, before: f64, after: f64) -> bool {
        let pending = std::mem::take(&mut self.pending);
        let ds = steps as f64 / n as f64;
        let observed = (after - before).abs() / ds;
        if pending {
            // Accepted: the next stretch asks for the rest again.
            self.fresh = true;
            if !above(
                TORQUE_RATIO_CEILING - before,
                TORQUE_RATE_FACTOR * observed * ds,
            ) {
                self.torque_rate = observed.is_finite().then_some(observed);
                self.fresh = self.torque_rate.is_some();
                return false;
            }
        } else if self.torque_rate.is_none() {
            self.fresh = true;
        }
        self.last = steps;
        self.torque_rate = if observed.is_finite() {
            Some(self.torque_rate.map_or(observed, |r| observed.max(0.5 * r)))
        } else {
            None
        };
        true
    }
}

impl Simulator {
    /// Grid steps of a motion covering `travel` metres of its fastest point.
    pub(super) fn grid_steps(&self, travel: f64) -> usize {
        ((travel / self.substep).ceil() as usize).clamp(1, 100_000)
    }

    /// How many grid steps (1 to `left`) the motion may take from the checked pose `st`, the
    /// poses in between certified to pass every check; `n` is the motion's grid steps in all.
    /// With what is known of them: [`Proof::Certified`] when a certificate covers them (the
    /// stretch's end among them); a single step may come without one.
    pub(super) fn certified_steps(
        &self,
        st: &State,
        motion: Motion,
        n: usize,
        left: usize,
        pace: &mut Pace,
    ) -> (usize, Proof) {
        if !self.advance || left <= 1 {
            return (1, Proof::Unknown);
        }
        // A motion's first stretch goes before the rate is known, its torque judged by its own
        // change once its end is checked (and taken back if that fails); after a take-back,
        // the first step is checked alone, which gives the rate.
        let rate = match pace.torque_rate {
            Some(rate) => rate,
            None if !pace.tried => {
                pace.tried = true;
                pace.fresh = true;
                0.0
            }
            None => return (1, Proof::Unknown),
        };
        if pace.wait > 0 {
            pace.wait -= 1;
            return (1, Proof::Unknown);
        }
        // At the start (and after the first stretch), ask for the rest; after another, for
        // twice the last.
        let ask = if pace.fresh { left } else { 2 * pace.last };
        pace.fresh = false;
        let first = left.min(MOST_STEPS).min(ask.max(2));
        let segs = super::PerLimb::of(&st.limbs, |l| {
            interference_segments(&l.pose, self.thigh_start)
        });
        let frame = Frame {
            body: self.body_box(st),
            segs: &segs,
        };
        let mut m = first;
        while m > 1 {
            if self.certifies(st, &frame, motion, m as f64 / n as f64, rate) {
                pace.waited = 0;
                pace.pending = pace.torque_rate.is_none();
                return (m, Proof::Certified);
            }
            m /= 2;
        }
        pace.waited = (2 * pace.waited).clamp(1, MOST_WAIT);
        pace.wait = pace.waited;
        (1, Proof::Unknown)
    }

    /// Whether every pose of the next `ds` of the motion from `st` passes the checks.
    fn certifies(
        &self,
        st: &State,
        frame: &Frame<'_>,
        motion: Motion,
        ds: f64,
        torque_rate: f64,
    ) -> bool {
        let f = &st.figures;
        let headroom = TORQUE_RATIO_CEILING - f.max_torque_ratio;
        if !above(headroom, TORQUE_RATE_FACTOR * torque_rate * ds) {
            return false;
        }
        let (t_level, phi) = match motion {
            Motion::Body { delta, angle } => (delta.xy().norm() * ds, angle * ds),
            Motion::Swing { .. } => (0.0, 0.0),
        };
        let rot = &frame.body.rot;
        let mut moves: smallvec::SmallVec<[Option<LimbMove>; super::INLINE_LIMBS]> =
            smallvec::SmallVec::new();
        for k in 0..st.limbs.len() {
            let mv = match motion {
                Motion::Body { delta, .. } => self.body_move_of(st, rot, k, delta * ds, phi),
                Motion::Swing { limb, delta } if limb == k => {
                    self.swing_move_of(st, rot, k, delta * ds)
                }
                Motion::Swing { .. } => Some(None),
            };
            // Each limb's own margins as soon as its motion is bounded: most refusals are
            // one limb's, and the others' bounds cost as much as its tests.
            match mv {
                Some(Some(m)) if !self.limb_clear(st, frame, k, &m) => return false,
                Some(m) => moves.push(m),
                None => return false,
            }
        }
        // Static stability: the centre of mass moves at most the weighted bound of its parts,
        // horizontally (the margin is the projection's distance from the support's edges).
        let model = &self.robot.limb_model;
        let mut moment = self.robot.body.mass * t_level;
        for m in moves.iter().flatten() {
            let [hip, knee, tip] = m.level;
            moment += model.thigh_mass * 0.5 * (hip + knee) + model.shank_mass * 0.5 * (knee + tip);
        }
        let com_move = moment / self.robot.mass();
        if !above(f.com_margin_m - self.cfg.stability_margin, com_move) {
            return false;
        }
        if let Motion::Body { delta, .. } = motion
            && !self.body_clear(st, &frame.body, delta * ds, phi)
        {
            return false;
        }
        self.pairs_clear(frame, &moves)
    }

    /// Limb `k`'s motion bounds while the body moves `delta` and turns `phi` (one or the other);
    /// `None` when its joints might leave their ranges.
    fn body_move_of(
        &self,
        st: &State,
        rot: &Rotation3<f64>,
        k: usize,
        delta: V3,
        phi: f64,
    ) -> Option<Option<LimbMove>> {
        let l = &st.limbs[k];
        let p = &l.pose;
        let t = delta.norm();
        // How far a point rigid with the body moves: in all, and horizontally (the
        // translation's level part), the turn's share once for both.
        let t_level = delta.xy().norm();
        let moved = |x: &V3| {
            let turned = phi * (x - st.body_pos).norm();
            (t + turned, t_level + turned)
        };
        let (hip, hip_level) = moved(&p.hip);
        let (knee_rigid, knee_rigid_level) = moved(&p.knee);
        if !l.contact {
            // Rigid with the body: its joints keep their angles.
            let (tip, tip_level) = moved(&p.tip);
            let mv = LimbMove {
                hip,
                knee: knee_rigid,
                tip,
                knee_rel: 0.0,
                tip_rel: 0.0,
                shank_turn: phi,
                // Translated with the body, it keeps its direction.
                sweep: (phi == 0.0).then_some(delta),
                thigh_turn: phi,
                hip_path: (phi == 0.0).then_some(delta),
                thigh_cone: None,
                level: [hip_level, knee_rigid_level, tip_level],
            };
            return Some(Some(mv));
        }
        let reach = t + phi * (l.tip - st.body_pos).norm();
        let (l1, l2) = (self.robot.limb_model.thigh, self.robot.limb_model.shank);
        let (knee_rel, knee, knee_level, shank_turn, thigh_turn, thigh_cone) = if phi == 0.0 {
            // The hip moves in a straight line, the foot stays: so does the hip-to-tip vector.
            // The knee moves with the hip and the thigh's turn, and at most the shank's turn
            // about the foot: whichever is less.
            let turns = self.joint_span_linear(st, rot, k, -delta)?;
            let knee_rel = l1 * turns.thigh;
            let knee = (knee_rigid + knee_rel).min(l2 * turns.shank);
            let knee_level = (knee_rigid_level + turns.knee_level).min(knee);
            (
                knee_rel,
                knee,
                knee_level,
                turns.shank.min(knee / l2),
                turns.thigh,
                Some(turns.cone),
            )
        } else {
            let turn = self.joint_turn(st, k, reach)?;
            let knee_rel = l1 * turn;
            let knee = knee_rigid + knee_rel;
            // In the world the thigh turns with its joints and with the body.
            (knee_rel, knee, knee, knee / l2, turn + phi, None)
        };
        Some(Some(LimbMove {
            hip,
            knee,
            tip: 0.0,
            knee_rel,
            tip_rel: reach,
            shank_turn,
            sweep: None,
            thigh_turn,
            hip_path: (phi == 0.0).then_some(delta),
            thigh_cone,
            level: [hip_level, knee_level, 0.0],
        }))
    }

    /// Limb `k`'s motion bounds while its tip moves by `delta`.
    fn swing_move_of(
        &self,
        st: &State,
        rot: &Rotation3<f64>,
        k: usize,
        delta: V3,
    ) -> Option<Option<LimbMove>> {
        let h = delta.norm();
        let turns = self.joint_span_linear(st, rot, k, delta)?;
        let knee = self.robot.limb_model.thigh * turns.thigh;
        Some(Some(LimbMove {
            hip: 0.0,
            knee,
            tip: h,
            knee_rel: knee,
            tip_rel: h,
            shank_turn: turns.shank.min((knee + h) / self.robot.limb_model.shank),
            sweep: Some(delta),
            thigh_turn: turns.thigh,
            hip_path: Some(V3::zeros()),
            thigh_cone: Some(turns.cone),
            // The hip stays; the tip moves along its path's level part.
            level: [0.0, turns.knee_level.min(knee), delta.xy().norm()],
        }))
    }

    /// The exact ranges of limb `k`'s joints while its hip-to-tip vector moves by `delta`
    /// (world) in a straight line: the yaw is monotone along a line clear of the yaw axis, the
    /// reach runs between the segment's nearest point to the hip and its farther end, the knee is
    /// monotone in the reach; the pitch, the elevation (monotone in height and in horizontal
    /// distance, so at a corner of their box) plus the thigh's angle above the line (a function
    /// of the reach), within the sum of their ranges. Returns how far the thigh's direction can
    /// turn (the pitch's and the yaw's spans) and the shank's (the elevation's, the shank's
    /// angle below the line and the yaw's), `None` when a joint might leave its range.
    fn joint_span_linear(
        &self,
        st: &State,
        rot: &Rotation3<f64>,
        k: usize,
        delta: V3,
    ) -> Option<Turns> {
        let model = &self.robot.limb_model;
        let pose = &st.limbs[k].pose;
        let (l1, l2) = (model.thigh, model.shank);
        let p0 = rot.inverse_transform_vector(&(pose.tip - pose.hip));
        let p1 = p0 + rot.inverse_transform_vector(&delta);
        // Horizontal distance from the yaw axis, and the reach, over the segment.
        let (rho_lo, rho_hi) = segment_span(&V3::new(p0.x, p0.y, 0.0), &V3::new(p1.x, p1.y, 0.0));
        let (d_lo, d_hi) = segment_span(&p0, &p1);
        if !(rho_lo > 1e-6 && d_hi <= l1 + l2 && d_lo > 1e-6) {
            return None;
        }
        let q = pose.q;
        // Angles within `ANGLE_ERROR` of the exact ones (a third of libm's cost), each range
        // widened by that much.
        let e = ANGLE_ERROR;
        let turned = angle::atan2(p0.x * p1.y - p0.y * p1.x, p0.x * p1.x + p0.y * p1.y);
        let (y_lo, y_hi) = (q[0].min(q[0] + turned) - e, q[0].max(q[0] + turned) + e);
        // The knee within its range is the reach within the reaches of the range's ends.
        let (d_folded, d_open) = self.knee_reach;
        // The thigh's angle above the hip-to-tip line and the shank's below it, by the law of
        // cosines (each monotone in the reach but past a turning point when the other segment
        // is shorter).
        let angle_at = |near: f64, far: f64, d: f64| {
            angle::acos(((near * near + d * d - far * far) / (2.0 * near * d)).clamp(-1.0, 1.0))
        };
        let range_over = |near: f64, far: f64| {
            let (lo, hi) = (angle_at(near, far, d_lo), angle_at(near, far, d_hi));
            let (mut lo, mut hi) = (lo.min(hi), lo.max(hi));
            if near > far {
                let turn_at = (near * near - far * far).sqrt();
                if d_lo < turn_at && turn_at < d_hi {
                    let b = angle_at(near, far, turn_at);
                    (lo, hi) = (lo.min(b), hi.max(b));
                }
            }
            (lo - e, hi + e)
        };
        let (b_lo, b_hi) = range_over(l1, l2);
        // Equal segments (the paper's robot): the same triangle's base angles, the same bits.
        let (c_lo, c_hi) = if l1 == l2 {
            (b_lo, b_hi)
        } else {
            range_over(l2, l1)
        };
        // The elevation atan2(z, rho) rises with z; with rho it falls above the hip and rises
        // below: its extremes are at two corners of the (z, rho) box.
        let (z_lo, z_hi) = (p0.z.min(p1.z), p0.z.max(p1.z));
        let a_lo = angle::atan2(z_lo, if z_lo < 0.0 { rho_lo } else { rho_hi }) - e;
        let a_hi = angle::atan2(z_hi, if z_hi < 0.0 { rho_hi } else { rho_lo }) + e;
        let (p_lo, p_hi) = (a_lo + b_lo, a_hi + b_hi);
        let inside = |lo: f64, hi: f64, j: &crate::robot::JointModel| lo >= j.min && hi <= j.max;
        (inside(y_lo, y_hi, &model.hip_yaw)
            && inside(p_lo, p_hi, &model.hip_pitch)
            && d_lo >= d_folded
            && d_hi <= d_open)
            .then(|| {
                // The azimuths' middle bisects the ends' (the segment keeps clear of the yaw
                // axis, so they are less than a half turn apart).
                let (h0, h1) = (p0.xy() / p0.xy().norm(), p1.xy() / p1.xy().norm());
                let mid = h0 + h1;
                let across = mid / mid.norm();
                // The knee relative to the hip is `l1 (cos p h(a), sin p)` in the body's frame
                // (`h` the unit horizontal of azimuth `a`): its horizontal part moves at most
                // `l1 (|cos p - cos p0| + |cos p0| |a - a0|)`, its vertical at most `l1 |p -
                // p0|`, which the body's tilt turns into the world's horizontal by its sine.
                // Without trigonometry: `|cos p - cos p0| = 2 |sin((p + p0) / 2) sin((p - p0) /
                // 2)|` is at most `|p - p0|` times the largest `|p + p0| / 2` (and 1).
                let p0 = q[1];
                let dp = p_hi - p_lo;
                let cos_change = dp * (0.5 * (p_lo + p0).abs().max((p_hi + p0).abs())).min(1.0);
                let tilt = (rot[(0, 2)] * rot[(0, 2)] + rot[(1, 2)] * rot[(1, 2)]).sqrt();
                let knee_level = l1 * (cos_change + (y_hi - y_lo) + dp * tilt);
                let thigh = dp + (y_hi - y_lo);
                Turns {
                    knee_level,
                    thigh,
                    // The shank's elevation is the line's less the shank's angle below it.
                    shank: (a_hi - a_lo) + (c_hi - c_lo) + (y_hi - y_lo),
                    cone: Cone {
                        across: [across.x, across.y],
                        el: 0.5 * (p_lo + p_hi),
                        radius: 0.5 * thigh + CONE_SLACK,
                    },
                }
            })
    }

    /// The most the thigh's direction turns (pitch plus yaw, radians) while limb `k`'s
    /// hip-to-tip vector moves along any path at most `reach` long; `None` when a joint might
    /// leave its range, the tip its reach, or the yaw its regular region. The yaw's gradient is
    /// `1 / rho`, the pitch's `1 / d + |d^2 - l1^2 + l2^2| / (2 l1 l2 d sin k)`, each bounded over
    /// the ball of radius `reach` (`rho` and `d` at least their value less it, the knee's sine at
    /// its least at an end of its range); the knee stays in range when the reach does.
    fn joint_turn(&self, st: &State, k: usize, reach: f64) -> Option<f64> {
        if reach == 0.0 {
            return Some(0.0);
        }
        let model = &self.robot.limb_model;
        let pose = &st.limbs[k].pose;
        let (l1, l2) = (model.thigh, model.shank);
        let v = pose.tip - pose.hip;
        let d0 = v.norm();
        let up = v.dot(&pose.yaw_axis);
        let rho0 = (d0 * d0 - up * up).max(0.0).sqrt();
        let (dlo, dhi) = (d0 - reach, d0 + reach);
        let (d_folded, d_open) = self.knee_reach;
        if !(dhi <= d_open && dlo >= d_folded && rho0 > reach && dlo > 0.0) {
            return None;
        }
        let sine = |d: f64| {
            let c = ((l1 * l1 + l2 * l2 - d * d) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
            (1.0 - c * c).max(0.0).sqrt()
        };
        let sin_min = sine(dlo).min(sine(dhi));
        if !above(sin_min, 1e-9) {
            return None;
        }
        let yaw = reach / (rho0 - reach);
        let lean = |d: f64| (d * d - l1 * l1 + l2 * l2).abs();
        let pitch =
            reach * (1.0 / dlo + lean(dlo).max(lean(dhi)) / (2.0 * l1 * l2 * dlo * sin_min));
        let q = pose.q;
        let inside =
            |x: f64, dx: f64, j: &crate::robot::JointModel| x - dx >= j.min && x + dx <= j.max;
        (inside(q[0], yaw, &model.hip_yaw) && inside(q[1], pitch, &model.hip_pitch))
            .then_some(pitch + yaw)
    }

    /// The body keeps its clearance while it moves by `delta` and turns `phi` about its centre.
    fn body_clear(&self, st: &State, body: &Obb, delta: V3, phi: f64) -> bool {
        let want = self.cfg.body_clearance + delta.norm() + phi * self.robot.body.half_diagonal();
        let known = st.figures.body_clearance_m;
        if known >= want {
            return true;
        }
        if !above(known, self.cfg.body_clearance) {
            return false;
        }
        if !self.terrain.has_solids() {
            // On the profile (uniform in y) a body that translates sweeps its outline along
            // the straight path: the convex hull of the outline and the outline moved, whose
            // distance is the least over the stretch. A turn has no such shape: bounded above.
            let Some(profile) = self.terrain.profile().filter(|_| phi == 0.0) else {
                return false;
            };
            return swept_clear(
                profile,
                body,
                &delta,
                self.cfg.body_clearance + POSITION_EPS,
            );
        }
        // Boxes and maps measure only up to a reach: measure again up to what is wanted.
        self.terrain
            .body_clearance(body, &body_outline(body), want + 0.001)
            >= want
    }

    /// Limb `k`, moving within `mv`, keeps its margins to the terrain and the body.
    fn limb_clear(&self, st: &State, frame: &Frame<'_>, k: usize, mv: &LimbMove) -> bool {
        let r = self.robot.limb_model.radius;
        let least = r - self.cfg.contact_tolerance - POSITION_EPS;
        let clearance = self.cfg.limb_clearance;
        let body = &frame.body;
        let l2 = self.robot.limb_model.shank;
        let l = &st.limbs[k];
        let p = &l.pose;
        let within = |a: &V3, c: &V3, thr: f64| self.terrain.segment_within(a, c, thr);
        // On the profile alone, a segment from a point moving straight (or within a bound)
        // and turning within a bound is cleared by the faces it is past (see
        // `Profile::moving_segment_clear`); where that refuses, the pieces' tests below.
        let profile = self
            .terrain
            .profile()
            .filter(|_| !self.terrain.has_solids());
        let moving_clear =
            |from: &V3, to: &V3, len: f64, path: Option<V3>, slack: f64, turn: f64| {
                profile.is_some_and(|profile| {
                    let dir = (to - from) / len.max(1e-12);
                    let path = path.unwrap_or_else(V3::zeros);
                    let seg = crate::terrain::MovingSegment {
                        pivot: V2::new(from.x, from.z),
                        path: V2::new(path.x, path.z),
                        slack,
                        dir: V2::new(dir.x, dir.z),
                        len,
                        turn,
                    };
                    profile.moving_segment_clear(&seg, least)
                })
            };
        let l1 = self.robot.limb_model.thigh;
        let hip_slack = if mv.hip_path.is_some() { 0.0 } else { mv.hip };
        // The thigh's directions, in the world and relative to the body: within a turn of its
        // own, or within the cone's radius of the cone's axis where that is less (the cone
        // holds both when the body does not turn).
        let own = (p.knee - p.hip) / l1.max(1e-12);
        let axis = mv.thigh_cone.map(|c| (c.axis(&body.rot), c.radius));
        let tighter = |turn: f64| match axis {
            Some((dir, radius)) if radius < turn => (dir, radius),
            _ => (own, turn),
        };
        let (world_dir, world_turn) = tighter(mv.thigh_turn);
        let thigh_end = p.hip + world_dir * l1;
        if !moving_clear(&p.hip, &thigh_end, l1, mv.hip_path, hip_slack, world_turn)
            && within(&p.hip, &p.knee, least + mv.hip.max(mv.knee))
        {
            return false;
        }
        if mv.tip == 0.0 && l.contact {
            // The shank pivots about its standing foot, its direction turning by at most its
            // turn. On the profile, by the faces it is past (linear along it); else (or when
            // that refuses) a point s from the foot moves at most s times the turn: pieces
            // growing from the foot, each tested with its far end's bound.
            let dir = (p.knee - p.tip) / l2.max(1e-12);
            let pieces = if moving_clear(&p.tip, &p.knee, l2, None, 0.0, mv.shank_turn) {
                &[][..]
            } else {
                &[0.5 * r, 2.0 * r, 4.0 * r, 8.0 * r, l2][..]
            };
            let mut near = p.tip;
            for &s in pieces {
                let s = s.min(l2);
                let far = if s >= l2 { p.knee } else { p.tip + dir * s };
                if within(&near, &far, least + mv.shank_turn * s) {
                    return false;
                }
                near = far;
                if s >= l2 {
                    break;
                }
            }
        } else if let (Some((delta, turn)), Some(profile)) = (
            mv.sweep
                .map(|d| (d, mv.shank_turn))
                .filter(|&(d, turn)| !moving_clear(&p.tip, &p.knee, l2, Some(d), 0.0, turn)),
            profile,
        ) {
            // A tip moving straight: a point s from it stays within s times the shank's turn
            // of where the piece's translation along the tip's path takes it. On the profile
            // (uniform in y) each translated piece sweeps a parallelogram in the x-z plane,
            // measured exactly.
            let dir = (p.knee - p.tip) / l2.max(1e-12);
            let mut near = 0.0;
            for far in [0.125 * r, 0.5 * r, 2.0 * r, 8.0 * r, l2] {
                let far = far.min(l2);
                let (a, c) = (p.tip + dir * near, p.tip + dir * far);
                let [a, c, e] = [a, c, a + delta].map(|q| V2::new(q.x, q.z));
                let (u, w) = (c - a, e - a);
                let turning = u.x * w.y - u.y * w.x;
                let thr = least + far * turn;
                let near_terrain = if turning.abs() > 1e-15 {
                    // The parallelogram a, c, c + delta, a + delta, counter-clockwise.
                    let quad = if turning > 0.0 {
                        [a, c, c + w, e]
                    } else {
                        [a, e, c + w, c]
                    };
                    profile.polygon_within(&quad, thr)
                } else {
                    // Flat: the piece and its path on one line; the four points' span.
                    let pts = [a, c, c + w, e];
                    let along = if u.norm_squared() >= w.norm_squared() {
                        u
                    } else {
                        w
                    };
                    let key = |q: &V2| q.x * along.x + q.y * along.y;
                    let lo = pts.iter().copied().min_by(|p, q| key(p).total_cmp(&key(q)));
                    let hi = pts.iter().copied().max_by(|p, q| key(p).total_cmp(&key(q)));
                    match (lo, hi) {
                        (Some(lo), Some(hi)) => profile.segment_within(lo, hi, thr),
                        _ => true,
                    }
                };
                if near_terrain {
                    return false;
                }
                near = far;
                if far >= l2 {
                    break;
                }
            }
        } else if (mv.sweep.is_none() || profile.is_none())
            && !moving_clear(&p.tip, &p.knee, l2, None, mv.tip, mv.shank_turn)
            && within(&p.knee, &p.tip, least + mv.knee.max(mv.tip))
        {
            return false;
        }
        if clearance > 0.0 {
            let short = super::constraints::clearance_end(p, r + clearance);
            let want = r + clearance - POSITION_EPS;
            if within(&p.hip, &p.knee, want + mv.hip.max(mv.knee))
                || within(&p.knee, &short, want + mv.knee.max(mv.tip))
            {
                return false;
            }
        }
        // Against the body, by the motion relative to it.
        if mv.knee_rel > 0.0 || mv.tip_rel > 0.0 {
            // The thigh turns about its hip, fixed to the body: a point l from the hip moves l
            // / l1 of the knee's bound. Pieces from where the test starts, each tested with
            // its far end's bound.
            let n = (p.knee - p.hip).norm().max(1e-12);
            let (dir, turn) = tighter(mv.knee_rel / l1);
            let mut near = HIP_CLEARANCE_RADII * r;
            if near < n && !thigh_beside(body, &p.hip, &dir, near, n, turn, r) {
                for far in [2.0 * near, 4.0 * near, n] {
                    let far = far.min(n);
                    let (a, c) = (p.hip + dir * near, p.hip + dir * far);
                    let bound = turn * far;
                    if crate::geometry::segment_obb_within(&a, &c, body, r + bound) {
                        return false;
                    }
                    near = far;
                    if far >= n {
                        break;
                    }
                }
            }
            if crate::geometry::segment_obb_within(
                &p.knee,
                &p.tip,
                body,
                r + mv.knee_rel.max(mv.tip_rel),
            ) {
                return false;
            }
        }
        true
    }

    /// The limbs keep their margins to each other: each pair of segments by how far their points
    /// can move apart or together: first in the world (one bound per limb, its fastest point),
    /// and where that refuses, per segment the lesser of the world's and the body frame's bound
    /// (a rigid motion keeps distances, so the body's own motion cancels; a thigh's hip is
    /// fixed there). Two limbs rigid with the body keep theirs.
    fn pairs_clear(&self, frame: &Frame<'_>, moves: &[Option<LimbMove>]) -> bool {
        let r = self.robot.limb_model.radius;
        let rigid = |k: usize| moves[k].is_some_and(|m| m.knee_rel == 0.0 && m.tip_rel == 0.0);
        let most = |m: &Option<LimbMove>| m.map_or(0.0, |m| m.most());
        let bounds = |m: &Option<LimbMove>| m.map_or([[0.0; 2]; 2], |m| m.segment_bounds());
        for i in 0..moves.len() {
            for j in (i + 1)..moves.len() {
                let (mi, mj) = (moves[i], moves[j]);
                if (mi.is_none() && mj.is_none()) || (rigid(i) && rigid(j)) {
                    continue;
                }
                let gap = 2.0 * r + most(&mi) + most(&mj);
                let (a, b) = (&frame.segs[i], &frame.segs[j]);
                if segments_apart(a, b, gap) {
                    continue;
                }
                for (x, sa) in a.segs.iter().enumerate() {
                    for (y, sb) in b.segs.iter().enumerate() {
                        let d = segment_segment_distance(&sa.0, &sa.1, &sb.0, &sb.1);
                        if d >= gap {
                            continue;
                        }
                        let ([wi, ri], [wj, rj]) = (bounds(&mi), bounds(&mj));
                        if d < 2.0 * r + (wi[x] + wj[y]).min(ri[x] + rj[y]) {
                            return false;
                        }
                    }
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::segment_obb_distance;
    use nalgebra::{Unit, UnitQuaternion};
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 256,
            max_global_rejects: 1_000_000,
            ..ProptestConfig::default()
        })]
        /// When `thigh_beside` says a thigh clears the body, every direction within the turn
        /// does: the thigh from `near` to `far` is at least `r` from the box, turned by part of
        /// the bound about a random axis, and by all of it towards each face's normal (the
        /// worst for that face).
        #[test]
        fn a_thigh_beside_the_body_clears_it_turned_anywhere_within_its_bound(
            (hx, hy, hz) in (-0.2f64..0.2, -0.12f64..0.12, -0.1f64..0.1),
            (ux, uy, uz) in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0),
            (vx, vy, vz) in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0),
            turn in 0.0f64..0.5,
            yaw in -3.2f64..3.2,
            t in 0.0f64..1.0,
        ) {
            let u = V3::new(ux, uy, uz);
            let v = V3::new(vx, vy, vz);
            prop_assume!(u.norm() > 0.1 && v.cross(&u).norm() > 1e-3);
            let u = u.normalize();
            let body = Obb {
                centre: V3::new(0.3, -0.2, 0.1),
                rot: UnitQuaternion::from_axis_angle(&V3::z_axis(), yaw).to_rotation_matrix(),
                half: V3::new(0.1016, 0.0508, 0.0508),
            };
            let hip = body.centre + body.rot * V3::new(hx, hy, hz);
            let (near, far, r) = (0.02, 0.1143, 0.008);
            prop_assume!(thigh_beside(&body, &hip, &u, near, far, turn, r));
            // The direction turned by `t` of the bound about an axis normal to it.
            let axis = Unit::new_normalize(v.cross(&u));
            let turned = UnitQuaternion::from_axis_angle(&axis, t * turn) * u;
            let d = segment_obb_distance(&(hip + turned * near), &(hip + turned * far), &body);
            prop_assert!(d >= r, "distance {d} with turn {}", t * turn);
            for k in 0..3 {
                for sign in [1.0, -1.0] {
                    let normal = body.rot * (V3::ith(k, 1.0) * sign);
                    let Some(axis) = Unit::try_new(u.cross(&normal), 1e-9) else {
                        continue;
                    };
                    let toward = UnitQuaternion::from_axis_angle(&axis, turn) * u;
                    let d =
                        segment_obb_distance(&(hip + toward * near), &(hip + toward * far), &body);
                    prop_assert!(d >= r, "distance {d} turned {turn} towards face {k} {sign}");
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 512,
            max_global_rejects: 1_000_000,
            ..ProptestConfig::default()
        })]
        /// Along a straight hip-to-tip path that `joint_span_linear` passes, every pose (65 of
        /// them, solved exactly) has its thigh within the cone's radius of its axis, and its
        /// knee within the knee's level bound of where it started, horizontally in the world,
        /// the body tilted.
        #[test]
        fn a_thigh_stays_in_its_cone_and_its_knee_within_its_level_bound(
            k in 0usize..6,
            (roll, pitch, yaw) in (-0.4f64..0.4, -0.4f64..0.4, -3.2f64..3.2),
            (ox, oy, oz) in (-0.1f64..0.1, -0.1f64..0.1, -0.2f64..0.05),
            (dx, dy, dz) in (-0.08f64..0.08, -0.08f64..0.08, -0.08f64..0.08),
        ) {
            let sim = Simulator::new(
                crate::robot::RobotModel::paper(),
                crate::config::SimConfig::with_goal(0.6),
                &[],
                &selfplan_proto::Inventory::paper(),
            )
            .expect("the paper's robot");
            let model = &sim.robot.limb_model;
            let mount = &sim.robot.limbs[k];
            let rot = (UnitQuaternion::from_axis_angle(&V3::z_axis(), yaw)
                * UnitQuaternion::from_axis_angle(&V3::y_axis(), pitch)
                * UnitQuaternion::from_axis_angle(&V3::x_axis(), roll))
            .to_rotation_matrix();
            let body_pos = V3::new(0.1, -0.05, 0.2);
            let hip = body_pos + rot * V3::from(mount.mount);
            let [hx, hy, _] = mount.home;
            let tip0 = hip + rot * V3::new(hx + ox, hy + oy, oz - 0.08);
            let solve = |tip: &V3| {
                crate::kinematics::solve_limb(model, mount, &body_pos, &rot, tip).ok()
            };
            let pose = solve(&tip0);
            prop_assume!(pose.is_some());
            let mut st = sim.start.clone();
            st.body_pos = body_pos;
            st.body_rot = UnitQuaternion::from_rotation_matrix(&rot);
            st.limbs[k].pose = pose.expect("solved");
            st.limbs[k].tip = tip0;
            let delta = V3::new(dx, dy, dz);
            let turns = sim.joint_span_linear(&st, &rot, k, delta);
            prop_assume!(turns.is_some());
            let turns = turns.expect("within range");
            let axis = turns.cone.axis(&rot);
            let knee0 = st.limbs[k].pose.knee;
            for i in 0..=64 {
                let tip = tip0 + delta * (f64::from(i) / 64.0);
                let at = solve(&tip);
                prop_assert!(at.is_some(), "the joints leave their ranges at {i}/64");
                let at = at.expect("solved");
                let dir = (at.knee - at.hip).normalize();
                let angle = dir.dot(&axis).clamp(-1.0, 1.0).acos();
                prop_assert!(
                    angle <= turns.cone.radius + 1e-9,
                    "thigh {angle} from the axis at {i}/64, radius {}", turns.cone.radius
                );
                prop_assert!(turns.cone.radius <= 0.5 * turns.thigh + 1e-9);
                let moved = (at.knee - knee0).xy().norm();
                prop_assert!(
                    moved <= turns.knee_level + 1e-12,
                    "knee moved {moved} horizontally at {i}/64, bound {}", turns.knee_level
                );
            }
        }
    }

    proptest! {
        /// The swept outline's clearance is at most the body's clearance at every pose of the
        /// straight translation (here 65 of them, both ends included), and over flat ground
        /// the least of them within rounding.
        #[test]
        fn a_translating_body_is_never_nearer_the_profile_than_its_swept_outline(
            (x, z) in (-0.3f64..0.3, 0.06f64..0.3),
            (yaw, pitch) in (-3.2f64..3.2, -0.4f64..0.4),
            (dx, dy, dz) in (-0.05f64..0.05, -0.05f64..0.05, -0.05f64..0.05),
            (at, rise, run) in (-0.2f64..0.2, prop_oneof![Just(0.0), -0.15f64..0.15], 0.05f64..0.4),
        ) {
            let profile = crate::terrain::Profile::new(&[
                crate::terrain::Step { at, rise, run: Some(run) },
            ]);
            let rot = (UnitQuaternion::from_axis_angle(&V3::z_axis(), yaw)
                * UnitQuaternion::from_axis_angle(&V3::y_axis(), pitch))
            .to_rotation_matrix();
            let half = V3::new(0.1016, 0.0508, 0.0508);
            let at_pose = |c: V3| Obb { centre: c, rot, half };
            let start = V3::new(x, 0.02, z);
            let delta = V3::new(dx, dy, dz);
            let swept = profile.polygon_distance(&swept_outline(&at_pose(start), &delta));
            // The test the certificate asks agrees with the distance.
            for least in [swept - 1e-6, swept + 1e-6] {
                prop_assert_eq!(swept_clear(&profile, &at_pose(start), &delta, least), swept >= least);
            }
            let mut least = f64::INFINITY;
            for k in 0..=64 {
                let body = at_pose(start + delta * (k as f64 / 64.0));
                let d = profile.polygon_distance(&body_outline(&body));
                prop_assert!(d >= swept - 1e-12, "pose {k}: {d} against swept {swept}");
                least = least.min(d);
            }
            // Over flat ground the least is at an end, which the poses include.
            if rise == 0.0 {
                prop_assert!((least - swept).abs() < 1e-9, "least {least}, swept {swept}");
            }
        }
    }

    #[test]
    fn a_thigh_out_of_a_side_face_is_beside_it_and_one_along_the_face_is_not() {
        let body = Obb {
            centre: V3::zeros(),
            rot: nalgebra::Rotation3::identity(),
            half: V3::new(0.1016, 0.0508, 0.0508),
        };
        let hip = V3::new(0.1016, 0.0508, 0.0);
        let out = V3::new(0.0, 0.8, -0.6);
        assert!(thigh_beside(&body, &hip, &out, 0.02, 0.1143, 0.1, 0.008));
        // Turned by as much as it leans out, it might graze the face: refused.
        assert!(!thigh_beside(&body, &hip, &out, 0.02, 0.1143, 0.8, 0.008));
        let along = V3::new(-0.6, 0.0, -0.8);
        assert!(!thigh_beside(&body, &hip, &along, 0.02, 0.1143, 0.0, 0.008));
    }
}
