//! The extremes of the Hermite segment the controller runs between two
//! knots: its peak acceleration and the bound it is held to, and its
//! lowest and highest position and fastest speed.
//!
//! Both sides use these: the controller refuses a knot whose segment asks
//! for more (`PositionLimit`, `VelocityLimit`, `AccelerationLimit`), and the
//! host checks a trajectory the same way before it sends anything, so the
//! two agree to the bit.
//!
//! Derivatives are in path time (before speed scaling): rad/s, rad/s².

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

/// Where one joint's segment goes: its lowest and highest position, its
/// fastest speed and its largest acceleration, over the whole segment, ends
/// included.
///
/// Positions come in two forms: the computed extremes, and the extremes
/// the segment reaches for certain, each computed value less what its f32
/// evaluation cannot resolve there ([`POSITION_ROUNDING_ULPS`] units in the
/// last place of the terms that make it up, evaluated from the nearer knot).
/// A limit check refuses on the certain ones: a segment that comes to rest
/// at a limit has a stationary point at its end, where the rounded
/// polynomial may sit a unit beyond the limit. At the knots both are the
/// knots' own positions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentExtremes {
    /// Lowest position, rad.
    pub q_min_rad: f32,
    /// Highest position, rad.
    pub q_max_rad: f32,
    /// The lowest position the segment reaches for certain, rad (≥
    /// `q_min_rad`).
    pub q_min_certain_rad: f32,
    /// The highest position the segment reaches for certain, rad (≤
    /// `q_max_rad`).
    pub q_max_certain_rad: f32,
    /// The speed of largest magnitude, signed, rad/s.
    pub qd_peak_rad_s: f32,
    /// The largest acceleration magnitude, rad/s²: for a quintic the
    /// larger of the knots' own and the acceleration where the jerk
    /// vanishes; for a cubic (linear acceleration) the larger end; 0 for
    /// linear segments.
    pub qdd_peak_rad_s2: f32,
}

/// Units in the last place, of the terms that make up a position between
/// two knots (the nearer knot's position, at least 1 rad, and the
/// coefficients' terms), that its f32 evaluation may be off by. Checked
/// against an f64 evaluation over 6·10⁶ segments of 100 µs to 10 s, ±6.3
/// rad, ±3 rad/s, ±40 rad/s², and 1.5·10⁶ with roots placed at the knots,
/// the middle and each other: at most 0.74 units were needed (tests
/// `the_hardest_case_found_is_within_its_rounding_allowance`,
/// `positions_are_within_their_rounding_allowance_of_the_exact_polynomial`).
pub const POSITION_ROUNDING_ULPS: f32 = 4.0;

/// Bisection steps for one root of a monotone stretch, before one Newton
/// step: the bracket shrinks to 2⁻¹⁰ of the segment, and the Newton step
/// from there (kept inside the bracket) squares the error. At a root of the
/// derivative the value is stationary, so its error is second order again.
const ROOT_BISECTIONS: usize = 10;

/// A polynomial in normalized time s ∈ [0, 1], coefficients from s⁰ up.
type Poly = [f32; 6];

fn eval(c: &Poly, s: f32) -> f32 {
    c.iter().rev().fold(0.0, |acc, &ci| acc * s + ci)
}

fn derivative(c: &Poly) -> Poly {
    let mut d = [0.0; 6];
    for (i, di) in d.iter_mut().enumerate().take(5) {
        *di = (i + 1) as f32 * c[i + 1];
    }
    d
}

/// Roots in (0, `hi`) of `a·s² + b·s + c`, ascending; the rest of the
/// array is padding past the count.
///
/// When the discriminant is not a normal f32 (`b²` or `4ac` overflowed,
/// which made both roots vanish, or fell below the normal range and lost
/// its digits; or a double root), it is computed again with the
/// coefficients scaled by the power of two that brings the largest to
/// [1, 2) (within 2^±126). A quadratic whose discriminant is normal takes
/// the path it always took, and gives the same roots to the bit; otherwise
/// the scaling is exact unless a scaled coefficient falls below f32's
/// normal range, where only roots below about 2⁻⁶³ can come out otherwise.
fn quadratic_roots_below(a: f32, b: f32, c: f32, hi: f32) -> ([f32; 2], usize) {
    let mut roots = [0.0f32; 2];
    let mut n = 0;
    let mut push = |s: f32| {
        if s > 0.0 && s < hi && n < 2 {
            roots[n] = s;
            n += 1;
        }
    };
    if a == 0.0 {
        if b != 0.0 {
            push(-c / b);
        }
    } else {
        let (mut a, mut b, mut c) = (a, b, c);
        let mut disc = b * b - 4.0 * a * c;
        if !disc.is_normal() {
            let scale = power_of_two_below(a.abs().max(b.abs()).max(c.abs()));
            (a, b, c) = (a / scale, b / scale, c / scale);
            disc = b * b - 4.0 * a * c;
        }
        if disc >= 0.0 {
            // The numerically stable pair of roots.
            let r = libm::sqrtf(disc);
            let q = -0.5 * (b + if b < 0.0 { -r } else { r });
            push(q / a);
            if q != 0.0 {
                push(c / q);
            }
        }
    }
    if n == 2 && roots[1] < roots[0] {
        roots.swap(0, 1);
    }
    (roots, n)
}

