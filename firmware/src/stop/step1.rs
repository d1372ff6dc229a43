//! Ruckig's velocity-interface step 1 (third order) for a target at rest:
//! the minimal-duration profile that takes one joint from its state to zero
//! velocity and acceleration, within its acceleration and jerk limits.
//!
//! A port of rsruckig 3.0.1's `VelocityThirdOrderStep1::get_profile` for the
//! one case a stop has, a target acceleration of zero, with the same
//! equations and order of cases. In that case Ruckig returns after the first
//! profile it finds, and a joint blocks no interval: its block is the
//! minimal profile and its duration. rsruckig's step 1 builds six candidate
//! `Profile`s per joint (≈ 0.5 KiB each) and its `Block` copies the one
//! found, which on the board cost more than the equations (memset and
//! memcpy a word at a time): here the candidates are tried in the joint's
//! own profile, which keeps the one found. A failed candidate leaves
//! nothing behind that the next one reads: `check_for_velocity` computes
//! every phase from the durations and the boundary (`a[0]`, `v[0]`,
//! `p[0]`), which it does not change. The zero-jerk case rsruckig also
//! handles cannot occur: the configuration check refuses a limit that is
//! not positive.

use rsruckig::profile::{ControlSigns, Profile, ReachedLimits};

/// Fills `profile` (whose boundary `v[0]`, `a[0]`, `p[0]`, `vf` = 0,
/// `af` = 0 and brake pre-profile are set) with the minimal-duration
/// profile to rest; returns its duration, brake included, or `None` if
/// there is none (or the limits are not positive).
pub(super) fn min_profile_to_rest(
    profile: &mut Profile,
    a_max: f64,
    a_min: f64,
    j_max: f64,
) -> Option<f64> {
    if j_max <= 0.0 || profile.af != 0.0 || profile.vf != 0.0 {
        return None;
    }
    let s = Step1 {
        a0: profile.a[0],
        af: profile.af,
        vd: profile.vf - profile.v[0],
    };
    // The direction of the velocity change first, as rsruckig orders it.
    let (a_max, a_min, j_max) = if s.vd >= 0.0 {
        (a_max, a_min, j_max)
    } else {
        (a_min, a_max, -j_max)
    };
    let found = s.time_none(profile, a_max, a_min, j_max)
        || s.time_acc0(profile, a_max, a_min, j_max)
        || s.time_none(profile, a_min, a_max, -j_max)
        || s.time_acc0(profile, a_min, a_max, -j_max);
    found.then(|| profile.t_sum[6] + profile.brake.duration + profile.accel.duration)
}

/// Boundary of one step-1 problem (after the brake pre-profile).
struct Step1 {
    a0: f64,
    af: f64,
    vd: f64,
}

impl Step1 {
    /// Acceleration saturated in the first phase (rsruckig `time_acc0`).
    fn time_acc0(&self, profile: &mut Profile, a_max: f64, a_min: f64, j_max: f64) -> bool {
        profile.t[0] = (-self.a0 + a_max) / j_max;
        profile.t[1] = (self.a0 * self.a0 + self.af * self.af) / (2.0 * a_max * j_max)
            - a_max / j_max
            + self.vd / a_max;
        profile.t[2] = (-self.af + a_max) / j_max;
        profile.t[3] = 0.0;
        profile.t[4] = 0.0;
        profile.t[5] = 0.0;
        profile.t[6] = 0.0;
        profile.check_for_velocity(ControlSigns::UDDU, ReachedLimits::Acc0, j_max, a_max, a_min)
    }

    /// No limit reached: jerk up then down, two solutions (rsruckig
    /// `time_none`, returning after the first found).
    fn time_none(&self, profile: &mut Profile, a_max: f64, a_min: f64, j_max: f64) -> bool {
        let h1 = (self.a0 * self.a0 + self.af * self.af) / 2.0 + j_max * self.vd;
        if h1 < 0.0 {
            return false;
        }
        let h1 = libm::sqrt(h1);
        for (t0, t2) in [
            (-(self.a0 + h1) / j_max, -(self.af + h1) / j_max),
            ((-self.a0 + h1) / j_max, (-self.af + h1) / j_max),
        ] {
            profile.t[0] = t0;
            profile.t[1] = 0.0;
            profile.t[2] = t2;
            profile.t[3] = 0.0;
            profile.t[4] = 0.0;
            profile.t[5] = 0.0;
            profile.t[6] = 0.0;
            if profile.check_for_velocity(
                ControlSigns::UDDU,
                ReachedLimits::None,
                j_max,
                a_max,
                a_min,
            ) {
                return true;
            }
        }
        false
    }
}
