//! Arctangent and arccosine with a stated error bound, for the certificates of conservative
//! advancement (`sim::advance`): they bound joint ranges, so an angle off by at most
//! [`ANGLE_ERROR`] is as good as an exact one once the ranges are widened by it, and it costs a
//! third of libm's correctly rounded one. Never used where a pose's own angles are computed
//! (those stay libm's, so the simulation's figures do not depend on this module).

use std::f64::consts::{FRAC_PI_2, PI};

/// The most [`atan2`] and [`acos`] differ from the exact angle, radians (the polynomial's
/// error is below 4e-8 on [0, 1]; the tests hold both to this bound on a dense sampling and on
/// random arguments).
pub const ANGLE_ERROR: f64 = 1e-7;

/// Odd minimax-style polynomial for atan on [0, 1], in powers of t^2 (degree 15).
const ATAN: [f64; 8] = [
    0.999_999_335_579_123_9,
    -0.333_298_607_839_533_36,
    0.199_465_656_270_323_25,
    -0.139_086_293_663_130_77,
    0.096_421_967_469_643_45,
    -0.055_912_317_695_749_81,
    0.021_862_950_960_586_366,
    -0.004_054_565_159_411_924,
];

/// `y.atan2(x)` within [`ANGLE_ERROR`]; NaN when either is NaN, 0 at the origin.
pub fn atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    if den == 0.0 {
        return if x.is_sign_negative() {
            PI.copysign(y)
        } else {
            0.0f64.copysign(y)
        };
    }
    let t = num / den;
    let t2 = t * t;
    let mut p = ATAN[7];
    for c in ATAN[..7].iter().rev() {
        p = p * t2 + c;
    }
    let mut a = t * p;
    if swap {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    a.copysign(y)
}

/// `c.acos()` within [`ANGLE_ERROR`] for `c` in [-1, 1] (NaN outside, as libm's).
pub fn acos(c: f64) -> f64 {
    if !(-1.0..=1.0).contains(&c) {
        return f64::NAN;
    }
    atan2(((1.0 - c) * (1.0 + c)).sqrt(), c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn atan2_is_within_its_bound_on_a_dense_circle() {
        let n = 2_000_000;
        let mut worst = 0.0f64;
        for i in 0..=n {
            let th = -PI + 2.0 * PI * (i as f64) / (n as f64);
            for r in [1e-9, 0.37, 1.0, 250.0] {
                let (y, x) = (r * th.sin(), r * th.cos());
                worst = worst.max((atan2(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst <= ANGLE_ERROR, "worst error {worst:e}");
    }

    #[test]
    fn acos_is_within_its_bound_on_a_dense_range() {
        let n = 2_000_000;
        let mut worst = 0.0f64;
        for i in 0..=n {
            let c = -1.0 + 2.0 * (i as f64) / (n as f64);
            worst = worst.max((acos(c) - c.acos()).abs());
        }
        assert!(worst <= ANGLE_ERROR, "worst error {worst:e}");
        assert!(acos(1.0 + 1e-12).is_nan() && acos(f64::NAN).is_nan());
    }

    #[test]
    fn the_axes_and_nan_are_as_libm_has_them() {
        for (y, x) in [
            (0.0, 1.0),
            (1.0, 0.0),
            (0.0, -1.0),
            (-1.0, 0.0),
            (0.0, 0.0),
            (-0.0, -1.0),
        ] {
            assert!(
                (atan2(y, x) - f64::atan2(y, x)).abs() <= ANGLE_ERROR,
                "({y}, {x})"
            );
        }
        assert!(atan2(f64::NAN, 1.0).is_nan() && atan2(1.0, f64::NAN).is_nan());
    }

    proptest! {
        #[test]
        fn atan2_is_within_its_bound(y in -1e3f64..1e3, x in -1e3f64..1e3) {
            prop_assert!((atan2(y, x) - y.atan2(x)).abs() <= ANGLE_ERROR);
        }
    }
}
