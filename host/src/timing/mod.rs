//! Time parametrization of joint paths: TOPP-RA with an exact per-stage LP,
//! a dense-check wrapper that tightens limits until they hold between
//! gridpoints too, and stretching to a prescribed duration.

pub mod lp2;
mod parametrization;
mod toppra;
mod verified;

pub use parametrization::PathParametrization;
pub use toppra::{TcpSpeedLimit, Toppra, ToppraSolution};
pub use verified::{
    solve_within_limits, solve_within_limits_at_knots, VerifiedError, VerifiedSolution,
};

/// Why a path could not be time-parametrized.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimingError {
    /// Limits or path have the wrong number of joints.
    #[error("{what}: expected {expected} joints, got {got}")]
    WrongDof {
        /// Which input.
        what: &'static str,
        /// Joints expected.
        expected: usize,
        /// Joints given.
        got: usize,
    },
    /// A limit is zero, negative or not finite.
    #[error("{what}: joint {joint} has unusable value {value}")]
    BadLimit {
        /// Which limit.
        what: &'static str,
        /// Zero-based joint.
        joint: usize,
        /// The value.
        value: f64,
    },
    /// Fewer than two gridpoints requested.
    #[error("need at least 2 gridpoints, got {0}")]
    TooFewGridpoints(usize),
    /// A boundary path velocity is negative or not finite.
    #[error("{what} {value} must be finite and ≥ 0")]
    BadBoundaryVelocity {
        /// Which boundary.
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// No admissible motion passes this stage.
    #[error("limits make the path infeasible at stage {stage} (s = {s:.6})")]
    Infeasible {
        /// Stage index.
        stage: usize,
        /// Path parameter where the stage starts.
        s: f64,
    },
    /// The requested start velocity is outside the controllable set.
    #[error("start path velocity {sd_start} outside the controllable range [{sd_min}, {sd_max}]")]
    StartVelocityInfeasible {
        /// Requested ṡ at the start.
        sd_start: f64,
        /// Smallest controllable ṡ.
        sd_min: f64,
        /// Largest controllable ṡ.
        sd_max: f64,
    },
    /// The requested end velocity violates the velocity limits at the end.
    #[error("end path velocity {sd_end} above the limit {sd_max} at the path end")]
    EndVelocityInfeasible {
        /// Requested ṡ at the end.
        sd_end: f64,
        /// Largest admissible ṡ there.
        sd_max: f64,
    },
    /// Stretching to a duration shorter than the time-optimal one.
    #[error("requested duration {requested_s} s is shorter than the time-optimal {minimum_s} s")]
    DurationTooShort {
        /// Requested duration.
        requested_s: f64,
        /// Time-optimal duration.
        minimum_s: f64,
    },
}
