//! Ballista learn: throws learned from human demonstrations (seed Ch. 4).
//!
//! Motion capture → pre-processing → demonstration data set → behavioural
//! cloning policies (feedforward, GRU) → autoregressive throw generation →
//! evaluation against the demonstrations.

pub mod cli;
pub mod crossval;
pub mod dataset;
pub mod eval;
pub mod mocap;
pub mod plot;
pub mod policy;
pub mod preprocess;
pub mod simulate;
pub mod sweep;
pub mod throw_csv;
