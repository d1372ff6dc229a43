//! Host side of the controller link: reading `TRAJ.json`, streaming it with
//! flow control, and recording what happened.
//!
//! - [`trajectory_file`]: the `TRAJ.json` format and its validation.
//! - [`streamer`]: the sans-IO streaming state machine (handshake, clock
//!   sync, paced knots, release, stop, close).
//! - [`client`]: the tokio shell (serial port or TCP, timers, Ctrl-C).
//! - [`demo`]: `ballista demo` — plan, stream, execute, throw, report.
//! - [`sim`]: a whole stream against the simulated cell in virtual time.
//! - [`throw_trial`]: one throw on the simulated cell, judged against its plan.
//! - [`telemetry_log`]: JSON-lines log of telemetry and events.
//! - [`plots`]: SVG plots of a demo throw.
//! - [`progress`]: the terminal progress bar.

pub mod client;
pub mod demo;
pub mod pick;
pub mod plots;
pub mod progress;
pub mod sim;
pub mod streamer;
pub mod telemetry_log;
pub mod throw_trial;
pub mod trajectory_file;

pub use streamer::{
    ReleaseStrategy, StreamError, StreamEvent, StreamOptions, StreamOutcome, StreamReport, Streamer,
};
pub use trajectory_file::{StreamTrajectory, TrajectoryRecord};
