//! Support: static stability (the centre of mass inside the support polygon) and contact forces
//! that only push. A stance is free of actuator saturation when *some* distribution of pushing
//! contact forces, each inside the friction cone, balances the robot with every joint torque within
//! its limit.
//!
//! The test is exact and cheap in the common case: vertical forces first (they lie inside any
//! friction cone, so a vertical distribution within the limits settles it): with three feet the
//! equations have one solution; with four, the solutions form a line f0 + t v and every constraint
//! is an interval of t. Only when no vertical distribution works, or with more than four feet, a
//! small linear program over forces in the friction pyramid (inscribed in the cone) and all six
//! equilibrium equations decides. Either way the distribution reported is the one that minimises
//! the largest torque ratio.

use crate::geometry::{Hull, V2};
use crate::kinematics::V3;
use crate::lp::{Row, minimise};

/// A standing foot: where it pushes, and how its leg's joint torques depend on the push.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Foot {
    /// Contact point, world frame.
    pub at: V3,
    /// Joint `j`'s torque is `w[j] . F + g[j]` for a contact force `F` (newtons).
    pub w: [V3; 3],
    /// Torques holding the leg's own segments, newton metres.
    pub g: [f64; 3],
    /// The terrain's normal at the contact (unit): the axis of its friction cone.
    pub normal: V3,
}

/// The accepted (or, when none is feasible, the least saturated) distribution of contact forces.
#[derive(Clone, Debug, PartialEq)]
pub struct Loads {
    /// Whether every joint of every supporting leg is within its limit.
    pub feasible: bool,
    /// Force at each foot, in the order given, newtons.
    pub forces: Forces,
    /// The largest |torque| / limit over the supporting legs' joints.
    pub max_torque_ratio: f64,
    /// The least vertical contact force, newtons.
    pub min_force: f64,
}

/// Forces at the feet (inline for up to six).
pub type Forces = smallvec::SmallVec<[V3; 6]>;

/// Signed distance of `com` (projected on x-y) inside the convex hull of the support points;
/// negative outside, `-inf` with fewer than three points or a degenerate hull.
pub fn support_margin(support: &[V3], com: &V3) -> f64 {
    support_hull(support).map_or(f64::NEG_INFINITY, |hull| hull_margin(&hull, com))
}

/// The support polygon: the convex hull (x-y, counter-clockwise) of the support points, `None`
/// with fewer than three points or a degenerate hull.
pub fn support_hull(support: &[V3]) -> Option<Hull> {
    if support.len() < 3 {
        return None;
    }
    let mut pts: smallvec::SmallVec<[V2; 8]> = support.iter().map(|p| V2::new(p.x, p.y)).collect();
    let hull = crate::geometry::convex_hull(&mut pts);
    (hull.len() >= 3).then_some(hull)
}

/// Signed distance of `com` (projected on x-y) inside a support polygon from [`support_hull`].
pub fn hull_margin(hull: &[V2], com: &V3) -> f64 {
    let mut margin = f64::INFINITY;
    for k in 0..hull.len() {
        let a = hull[k];
        let b = hull[(k + 1) % hull.len()];
        let e = b - a;
        let len = e.norm();
        if len < 1e-12 {
            continue;
        }
        let cross = e.x * (com.y - a.y) - e.y * (com.x - a.x);
        margin = margin.min(cross / len);
    }
    margin
}

/// Distributes `weight` (newtons, acting at `com`) over `feet`. `limits` are the joint torque
/// limits (hip yaw, hip pitch, knee); `mu` the friction coefficient.
pub fn distribute(feet: &[Foot], com: &V3, weight: f64, limits: [f64; 3], mu: f64) -> Loads {
    let vertical = match feet.len() {
        3 => vertical_three(feet, com, weight, limits),
        4 => vertical_four(feet, com, weight, limits),
        _ => None,
    };
    match vertical {
        Some(l) if l.feasible => l,
        vertical => with_friction(feet, com, weight, limits, mu)
            .or(vertical)
            .unwrap_or_else(|| unreachable_loads(feet.len())),
    }
}

/// What is reported when no distribution with pushing forces balances the robot at all.
fn unreachable_loads(n: usize) -> Loads {
    Loads {
        feasible: false,
        forces: smallvec::smallvec![V3::zeros(); n],
        max_torque_ratio: f64::INFINITY,
        min_force: f64::NEG_INFINITY,
    }
}