/// The power of two at or below `m`, within 2⁻¹²⁶..=2¹²⁶; 1 for zero, a
/// non-finite `m` (its quadratic has no finite roots to find) or a
/// subnormal one (left as it was).
fn power_of_two_below(m: f32) -> f32 {
    let exponent = (m.to_bits() >> 23) & 0xff;
    if exponent == 0 || exponent == 0xff {
        return 1.0;
    }
    f32::from_bits(exponent.clamp(1, 253) << 23)
}

/// Roots in (0, `hi`] of `f`, which is monotone between consecutive
/// `splits` (ascending, inside (0, `hi`)); `df` is its derivative. Each
/// stretch whose ends differ in sign is bisected [`ROOT_BISECTIONS`] times
/// and finished with one Newton step inside the bracket, so at most
/// `splits.len() + 1` roots, ascending, in a fixed number of steps.
fn roots_between(f: &Poly, df: &Poly, splits: &[f32], hi: f32, out: &mut [f32; 4]) -> usize {
    let mut n = 0;
    let mut a = 0.0f32;
    let mut fa = eval(f, a);
    for &b in splits.iter().chain(core::iter::once(&hi)).take(4) {
        let fb = eval(f, b);
        if fb == 0.0 {
            out[n] = b;
            n += 1;
        } else if (fa < 0.0 && fb > 0.0) || (fa > 0.0 && fb < 0.0) {
            let (mut lo, mut up, rising) = (a, b, fb > 0.0);
            for _ in 0..ROOT_BISECTIONS {
                let mid = 0.5 * (lo + up);
                if (eval(f, mid) > 0.0) == rising {
                    up = mid;
                } else {
                    lo = mid;
                }
            }
            let mid = 0.5 * (lo + up);
            let newton = mid - eval(f, mid) / eval(df, mid);
            // Kept inside the bracket; a flat slope's NaN keeps the middle.
            out[n] = if newton.is_nan() {
                mid
            } else {
                newton.max(lo).min(up)
            };
            n += 1;
        }
        a = b;
        fa = fb;
    }
    n
}

/// The lowest and highest position, the fastest speed and the largest
/// acceleration of one joint's segment of `duration_s` from `k0` to `k1`,
/// found from the polynomial's stationary points:
///
/// - the acceleration's extremes lie at the ends or where the jerk, a
///   quadratic, vanishes (closed form);
/// - the speed's extremes lie at the ends or where the acceleration
///   vanishes; the acceleration is monotone between the roots of the jerk
///   (a quadratic, in closed form), so each of its roots is bracketed and
///   bisected;
/// - the position's extremes lie at the ends or where the speed vanishes,
///   bracketed by the acceleration's roots.
///
/// Each half of the segment is searched from its nearer knot, with the
/// polynomial expanded about that knot: there its terms, and so the f32
/// rounding, are smallest (from the far knot, a root's place can be off by
/// a hundredth of the segment). The middle, where the halves meet, is a
/// candidate too. Every loop is bounded (per half at most 3 roots of the
/// acceleration and 4 of the speed, 10 bisection steps and one Newton step
/// each). Linear segments run at constant speed between their ends.
/// Returns NaN fields for a non-positive or non-finite duration.
pub fn segment_extremes(
    interpolation: Interpolation,
    duration_s: f32,
    k0: SegmentEnd,
    k1: SegmentEnd,
) -> SegmentExtremes {
    if !(duration_s > 0.0 && duration_s.is_finite()) {
        return SegmentExtremes {
            q_min_rad: f32::NAN,
            q_max_rad: f32::NAN,
            q_min_certain_rad: f32::NAN,
            q_max_certain_rad: f32::NAN,
            qd_peak_rad_s: f32::NAN,
            qdd_peak_rad_s2: f32::NAN,
        };
    }
    let t = duration_s;
    // The polynomial expanded about each knot, in the normalized time from
    // that knot: about k1 the time runs backwards, so speeds change sign.
    let flip = |k: SegmentEnd| SegmentEnd {
        qd_rad_s: -k.qd_rad_s,
        ..k
    };
    let from0 = Expansion::about(interpolation, t, k0, k1);
    let from1 = Expansion::about(interpolation, t, flip(k1), flip(k0));
    let mut x = SegmentExtremes {
        q_min_rad: min_or_nan(k0.q_rad, k1.q_rad),
        q_max_rad: max_or_nan(k0.q_rad, k1.q_rad),
        q_min_certain_rad: min_or_nan(k0.q_rad, k1.q_rad),
        q_max_certain_rad: max_or_nan(k0.q_rad, k1.q_rad),
        qd_peak_rad_s: match interpolation {
            Interpolation::Linear => (k1.q_rad - k0.q_rad) / t,
            _ => k0.qd_rad_s,
        },
        // A quintic's knots carry their own accelerations; a cubic's
        // follow from its coefficients, taken at each end below.
        qdd_peak_rad_s2: match interpolation {
            Interpolation::Quintic => max_or_nan(k0.qdd_rad_s2.abs(), k1.qdd_rad_s2.abs()),
            _ => 0.0,
        },
    };
    if interpolation != Interpolation::Linear {
        x.take_speed(k1.qd_rad_s);
    }
    if interpolation == Interpolation::Linear {
        return x;
    }
    if interpolation == Interpolation::Cubic {
        // The acceleration is linear in time: its extremes are the ends,
        // 2·c2 of each end's expansion.
        let inv_t2 = 1.0 / (t * t);
        x.take_acceleration(2.0 * from0.rel[2] * inv_t2);
        x.take_acceleration(2.0 * from1.rel[2] * inv_t2);
    }
    // Each half from its nearer knot, where the terms, and so the
    // rounding, are smallest; the middle from both sides' view (a root
    // there may fall between the two halves' roundings).
    from0.stationary_points(1.0 / t, &mut x);
    from1.stationary_points(-1.0 / t, &mut x);
    x.take_position(from0.position(0.5));
    let vel = derivative(&from0.rel);
    x.take_speed(eval(&vel, 0.5) / t);
    x.take_acceleration(eval(&derivative(&vel), 0.5) / (t * t));

    x
}

