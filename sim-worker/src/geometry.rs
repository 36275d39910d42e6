//! Exact double-precision distances in closed form: 2D segments, convex polygons and axis-aligned
//! rectangles (the terrain's profile in the x-z plane), 3D segments against each other and against
//! an oriented box (the body). No iterations, no tolerances inside: callers compare the distances
//! with their own margins, so acceptance is monotonic in every margin.

use nalgebra::{Rotation3, Vector2, Vector3};

/// A point or vector in the x-z plane (`x`, `z`), metres.
pub type V2 = Vector2<f64>;
type V3 = Vector3<f64>;

/// An axis-aligned rectangle in the x-z plane: `x0 <= x <= x1`, `z0 <= z <= z1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub x0: f64,
    pub x1: f64,
    pub z0: f64,
    pub z1: f64,
}

impl Rect {
    fn corners(&self) -> [V2; 4] {
        [
            V2::new(self.x0, self.z0),
            V2::new(self.x1, self.z0),
            V2::new(self.x1, self.z1),
            V2::new(self.x0, self.z1),
        ]
    }
}

/// Distance from point `p` to rectangle `r` (0 inside).
pub fn point_rect_distance(p: V2, r: &Rect) -> f64 {
    let dx = (r.x0 - p.x).max(p.x - r.x1).max(0.0);
    let dz = (r.z0 - p.y).max(p.y - r.z1).max(0.0);
    gap_length(dx, dz)
}

/// `x.hypot(z)` for `x, z >= 0`, the same bits, without the call when one is zero (a point
/// above or beside a rectangle, the common case).
pub fn gap_length(x: f64, z: f64) -> f64 {
    if x == 0.0 {
        z
    } else if z == 0.0 {
        x
    } else {
        x.hypot(z)
    }
}

/// Distance from point `p` to the segment `a`-`b`.
pub fn point_segment_distance(p: V2, a: V2, b: V2) -> f64 {
    let d = b - a;
    let len2 = d.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + d * t - p).norm()
}