// `j` indexes three parallel arrays (axes of w, torques g, limits).
#[allow(clippy::needless_range_loop)]
fn ratio_of(feet: &[Foot], fz: &[f64], limits: [f64; 3]) -> f64 {
    let mut worst = 0.0f64;
    for (f, &z) in feet.iter().zip(fz) {
        for j in 0..3 {
            worst = worst.max((f.w[j].z * z + f.g[j]).abs() / limits[j]);
        }
    }
    worst
}

fn loads_of(fz: &[f64], ratio: f64) -> Loads {
    Loads {
        feasible: ratio <= 1.0 && fz.iter().all(|&f| f >= 0.0),
        forces: fz.iter().map(|&f| V3::new(0.0, 0.0, f)).collect(),
        max_torque_ratio: ratio,
        min_force: fz.iter().copied().fold(f64::INFINITY, f64::min),
    }
}

/// Three feet: the one vertical solution (Cramer's rule on the three equilibrium equations).
fn vertical_three(feet: &[Foot], com: &V3, weight: f64, limits: [f64; 3]) -> Option<Loads> {
    let col = |f: &Foot| V3::new(1.0, f.at.x - com.x, f.at.y - com.y);
    let (a, b, c) = (col(&feet[0]), col(&feet[1]), col(&feet[2]));
    let det = a.dot(&b.cross(&c));
    if det.abs() < 1e-12 {
        return None;
    }
    let rhs = V3::new(weight, 0.0, 0.0);
    let fz = [
        rhs.dot(&b.cross(&c)) / det,
        a.dot(&rhs.cross(&c)) / det,
        a.dot(&b.cross(&rhs)) / det,
    ];
    Some(loads_of(&fz, ratio_of(feet, &fz, limits)))
}

/// Four feet: f = f0 + t v over the interval of t where every force pushes and every torque is
/// within its limit; the t that minimises the largest torque ratio (a convex, piecewise linear
/// function of t, minimised exactly by [`minimise_convex`]).
fn vertical_four(feet: &[Foot], com: &V3, weight: f64, limits: [f64; 3]) -> Option<Loads> {
    let cols: [V3; 4] = std::array::from_fn(|i| {
        let f = &feet[i];
        V3::new(1.0, f.at.x - com.x, f.at.y - com.y)
    });
    // Null vector of the 3 x 4 matrix: signed 3 x 3 minors.
    let minor = |i: usize, j: usize, k: usize| cols[i].dot(&cols[j].cross(&cols[k]));
    let v = [
        minor(1, 2, 3),
        -minor(0, 2, 3),
        minor(0, 1, 3),
        -minor(0, 1, 2),
    ];
    // A particular solution: the minimum-norm one, f0 = A^T (A A^T)^-1 b.
    let mut aat = nalgebra::Matrix3::<f64>::zeros();
    for c in &cols {
        aat += c * c.transpose();
    }
    let inv = aat.try_inverse()?;
    let lambda = inv * V3::new(weight, 0.0, 0.0);
    let f0: [f64; 4] = cols.map(|c| c.dot(&lambda));
    let vn = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if vn < 1e-15 {
        let ratio = ratio_of(feet, &f0, limits);
        return Some(loads_of(&f0, ratio));
    }
    let v: [f64; 4] = v.map(|x| x / vn);
    // Each constraint lo <= alpha + beta t <= hi gives an interval of t.
    fn clamp(span: &mut (f64, f64), alpha: f64, beta: f64, lo: f64, hi: f64) {
        if beta.abs() < 1e-15 {
            if alpha < lo || alpha > hi {
                span.0 = f64::INFINITY;
            }
        } else {
            let (a, b) = ((lo - alpha) / beta, (hi - alpha) / beta);
            span.0 = span.0.max(a.min(b));
            span.1 = span.1.min(a.max(b));
        }
    }
    let mut span = (f64::NEG_INFINITY, f64::INFINITY);
    for i in 0..4 {
        clamp(&mut span, f0[i], v[i], 0.0, f64::INFINITY);
    }
    // The torque terms: alpha_k + beta_k t, scaled by the limit.
    let mut terms = [(0.0, 0.0); 12];
    for (i, f) in feet.iter().enumerate() {
        for j in 0..3 {
            let alpha = (f.w[j].z * f0[i] + f.g[j]) / limits[j];
            let beta = f.w[j].z * v[i] / limits[j];
            terms[i * 3 + j] = (alpha, beta);
        }
    }
    let pushing = span;
    for &(a, b) in &terms {
        clamp(&mut span, a, b, -1.0, 1.0);
    }
    let (tlo, thi) = span;
    let worst = |t: f64| {
        terms
            .iter()
            .map(|&(a, b)| (a + b * t).abs())
            .fold(0.0f64, f64::max)
    };
    let at = |t: f64| -> [f64; 4] { std::array::from_fn(|i| f0[i] + t * v[i]) };
    if tlo <= thi {
        // Feasible: minimise the largest ratio on [tlo, thi].
        let t = minimise_convex(&terms, tlo, thi);
        let fz = at(t);
        return Some(loads_of(&fz, worst(t)));
    }
    // No vertical distribution within the limits; report the least saturated pushing one.
    if pushing.0 <= pushing.1 {
        let (lo, hi) = (pushing.0.max(-1e3 * weight), pushing.1.min(1e3 * weight));
        let t = minimise_convex(&terms, lo, hi);
        let fz = at(t);
        let mut l = loads_of(&fz, worst(t));
        l.feasible = false;
        return Some(l);
    }
    None
}

