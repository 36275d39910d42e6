//! The profile: flat ground at z = 0 with steps along +x (`[[terrain.step]]`). It is piecewise
//! constant in x and uniform in y, so it is a union of axis-aligned rectangles in the x-z plane
//! and every distance to it is exact and closed form in f64 (see `geometry`).

use crate::geometry::{Rect, V2, gap_length, polygon_rect_signed_distance, segment_rect_distance};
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

/// A segment that moves (in the x-z plane): it starts at a point within `slack` of `pivot` +
/// λ `path` (some λ in [0, 1]) and runs `len` along a unit direction within `turn` radians of
/// one with x and z components `dir`. See [`Profile::moving_segment_clear`].
#[derive(Clone, Copy, Debug)]
pub struct MovingSegment {
    pub pivot: V2,
    pub path: V2,
    pub slack: f64,
    pub dir: V2,
    pub len: f64,
    pub turn: f64,
}

/// A convex polygon's extent in x and its lowest vertex (the first of equals), which the
/// profile's polygon tests cull and shortcut by.
struct Extent {
    lo: f64,
    hi: f64,
    low: Option<V2>,
    zmin: f64,
}

impl Extent {
    fn of(poly: &[V2]) -> Extent {
        let lo = poly.iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
        let hi = poly.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max);
        let low = poly
            .iter()
            .copied()
            .reduce(|a, b| if b.y < a.y { b } else { a });
        let zmin = low.map_or(f64::INFINITY, |p| p.y);
        Extent { lo, hi, low, zmin }
    }
}

/// Whether a convex polygon whose lowest vertex is `low` lies above `r`'s top with that vertex
/// over it: then every point is at least as high above the top as that vertex, which is that
/// far from it (its distance, exactly).
fn over(r: &Rect, low: Option<V2>) -> bool {
    low.is_some_and(|p| r.x0 <= p.x && p.x <= r.x1 && p.y >= r.z1)
}

/// A stretch of constant height: `x0 <= x < x1` at height `z`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub x0: f64,
    pub x1: f64,
    pub z: f64,
}

/// How far the profile reaches in x beyond anything of interest, metres.
const FAR: f64 = 1.0e3;
/// How deep the terrain's rectangles go below its lowest level, metres.
const DEPTH: f64 = 10.0;
/// How far beyond a threshold a gap must be for [`Profile::segment_within`] to decide without
/// measuring, metres: far above the rounding of any distance here (coordinates within 1 km,
/// so below 1e-12 m), so the computed distance is past the threshold too.
pub const CULL_MARGIN: f64 = 1e-9;

/// The profile as heights and as rectangles in the x-z plane.
#[derive(Clone, Debug)]
pub struct Profile {
    segments: Vec<Segment>,
    rects: Vec<Rect>,
    /// x of every change of level (risers up and down), ascending.
    edges: Vec<f64>,
}

/// A horizontal stretch a foot may stand on: `x0 <= x < x1` at height `z`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tread {
    pub x0: f64,
    pub x1: f64,
    pub z: f64,
}

