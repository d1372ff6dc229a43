//! The peak acceleration of the Hermite segment the controller runs between
//! two knots, and the acceleration bound it is held to.
//!
//! Both sides use these: the controller refuses a knot whose segment asks
//! for more (`AccelerationLimit`), and the host checks a trajectory the same
//! way before it sends anything, so the two agree to the bit.
//!
//! Accelerations are in path time (before speed scaling), rad/s².

use crate::units::Interpolation;

/// Relative excess over the acceleration limit tolerated inside a segment
/// (the knots themselves are held to the limit exactly).
pub const SEGMENT_ACCELERATION_TOLERANCE: f32 = 0.05;

/// One end of a segment: position (rad), velocity (rad/s), acceleration
/// (rad/s²). Fields the interpolation does not use are ignored.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SegmentEnd {
    /// Position, rad.
    pub q_rad: f32,
    /// Velocity, rad/s.
    pub qd_rad_s: f32,
    /// Acceleration, rad/s².
    pub qdd_rad_s2: f32,
}

/// Largest |q̈| of one joint's segment of `duration_s` from `k0` to `k1`.
///
/// - quintic: the acceleration is a cubic in time; its extremes are at the
///   ends (the knots' own accelerations) or where the jerk, a quadratic,
///   vanishes. Found in closed form, a fixed number of operations.
/// - cubic: the acceleration is linear, so its extremes are at the ends
///   (knots carry no acceleration of their own here).
/// - linear: 0 inside a segment.
///
/// Returns NaN for a non-positive or non-finite duration.
pub fn segment_peak_acceleration(
    interpolation: Interpolation,
    duration_s: f32,
    k0: SegmentEnd,
    k1: SegmentEnd,
) -> f32 {
    // NaN-safe: refuses NaN as well as t ≤ 0.
    if !(duration_s > 0.0 && duration_s.is_finite()) {
        return f32::NAN;
    }
    let t = duration_s;
    let inv_t2 = 1.0 / (t * t);
    let dp = k1.q_rad - k0.q_rad;
    let (v0, v1) = (k0.qd_rad_s * t, k1.qd_rad_s * t);
    match interpolation {
        Interpolation::Linear => 0.0,
        Interpolation::Cubic => {
            // q(s) = p0 + v0·s + c2·s² + c3·s³ in normalized time s = τ/T.
            let c2 = 3.0 * dp - 2.0 * v0 - v1;
            let c3 = -2.0 * dp + v0 + v1;
            let start = 2.0 * c2;
            let end = 2.0 * c2 + 6.0 * c3;
            start.abs().max(end.abs()) * inv_t2
        }
        Interpolation::Quintic => {
            let (a0, a1) = (0.5 * k0.qdd_rad_s2 * t * t, 0.5 * k1.qdd_rad_s2 * t * t);
            // q(s) = Σ cᵢ sⁱ with c1 = v0, c2 = a0 (both pre-scaled above).
            let c3 = 10.0 * dp - 6.0 * v0 - 4.0 * v1 - 3.0 * a0 + a1;
            let c4 = -15.0 * dp + 8.0 * v0 + 7.0 * v1 + 3.0 * a0 - 2.0 * a1;
            let c5 = 6.0 * dp - 3.0 * (v0 + v1) - a0 + a1;
            // d²q/ds² = 2a0 + 6c3·s + 12c4·s² + 20c5·s³.
            let acc = |s: f32| 2.0 * a0 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5));
            let mut worst = k0.qdd_rad_s2.abs().max(k1.qdd_rad_s2.abs());
            // Jerk ∝ 10c5·s² + 4c4·s + c3: its roots in (0, 1).
            let (a, b, c) = (10.0 * c5, 4.0 * c4, c3);
            let mut check = |s: f32| {
                if s > 0.0 && s < 1.0 {
                    worst = worst.max(acc(s).abs() * inv_t2);
                }
            };
            if a == 0.0 {
                if b != 0.0 {
                    check(-c / b);
                }
            } else {
                let disc = b * b - 4.0 * a * c;
                if disc >= 0.0 {
                    // The numerically stable pair of roots.
                    let r = libm::sqrtf(disc);
                    let q = -0.5 * (b + if b < 0.0 { -r } else { r });
                    check(q / a);
                    if q != 0.0 {
                        check(c / q);
                    }
                }
            }
            worst
        }
    }
}