/// argmin over [lo, hi] of F(t) = max_k |alpha_k + beta_k t|, exactly: F is convex and piecewise
/// linear, the upper envelope of the 2n lines +-(alpha_k + beta_k t). From `lo` the walk follows
/// the envelope rightwards: while the line that rises fastest among those attaining F (its right
/// slope) falls, it jumps to the nearest point where a line of greater slope overtakes it. The
/// slope grows at every jump, so at most 2n jumps; the minimum is the first point where the right
/// slope is not negative, or `hi`.
fn minimise_convex(terms: &[(f64, f64)], lo: f64, hi: f64) -> f64 {
    let line = |k: usize| -> (f64, f64) {
        let (a, b) = terms[k / 2];
        if k.is_multiple_of(2) {
            (a, b)
        } else {
            (-a, -b)
        }
    };
    let lines = 2 * terms.len();
    if lines == 0 || lo >= hi || lo.is_nan() || hi.is_nan() {
        return lo;
    }
    // The active line at `lo`: the largest value, then the largest slope.
    let (mut best, mut a_act, mut b_act) = (f64::NEG_INFINITY, 0.0, f64::NEG_INFINITY);
    for k in 0..lines {
        let (a, b) = line(k);
        let v = a + b * lo;
        if v > best || (v == best && b > b_act) {
            (best, a_act, b_act) = (v, a, b);
        }
    }
    let mut t = lo;
    for _ in 0..=lines {
        if b_act >= 0.0 || !b_act.is_finite() {
            return t;
        }
        // The nearest point right of t where a steeper line reaches the active one.
        let mut next = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
        for k in 0..lines {
            let (a, b) = line(k);
            if b <= b_act {
                continue;
            }
            let x = ((a_act - a) / (b - b_act)).max(t);
            if x < next.0 || (x == next.0 && b > next.1) {
                next = (x, b, a);
            }
        }
        if next.0 >= hi {
            return hi;
        }
        t = next.0;
        (a_act, b_act) = (next.2, next.1);
    }
    t
}