/// Whether the segment `a`-`b` meets the rectangle (Liang-Barsky clipping).
fn segment_meets_rect(a: V2, b: V2, r: &Rect) -> bool {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-d.x, a.x - r.x0),
        (d.x, r.x1 - a.x),
        (-d.y, a.y - r.z0),
        (d.y, r.z1 - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Exact distance from the segment `a`-`b` to rectangle `r`: zero when they meet, otherwise the
/// least of the endpoints' distances to the rectangle and the corners' distances to the segment.
pub fn segment_rect_distance(a: V2, b: V2, r: &Rect) -> f64 {
    if segment_meets_rect(a, b, r) {
        return 0.0;
    }
    let mut d = point_rect_distance(a, r).min(point_rect_distance(b, r));
    let (lo, hi) = (a.inf(&b), a.sup(&b));
    for c in r.corners() {
        // A corner farther than `d` from the segment's bounding box is farther than `d` from
        // the segment: it cannot lower the minimum.
        if c.x < lo.x - d || c.x > hi.x + d || c.y < lo.y - d || c.y > hi.y + d {
            continue;
        }
        d = d.min(point_segment_distance(c, a, b));
    }
    d
}

/// A convex hull's vertices (inline up to 10: a body box's outline, or six feet).
pub type Hull = smallvec::SmallVec<[V2; 10]>;

/// The convex hull of `pts` in counter-clockwise order (Andrew's monotone chain); collinear and
/// repeated points are dropped.
pub fn convex_hull(pts: &mut [V2]) -> Hull {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    // The chains on a plain buffer, on the stack for the few points hulls here have (an inline
    // vector's length checks on every index and push cost more than the arithmetic): at most
    // `2 n` points are ever on them.
    let mut small = [V2::zeros(); 2 * SMALL_HULL];
    let mut large = Vec::new();
    let chain = if pts.len() <= SMALL_HULL {
        &mut small[..]
    } else {
        large.resize(2 * pts.len(), V2::zeros());
        &mut large[..]
    };
    let len = monotone_chains(pts, chain);
    Hull::from_slice(&chain[..len])
}

/// Andrew's lower then upper chain of the sorted `pts` into `chain` (at least `2 n` long);
/// returns how many points the hull has.
fn monotone_chains(pts: &[V2], chain: &mut [V2]) -> usize {
    let cross = |o: V2, a: V2, b: V2| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    let mut len = 0;
    for pass in 0..2 {
        let start = len;
        for k in 0..pts.len() {
            let p = if pass == 0 {
                pts[k]
            } else {
                pts[pts.len() - 1 - k]
            };
            while len >= start + 2 && cross(chain[len - 2], chain[len - 1], p) <= 0.0 {
                len -= 1;
            }
            chain[len] = p;
            len += 1;
        }
        len = len.saturating_sub(1);
    }
    len
}

/// Hulls of up to this many points are built on the stack ([`convex_hull`]).
const SMALL_HULL: usize = 8;

/// Signed distance between a convex polygon (counter-clockwise, as from [`convex_hull`]) and a
/// rectangle: the gap when they are apart, minus the least penetration depth over the separating
/// axes (the rectangle's two and the polygon's edge normals) when they overlap.
pub fn polygon_rect_signed_distance(poly: &[V2], r: &Rect) -> f64 {
    if poly.is_empty() {
        return f64::INFINITY;
    }
    // Overlap along each candidate axis; a positive gap on any axis means they are apart.
    let mut least_overlap = f64::INFINITY;
    let mut apart = false;
    let axis_overlap = |n: V2, least: &mut f64| {
        let (mut plo, mut phi) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in poly {
            let s = p.dot(&n);
            plo = plo.min(s);
            phi = phi.max(s);
        }
        let (mut rlo, mut rhi) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in r.corners() {
            let s = c.dot(&n);
            rlo = rlo.min(s);
            rhi = rhi.max(s);
        }
        let overlap = phi.min(rhi) - plo.max(rlo);
        if overlap < 0.0 {
            true
        } else {
            *least = least.min(overlap);
            false
        }
    };
    for n in [V2::new(1.0, 0.0), V2::new(0.0, 1.0)] {
        apart |= axis_overlap(n, &mut least_overlap);
    }
    for k in 0..poly.len() {
        let e = poly[(k + 1) % poly.len()] - poly[k];
        let len = e.norm();
        if len > 0.0 {
            apart |= axis_overlap(V2::new(e.y, -e.x) / len, &mut least_overlap);
        }
    }
    if !apart {
        return -least_overlap;
    }
    let mut d = f64::INFINITY;
    for k in 0..poly.len() {
        d = d.min(segment_rect_distance(
            poly[k],
            poly[(k + 1) % poly.len()],
            r,
        ));
    }
    if poly.len() == 1 {
        d = point_rect_distance(poly[0], r);
    }
    d
}

/// Distance between the 3D segments `p1`-`q1` and `p2`-`q2` (Ericson, *Real-Time Collision
/// Detection*, 5.1.9), closed form.
pub fn segment_segment_distance(p1: &V3, q1: &V3, p2: &V3, q2: &V3) -> f64 {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let (s, t);
    if a <= f64::EPSILON * f64::EPSILON && e <= f64::EPSILON * f64::EPSILON {
        return r.norm();
    }
    if a <= f64::EPSILON * f64::EPSILON {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= f64::EPSILON * f64::EPSILON {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    ((p1 + d1 * s) - (p2 + d2 * t)).norm()
}

/// An oriented box: centre, orientation and half extents.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obb {
    pub centre: V3,
    /// Its orientation as a matrix (every test turns points into the box's frame).
    pub rot: Rotation3<f64>,
    pub half: V3,
}

impl Obb {
    /// The point `p` (world) in the box's frame: from its centre, along its axes.
    pub fn local(&self, p: &V3) -> V3 {
        self.rot.inverse_transform_vector(&(p - self.centre))
    }

    /// The eight corners, world frame.
    pub fn corners(&self) -> [V3; 8] {
        let mut out = [V3::zeros(); 8];
        for (k, c) in out.iter_mut().enumerate() {
            let s = |bit: usize| if k & bit == 0 { -1.0 } else { 1.0 };
            *c = self.centre
                + self.rot * V3::new(s(1) * self.half.x, s(2) * self.half.y, s(4) * self.half.z);
        }
        out
    }
}

/// How far past a threshold (metres) a bounding box's gap must be for a distance test to be
/// skipped: far more than the distances' rounding, far less than anything they measure.
const CULL_SLACK: f64 = 1e-12;

/// Whether the 3D segment `a`-`b` comes closer than `r` to the oriented box: the same answer as
/// `segment_obb_distance(a, b, obb) < r`, with cheap early answers (the segment's bounding box
/// in the box's frame, then its endpoints) before the exact test, and each of the box's edges
/// measured only when the segment's bounding box comes within `r` of it.
pub fn segment_obb_within(a: &V3, b: &V3, obb: &Obb, r: f64) -> bool {
    let (pa, pb) = (obb.local(a), obb.local(b));
    let h = obb.half;
    // The segment's bounding box and its gap from the box's along each axis.
    let (mut lo, mut hi, mut gap) = ([0.0; 3], [0.0; 3], [0.0; 3]);
    let mut gap2 = 0.0;
    for k in 0..3 {
        lo[k] = pa[k].min(pb[k]);
        hi[k] = pa[k].max(pb[k]);
        gap[k] = (lo[k] - h[k]).max(-h[k] - hi[k]).max(0.0);
        gap2 += gap[k] * gap[k];
    }
    // A bounding box's gap is at most the distance; its square is compared a picometre past
    // `r`, so that rounding never culls what the exact distance would find within.
    let rr = (r + CULL_SLACK) * (r + CULL_SLACK);
    let cull = r > 0.0;
    if cull && gap2 >= rr {
        return false;
    }
    if local_segment_meets_box(&pa, &pb, &h) {
        return 0.0 < r;
    }
    if local_point_box(&pa, &h) < r || local_point_box(&pb, &h) < r {
        return true;
    }
    // An edge along `axis` at `u`, `v`: its bounding box against the segment's.
    let beyond = |k: usize, at: f64| (lo[k] - at).max(at - hi[k]).max(0.0);
    box_edges(&h).any(|(axis, e0, e1)| {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        let (g, gu, gv) = (gap[axis], beyond(u, e0[u]), beyond(v, e0[v]));
        (!cull || g * g + gu * gu + gv * gv < rr)
            && segment_segment_distance(&pa, &pb, &e0, &e1) < r
    })
}

/// Whether the segment `pa`-`pb` (in a box's frame, half extents `h`) enters the box: slab
/// clipping.
fn local_segment_meets_box(pa: &V3, pb: &V3, h: &V3) -> bool {
    let d = pb - pa;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..3 {
        if d[k] == 0.0 {
            if pa[k] < -h[k] || pa[k] > h[k] {
                return false;
            }
        } else {
            let (mut ta, mut tb) = ((-h[k] - pa[k]) / d[k], (h[k] - pa[k]) / d[k]);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Distance from the point `p` (in a box's frame, half extents `h`) to the box.
fn local_point_box(p: &V3, h: &V3) -> f64 {
    let mut s = 0.0;
    for k in 0..3 {
        let e = (p[k].abs() - h[k]).max(0.0);
        s += e * e;
    }
    s.sqrt()
}

/// The twelve edges of the box of half extents `h` (its own frame): (axis, start, end).
fn box_edges(h: &V3) -> impl Iterator<Item = (usize, V3, V3)> + '_ {
    (0..3).flat_map(move |axis| {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)].map(move |(su, sv)| {
            let mut e0 = V3::zeros();
            e0[axis] = -h[axis];
            e0[u] = su * h[u];
            e0[v] = sv * h[v];
            let mut e1 = e0;
            e1[axis] = h[axis];
            (axis, e0, e1)
        })
    })
}

/// Distance from the 3D segment `a`-`b` to the oriented box (0 when they meet). Exact: when apart,
/// the closest pair involves an endpoint of the segment or an edge of the box (a segment parallel
/// to a face is as close at an endpoint or where it crosses above an edge).
pub fn segment_obb_distance(a: &V3, b: &V3, obb: &Obb) -> f64 {
    let (pa, pb) = (obb.local(a), obb.local(b));
    let h = obb.half;
    if local_segment_meets_box(&pa, &pb, &h) {
        return 0.0;
    }
    let best = local_point_box(&pa, &h).min(local_point_box(&pb, &h));
    box_edges(&h).fold(best, |best, (_, e0, e1)| {
        best.min(segment_segment_distance(&pa, &pb, &e0, &e1))
    })
}

#[cfg(test)]
mod tests {
    /// The chains on an inline vector (how hulls were built before the stack buffer), the
    /// reference for the buffer's property.
    fn hull_chains(mut pts: Vec<super::V2>) -> super::Hull {
        use super::{Hull, V2};
        pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
        let cross = |o: V2, a: V2, b: V2| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
        let mut hull = Hull::new();
        for pass in 0..2 {
            let start = hull.len();
            let order: Vec<V2> = if pass == 0 {
                pts.clone()
            } else {
                pts.iter().rev().copied().collect()
            };
            for p in order {
                while hull.len() >= start + 2
                    && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
                {
                    hull.pop();
                }
                hull.push(p);
            }
            hull.pop();
        }
        hull
    }

    proptest::proptest! {
        /// Hulls on the buffer (on the stack up to eight points, past them on the heap) are the
        /// inline vector's, bit for bit: on a coarse lattice, so that collinear and repeated
        /// points are common.
        #[test]
        fn small_hulls_match_the_general_chains(
            raw in proptest::collection::vec((-3i8..3, -3i8..3), 0..12),
        ) {
            let pts: Vec<super::V2> = raw
                .iter()
                .map(|&(x, y)| super::V2::new(f64::from(x) * 0.5, f64::from(y) / 3.0))
                .collect();
            let bits = |v: &[super::V2]| v.iter().map(|p| (p.x.to_bits(), p.y.to_bits())).collect::<Vec<_>>();
            let mut a = pts.clone();
            let ours = super::convex_hull(&mut a);
            let general = hull_chains(pts);
            proptest::prop_assert_eq!(bits(&ours), bits(&general));
        }
    }

    use super::*;

    fn rect() -> Rect {
        Rect {
            x0: 0.0,
            x1: 1.0,
            z0: -1.0,
            z1: 0.0,
        }
    }

    #[test]
    fn segment_above_a_rectangle_is_as_far_as_its_lowest_point() {
        let d = segment_rect_distance(V2::new(0.2, 0.3), V2::new(0.8, 0.1), &rect());
        assert!((d - 0.1).abs() < 1e-15, "{d}");
    }

    #[test]
    fn segment_beside_a_corner_is_as_far_as_the_corner() {
        // A vertical segment 13 mm to the left of a riser's top corner.
        let d = segment_rect_distance(V2::new(-0.013, -0.05), V2::new(-0.013, 0.2), &rect());
        assert!((d - 0.013).abs() < 1e-15, "{d}");
        // A diagonal passing the corner at distance 0.2 / sqrt(2).
        let d = segment_rect_distance(V2::new(-0.2, 0.0), V2::new(0.0, 0.2), &rect());
        assert!(
            (d - 0.2 * std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15,
            "{d}"
        );
    }

    #[test]
    fn crossing_segments_meet() {
        assert_eq!(
            segment_rect_distance(V2::new(-1.0, -0.5), V2::new(2.0, -0.5), &rect()),
            0.0
        );
    }

    #[test]
    fn polygon_distance_and_penetration() {
        let mut sq = [
            V2::new(0.2, 0.1),
            V2::new(0.4, 0.1),
            V2::new(0.4, 0.3),
            V2::new(0.2, 0.3),
        ];
        let hull = convex_hull(&mut sq);
        assert_eq!(hull.len(), 4);
        assert!((polygon_rect_signed_distance(&hull, &rect()) - 0.1).abs() < 1e-15);
        let mut low = [
            V2::new(0.2, -0.02),
            V2::new(0.4, -0.02),
            V2::new(0.4, 0.3),
            V2::new(0.2, 0.3),
        ];
        let hull = convex_hull(&mut low);
        assert!((polygon_rect_signed_distance(&hull, &rect()) + 0.02).abs() < 1e-15);
    }

    #[test]
    fn segment_segment_closed_form() {
        let d = segment_segment_distance(
            &V3::new(0.0, 0.0, 0.0),
            &V3::new(1.0, 0.0, 0.0),
            &V3::new(0.5, 0.3, -1.0),
            &V3::new(0.5, 0.3, 1.0),
        );
        assert!((d - 0.3).abs() < 1e-15);
        let parallel = segment_segment_distance(
            &V3::new(0.0, 0.0, 0.0),
            &V3::new(1.0, 0.0, 0.0),
            &V3::new(2.0, 0.1, 0.0),
            &V3::new(3.0, 0.1, 0.0),
        );
        assert!((parallel - (1.0f64 + 0.01).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn segment_against_a_turned_box() {
        let obb = Obb {
            centre: V3::zeros(),
            rot: Rotation3::from_axis_angle(&V3::z_axis(), std::f64::consts::FRAC_PI_4),
            half: V3::new(1.0, 1.0, 1.0),
        };
        // A vertical segment off the box's turned corner along x.
        let x = std::f64::consts::SQRT_2 + 0.5;
        let d = segment_obb_distance(&V3::new(x, 0.0, -0.5), &V3::new(x, 0.0, 0.5), &obb);
        assert!((d - 0.5).abs() < 1e-12, "{d}");
        let inside = segment_obb_distance(&V3::new(0.0, 0.0, 0.0), &V3::new(5.0, 0.0, 0.0), &obb);
        assert_eq!(inside, 0.0);
        // Over a face, parallel to it.
        let d = segment_obb_distance(&V3::new(-0.2, 0.0, 1.3), &V3::new(0.2, 0.0, 1.3), &obb);
        assert!((d - 0.3).abs() < 1e-12, "{d}");
    }
}

#[cfg(test)]
mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The early answers of `segment_obb_within` never differ from the exact distance.
        #[test]
        fn within_agrees_with_the_distance(
            a in proptest::array::uniform3(-2.0f64..2.0),
            b in proptest::array::uniform3(-2.0f64..2.0),
            angle in -3.2f64..3.2,
            r in 0.0f64..0.5,
        ) {
            let obb = Obb {
                centre: V3::new(0.1, -0.2, 0.3),
                rot: Rotation3::from_axis_angle(&V3::y_axis(), angle),
                half: V3::new(0.5, 0.25, 0.3),
            };
            let (a, b) = (V3::from(a), V3::from(b));
            prop_assert_eq!(segment_obb_within(&a, &b, &obb, r), segment_obb_distance(&a, &b, &obb) < r);
        }

        /// Each edge measured only when the segment's bounding box comes near it gives the
        /// exact distance's answer at the distance itself and a hair either side, however the
        /// box is turned.
        #[test]
        fn within_agrees_with_the_distance_at_the_distance(
            a in proptest::array::uniform3(-1.0f64..1.0),
            b in proptest::array::uniform3(-1.0f64..1.0),
            axis in proptest::array::uniform3(-1.0f64..1.0),
            angle in -3.2f64..3.2,
        ) {
            let axis = nalgebra::Unit::try_new(V3::from(axis), 1e-6);
            prop_assume!(axis.is_some());
            let obb = Obb {
                centre: V3::new(0.1, -0.2, 0.3),
                rot: Rotation3::from_axis_angle(&axis.expect("an axis"), angle),
                half: V3::new(0.5, 0.25, 0.3),
            };
            let (a, b) = (V3::from(a), V3::from(b));
            let d = segment_obb_distance(&a, &b, &obb);
            for r in [d, d + 1e-9, d - 1e-9, d.next_up()] {
                prop_assert_eq!(segment_obb_within(&a, &b, &obb, r), d < r, "r {} d {}", r, d);
            }
        }
    }
}
