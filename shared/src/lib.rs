//! The wire protocol Ballista's host and controller speak.
//!
//! `#![no_std]`, no allocation: the same code runs on the controller board,
//! in the simulator and in the async host.
//!
//! - [`units`]: knots, limits, tolerances, the release event.
//! - [`message`]: every message, with who sends it and what the receiver does.
//! - [`error`]: refusal codes and frame errors.
//! - [`frame`]: `COBS(postcard(envelope) ‖ CRC-32) ‖ 0x00` and a streaming decoder.
//! - [`link`]: reliability (sequence numbers, acks, retransmission, credit).
//! - [`session`]: handshake, session ownership, watchdog.
//! - [`clock`]: controller clock offset and drift estimation.
//! - [`stats`]: link counters.
//! - [`segment`]: the extremes of a segment between knots (position, speed,
//!   acceleration), and the acceleration bound.
#![no_std]

pub mod clock;
pub mod error;
pub mod frame;
pub mod link;
pub mod message;
pub mod segment;
pub mod session;
pub mod stats;
pub mod units;

pub use error::{ErrorCode, FrameError, Reject};
pub use frame::{Body, Envelope, FrameDecoder, MAX_FRAME_LEN};
pub use message::{ControllerMessage, Event, HostMessage, PROTOCOL_VERSION};
pub use stats::LinkStats;
pub use units::{
    Interpolation, JointLimit, JointVector, Knot, ReleaseEvent, ReleaseMode, MAX_JOINTS,
};