/// The general case: forces in each foot's friction pyramid (|f.t1| + |f.t2| <= mu f.n about its
/// contact's normal n, inscribed in the cone; on level ground |fx| + |fy| <= mu fz),
/// force and moment balance about the centre of mass, every torque within s times its limit;
/// minimises s. `None` when no pushing distribution balances the robot.
// `j` indexes three parallel arrays (axes of w, torques g, limits).
#[allow(clippy::needless_range_loop)]
fn with_friction(feet: &[Foot], com: &V3, weight: f64, limits: [f64; 3], mu: f64) -> Option<Loads> {
    let level: Vec<V3> = if mu > 0.0 {
        vec![
            V3::new(mu, 0.0, 1.0),
            V3::new(-mu, 0.0, 1.0),
            V3::new(0.0, mu, 1.0),
            V3::new(0.0, -mu, 1.0),
        ]
    } else {
        vec![V3::new(0.0, 0.0, 1.0)]
    };
    let k = level.len();
    // Each foot's generators: the level ones turned onto its normal.
    let rays: Vec<Vec<V3>> = feet
        .iter()
        .map(|f| {
            if f.normal == V3::z() {
                level.clone()
            } else {
                let n = f.normal;
                let t1 = if n.x.abs() < 0.9 { V3::x() } else { V3::y() };
                let t1 = (t1 - n * n.dot(&t1)).normalize();
                let t2 = n.cross(&t1);
                level
                    .iter()
                    .map(|g| t1 * g.x + t2 * g.y + n * g.z)
                    .collect()
            }
        })
        .collect();
    let n = feet.len() * k + 1; // lambdas (forces in units of the weight), then s
    let s = n - 1;
    let mut rows: Vec<(Vec<f64>, Row, f64)> = Vec::with_capacity(6 + feet.len() * 6);
    // Force balance (in units of the weight) and moments about the centre of mass (in metres).
    for axis in 0..3 {
        let mut a = vec![0.0; n];
        for (i, gens) in rays.iter().enumerate() {
            for (g, ray) in gens.iter().enumerate() {
                a[i * k + g] = ray[axis];
            }
        }
        rows.push((a, Row::Equal, if axis == 2 { 1.0 } else { 0.0 }));
    }
    for axis in 0..3 {
        let mut a = vec![0.0; n];
        for (i, (f, gens)) in feet.iter().zip(&rays).enumerate() {
            let r = f.at - com;
            for (g, ray) in gens.iter().enumerate() {
                a[i * k + g] = r.cross(ray)[axis];
            }
        }
        rows.push((a, Row::Equal, 0.0));
    }
    for (i, (f, gens)) in feet.iter().zip(&rays).enumerate() {
        for j in 0..3 {
            let mut a = vec![0.0; n];
            for (g, ray) in gens.iter().enumerate() {
                a[i * k + g] = weight * f.w[j].dot(ray) / limits[j];
            }
            let g0 = f.g[j] / limits[j];
            let mut neg: Vec<f64> = a.iter().map(|x| -x).collect();
            a[s] = -1.0;
            neg[s] = -1.0;
            rows.push((a, Row::AtMost, -g0));
            rows.push((neg, Row::AtMost, g0));
        }
    }
    let mut c = vec![0.0; n];
    c[s] = 1.0;
    let sol = minimise(&c, &rows).ok()?;
    let forces: Forces = feet
        .iter()
        .enumerate()
        .map(|(i, _)| {
            rays[i]
                .iter()
                .enumerate()
                .map(|(g, ray)| ray * (sol.x[i * k + g] * weight))
                .sum()
        })
        .collect();
    // The ratio of the distribution itself (the LP's s up to rounding).
    let mut ratio = 0.0f64;
    for (f, force) in feet.iter().zip(&forces) {
        for j in 0..3 {
            ratio = ratio.max((f.w[j].dot(force) + f.g[j]).abs() / limits[j]);
        }
    }
    let min_force = forces.iter().map(|f| f.z).fold(f64::INFINITY, f64::min);
    Some(Loads {
        feasible: ratio <= 1.0 + 1e-12,
        max_torque_ratio: ratio,
        min_force: min_force.max(0.0),
        forces,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn foot(x: f64, y: f64) -> Foot {
        // A leg whose knee torque is 0.1 m times the vertical force.
        Foot {
            at: V3::new(x, y, 0.0),
            w: [V3::zeros(), V3::new(0.0, 0.0, 0.05), V3::new(0.0, 0.0, 0.1)],
            g: [0.0; 3],
            normal: V3::z(),
        }
    }

    #[test]
    fn three_feet_share_by_lever_arms() {
        let feet = [foot(0.0, 0.0), foot(1.0, 0.0), foot(0.0, 1.0)];
        let l = distribute(&feet, &V3::new(0.25, 0.25, 0.5), 40.0, [10.0; 3], 0.5);
        assert!(l.feasible);
        let fz: Vec<f64> = l.forces.iter().map(|f| f.z).collect();
        assert!((fz[0] - 20.0).abs() < 1e-9 && (fz[1] - 10.0).abs() < 1e-9);
        assert!((l.max_torque_ratio - 0.2).abs() < 1e-9);
    }

    #[test]
    fn four_feet_never_pull_although_the_minimum_norm_forces_do() {
        // Centre of mass near one edge of a long rectangle: the minimum-norm solution pulls on
        // the far feet; a pushing one exists (the near pair carries it).
        let feet = [
            foot(0.0, 0.0),
            foot(0.0, 1.0),
            foot(3.0, 0.0),
            foot(3.0, 1.0),
        ];
        let l = distribute(&feet, &V3::new(0.05, 0.5, 0.2), 40.0, [100.0; 3], 0.0);
        assert!(l.feasible, "{l:?}");
        assert!(l.min_force >= -1e-12, "{l:?}");
        let total: f64 = l.forces.iter().map(|f| f.z).sum();
        assert!((total - 40.0).abs() < 1e-9);
    }

    #[test]
    fn friction_can_relieve_a_joint_that_vertical_forces_saturate() {
        // Knees loaded by the vertical force, relieved by a push along x that is forward on the
        // rear feet and backward on the front ones (which balance each other).
        let mk = |x: f64, y: f64| Foot {
            at: V3::new(x, y, 0.0),
            w: [
                V3::zeros(),
                V3::zeros(),
                V3::new(if x < 0.5 { -0.1 } else { 0.1 }, 0.0, 0.1),
            ],
            g: [0.0; 3],
            normal: V3::z(),
        };
        let feet = [mk(0.0, 0.0), mk(1.0, 0.0), mk(0.0, 1.0), mk(1.0, 1.0)];
        let com = V3::new(0.5, 0.5, 0.3);
        let none = distribute(&feet, &com, 100.0, [2.0; 3], 0.0);
        assert!(!none.feasible, "{none:?}");
        let some = distribute(&feet, &com, 100.0, [2.0; 3], 0.8);
        assert!(some.feasible, "{some:?}");
        assert!(some.max_torque_ratio <= 1.0 + 1e-9);
        for f in &some.forces {
            assert!(f.z >= -1e-9);
            assert!(f.x.abs() + f.y.abs() <= 0.8 * f.z + 1e-9, "{f:?}");
        }
    }

    #[test]
    fn margin_is_the_distance_to_the_nearest_edge() {
        let sq = [
            V3::new(0.0, 0.0, 0.0),
            V3::new(1.0, 0.0, 0.0),
            V3::new(1.0, 1.0, 0.0),
            V3::new(0.0, 1.0, 0.0),
        ];
        assert!((support_margin(&sq, &V3::new(0.2, 0.5, 0.0)) - 0.2).abs() < 1e-12);
        assert!((support_margin(&sq, &V3::new(-0.1, 0.5, 0.0)) + 0.1).abs() < 1e-12);
        assert_eq!(support_margin(&sq[..2], &V3::zeros()), f64::NEG_INFINITY);
    }

    /// max_k |alpha_k + beta_k t|.
    fn envelope(terms: &[(f64, f64)], t: f64) -> f64 {
        terms
            .iter()
            .map(|&(a, b)| (a + b * t).abs())
            .fold(0.0, f64::max)
    }

    proptest::proptest! {
        /// The walk's point is in [lo, hi] and no worse than any candidate a minimum can be at:
        /// the ends and every crossing of two of the lines +-(alpha + beta t) inside.
        #[test]
        fn the_exact_minimiser_finds_the_least_largest_term(
            terms in proptest::collection::vec(
                (
                    proptest::prop_oneof![-2.0f64..2.0, proptest::strategy::Just(0.0), proptest::strategy::Just(0.5)],
                    proptest::prop_oneof![-1e-2f64..1e-2, proptest::strategy::Just(0.0), proptest::strategy::Just(1e-3)],
                ),
                1..16,
            ),
            lo in -1e3f64..1e3,
            width in proptest::prop_oneof![0.0f64..1e-6, 0.0f64..1.0, 0.0f64..1e4],
        ) {
            let hi = lo + width;
            let t = minimise_convex(&terms, lo, hi);
            proptest::prop_assert!(lo <= t && t <= hi, "{} outside [{}, {}]", t, lo, hi);
            let got = envelope(&terms, t);
            let mut candidates = vec![lo, hi];
            let lines: Vec<(f64, f64)> = terms.iter().flat_map(|&(a, b)| [(a, b), (-a, -b)]).collect();
            for (i, &(a1, b1)) in lines.iter().enumerate() {
                for &(a2, b2) in &lines[i + 1..] {
                    if b1 != b2 {
                        let x = (a2 - a1) / (b1 - b2);
                        if lo < x && x < hi {
                            candidates.push(x);
                        }
                    }
                }
            }
            let scale = terms.iter().map(|&(a, b)| a.abs() + b.abs() * (lo.abs() + width)).fold(1.0, f64::max);
            for x in candidates {
                let v = envelope(&terms, x);
                proptest::prop_assert!(got <= v + 1e-12 * scale, "{} at {} beats {} at {}: {:?}", v, x, got, t, terms);
            }
        }
    }
}
