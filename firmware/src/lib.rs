//! Ballista's real-time trajectory executor, `#![no_std]`: the same code runs
//! on a controller board and inside the simulator.
//!
//! - [`config`]: what the controller is (DoF, servo period, limits) and the
//!   executor's tolerances and timeouts.
//! - [`setpoint`]: a tick's input ([`Measured`]) and output ([`Setpoint`]).
//! - `buffer`: the fixed knot ring; `validate`: knot checks at ingestion
//!   ([`KnotValidator`] runs them outside an executor, for the host).
//! - `interpolate`: quintic, cubic and linear Hermite segments.
//! - `scaling`: the slewed speed scale and its integer clock.
//! - `release`: the throw release trigger (timed, sub-tick; or tolerance).
//! - `stop`: jerk-limited controlled stops (Ruckig).
//! - [`executor`]: lifecycle, monitors and the tick.
//! - [`controller`]: executor plus link side (session, messages), bytes in
//!   and out; [`Link`] alone for a board that ticks from its interrupt.
//!
//! The tick allocates nothing and has no panic path; the Ruckig stop planner
//! allocates its buffers once, at init (boards provide a fixed static heap).
#![no_std]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::indexing_slicing,
        clippy::panic_in_result_fn
    )
)]

extern crate alloc;

mod buffer;
pub mod config;
pub mod controller;
pub mod executor;
mod interpolate;
mod release;
mod scaling;
pub mod setpoint;
mod stop;
mod validate;

pub use config::{
    ConfigError, ControllerConfig, DEFAULT_SERVO_PERIOD_US, DEFAULT_STOPPED_VELOCITY_RAD_S,
    KNOT_CAPACITY,
};
pub use controller::{Controller, ExecutorAccess, Link};
pub use executor::{CommitError, Executor, ExecutorStats, KnotIntake, KnotsChecked};
pub use setpoint::{Measured, Setpoint};
pub use validate::{min_segment_us, KnotValidator, SEGMENT_VELOCITY_TOLERANCE};

/// Re-exported so the simulator and the boards name the same types.
pub use ballista_shared::units::{GripperState, JointLimit, JointLimits, JointVector};