/// The smaller of `a` and `b`, NaN if either is: a candidate that did not
/// evaluate (an overflow inside the segment) must not vanish from the
/// extremes, as it would with `f32::min`.
fn min_or_nan(a: f32, b: f32) -> f32 {
    if a < b || a.is_nan() {
        a
    } else {
        b
    }
}

/// The larger of `a` and `b`, NaN if either is (see [`min_or_nan`]).
fn max_or_nan(a: f32, b: f32) -> f32 {
    if a > b || a.is_nan() {
        a
    } else {
        b
    }
}

impl SegmentExtremes {
    fn take_position(&mut self, (q, rounding): (f32, f32)) {
        // An allowance that overflowed leaves nothing certain.
        let rounding = if rounding.is_finite() {
            rounding
        } else {
            f32::NAN
        };
        self.q_min_rad = min_or_nan(self.q_min_rad, q);
        self.q_max_rad = max_or_nan(self.q_max_rad, q);
        self.q_min_certain_rad = min_or_nan(self.q_min_certain_rad, q + rounding);
        self.q_max_certain_rad = max_or_nan(self.q_max_certain_rad, q - rounding);
    }

    fn take_speed(&mut self, qd_rad_s: f32) {
        // Taken when larger, or NaN; a NaN peak stays.
        if !self.qd_peak_rad_s.is_nan()
            && (qd_rad_s.is_nan() || qd_rad_s.abs() > self.qd_peak_rad_s.abs())
        {
            self.qd_peak_rad_s = qd_rad_s;
        }
    }

    fn take_acceleration(&mut self, qdd_rad_s2: f32) {
        self.qdd_peak_rad_s2 = max_or_nan(self.qdd_peak_rad_s2, qdd_rad_s2.abs());
    }
}

/// A segment's position polynomial expanded about one of its knots, in
/// normalized time from it.
struct Expansion {
    /// The knot's position, rad.
    base: f32,
    /// Position relative to `base`, coefficients from s⁰ up.
    rel: Poly,
    /// The magnitudes of the terms each coefficient is made of: bounds the
    /// coefficients' rounding, cancellation included.
    terms: Poly,
}