impl Profile {
    /// Builds the profile from steps sorted by `at` (the caller validates ordering and values).
    pub fn new(steps: &[Step]) -> Profile {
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
        // Neighbours at the same level make one stretch.
        let mut merged: Vec<Segment> = Vec::with_capacity(segments.len());
        for s in segments {
            match merged.last_mut() {
                Some(m) if m.z == s.z => m.x1 = s.x1,
                _ => merged.push(s),
            }
        }
        let floor = merged.iter().map(|s| s.z).fold(0.0f64, f64::min) - DEPTH;
        let rects = merged
            .iter()
            .map(|s| Rect {
                x0: s.x0,
                x1: s.x1,
                z0: floor,
                z1: s.z,
            })
            .collect();
        let edges = merged.iter().skip(1).map(|s| s.x0).collect();
        Profile {
            segments: merged,
            rects,
            edges,
        }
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

    /// The stretch of constant height under `x`.
    pub fn tread_at(&self, x: f64) -> Tread {
        let s = self
            .segments
            .iter()
            .find(|s| x >= s.x0 && x < s.x1)
            .or(self.segments.last())
            .copied()
            .unwrap_or(Segment {
                x0: -FAR,
                x1: FAR,
                z: 0.0,
            });
        Tread {
            x0: s.x0,
            x1: s.x1,
            z: s.z,
        }
    }

    /// The x of the nearest change of level to `x`, if any.
    pub fn nearest_edge(&self, x: f64) -> Option<f64> {
        self.edges
            .iter()
            .copied()
            .min_by(|a, b| (a - x).abs().total_cmp(&(b - x).abs()))
    }

    /// Exact distance in the x-z plane from the segment `a`-`b` (x, z) to the terrain.
    pub fn segment_distance(&self, a: V2, b: V2) -> f64 {
        let (lo, hi) = (a.x.min(b.x), a.x.max(b.x));
        let zmin = a.y.min(b.y);
        let mut d = f64::INFINITY;
        for r in &self.rects {
            // A rectangle can be nearer than `d` only if its x range or top comes within `d`.
            let gap_x = (r.x0 - hi).max(lo - r.x1).max(0.0);
            let gap_z = (zmin - r.z1).max(0.0);
            if gap_length(gap_x, gap_z) >= d {
                continue;
            }
            d = d.min(segment_rect_distance(a, b, r));
            if d == 0.0 {
                break;
            }
        }
        d
    }

    /// Whether the segment `a`-`b` (x, z) comes closer than `least` to the terrain: the same
    /// answer as `segment_distance(a, b) < least`, bit for bit. A segment whose gap to every
    /// rectangle (in x or below it in z) is `least` and [`CULL_MARGIN`] more is decided without
    /// a distance (a standing shank and every thigh clear of a riser); any other is measured.
    pub fn segment_within(&self, a: V2, b: V2, least: f64) -> bool {
        let (lo, hi) = (a.x.min(b.x), a.x.max(b.x));
        let zmin = a.y.min(b.y);
        let clear = least + CULL_MARGIN;
        for r in &self.rects {
            let gap_x = (r.x0 - hi).max(lo - r.x1);
            let gap_z = zmin - r.z1;
            // Written so that a NaN is measured, not passed.
            if !(gap_x >= clear || gap_z >= clear) {
                return self.segment_distance(a, b) < least;
            }
        }
        false
    }

    /// Whether a moving segment ([`MovingSegment`]) stays farther than `least` from the
    /// terrain. Past a
    /// rectangle's face a point is at least as far from the rectangle as it is past the face's
    /// line, which is linear in λ and in the distance along the segment; a unit vector turned by
    /// at most `turn` moves each component by at most that. So a rectangle is cleared by a face
    /// the four corners of (λ, distance) are past by more than `least`. Refuses (never wrongly
    /// accepts) when no face does.
    pub fn moving_segment_clear(&self, seg: &MovingSegment, least: f64) -> bool {
        let MovingSegment {
            pivot,
            path,
            slack,
            dir,
            len,
            turn,
        } = *seg;
        let least = least + slack + CULL_MARGIN;
        self.rects.iter().all(|r| {
            [
                (r.x0 - pivot.x, -path.x, -dir.x),
                (pivot.x - r.x1, path.x, dir.x),
                (pivot.y - r.z1, path.y, dir.y),
                (r.z0 - pivot.y, -path.y, -dir.y),
            ]
            .iter()
            // Written so that a NaN refuses.
            .any(|&(a, along, out)| {
                let a = a + along.min(0.0);
                a > least && a + len * (out - turn) > least
            })
        })
    }

    /// Whether a convex polygon (x, z, counter-clockwise) comes closer than `least` to the
    /// terrain (or into it): the same answer as `polygon_distance(poly) < least`, rectangles
    /// whose gap in x or below in z is `least` and [`CULL_MARGIN`] more decided without a
    /// distance.
    pub fn polygon_within(&self, poly: &[V2], least: f64) -> bool {
        let Extent { lo, hi, low, zmin } = Extent::of(poly);
        let clear = least + CULL_MARGIN;
        for r in &self.rects {
            let gap_x = (r.x0 - hi).max(lo - r.x1);
            let gap_z = zmin - r.z1;
            // Written so that a NaN is measured, not passed.
            if gap_x >= clear || gap_z >= clear {
                continue;
            }
            let d = if over(r, low) {
                zmin - r.z1
            } else {
                polygon_rect_signed_distance(poly, r)
            };
            if d.is_nan() || d < least {
                return true;
            }
        }
        false
    }

    /// Signed distance in the x-z plane from a convex polygon (counter-clockwise) to the
    /// terrain: negative by the least penetration depth when it reaches into the terrain.
    pub fn polygon_distance(&self, poly: &[V2]) -> f64 {
        let Extent { lo, hi, low, zmin } = Extent::of(poly);
        // The rectangle under the lowest vertex first: its distance is that cheap shortcut,
        // and most others then fall to the gap test (the least is the same in any order).
        let first = self.rects.iter().position(|r| over(r, low));
        let mut d = first.map_or(f64::INFINITY, |k| zmin - self.rects[k].z1);
        for (k, r) in self.rects.iter().enumerate() {
            if Some(k) == first {
                continue;
            }
            let gap_x = (r.x0 - hi).max(lo - r.x1).max(0.0);
            let gap_z = (zmin - r.z1).max(0.0);
            if d >= 0.0 && gap_length(gap_x, gap_z) >= d {
                continue;
            }
            d = d.min(if over(r, low) {
                zmin - r.z1
            } else {
                polygon_rect_signed_distance(poly, r)
            });
        }
        d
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
mod polygon_properties {
    use super::*;
    use crate::geometry::convex_hull;
    use proptest::prelude::*;

    proptest! {
        /// The lowest vertex's shortcut gives the distance the separating-axis test gives.
        #[test]
        fn polygon_distance_is_the_least_rectangle_distance(
            pts in proptest::collection::vec((-0.3f64..0.9, -0.05f64..0.4), 3..9),
            rise in 0.0f64..0.2,
        ) {
            let t = Profile::new(&[Step { at: 0.5, rise, run: Some(0.3) }]);
            let mut v: Vec<V2> = pts.iter().map(|&(x, z)| V2::new(x, z)).collect();
            let hull = convex_hull(&mut v);
            prop_assume!(hull.len() >= 3);
            let want = t
                .rects
                .iter()
                .map(|r| polygon_rect_signed_distance(&hull, r))
                .fold(f64::INFINITY, f64::min);
            let got = t.polygon_distance(&hull);
            prop_assert!((got - want).abs() <= 1e-12, "{got} against {want}");
        }

        /// What `moving_segment_clear` accepts stays clear: starts within the slack of points
        /// of the path, directions turned by up to the turn about axes all round, points along
        /// the segment, all farther than `least` from the terrain.
        #[test]
        fn a_moving_segment_said_clear_is_clear_wherever_it_moves(
            (px, pz) in (0.2f64..0.8, -0.05f64..0.35),
            (gx, gz) in (-0.04f64..0.04, -0.04f64..0.04),
            slack in prop_oneof![Just(0.0), 0.0f64..0.01],
            (ux, uy, uz) in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0),
            (len, turn, least) in (0.01f64..0.12, 0.0f64..0.4, 0.001f64..0.01),
            (rise, second) in (-0.15f64..0.2, -0.1f64..0.15),
        ) {
            let t_profile = Profile::new(&[
                Step { at: 0.45, rise, run: Some(0.12) },
                Step { at: 0.57, rise: second, run: None },
            ]);
            let u = nalgebra::Vector3::new(ux, uy, uz);
            prop_assume!(u.norm() > 0.1);
            let u = u.normalize();
            let (pivot, path) = (V2::new(px, pz), V2::new(gx, gz));
            let seg = MovingSegment { pivot, path, slack, dir: V2::new(u.x, u.z), len, turn };
            prop_assume!(t_profile.moving_segment_clear(&seg, least));
            // Two axes normal to the direction, and the axes between them.
            let e1 = u.cross(&nalgebra::Vector3::x()).try_normalize(1e-6)
                .unwrap_or_else(|| u.cross(&nalgebra::Vector3::y()).normalize());
            let e2 = u.cross(&e1);
            for k in 0..12 {
                let phi = k as f64 * std::f64::consts::PI / 6.0;
                let axis = nalgebra::Unit::new_normalize(e1 * phi.cos() + e2 * phi.sin());
                for amount in [0.5, 1.0] {
                    let turned = nalgebra::UnitQuaternion::from_axis_angle(&axis, amount * turn) * u;
                    for o in 0..9 {
                        let off = if o == 8 {
                            V2::zeros()
                        } else {
                            let a = o as f64 * std::f64::consts::PI / 4.0;
                            V2::new(a.cos(), a.sin()) * slack
                        };
                        for lambda in [0.0, 0.5, 1.0] {
                            for along in [0.0, 0.25, 0.5, 0.75, 1.0] {
                                let q = pivot + path * lambda + off
                                    + V2::new(turned.x, turned.z) * (along * len);
                                let d = t_profile.segment_distance(q, q);
                                prop_assert!(d > least, "distance {d}, least {least}");
                            }
                        }
                    }
                }
            }
        }
    }

    /// A shank standing on a tread is clear of it by the tread's face while its turn is below
    /// its direction's upward component; beyond, refused (the bound is per component).
    #[test]
    fn a_standing_shank_turning_less_than_its_elevation_clears_its_tread() {
        let t = Profile::new(&[Step {
            at: 0.5,
            rise: 0.127,
            run: None,
        }]);
        let (r, least) = (0.008, 0.0069);
        let foot = V2::new(0.3, r);
        let pivoting = |dir: V2, len: f64, turn: f64| MovingSegment {
            pivot: foot,
            path: V2::zeros(),
            slack: 0.0,
            dir,
            len,
            turn,
        };
        let up = V2::new(0.5, 0.866);
        assert!(t.moving_segment_clear(&pivoting(up, 0.1143, 0.5), least));
        assert!(!t.moving_segment_clear(&pivoting(up, 0.1143, 0.9), least));
        // Towards the riser, 0.2 m ahead: clear for a short segment, not for one reaching it.
        let ahead = V2::new(1.0, 0.0);
        assert!(t.moving_segment_clear(&pivoting(ahead, 0.1, 0.0), least));
        assert!(!t.moving_segment_clear(&pivoting(ahead, 0.25, 0.0), least));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_without_run_is_flat_from_there_on() {
        let t = Profile::new(&[Step {
            at: 0.5,
            rise: 0.127,
            run: None,
        }]);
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
        let t = Profile::new(&steps);
        assert_eq!(t.height_at(1.1), 0.1);
        assert!((t.height_at(1.3) - 0.2).abs() < 1e-12);
        // The second tread ends at 1.4 and returns to the level before it (0.1).
        assert!((t.height_at(1.5) - 0.1).abs() < 1e-12);
    }
}

#[cfg(test)]
mod distance_tests {
    use super::*;

    #[test]
    fn a_thigh_clear_of_a_riser_is_as_far_as_it_is() {
        // A 5 in riser at 0.508: a vertical segment 13 mm before it, reaching below its top.
        let t = Profile::new(&[Step {
            at: 0.508,
            rise: 0.127,
            run: None,
        }]);
        let d = t.segment_distance(V2::new(0.495, 0.05), V2::new(0.495, 0.2));
        assert!((d - 0.013).abs() < 1e-12, "{d}");
        let d = t.segment_distance(V2::new(0.3, 0.05), V2::new(0.6, 0.05));
        assert_eq!(d, 0.0);
        assert_eq!(t.nearest_edge(0.4), Some(0.508));
        assert_eq!(t.tread_at(0.6).x0, 0.508);
    }
}
