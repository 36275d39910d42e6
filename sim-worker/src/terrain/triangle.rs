//! Triangles in 3D: closest points and distances to points and segments, and the exact height
//! at which a falling sphere first touches one (a foot descending onto the terrain). Closed form
//! in f64 (Ericson, *Real-Time Collision Detection*, 5.1.5 and 5.1.9), no iteration.

use crate::geometry::segment_segment_distance;
use crate::kinematics::V3;

/// A triangle with its unit normal (counter-clockwise seen from the side it points to).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tri {
    pub v: [V3; 3],
    pub n: V3,
}

impl Tri {
    /// The triangle `a`, `b`, `c`; `None` when degenerate.
    pub fn new(a: V3, b: V3, c: V3) -> Option<Tri> {
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        (len > 1e-15).then(|| Tri {
            v: [a, b, c],
            n: n / len,
        })
    }

    /// The lowest and highest corner along `k` (0 x, 1 y, 2 z).
    pub fn span(&self, k: usize) -> (f64, f64) {
        let [a, b, c] = self.v;
        (a[k].min(b[k]).min(c[k]), a[k].max(b[k]).max(c[k]))
    }
}

/// The point of the triangle closest to `p`.
pub fn closest_point(p: &V3, t: &Tri) -> V3 {
    let [a, b, c] = t.v;
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Distance from `p` to the triangle.
pub fn point_triangle_distance(p: &V3, t: &Tri) -> f64 {
    (p - closest_point(p, t)).norm()
}

/// Whether the segment `p`-`q` meets the triangle (touching counts).
pub fn segment_meets_triangle(p: &V3, q: &V3, t: &Tri) -> bool {
    let [a, b, c] = t.v;
    let dp = t.n.dot(&(p - a));
    let dq = t.n.dot(&(q - a));
    if (dp > 0.0 && dq > 0.0) || (dp < 0.0 && dq < 0.0) {
        return false;
    }
    if dp == dq {
        // In the triangle's plane: it meets the triangle only where it meets an edge or lies
        // inside, which the distances of the caller settle (an endpoint inside is at 0).
        return false;
    }
    let s = dp / (dp - dq);
    let x = p + (q - p) * s;
    // Inside: the same side of every edge as the normal says.
    let inside = |u: &V3, v: &V3| (v - u).cross(&(x - u)).dot(&t.n) >= 0.0;
    inside(&a, &b) && inside(&b, &c) && inside(&c, &a)
}

/// Distance from the segment `p`-`q` to the triangle: 0 when they meet, else the least of its
/// endpoints to the triangle and of the segment to the triangle's edges (the closest pair of a
/// segment and a triangle apart is one of these).
pub fn segment_triangle_distance(p: &V3, q: &V3, t: &Tri) -> f64 {
    if segment_meets_triangle(p, q, t) {
        return 0.0;
    }
    let [a, b, c] = t.v;
    point_triangle_distance(p, t)
        .min(point_triangle_distance(q, t))
        .min(segment_segment_distance(p, q, &a, &b))
        .min(segment_segment_distance(p, q, &b, &c))
        .min(segment_segment_distance(p, q, &c, &a))
}

/// Where a sphere of radius `r` falling along the vertical line through (`x`, `y`) first
/// touches the triangle: the centre's height and the touching point, or `None` when it falls
/// past. The first touch is the highest among the face (either side: from above),
/// the edges and the corners.
pub fn sphere_drop(x: f64, y: f64, r: f64, t: &Tri) -> Option<(f64, V3)> {
    let mut best: Option<(f64, V3)> = None;
    let mut take = |z: f64, at: V3| {
        if best.is_none_or(|(b, _)| z > b) {
            best = Some((z, at));
        }
    };
    let [a, b, c] = t.v;
    // The face: the centre r along the normal from the plane, its foot inside the triangle.
    let up = if t.n.z < 0.0 { -t.n } else { t.n };
    if up.z > 1e-12 {
        let z = a.z + (r - up.x * (x - a.x) - up.y * (y - a.y)) / up.z;
        let foot = V3::new(x, y, z) - up * r;
        let inside = |u: &V3, v: &V3| (v - u).cross(&(foot - u)).dot(&t.n) >= 0.0;
        if inside(&a, &b) && inside(&b, &c) && inside(&c, &a) {
            take(z, foot);
        }
    }
    // The edges' cylinders: |w|^2 - (w.u)^2 = r^2 in the centre's height, the touch inside the
    // edge.
    for (p, q) in [(a, b), (b, c), (c, a)] {
        let d = q - p;
        let len = d.norm();
        let u = d / len;
        let (wx, wy) = (x - p.x, y - p.y);
        let qa = 1.0 - u.z * u.z;
        if qa > 1e-12 {
            let k = wx * u.x + wy * u.y;
            let qb = -2.0 * k * u.z;
            let qc = wx * wx + wy * wy - k * k - r * r;
            let disc = qb * qb - 4.0 * qa * qc;
            if disc >= 0.0 {
                let s = (-qb + disc.sqrt()) / (2.0 * qa);
                let along = k + s * u.z;
                if (0.0..=len).contains(&along) {
                    take(p.z + s, p + u * along);
                }
            }
        }
    }
    // The corners' spheres.
    for v in [a, b, c] {
        let h2 = (x - v.x).powi(2) + (y - v.y).powi(2);
        if h2 <= r * r {
            take(v.z + (r * r - h2).sqrt(), v);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat() -> Tri {
        Tri::new(
            V3::new(0.0, 0.0, 0.0),
            V3::new(1.0, 0.0, 0.0),
            V3::new(0.0, 1.0, 0.0),
        )
        .unwrap()
    }

    #[test]
    fn a_sphere_rests_on_a_face_at_its_radius() {
        let (z, at) = sphere_drop(0.2, 0.2, 0.01, &flat()).unwrap();
        assert!((z - 0.01).abs() < 1e-15);
        assert!((at - V3::new(0.2, 0.2, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn a_sphere_beside_an_edge_rests_on_the_edge() {
        // 6 mm beyond the hypotenuse's corner (1, 0) along x: the corner's sphere.
        let (z, at) = sphere_drop(1.006, 0.0, 0.01, &flat()).unwrap();
        assert!((z - 0.008).abs() < 1e-12, "{z}");
        assert_eq!(at, V3::new(1.0, 0.0, 0.0));
        // Beyond the edge along -y, over its middle: the edge's cylinder.
        let (z, _) = sphere_drop(0.5, -0.006, 0.01, &flat()).unwrap();
        assert!((z - 0.008).abs() < 1e-12, "{z}");
        assert!(sphere_drop(0.5, -0.011, 0.01, &flat()).is_none());
    }

    #[test]
    fn a_segment_through_the_face_meets_it() {
        let t = flat();
        let d = segment_triangle_distance(&V3::new(0.2, 0.2, -1.0), &V3::new(0.2, 0.2, 1.0), &t);
        assert_eq!(d, 0.0);
        let d = segment_triangle_distance(&V3::new(0.2, 0.2, 0.3), &V3::new(0.4, 0.2, 0.5), &t);
        assert!((d - 0.3).abs() < 1e-15);
        let d = segment_triangle_distance(&V3::new(2.0, 0.0, 0.0), &V3::new(2.0, 1.0, 0.0), &t);
        assert!((d - 1.0).abs() < 1e-15, "{d}");
    }
}

#[cfg(test)]
mod properties {
    use super::*;
    use proptest::prelude::*;

    fn v3() -> impl Strategy<Value = V3> {
        proptest::array::uniform3(-1.0f64..1.0).prop_map(V3::from)
    }

    proptest! {
        /// The segment's distance is no more than that of any point sampled on it, and within
        /// the sampling's reach of the least of them.
        #[test]
        fn segment_distance_agrees_with_sampling(a in v3(), b in v3(), c in v3(), p in v3(), q in v3()) {
            let Some(t) = Tri::new(a, b, c) else { return Ok(()) };
            let d = segment_triangle_distance(&p, &q, &t);
            let n = 400;
            let mut least = f64::INFINITY;
            for k in 0..=n {
                let s = p + (q - p) * (k as f64 / n as f64);
                least = least.min(point_triangle_distance(&s, &t));
            }
            prop_assert!(d <= least + 1e-12, "{d} > {least}");
            prop_assert!(least - d <= (q - p).norm() / n as f64 + 1e-12, "{d} << {least}");
        }

        /// The closest point is no farther than any point of the triangle sampled.
        #[test]
        fn closest_point_is_closest(a in v3(), b in v3(), c in v3(), p in v3(), u in 0.0f64..1.0, w in 0.0f64..1.0) {
            let Some(t) = Tri::new(a, b, c) else { return Ok(()) };
            let (u, w) = if u + w > 1.0 { (1.0 - u, 1.0 - w) } else { (u, w) };
            let s = a + (b - a) * u + (c - a) * w;
            prop_assert!(point_triangle_distance(&p, &t) <= (p - s).norm() + 1e-12);
        }

        /// A dropped sphere touches the triangle and no higher centre does.
        #[test]
        fn a_dropped_sphere_just_touches(a in v3(), b in v3(), c in v3(), x in -1.0f64..1.0, y in -1.0f64..1.0, r in 0.001f64..0.3) {
            let Some(t) = Tri::new(a, b, c) else { return Ok(()) };
            match sphere_drop(x, y, r, &t) {
                Some((z, _)) => {
                    let d = point_triangle_distance(&V3::new(x, y, z), &t);
                    prop_assert!((d - r).abs() < 1e-9, "touch at {d}, r {r}");
                    for k in 1..=50 {
                        let above = V3::new(x, y, z + k as f64 * 0.05);
                        prop_assert!(point_triangle_distance(&above, &t) >= r - 1e-9);
                    }
                }
                None => {
                    // The vertical line stays more than r from the triangle.
                    let lo = V3::new(x, y, -10.0);
                    let hi = V3::new(x, y, 10.0);
                    prop_assert!(segment_triangle_distance(&lo, &hi, &t) >= r - 1e-9);
                }
            }
        }
    }
}