impl Expansion {
    /// The segment from `near` to `far` (speeds in the direction of travel).
    fn about(interpolation: Interpolation, t: f32, near: SegmentEnd, far: SegmentEnd) -> Self {
        let dp = far.q_rad - near.q_rad;
        let (v0, v1) = (near.qd_rad_s * t, far.qd_rad_s * t);
        let (d, w0, w1) = (dp.abs(), v0.abs(), v1.abs());
        let (rel, terms) = match interpolation {
            Interpolation::Linear => ([0.0, dp, 0.0, 0.0, 0.0, 0.0], [0.0, d, 0.0, 0.0, 0.0, 0.0]),
            Interpolation::Cubic => (
                [
                    0.0,
                    v0,
                    3.0 * dp - 2.0 * v0 - v1,
                    -2.0 * dp + v0 + v1,
                    0.0,
                    0.0,
                ],
                [
                    0.0,
                    w0,
                    3.0 * d + 2.0 * w0 + w1,
                    2.0 * d + w0 + w1,
                    0.0,
                    0.0,
                ],
            ),
            Interpolation::Quintic => {
                let (a0, a1) = (0.5 * near.qdd_rad_s2 * t * t, 0.5 * far.qdd_rad_s2 * t * t);
                let (b0, b1) = (a0.abs(), a1.abs());
                (
                    [
                        0.0,
                        v0,
                        a0,
                        10.0 * dp - 6.0 * v0 - 4.0 * v1 - 3.0 * a0 + a1,
                        -15.0 * dp + 8.0 * v0 + 7.0 * v1 + 3.0 * a0 - 2.0 * a1,
                        6.0 * dp - 3.0 * (v0 + v1) - a0 + a1,
                    ],
                    [
                        0.0,
                        w0,
                        b0,
                        10.0 * d + 6.0 * w0 + 4.0 * w1 + 3.0 * b0 + b1,
                        15.0 * d + 8.0 * w0 + 7.0 * w1 + 3.0 * b0 + 2.0 * b1,
                        6.0 * d + 3.0 * (w0 + w1) + b0 + b1,
                    ],
                )
            }
        };
        Expansion {
            base: near.q_rad,
            rel,
            terms,
        }
    }

    /// Takes into `x` the acceleration's, the speed's and the position's
    /// stationary points in the half of the segment nearer the knot
    /// (normalized time (0, ½]): the acceleration's where the jerk
    /// vanishes, the speed's where the acceleration vanishes (bracketed by the
    /// jerk's roots), the position's where the speed vanishes (bracketed by
    /// the acceleration's). `speed_per_unit` turns the normalized speed into
    /// rad/s (negative from the far knot, whose time runs backwards).
    fn stationary_points(&self, speed_per_unit: f32, x: &mut SegmentExtremes) {
        let vel = derivative(&self.rel);
        let acc = derivative(&vel);
        let jerk = derivative(&acc);
        // The jerk is at most quadratic; where it vanishes, the
        // acceleration is stationary.
        let (jerk_roots, nj) = quadratic_roots_below(jerk[2], jerk[1], jerk[0], 0.5);
        let acceleration_per_unit = speed_per_unit * speed_per_unit;
        for &s in &jerk_roots[..nj] {
            x.take_acceleration(eval(&acc, s) * acceleration_per_unit);
        }
        let mut acc_roots = [0.0f32; 4];
        let na = roots_between(&acc, &jerk, &jerk_roots[..nj], 0.5, &mut acc_roots);
        let mut vel_roots = [0.0f32; 4];
        let nv = roots_between(&vel, &acc, &acc_roots[..na], 0.5, &mut vel_roots);
        for &s in &acc_roots[..na] {
            x.take_speed(eval(&vel, s) * speed_per_unit);
        }
        for &s in &vel_roots[..nv] {
            x.take_position(self.position(s));
        }
    }

