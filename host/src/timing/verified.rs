//! TOPP-RA enforces the limits at gridpoints only; between them the
//! acceleration can overshoot by a fraction of a percent. This wrapper
//! resamples the result at a dense rate and, while a limit is exceeded,
//! re-plans with that limit tightened by the overshoot, so what leaves the
//! host honours the limits on the dense check.

use super::{TimingError, Toppra, ToppraSolution};
use crate::robot::JointLimits;
use crate::trajectory::{verify_limits, LimitUsage, LimitViolation};

/// Rounds of tightening before giving up (one or two suffice in practice).
const MAX_ROUNDS: usize = 6;

/// Why no verified parametrization was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VerifiedError {
    /// TOPP-RA itself failed.
    #[error(transparent)]
    Timing(#[from] TimingError),
    /// A position limit or a non-finite value showed up on the dense check
    /// (tightening speed limits cannot fix those).
    #[error("dense limit check: {0}")]
    Violation(#[from] LimitViolation),
    /// Tightening did not converge.
    #[error("limits still exceeded after {rounds} rounds of tightening (velocity use {velocity:.4}, acceleration use {acceleration:.4})")]
    NotConverged {
        /// Rounds tried.
        rounds: usize,
        /// Last velocity use.
        velocity: f64,
        /// Last acceleration use.
        acceleration: f64,
    },
}

/// A parametrization that passed the dense check.
#[derive(Debug, Clone)]
pub struct VerifiedSolution {
    /// The final solve (its `solve_time_us` is that of the last round).
    pub solution: ToppraSolution,
    /// Worst limit use on the dense check (≤ 1 + `rel_tol`).
    pub usage: LimitUsage,
    /// Factor applied to the velocity limits in the final round (≤ 1).
    pub velocity_scale: f64,
    /// Factor applied to the acceleration limits in the final round (≤ 1).
    pub acceleration_scale: f64,
    /// Rounds used (1 = the plain solve passed).
    pub rounds: usize,
}

/// Solves `problem`, checks it against `limits` at `rate_hz`, and tightens
/// the speed and acceleration limits until the check passes within
/// `rel_tol`. `limits` also supplies the position limits checked.
pub fn solve_within_limits(
    problem: &Toppra<'_>,
    limits: &JointLimits,
    rate_hz: f64,
    rel_tol: f64,
) -> Result<VerifiedSolution, VerifiedError> {
    solve_within_limits_at_knots(problem, limits, rate_hz, None, rel_tol)
}

/// [`solve_within_limits`], also holding the limits between the knots the
/// motion will be streamed as (`knot_rate_hz`): the executor interpolates
/// them with quintic Hermite segments, which overshoot where the
/// time-optimal path acceleration switches inside a knot interval
/// ([`crate::trajectory::knot_interpolant_usage`]). The overshoot is
/// measured each round and the limits tightened by it, as for the dense
/// check.
pub fn solve_within_limits_at_knots(
    problem: &Toppra<'_>,
    limits: &JointLimits,
    rate_hz: f64,
    knot_rate_hz: Option<f64>,
    rel_tol: f64,
) -> Result<VerifiedSolution, VerifiedError> {
    let mut v_scale: f64 = 1.0;
    let mut a_scale: f64 = 1.0;
    let mut usage = LimitUsage {
        velocity: 0.0,
        acceleration: 0.0,
        samples: 0,
    };
    for round in 1..=MAX_ROUNDS {
        let vel: Vec<f64> = problem
            .vel_limits_rad_s
            .iter()
            .map(|v| v * v_scale)
            .collect();
        let acc: Vec<f64> = problem
            .acc_limits_rad_s2
            .iter()
            .map(|a| a * a_scale)
            .collect();
        let solution = Toppra {
            vel_limits_rad_s: &vel,
            acc_limits_rad_s2: &acc,
            ..problem.clone()
        }
        .solve()?;
        // Infinite slack: only positions and non-finite values error here;
        // speed and acceleration overshoot are measured and fixed below.
        usage = verify_limits(&solution.parametrization, limits, rate_hz, f64::INFINITY)?;
        if let Some(knot_rate_hz) = knot_rate_hz {
            let knots = crate::trajectory::sample_knots(&solution.parametrization, knot_rate_hz);
            let (v, a) = crate::trajectory::knot_interpolant_usage(&knots, limits);
            usage.velocity = usage.velocity.max(v);
            usage.acceleration = usage.acceleration.max(a);
        }
        if usage.velocity <= 1.0 + rel_tol && usage.acceleration <= 1.0 + rel_tol {
            return Ok(VerifiedSolution {
                solution,
                usage,
                velocity_scale: v_scale,
                acceleration_scale: a_scale,
                rounds: round,
            });
        }
        // A hair beyond the measured overshoot, so the next round lands inside.
        if usage.velocity > 1.0 + rel_tol {
            v_scale *= (1.0 - 1e-4) / usage.velocity;
        }
        if usage.acceleration > 1.0 + rel_tol {
            a_scale *= (1.0 - 1e-4) / usage.acceleration;
        }
    }
    Err(VerifiedError::NotConverged {
        rounds: MAX_ROUNDS,
        velocity: usage.velocity,
        acceleration: usage.acceleration,
    })
}