/// The acceleration bound a segment is held to: the limit plus
/// [`SEGMENT_ACCELERATION_TOLERANCE`], plus what positions sent as `f32`
/// cannot resolve over the segment.
///
/// Each knot position is rounded to half a unit in the last place, so the
/// difference of the two can be off by one unit, at most `|q| · ε`
/// (ε = 2⁻²³). The largest acceleration the quintic makes of a position
/// step `h` is `(10/√3) h / T²` (the cubic's `6 h / T²`), so the allowance
/// is `6 · |q| · ε / T²`: at 1 kHz 1.07 rad/s² at |q| = 1.5 rad and 4.3
/// rad/s² at 6 rad, at 500 Hz a quarter of that. It grows as 1/T², so a
/// segment much shorter than the servo period is checked only loosely
/// (Ballista's planners make none shorter than half their knot period).
/// The controller's setpoints are `f32` positions too, so this is no
/// acceleration a planner could remove.
pub fn segment_acceleration_bound(
    acceleration_max_rad_s2: f32,
    duration_s: f32,
    q0_rad: f32,
    q1_rad: f32,
) -> f32 {
    let rounding = 6.0 * q0_rad.abs().max(q1_rad.abs()) * f32::EPSILON / (duration_s * duration_s);
    acceleration_max_rad_s2 * (1.0 + SEGMENT_ACCELERATION_TOLERANCE) + rounding
}

#[cfg(test)]
mod tests {
    use super::*;

    fn end(q: f32, v: f32, a: f32) -> SegmentEnd {
        SegmentEnd {
            q_rad: q,
            qd_rad_s: v,
            qdd_rad_s2: a,
        }
    }

