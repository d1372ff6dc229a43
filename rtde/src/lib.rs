//! Universal Robots RTDE (Real-Time Data Exchange) for Ballista.
//!
//! - [`types`]: the ten RTDE data types and their big-endian encoding.
//! - [`message`]: protocol v2 packages and the stream reader.
//! - [`variables`]: every output and input name of UR's guide, by version.
//! - [`robot_state`]: what the robot reports each cycle, the I/O clients write,
//!   and the [`RobotStateProvider`] trait the simulated robot implements.
//! - [`controller`]: the controller side of a connection, sans-IO.
//! - [`client`]: the client side of a connection, sans-IO.
//! - [`server`]: a tokio RTDE server at a steady 500 Hz.
//! - [`registers`]: the register layout of Ballista's URScript streaming
//!   program (`urscript/ballista_stream.script`).
//! - [`servoj`]: the controller-side emulation of that program.
//! - [`sim`]: a simulated UR controller running it over a joint plant.
//! - [`hil_plant`]: the hil crate's simulated arm as that joint plant.
//! - [`trajectory`]: `TRAJ.json` read and resampled to the controller rate.
//! - [`stream`]: the host backend: stream a trajectory to a UR over RTDE.
//! - [`cli`]: `ballista stream --rtde` and `ballista sim --rtde` arguments.

#![allow(non_snake_case)] // frame names such as base_T_tcp

pub mod cli;
pub mod client;
pub mod controller;
pub mod hil_plant;
pub mod message;
pub mod registers;
pub mod robot_state;
pub mod server;
pub mod servoj;
pub mod sim;
pub mod stream;
pub mod trajectory;
pub mod types;
pub mod variables;

pub use robot_state::{ControllerIo, RobotSnapshot, RobotStateProvider};

pub use server::{Pace, RtdeServer, ServerConfig};
pub use stream::{stream_rtde, stream_rtde_trajectory, Report, StreamOptions};
