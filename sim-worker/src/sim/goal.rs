//! The goal and the distance to it (the line `goal_x` or a region in the plane), and where a
//! foot comes to rest on the terrain: what a plan's fitness is measured by.

use super::{POSITION_EPS, Simulator, State, Violation, violation};
use crate::kinematics::V3;
use crate::robot::LimbRole;
use crate::terrain::Rest;
use selfplan_proto::Constraint;

/// How near the goal's level a foot stands on boxes or a map to count as on the top, metres.
pub const GOAL_LEVEL_TOLERANCE: f64 = 0.005;

impl Simulator {
    /// The targets of a goal in the plane: the body over the disk's centre at its start height,
    /// each foot where the start posture moved there puts it.
    pub(super) fn targets_in_plane(&mut self, start: &State, g: crate::config::GoalDisk) {
        let (dx, dy) = (g.x - start.body_pos.x, g.y - start.body_pos.y);
        self.body_target = V3::new(g.x, g.y, self.ground_at(g.x, g.y) + self.cfg.start.height);
        self.tip_targets = self.leg_targets(start, |p| {
            let (x, y) = (p.x + dx, p.y + dy);
            V3::new(x, y, self.ground_at(x, y))
        });
    }

    /// Every leg's target, `to` of its foothold at `start` (none for a manipulator).
    pub(super) fn leg_targets(&self, start: &State, to: impl Fn(&V3) -> V3) -> Vec<Option<V3>> {
        self.robot
            .limbs
            .iter()
            .zip(&start.limbs)
            .map(|(m, l)| (m.role == LimbRole::Leg).then(|| to(&l.foothold)))
            .collect()
    }

    /// The terrain's height under (x, y): the highest surface there, 0 where there is none.
    pub(super) fn ground_at(&self, x: f64, y: f64) -> f64 {
        match self.terrain.profile() {
            Some(p) if !self.terrain.has_solids() => p.height_at(x),
            _ => self.terrain.surface_at(x, y).unwrap_or(0.0),
        }
    }

    /// Where limb `i`'s foot comes to rest at (x, y) (see [`Terrain::rest`]); a violation
    /// naming the limb when there is no terrain under it.
    pub(super) fn rest_at(&self, i: usize, x: f64, y: f64) -> Result<Rest, Violation> {
        self.terrain
            .rest(x, y, self.robot.limb_model.radius)
            .ok_or_else(|| {
                violation(
                    Constraint::TerrainInterference,
                    format!(
                        "limb {}: no terrain under the foot at ({x:.4}, {y:.4}) m",
                        self.robot.limbs[i].id
                    ),
                )
            })
    }

    /// Whether the goal holds: every leg stands, the body's centre is at x >= goal_x (or over
    /// the goal's disk, every foot standing in it), and every foot is where the feet goal asks
    /// (past its line, on the top tread at least its radius from the edges); positions compare
    /// within 1e-9 m. The checks have established stability.
    pub fn reached(&self, state: &State) -> bool {
        let r = self.robot.limb_model.radius;
        if let Some(g) = self.cfg.goal_disk {
            let inside = |p: &V3| {
                ((p.x - g.x).powi(2) + (p.y - g.y).powi(2)).sqrt() <= g.radius + POSITION_EPS
            };
            let feet_in = self
                .robot
                .limbs
                .iter()
                .zip(&state.limbs)
                .filter(|(m, _)| m.role == LimbRole::Leg)
                .all(|(_, l)| l.contact && inside(&l.foothold));
            if !(feet_in && inside(&state.body_pos)) {
                return false;
            }
        } else if state.body_pos.x < self.cfg.goal_x - POSITION_EPS {
            return false;
        }
        self.robot
            .limbs
            .iter()
            .zip(&state.limbs)
            .filter(|(m, _)| m.role == LimbRole::Leg)
            .all(|(_, l)| {
                let p = l.foothold;
                l.contact
                    && self
                        .cfg
                        .feet_goal
                        .past_x
                        .is_none_or(|x| p.x >= x - POSITION_EPS)
                    && self
                        .goal_level
                        .is_none_or(|z| (p.z - z).abs() <= GOAL_LEVEL_TOLERANCE)
                    && self.goal_tread.is_none_or(|t| {
                        (p.z - t.z).abs() <= POSITION_EPS
                            && p.x >= t.x0 + r - POSITION_EPS
                            && p.x <= t.x1 - r + POSITION_EPS
                    })
            })
    }

    /// The robot's distance to the goal: a blend (`feet_share`) of the body centre's distance to
    /// its target and the feet's distances to theirs (the mean, blended by `laggard_share` with
    /// the farthest foot's), in the x-z plane (in 3D toward a goal in the plane). A raised foot counts where it last stood: only
    /// standing feet make progress.
    pub fn distance(&self, state: &State) -> f64 {
        let planar = self.cfg.goal_disk.is_some();
        let xz = |a: &V3, b: &V3| {
            if planar {
                (a - b).norm()
            } else {
                ((a.x - b.x).powi(2) + (a.z - b.z).powi(2)).sqrt()
            }
        };
        let body = xz(&state.body_pos, &self.body_target);
        let (sum, max, n) = self
            .tip_targets
            .iter()
            .zip(&state.limbs)
            .filter_map(|(t, l)| t.map(|t| xz(&l.foothold, &t)))
            .fold((0.0, 0.0f64, 0usize), |(s, m, n), d| {
                (s + d, m.max(d), n + 1)
            });
        let w = &self.cfg.fitness;
        let feet = if n > 0 {
            (1.0 - w.laggard_share) * sum / n as f64 + w.laggard_share * max
        } else {
            body
        };
        (1.0 - w.feet_share) * body + w.feet_share * feet
    }
}
