//! Terrain: flat ground at z = 0 with steps along +x. The profile is piecewise constant in x and
//! uniform in y; parry3d cuboids, shrunk by the contact tolerance, stand for it in collision tests.

use parry3d::math::{Pose, Vector};
use parry3d::shape::Cuboid;
use serde::{Deserialize, Serialize};

/// One step: a riser at `at` (x, metres) raising the level by `rise`; a tread of depth `run`, or
/// flat from there on when `run` is omitted. After a tread that no later step continues, the
/// level drops back to what it was before the step (the step is then a block).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    pub at: f64,
    pub rise: f64,
    #[serde(default)]
    pub run: Option<f64>,
}

/// A stretch of constant height: `x0 <= x < x1` at height `z`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub x0: f64,
    pub x1: f64,
    pub z: f64,
}

/// How far the terrain's boxes reach in x and y beyond anything of interest, metres.
const FAR: f64 = 1.0e3;
/// How deep the terrain's boxes go below their top, metres.
const DEPTH: f64 = 1.0;

/// The terrain as a height profile and as collision boxes.
#[derive(Clone, Debug)]
pub struct Terrain {
    segments: Vec<Segment>,
    boxes: Vec<(Pose, Cuboid, Segment)>,
}

impl Terrain {
    /// Builds the profile from steps sorted by `at` (the caller validates ordering and values).
    /// `tolerance` (metres) is how far a shape may touch into the terrain without counting as
    /// interference: feet stand on it.
    pub fn new(steps: &[Step], tolerance: f64) -> Terrain {
        let mut segments = Vec::new();
        let mut x = -FAR;
        let mut level = 0.0;
        // Levels to return to after a bounded tread: (x where it ends, level to return to).
        let mut pending: Option<(f64, f64)> = None;
        for s in steps {
            if let Some((end, back)) = pending.take()
                && s.at > end + 1e-9
            {
                end_tread(&mut segments, &mut x, &mut level, end, back);
            }
            segments.push(Segment {
                x0: x,
                x1: s.at,
                z: level,
            });
            let before = level;
            x = s.at;
            level += s.rise;
            if let Some(run) = s.run {
                pending = Some((s.at + run, before));
            }
        }
        if let Some((end, back)) = pending {
            end_tread(&mut segments, &mut x, &mut level, end, back);
        }
        segments.push(Segment {
            x0: x,
            x1: FAR,
            z: level,
        });
        segments.retain(|s| s.x1 > s.x0);
        let boxes = segments
            .iter()
            .map(|s| {
                let x0 = s.x0 + tolerance;
                let x1 = s.x1 - tolerance;
                let top = s.z - tolerance;
                let half = Vector::new(
                    ((x1 - x0) / 2.0).max(1e-6) as f32,
                    FAR as f32,
                    (DEPTH / 2.0) as f32,
                );
                let centre = Vector::new(((x0 + x1) / 2.0) as f32, 0.0, (top - DEPTH / 2.0) as f32);
                (Pose::from_translation(centre), Cuboid::new(half), *s)
            })
            .collect();
        Terrain { segments, boxes }
    }

    /// The profile, from x = -1 km to +1 km.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Height of the terrain at `x`.
    pub fn height_at(&self, x: f64) -> f64 {
        self.segments
            .iter()
            .find(|s| x >= s.x0 && x < s.x1)
            .or(self.segments.last())
            .map_or(0.0, |s| s.z)
    }

    /// The highest terrain over `[xa, xb]` (either order).
    pub fn max_height(&self, xa: f64, xb: f64) -> f64 {
        let (lo, hi) = if xa <= xb { (xa, xb) } else { (xb, xa) };
        self.segments
            .iter()
            .filter(|s| s.x1 > lo && s.x0 <= hi)
            .map(|s| s.z)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Collision boxes whose x range overlaps `[lo, hi]` and whose top reaches above `z_min`.
    pub fn boxes_near(
        &self,
        lo: f64,
        hi: f64,
        z_min: f64,
    ) -> impl Iterator<Item = (&Pose, &Cuboid)> + '_ {
        self.boxes
            .iter()
            .filter(move |(_, _, s)| s.x1 > lo && s.x0 <= hi && s.z > z_min)
            .map(|(p, c, _)| (p, c))
    }
}

/// Closes the tread running from `x` at `level` at `end`; the terrain drops back to `back`.
fn end_tread(segments: &mut Vec<Segment>, x: &mut f64, level: &mut f64, end: f64, back: f64) {
    segments.push(Segment {
        x0: *x,
        x1: end,
        z: *level,
    });
    *x = end;
    *level = back;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_without_run_is_flat_from_there_on() {
        let t = Terrain::new(
            &[Step {
                at: 0.5,
                rise: 0.127,
                run: None,
            }],
            0.001,
        );
        assert_eq!(t.height_at(0.0), 0.0);
        assert_eq!(t.height_at(0.499), 0.0);
        assert_eq!(t.height_at(0.5), 0.127);
        assert_eq!(t.height_at(30.0), 0.127);
        assert_eq!(t.max_height(0.4, 0.6), 0.127);
        assert_eq!(t.max_height(0.1, 0.4), 0.0);
    }

    #[test]
    fn stairs_accumulate_and_a_last_bounded_tread_drops_back() {
        let steps = [
            Step {
                at: 1.0,
                rise: 0.1,
                run: Some(0.2),
            },
            Step {
                at: 1.2,
                rise: 0.1,
                run: Some(0.2),
            },
        ];
        let t = Terrain::new(&steps, 0.001);
        assert_eq!(t.height_at(1.1), 0.1);
        assert!((t.height_at(1.3) - 0.2).abs() < 1e-12);
        // The second tread ends at 1.4 and returns to the level before it (0.1).
        assert!((t.height_at(1.5) - 0.1).abs() < 1e-12);
    }
}