    /// The quintic through both ends, evaluated in f64 on a fine grid: an
    /// independent evaluation of the same polynomial (its coefficients
    /// solved from the six end conditions by hand, as in docs/executor.md).
    fn dense_peak(t: f64, k0: SegmentEnd, k1: SegmentEnd) -> f64 {
        let (p0, v0, a0) = (k0.q_rad as f64, k0.qd_rad_s as f64, k0.qdd_rad_s2 as f64);
        let (p1, v1, a1) = (k1.q_rad as f64, k1.qd_rad_s as f64, k1.qdd_rad_s2 as f64);
        let h = p1 - p0;
        let c3 =
            (20.0 * h - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t * t) / (2.0 * t.powi(3));
        let c4 = (-30.0 * h + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t * t)
            / (2.0 * t.powi(4));
        let c5 = (12.0 * h - 6.0 * (v1 + v0) * t + (a1 - a0) * t * t) / (2.0 * t.powi(5));
        (0..=20_000)
            .map(|i| {
                let tau = t * i as f64 / 20_000.0;
                (a0 + 6.0 * c3 * tau + 12.0 * c4 * tau * tau + 20.0 * c5 * tau.powi(3)).abs()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_quintic_peak_matches_a_dense_evaluation() {
        // A mix of shapes: rest to rest, through a speed, with end
        // accelerations pulling both ways, long and short segments.
        let cases = [
            (0.5, end(0.0, 0.0, 0.0), end(0.3, 0.0, 0.0)),
            (0.002, end(1.2, 2.0, 5.0), end(1.204, 2.0, -5.0)),
            (0.1, end(-0.4, 1.0, 8.0), end(-0.3, -0.5, -9.0)),
            (1.0, end(0.0, 0.0, 10.0), end(0.0, 0.0, 10.0)),
            (0.02, end(2.0, -3.0, 0.0), end(1.95, -2.0, 4.0)),
        ];
        for (t, k0, k1) in cases {
            let ours = segment_peak_acceleration(Interpolation::Quintic, t as f32, k0, k1) as f64;
            let dense = dense_peak(t, k0, k1);
            assert!(
                (ours - dense).abs() <= 1e-3 * dense.max(1.0),
                "T = {t}: {ours} vs {dense}"
            );
        }
    }

    #[test]
    fn rest_to_rest_peaks_at_the_closed_form() {
        // Minimum-jerk step h in T: peak |q̈| = (10/√3)·h/T².
        let (h, t) = (0.3f32, 0.5f32);
        let peak = segment_peak_acceleration(
            Interpolation::Quintic,
            t,
            end(0.0, 0.0, 0.0),
            end(h, 0.0, 0.0),
        );
        let exact = 10.0 / 3f32.sqrt() * h / (t * t);
        assert!((peak - exact).abs() < 1e-5 * exact, "{peak} vs {exact}");
        // The cubic's, 6·h/T², at both ends.
        let cubic = segment_peak_acceleration(
            Interpolation::Cubic,
            t,
            end(0.0, 0.0, 0.0),
            end(h, 0.0, 0.0),
        );
        assert!((cubic - 6.0 * h / (t * t)).abs() < 1e-5 * cubic);
        let linear = segment_peak_acceleration(
            Interpolation::Linear,
            t,
            end(0.0, 0.0, 0.0),
            end(h, 0.0, 0.0),
        );
        assert_eq!(linear, 0.0);
    }

    #[test]
    fn a_knot_sampled_quintic_is_its_own_peak() {
        // Knots sampled from one quintic polynomial at 1 kHz: each segment
        // is that polynomial, whose peak |q̈| is known.
        let p = |t: f64| 0.8 + t * (0.5 + t * t * (2.0 + t * (-1.5)));
        let dp = |t: f64| 0.5 + t * t * (6.0 + t * (-6.0));
        let ddp = |t: f64| t * (12.0 + t * (-18.0));
        let mut worst = 0.0f32;
        for i in 0..1000 {
            let (ta, tb) = (i as f64 * 1e-3, (i + 1) as f64 * 1e-3);
            let k = |t: f64| end(p(t) as f32, dp(t) as f32, ddp(t) as f32);
            let peak = segment_peak_acceleration(Interpolation::Quintic, 1e-3, k(ta), k(tb));
            let bound = segment_acceleration_bound(0.0, 1e-3, p(ta) as f32, p(tb) as f32);
            let exact = ddp(ta)
                .abs()
                .max(ddp(tb).abs())
                .max(if ta < 1.0 / 3.0 && tb > 1.0 / 3.0 {
                    2.0
                } else {
                    0.0
                }) as f32;
            // Off by no more than what f32 positions cannot resolve.
            assert!(
                (peak - exact).abs() <= bound,
                "{i}: {peak} vs {exact} (allowance {bound})"
            );
            worst = worst.max(peak);
        }
        // |q̈| peaks at 6 at t = 1 (q = 1.8 rad there: 1.3 rad/s² of rounding).
        let rounding = segment_acceleration_bound(0.0, 1e-3, 1.8, 1.8);
        assert!((worst - 6.0).abs() <= rounding, "{worst}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// Any segment: the closed form agrees with the dense f64
        /// evaluation, within what f32 inputs and arithmetic can resolve.
        #[test]
        fn the_peak_matches_a_dense_evaluation_for_any_segment(
            q in proptest::array::uniform2(-6.0f32..6.0), v in proptest::array::uniform2(-3.0f32..3.0),
            a in proptest::array::uniform2(-20.0f32..20.0), t_us in 500u32..2_000_000,
        ) {
            let t = t_us as f32 * 1e-6;
            let (k0, k1) = (end(q[0], v[0], a[0]), end(q[1], v[1], a[1]));
            let ours = segment_peak_acceleration(Interpolation::Quintic, t, k0, k1) as f64;
            let dense = dense_peak(t as f64, k0, k1);
            // f32 rounding of the coefficients: relative to the terms that
            // make them up, ∝ (|q| + |v|·T + |a|·T²) / T².
            let t = t as f64;
            let scale = (q[0].abs().max(q[1].abs()) as f64 + (v[0].abs() + v[1].abs()) as f64 * t
                + (a[0].abs() + a[1].abs()) as f64 * t * t) / (t * t);
            let allowed = 1e-3 * dense + 2e-5 * scale + 1e-3;
            proptest::prop_assert!((ours - dense).abs() <= allowed, "{} vs {} (allowed {})", ours, dense, allowed);
        }
    }

    #[test]
    fn a_bad_duration_gives_nan() {
        let k = end(0.0, 0.0, 0.0);
        assert!(segment_peak_acceleration(Interpolation::Quintic, 0.0, k, k).is_nan());
        assert!(segment_peak_acceleration(Interpolation::Cubic, f32::NAN, k, k).is_nan());
    }
}
