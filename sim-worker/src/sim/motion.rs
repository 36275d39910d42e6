//! The two motions checked along a grid (see [`super::advance`]): the body moving with the
//! standing feet put, and one tip travelling through waypoints in straight lines. Each checks
//! the grid poses no certificate covers, in place on one state.

use super::advance::{Motion, Pace};
use super::{
    Before, Ctx, Failed, Figures, INLINE_LIMBS, Phase, Probe, Proof, Scope, Simulator, State,
    Violation,
};
use crate::kinematics::V3;
use nalgebra::UnitQuaternion;

/// A stretch of `m` of a motion's `n` grid steps, from a pose whose torque ratio was `ratio`;
/// `start` is that pose when the stretch may be taken back ([`Pace::pending`]), borrowed (a
/// state moved into every stretch would be copied whether it is there or not).
struct Stretch<'s> {
    m: usize,
    n: usize,
    /// What is known of its poses, its end among them (see [`Proof::Certified`]).
    proof: Proof,
    ratio: f64,
    start: Option<&'s State>,
}

impl Simulator {
    /// Checks the pose `next` a stretch reached (`prev` what the work needs of where it began).
    /// `Ok(false)` when the stretch is taken back: certified before the torque's rate was known,
    /// its change (or its failure) says it should not have been; `next` is its start again, to
    /// be taken again with the rate.
    fn check_stretch(
        &self,
        next: &mut State,
        scope: Scope,
        prev: &Before,
        stretch: Stretch<'_>,
        pace: &mut Pace,
        ctx: &mut Ctx<'_, '_>,
    ) -> Result<bool, Failed> {
        let checked = self.checked(next, scope, stretch.proof, prev, ctx.memo);
        let after = checked
            .as_ref()
            .map_or(f64::NAN, |()| next.figures.max_torque_ratio);
        if !pace.verdict(stretch.m, stretch.n, stretch.ratio, after)
            && let Some(start) = stretch.start
        {
            next.clone_from(start);
            return Ok(false);
        }
        checked.map(|()| true)
    }

    /// Moves the body by `delta` and turns it by `angle` about its own `axis`, along the grid;
    /// standing feet stay, other tips keep their place relative to the body.
    pub(super) fn move_body(
        &self,
        next: &mut State,
        delta: V3,
        axis: nalgebra::Unit<V3>,
        angle: f64,
        ctx: &mut Ctx<'_, '_>,
    ) -> Result<(), Failed> {
        let from = &*next;
        let reach = self.robot.body.half_diagonal();
        let far_tip = from
            .limbs
            .iter()
            .filter(|l| !l.contact)
            .map(|l| (l.tip - from.body_pos).norm())
            .fold(reach, f64::max);
        let travel = delta.norm() + angle.abs() * far_tip;
        let n = self.grid_steps(travel);
        let motion = Motion::Body {
            delta,
            angle: angle.abs(),
        };
        // One state moved in place through the sub-steps (a copy per sub-step would cost more
        // than some checks): what the work needs of the pose before is kept aside.
        let (rot0, pos0) = (from.body_rot, from.body_pos);
        let inv = from.body_rot.inverse();
        // Raised tips in the body's frame (standing feet stay where they are).
        let locals: smallvec::SmallVec<[Option<V3>; INLINE_LIMBS]> = from
            .limbs
            .iter()
            .map(|l| (!l.contact).then(|| inv * (l.tip - from.body_pos)))
            .collect();
        let (mut k, mut pace) = (0, Pace::default());
        while k < n {
            let (m, proof) = self.certified_steps(next, motion, n, n - k, &mut pace);
            let start = pace.pending().then(|| next.clone());
            k += m;
            let s = k as f64 / n as f64;
            let rot = rot0 * UnitQuaternion::from_axis_angle(&axis, angle * s);
            let pos = pos0 + delta * s;
            let prev = Before::of(next);
            let ratio = next.figures.max_torque_ratio;
            next.body_pos = pos;
            next.body_rot = rot;
            for (l, local) in next.limbs.iter_mut().zip(&locals) {
                if let Some(tip) = local {
                    l.tip = pos + rot * tip;
                }
            }
            let start = start.as_ref();
            let stretch = Stretch {
                m,
                n,
                proof,
                ratio,
                start,
            };
            let kept = self.check_stretch(next, Scope::All, &prev, stretch, &mut pace, ctx);
            if let Ok(false) = kept {
                k -= m;
                continue;
            }
            kept.map_err(|(v, p)| {
                let v = if n > 1 && k < n {
                    Violation {
                        detail: format!("{} (at {k}/{n} of the motion)", v.detail),
                        ..v
                    }
                } else {
                    v
                };
                (v, p)
            })?;
        }
        Ok(())
    }

    /// Limb `i`'s tip travels through `waypoints` in straight lines, checked along the grid; reports
    /// one swing probe with the worst figures.
    pub(super) fn travel(
        &self,
        next: &mut State,
        i: usize,
        waypoints: &[V3],
        ctx: &mut Ctx<'_, '_>,
    ) -> Result<(), Failed> {
        let limb = self.robot.limbs[i].id;
        // One state moved in place through the sub-steps (see `move_body`).
        let mut worst: Option<Figures> = None;
        let mut pace = Pace::default();
        for &to in waypoints {
            let a = next.limbs[i].tip;
            let n = self.grid_steps((to - a).norm());
            let motion = Motion::Swing {
                limb: i,
                delta: to - a,
            };
            let mut k = 0;
            while k < n {
                let (m, proof) = self.certified_steps(next, motion, n, n - k, &mut pace);
                let start = pace.pending().then(|| next.clone());
                k += m;
                let prev = Before::of_limb(next, i);
                let ratio = next.figures.max_torque_ratio;
                next.limbs[i].tip = if k == n {
                    to
                } else {
                    a + (to - a) * (k as f64 / n as f64)
                };
                let start = start.as_ref();
                let stretch = Stretch {
                    m,
                    n,
                    proof,
                    ratio,
                    start,
                };
                let kept = self.check_stretch(next, Scope::Limb(i), &prev, stretch, &mut pace, ctx);
                if let Ok(false) = kept {
                    k -= m;
                    continue;
                }
                kept.map_err(|(v, p)| {
                    let v = Violation {
                        detail: format!("while limb {limb} swings: {}", v.detail),
                        ..v
                    };
                    (v, p)
                })?;
                worst = Some(worst.map_or(next.figures, |w| w.worst(next.figures)));
            }
        }
        if let Some(figures) = worst {
            (ctx.observe)(&Probe {
                phase: Phase::Swing,
                state: next,
                figures,
                module: ctx.id,
                violated: false,
                path: Some((i, waypoints)),
            });
        }
        Ok(())
    }
}