    /// The position `s` (normalized) from the knot, and what its f32
    /// evaluation cannot resolve, rad.
    fn position(&self, s: f32) -> (f32, f32) {
        let q = self.base + eval(&self.rel, s);
        // At least 1 rad: near zero the terms are tiny while a root's
        // place still carries the rounding of the whole polynomial.
        let scale = self.base.abs().max(1.0) + eval(&self.terms, s);
        (q, POSITION_ROUNDING_ULPS * f32::EPSILON * scale)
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
/// segment much shorter than the servo period would be checked only
/// loosely: the controller refuses segments shorter than half its servo
/// period (`ErrorCode::SegmentTooShort`); Ballista's knot sampler keeps
/// its grid knots half a period, and at least 500 µs, from an extra knot.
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
    extern crate std;
    use super::*;

    /// Roots placed by construction, `a·(s − r1)(s − r2)`, for leading
    /// coefficients from 10⁻³⁰ to 10³⁰: before the scaling, `b²` overflowed
    /// from |a| ≈ 10¹⁹ and both roots vanished.
    #[test]
    fn quadratic_roots_are_found_whatever_the_scale_of_the_coefficients() {
        for exp in -30..=30 {
            for sign in [1.0f32, -1.0] {
                let a = sign * 10f32.powi(exp);
                let (r1, r2) = (0.125f32, 0.375f32);
                let (roots, n) = quadratic_roots_below(a, -a * (r1 + r2), a * r1 * r2, 0.5);
                assert_eq!(n, 2, "a = {a}: {roots:?}");
                assert!((roots[0] - r1).abs() < 1e-6 && (roots[1] - r2).abs() < 1e-6);
                // A linear one (a = 0) and a double root.
                let (roots, n) = quadratic_roots_below(0.0, a, -a * r2, 0.5);
                assert!(n == 1 && (roots[0] - r2).abs() < 1e-6, "b = {a}: {roots:?}");
                let (roots, n) = quadratic_roots_below(a, -2.0 * a * r1, a * r1 * r1, 0.5);
                assert!(n >= 1 && (roots[0] - r1).abs() < 1e-3, "a = {a}: {roots:?}");
            }
        }
        // Nothing to find in a zero or non-finite quadratic.
        assert_eq!(quadratic_roots_below(0.0, 0.0, 0.0, 0.5).1, 0);
        assert_eq!(quadratic_roots_below(f32::NAN, 1.0, -0.25, 0.5).1, 0);
        assert_eq!(quadratic_roots_below(f32::INFINITY, 1.0, -0.25, 0.5).1, 0);
    }

    #[test]
    fn an_overflow_inside_the_segment_shows_in_the_extremes() {
        // Finite knots whose interior candidates overflow (f32): before,
        // `f32::min`/`max` dropped the NaN candidates, and the first of
        // these segments claimed to stay within [0, 1] rad.
        for (k0, k1, t_s) in [
            ((0.0, 3e38, 3e38), (1.0, -3e38, 3e38), 1.0),
            ((3e38, 3e38, 3e38), (-3e38, 3e38, -3e38), 10.0),
        ] {
            let end = |(q_rad, qd_rad_s, qdd_rad_s2)| SegmentEnd {
                q_rad,
                qd_rad_s,
                qdd_rad_s2,
            };
            let x = segment_extremes(Interpolation::Quintic, t_s, end(k0), end(k1));
            assert!(
                x.q_min_certain_rad.is_nan() && x.q_max_certain_rad.is_nan(),
                "{x:?}"
            );
            assert!(
                x.qd_peak_rad_s.is_nan() && x.qdd_peak_rad_s2.is_nan(),
                "{x:?}"
            );
        }
    }

    fn peak_acceleration(i: Interpolation, t: f32, k0: SegmentEnd, k1: SegmentEnd) -> f32 {
        segment_extremes(i, t, k0, k1).qdd_peak_rad_s2
    }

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
            let ours = peak_acceleration(Interpolation::Quintic, t as f32, k0, k1) as f64;
            let dense = dense_peak(t, k0, k1);
            assert!(
                (ours - dense).abs() <= 1e-3 * dense.max(1.0),
                "T = {t}: {ours} vs {dense}"
            );
        }
    }

    #[test]
    fn an_acceleration_peak_where_the_halves_meet_is_found() {
        // Out and back at 1 rad/s: q = s − 2s³ + s⁴ (T = 1 s), so
        // q̈ = −12s + 12s², zero at both knots and −3 rad/s² at s = ½, the
        // jerk's root, which neither half's open interval holds.
        let peak = peak_acceleration(
            Interpolation::Quintic,
            1.0,
            end(0.0, 1.0, 0.0),
            end(0.0, -1.0, 0.0),
        );
        assert!((peak - 3.0).abs() < 1e-5, "{peak}");
    }

    #[test]
    fn rest_to_rest_peaks_at_the_closed_form() {
        // Minimum-jerk step h in T: peak |q̈| = (10/√3)·h/T².
        let (h, t) = (0.3f32, 0.5f32);
        let peak = peak_acceleration(
            Interpolation::Quintic,
            t,
            end(0.0, 0.0, 0.0),
            end(h, 0.0, 0.0),
        );
        let exact = 10.0 / 3f32.sqrt() * h / (t * t);
        assert!((peak - exact).abs() < 1e-5 * exact, "{peak} vs {exact}");
        // The cubic's, 6·h/T², at both ends.
        let cubic = peak_acceleration(
            Interpolation::Cubic,
            t,
            end(0.0, 0.0, 0.0),
            end(h, 0.0, 0.0),
        );
        assert!((cubic - 6.0 * h / (t * t)).abs() < 1e-5 * cubic);
        let linear = peak_acceleration(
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
            let peak = peak_acceleration(Interpolation::Quintic, 1e-3, k(ta), k(tb));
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

        /// Any segment: the peak agrees with the dense f64 evaluation (the
        /// quintic) or the f64 closed form (the cubic), within what f32
        /// inputs and arithmetic can resolve.
        #[test]
        fn the_peak_matches_a_dense_evaluation_for_any_segment(
            q in proptest::array::uniform2(-6.0f32..6.0), v in proptest::array::uniform2(-3.0f32..3.0),
            a in proptest::array::uniform2(-20.0f32..20.0), t_us in 500u32..2_000_000,
        ) {
            let t = t_us as f32 * 1e-6;
            let (k0, k1) = (end(q[0], v[0], a[0]), end(q[1], v[1], a[1]));
            let ours = peak_acceleration(Interpolation::Quintic, t, k0, k1) as f64;
            let dense = dense_peak(t as f64, k0, k1);
            // f32 rounding of the coefficients: relative to the terms that
            // make them up, ∝ (|q| + |v|·T + |a|·T²) / T².
            let t = t as f64;
            let scale = (q[0].abs().max(q[1].abs()) as f64 + (v[0].abs() + v[1].abs()) as f64 * t
                + (a[0].abs() + a[1].abs()) as f64 * t * t) / (t * t);
            let allowed = 1e-3 * dense + 2e-5 * scale + 1e-3;
            proptest::prop_assert!((ours - dense).abs() <= allowed, "{} vs {} (allowed {})", ours, dense, allowed);
            // The cubic's acceleration is linear in time: its ends in f64,
            // q̈(0) = (6h − 4v₀T − 2v₁T)/T², q̈(T) = (−6h + 2v₀T + 4v₁T)/T².
            let cubic = peak_acceleration(Interpolation::Cubic, t as f32, k0, k1) as f64;
            let (h, w0, w1) = ((q[1] - q[0]) as f64, v[0] as f64 * t, v[1] as f64 * t);
            let exact = ((6.0 * h - 4.0 * w0 - 2.0 * w1).abs())
                .max((-6.0 * h + 2.0 * w0 + 4.0 * w1).abs()) / (t * t);
            let allowed = 1e-5 * exact + 2e-5 * scale;
            proptest::prop_assert!((cubic - exact).abs() <= allowed, "cubic {} vs {} (allowed {})", cubic, exact, allowed);
        }
    }

    /// Position and speed of the cubic or quintic through both ends, in f64
    /// on a fine grid (coefficients solved from the end conditions by hand,
    /// in path time): (lowest q, highest q, largest |q̇|).
    fn dense_extremes(
        interpolation: Interpolation,
        t: f64,
        k0: SegmentEnd,
        k1: SegmentEnd,
    ) -> (f64, f64, f64) {
        let (p0, v0, a0) = (k0.q_rad as f64, k0.qd_rad_s as f64, k0.qdd_rad_s2 as f64);
        let (p1, v1, a1) = (k1.q_rad as f64, k1.qd_rad_s as f64, k1.qdd_rad_s2 as f64);
        let h = p1 - p0;
        // q(τ) = p0 + v0·τ + Σ cᵢ τⁱ, i = 2..=5.
        let c = match interpolation {
            Interpolation::Quintic => [
                a0 / 2.0,
                (20.0 * h - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t * t)
                    / (2.0 * t.powi(3)),
                (-30.0 * h + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t * t)
                    / (2.0 * t.powi(4)),
                (12.0 * h - 6.0 * (v1 + v0) * t + (a1 - a0) * t * t) / (2.0 * t.powi(5)),
            ],
            _ => [
                (3.0 * h - (2.0 * v0 + v1) * t) / (t * t),
                (-2.0 * h + (v0 + v1) * t) / t.powi(3),
                0.0,
                0.0,
            ],
        };
        let q = |tau: f64| {
            p0 + v0 * tau
                + c[0] * tau.powi(2)
                + c[1] * tau.powi(3)
                + c[2] * tau.powi(4)
                + c[3] * tau.powi(5)
        };
        let v = |tau: f64| {
            v0 + 2.0 * c[0] * tau
                + 3.0 * c[1] * tau.powi(2)
                + 4.0 * c[2] * tau.powi(3)
                + 5.0 * c[3] * tau.powi(4)
        };
        let a = |tau: f64| {
            2.0 * c[0] + 6.0 * c[1] * tau + 12.0 * c[2] * tau.powi(2) + 20.0 * c[3] * tau.powi(3)
        };
        // A root of `f` in a grid step where it changes sign, to f64
        // precision.
        let refine = |f: &dyn Fn(f64) -> f64, mut lo: f64, mut hi: f64| {
            let rising = f(hi) > f(lo);
            for _ in 0..100 {
                let mid = 0.5 * (lo + hi);
                if (f(mid) > 0.0) == rising {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            0.5 * (lo + hi)
        };
        let (mut lo, mut hi, mut fast) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
        let n = 20_000;
        for i in 0..=n {
            let tau = t * i as f64 / n as f64;
            lo = lo.min(q(tau));
            hi = hi.max(q(tau));
            fast = fast.max(v(tau).abs());
            if i > 0 {
                let before = t * (i - 1) as f64 / n as f64;
                if (v(before) > 0.0) != (v(tau) > 0.0) {
                    let r = refine(&v, before, tau);
                    lo = lo.min(q(r));
                    hi = hi.max(q(r));
                }
                if (a(before) > 0.0) != (a(tau) > 0.0) {
                    fast = fast.max(v(refine(&a, before, tau)).abs());
                }
            }
        }
        (lo, hi, fast)
    }

    #[test]
    fn rest_to_rest_extremes_are_the_closed_form() {
        // Minimum-jerk step h in T: no overshoot, peak speed 15h/(8T) in
        // the middle; the cubic's 3h/(2T).
        let (h, t) = (0.3f32, 0.5f32);
        let (k0, k1) = (end(1.0, 0.0, 0.0), end(1.0 + h, 0.0, 0.0));
        let x = segment_extremes(Interpolation::Quintic, t, k0, k1);
        assert_eq!((x.q_min_rad, x.q_max_rad), (1.0, 1.0 + h));
        assert!(
            (x.qd_peak_rad_s - 15.0 * h / (8.0 * t)).abs() < 1e-5,
            "{x:?}"
        );
        let x = segment_extremes(Interpolation::Cubic, t, k0, k1);
        assert!((x.qd_peak_rad_s - 1.5 * h / t).abs() < 1e-5, "{x:?}");
        let x = segment_extremes(Interpolation::Linear, t, k0, k1);
        assert!((x.qd_peak_rad_s - h / t).abs() < 1e-5, "{x:?}");
        // Downhill: the peak speed keeps its sign.
        let x = segment_extremes(Interpolation::Quintic, t, k1, k0);
        assert!(
            (x.qd_peak_rad_s + 15.0 * h / (8.0 * t)).abs() < 1e-5,
            "{x:?}"
        );
    }

    #[test]
    fn an_overshoot_between_knots_is_found() {
        // Both ends at 0.5 rad, leaving and arriving at +1 rad/s over 0.4 s:
        // the segment rises above the ends, then dips below them (the
        // cubic to 0.5385 and 0.4615 rad).
        let (k0, k1) = (end(0.5, 1.0, 0.0), end(0.5, 1.0, 0.0));
        for i in [Interpolation::Cubic, Interpolation::Quintic] {
            let x = segment_extremes(i, 0.4, k0, k1);
            let (lo, hi, fast) = dense_extremes(i, 0.4, k0, k1);
            assert!(hi > 0.52 && lo < 0.48, "{i:?}: the test shape overshoots");
            assert!(
                (x.q_max_rad as f64 - hi).abs() < 1e-6,
                "{i:?}: {x:?} vs {hi}"
            );
            assert!(
                (x.q_min_rad as f64 - lo).abs() < 1e-6,
                "{i:?}: {x:?} vs {lo}"
            );
            assert!(
                (x.qd_peak_rad_s.abs() as f64 - fast).abs() < 1e-5,
                "{i:?}: {x:?} vs {fast}"
            );
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(512))]

        /// Any segment: the computed extremes lie within their rounding
        /// allowance of the exact polynomial (f64, roots refined), the
        /// extremes reached for certain never beyond it (no false refusal
        /// of a segment that touches a limit), and the fastest speed
        /// agrees within what f32 coefficients resolve.
        #[test]
        fn positions_are_within_their_rounding_allowance_of_the_exact_polynomial(
            q in proptest::array::uniform2(-6.3f32..6.3), v in proptest::array::uniform2(-3.0f32..3.0),
            a in proptest::array::uniform2(-40.0f32..40.0), t_us in 100u32..10_000_000,
            quintic in proptest::bool::ANY,
        ) {
            let i = if quintic { Interpolation::Quintic } else { Interpolation::Cubic };
            let t = t_us as f32 * 1e-6;
            let (k0, k1) = (end(q[0], v[0], a[0]), end(q[1], v[1], a[1]));
            let x = segment_extremes(i, t, k0, k1);
            let (lo, hi, fast) = dense_extremes(i, t as f64, k0, k1);
            // The reference's f64 evaluation noise, relative to the terms of
            // its polynomial, and half a unit in the last place of the f32
            // result (a dip finer than f32 resolves).
            let tt = t as f64;
            let terms = q[0].abs().max(q[1].abs()) as f64 + 30.0 * (q[1] - q[0]).abs() as f64
                + 20.0 * (v[0].abs() + v[1].abs()) as f64 * tt
                + 10.0 * (a[0].abs() + a[1].abs()) as f64 * tt * tt;
            let noise = 1e-13 * terms + 0.5 * f32::EPSILON as f64 * hi.abs().max(lo.abs());
            let (above, below) = ((x.q_max_rad - x.q_max_certain_rad) as f64, (x.q_min_certain_rad - x.q_min_rad) as f64);
            proptest::prop_assert!((x.q_max_rad as f64 - hi).abs() <= above + noise, "{:?}: {:?} vs {}", i, x, hi);
            proptest::prop_assert!((x.q_min_rad as f64 - lo).abs() <= below + noise, "{:?}: {:?} vs {}", i, x, lo);
            proptest::prop_assert!(x.q_max_certain_rad as f64 <= hi + noise, "{:?}: {:?} vs {}", i, x, hi);
            proptest::prop_assert!(x.q_min_certain_rad as f64 >= lo - noise, "{:?}: {:?} vs {}", i, x, lo);
            // Speeds: relative to the terms of the coefficients, over T.
            let t = t as f64;
            let v_scale = (q[0].abs().max(q[1].abs()) as f64 + (v[0].abs() + v[1].abs()) as f64 * t
                + (a[0].abs() + a[1].abs()) as f64 * t * t) / t;
            proptest::prop_assert!((x.qd_peak_rad_s.abs() as f64 - fast).abs() <= 1e-5 * v_scale, "{:?}: {:?} vs {}", i, x, fast);
        }
    }

    #[test]
    fn a_segment_at_rest_at_its_highest_end_never_tops_it() {
        // Segments arriving at rest at q1 without passing it (checked in
        // f64), the case of a move that stops at a limit: evaluated from
        // the nearer knot, no extreme comes out above q1, not even by a
        // unit in the last place. Seeded xorshift inputs.
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut monotone = 0;
        for _ in 0..20_000 {
            let q1 = -6.0 + 12.0 * uniform();
            let t = 0.0005 + 2.0 * uniform();
            let v0 = 3.0 * uniform();
            let a1 = -20.0 * uniform();
            let q0 = q1 - v0 * t * (0.3 + 0.7 * uniform());
            let a0 = -2.0 * uniform();
            let (k0, k1) = (end(q0, v0, a0), end(q1, 0.0, a1));
            let (_, top, _) = dense_extremes(Interpolation::Quintic, t as f64, k0, k1);
            if top > q1 as f64 {
                continue;
            }
            monotone += 1;
            let x = segment_extremes(Interpolation::Quintic, t, k0, k1);
            assert!(x.q_max_rad <= q1, "{k0:?} {k1:?} {t}: {x:?}");
        }
        assert!(monotone > 10_000, "{monotone}");
    }

    #[test]
    fn the_hardest_case_found_is_within_its_rounding_allowance() {
        // Of 6·10⁶ fuzzed segments (100 µs to 10 s, ±6.3 rad, ±3 rad/s,
        // ±40 rad/s²), the one whose computed top was off by the most
        // units of its scale: 0.74 of the allowance's 4, 2.3 µrad on a
        // 3.6 s swing. Exact top from an f64 evaluation with the roots
        // refined.
        let k0 = end(0.452_377_97, 0.0, 13.743_107);
        let k1 = end(-1.308_774_8, 0.0, -2.482_491_3);
        let x = segment_extremes(Interpolation::Quintic, 3.560_519, k0, k1);
        let (_, hi, _) = dense_extremes(Interpolation::Quintic, 3.560_519f32 as f64, k0, k1);
        assert!((hi - 2.691_769_404_166_014_7).abs() < 1e-12, "{hi}");
        let allowance = (x.q_max_rad - x.q_max_certain_rad) as f64;
        let error = (x.q_max_rad as f64 - hi).abs();
        assert!(error <= allowance, "{x:?} vs {hi}");
        assert!(
            error > 0.15 * allowance,
            "the case still tests the allowance: {error} of {allowance}"
        );
        assert!(x.q_max_certain_rad as f64 <= hi, "{x:?} vs {hi}");
    }

    #[test]
    fn a_minimum_where_the_halves_meet_is_found() {
        // A symmetric dip whose speed has a triple root in the middle of
        // the segment, where the two halves meet (the middle is also a
        // candidate of its own): found within its allowance from whichever
        // side. Exact low from an f64 evaluation with the roots refined.
        let k0 = end(-3.004_296, -0.213_457_7, 71.686_24);
        let k1 = end(-3.004_296, 0.213_457_78, 71.686_25);
        let x = segment_extremes(Interpolation::Quintic, 0.017_866, k0, k1);
        let (lo, _, _) = dense_extremes(Interpolation::Quintic, 0.017_866f32 as f64, k0, k1);
        let allowance = (x.q_min_certain_rad - x.q_min_rad) as f64;
        assert!(
            (x.q_min_rad as f64 - lo).abs() <= allowance,
            "{x:?} vs {lo}"
        );
        assert!(x.q_min_certain_rad as f64 >= lo, "{x:?} vs {lo}");
    }

    #[test]
    fn a_bad_duration_gives_nan() {
        let k = end(0.0, 0.0, 0.0);
        let x = segment_extremes(Interpolation::Quintic, -1.0, k, k);
        assert!(x.q_min_rad.is_nan() && x.q_max_rad.is_nan() && x.qd_peak_rad_s.is_nan());
        let k = end(0.0, 0.0, 0.0);
        assert!(peak_acceleration(Interpolation::Quintic, 0.0, k, k).is_nan());
        assert!(peak_acceleration(Interpolation::Cubic, f32::NAN, k, k).is_nan());
    }
}
