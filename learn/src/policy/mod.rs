//! Behavioural-cloning policies (seed Ch. 4.3.3): a feedforward network on
//! shuffled state transitions and a GRU on whole demonstrations, both with
//! the footprint of [`features`], trained with a Huber loss, saved as
//! safetensors weights plus a JSON description, run autoregressively.

pub mod features;
pub mod net;
pub mod train;

use crate::dataset::State;
use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use features::Standardizer;
use nalgebra::{UnitQuaternion, Vector3};
pub use net::Architecture;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
pub use train::{train, TrainConfig, TrainingReport};

/// What a saved policy needs besides its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyConfig {
    /// Network type.
    pub architecture: Architecture,
    /// Units per hidden layer (feedforward) or in the GRU.
    pub hidden_units: usize,
    /// Whether the input carries the time signal t/f.
    pub time_signal: bool,
    /// Sampling rate of the demonstrations, Hz (one step = 1/rate).
    pub rate_hz: f64,
    /// Input standardisation (training set).
    pub input: Standardizer,
    /// Output standardisation (training set).
    pub output: Standardizer,
    /// Median training-demonstration length: the default generation length, samples.
    pub typical_samples: usize,
    /// Mean initial orientation of the training demonstrations [qx, qy, qz, qw]:
    /// the default start orientation for generation.
    pub initial_orientation: [f64; 4],
}

/// `policy.json`: the configuration and how the weights were obtained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyFile {
    /// Network description.
    pub config: PolicyConfig,
    /// Training run.
    pub training: TrainingReport,
}

/// Why a policy could not be saved, loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// File system error.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Malformed `policy.json`.
    #[error("{path}: {source}")]
    Json {
        /// File.
        path: PathBuf,
        /// Cause.
        source: serde_json::Error,
    },
    /// Tensor or weights-file error.
    #[error("{context}: {source}")]
    Candle {
        /// What was being done.
        context: String,
        /// Cause.
        source: candle_core::Error,
    },
    /// Training cannot start.
    #[error("cannot train: {0}")]
    Training(String),
    /// A generation request is invalid.
    #[error("invalid generation request: {0}")]
    Request(String),
    /// `policy.json` parsed but describes no usable network.
    #[error("{path}: {reason}")]
    Config {
        /// File.
        path: PathBuf,
        /// The field and what is wrong with it.
        reason: String,
    },
}

/// Largest target component [`Policy::generate`] accepts, metres (a throw
/// lands within metres; far beyond, the network's inputs lose all meaning).
pub const MAX_TARGET_M: f64 = 100.0;

/// Most states one [`Policy::generate`] call produces (an hour at 250 Hz).
pub const MAX_GENERATED_SAMPLES: usize = 1_000_000;

impl PolicyConfig {
    /// Checks what [`Policy::load`] and [`Policy::generate`] rely on, naming the field.
    pub fn check(&self) -> Result<(), String> {
        let inputs = features::inputs(self.time_signal);
        if !(1..=train::MAX_HIDDEN_UNITS).contains(&self.hidden_units) {
            return Err(format!(
                "config.hidden_units {} must be 1..={}",
                self.hidden_units,
                train::MAX_HIDDEN_UNITS
            ));
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(format!(
                "config.rate_hz {:?} must be positive",
                self.rate_hz
            ));
        }
        if !(1..=MAX_GENERATED_SAMPLES).contains(&self.typical_samples) {
            return Err(format!(
                "config.typical_samples {} must be 1..={MAX_GENERATED_SAMPLES}",
                self.typical_samples
            ));
        }
        let q = self.initial_orientation;
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 1e-9) {
            return Err(format!(
                "config.initial_orientation {q:?} is not a rotation"
            ));
        }
        for (name, st, width) in [
            ("input", &self.input, inputs),
            ("output", &self.output, features::OUTPUTS),
        ] {
            if st.mean.len() != width || st.std.len() != width {
                return Err(format!(
                    "config.{name} has {} means and {} deviations, the network {width}",
                    st.mean.len(),
                    st.std.len()
                ));
            }
            if st.mean.iter().any(|v| !v.is_finite())
                || st.std.iter().any(|v| !(v.is_finite() && *v > 0.0))
            {
                return Err(format!(
                    "config.{name}: means must be finite and deviations positive"
                ));
            }
        }
        Ok(())
    }
}

pub(crate) fn candle_err(
    context: impl Into<String>,
) -> impl FnOnce(candle_core::Error) -> PolicyError {
    let context = context.into();
    move |source| PolicyError::Candle { context, source }
}

/// A trained policy, ready to generate throws.
pub struct Policy {
    /// Description and training record.
    pub file: PolicyFile,
    varmap: VarMap,
    fast: net::FastNet,
}

/// Weights file name inside a policy directory.
pub const WEIGHTS_FILE: &str = "policy.safetensors";
/// Description file name inside a policy directory.
pub const CONFIG_FILE: &str = "policy.json";

impl std::fmt::Debug for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Policy")
            .field("file", &self.file)
            .finish_non_exhaustive()
    }
}

impl Policy {
    /// Wraps trained variables.
    pub fn new(file: PolicyFile, varmap: VarMap) -> Result<Self, PolicyError> {
        let fast = net::FastNet::from_varmap(file.config.architecture, &varmap)
            .map_err(candle_err("extracting weights"))?;
        Ok(Self { file, varmap, fast })
    }

    /// The network description.
    pub fn config(&self) -> &PolicyConfig {
        &self.file.config
    }

    /// Writes `policy.safetensors` and `policy.json` into `dir` (created if
    /// missing). Both or neither: when one cannot be written, the other is
    /// removed again, so no half policy is left to load.
    pub fn save(&self, dir: &Path) -> Result<(), PolicyError> {
        std::fs::create_dir_all(dir).map_err(|source| PolicyError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let weights = dir.join(WEIGHTS_FILE);
        let path = dir.join(CONFIG_FILE);
        let result = (|| {
            let json =
                serde_json::to_string_pretty(&self.file).map_err(|source| PolicyError::Json {
                    path: path.clone(),
                    source,
                })?;
            self.varmap
                .save(&weights)
                .map_err(candle_err(format!("writing {}", weights.display())))?;
            std::fs::write(&path, json).map_err(|source| PolicyError::Io {
                path: path.clone(),
                source,
            })
        })();
        if result.is_err() {
            // Best effort: the error that stopped the writing is what matters.
            let _ = std::fs::remove_file(&weights);
            if path.is_file() {
                let _ = std::fs::remove_file(&path);
            }
        }
        result
    }

    /// Reads a policy directory written by [`Policy::save`].
    pub fn load(dir: &Path) -> Result<Self, PolicyError> {
        let path = dir.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&path).map_err(|source| PolicyError::Io {
            path: path.clone(),
            source,
        })?;
        let file: PolicyFile = serde_json::from_str(&text).map_err(|source| PolicyError::Json {
            path: path.clone(),
            source,
        })?;
        file.config.check().map_err(|reason| PolicyError::Config {
            path: path.clone(),
            reason,
        })?;
        let c = &file.config;
        let mut varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        net::Net::new(
            c.architecture,
            features::inputs(c.time_signal),
            c.hidden_units,
            features::OUTPUTS,
            vb,
        )
        .map_err(candle_err("building the network"))?;
        let weights = dir.join(WEIGHTS_FILE);
        varmap
            .load(&weights)
            // Candle's error names the file itself.
            .map_err(candle_err("reading the policy weights"))?;
        Self::new(file, varmap)
    }

    /// The default start state: at the origin, the training set's mean
    /// initial orientation, gripper closed.
    pub fn default_initial_state(&self) -> State {
        let [x, y, z, w] = self.file.config.initial_orientation;
        State {
            position_m: Vector3::zeros(),
            orientation: UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
            release: 0.0,
        }
    }

    /// Runs the policy autoregressively for `samples` states (the first is
    /// `initial`), aiming at `target_m` (relative to the motion start).
    pub fn generate(
        &self,
        initial: &State,
        target_m: &Vector3<f64>,
        samples: usize,
    ) -> Result<Vec<State>, PolicyError> {
        if !(1..=MAX_GENERATED_SAMPLES).contains(&samples) {
            return Err(PolicyError::Request(format!(
                "{samples} samples; 1..={MAX_GENERATED_SAMPLES}"
            )));
        }
        let finite = initial
            .position_m
            .iter()
            .chain(target_m.iter())
            .all(|v| v.is_finite())
            && initial.release.is_finite();
        if !finite {
            return Err(PolicyError::Request(
                "initial state and target must be finite".into(),
            ));
        }
        if let Some(v) = target_m.iter().find(|v| v.abs() > MAX_TARGET_M) {
            return Err(PolicyError::Request(format!(
                "target component {v:?} m is beyond ±{MAX_TARGET_M} m"
            )));
        }
        let c = &self.file.config;
        let mut out = Vec::with_capacity(samples);
        out.push(*initial);
        let mut s = *initial;
        let mut net_state = self.fast.start();
        let mut y = [0.0f32; features::OUTPUTS];
        for step in 0..samples - 1 {
            let mut x = features::input(step, c.rate_hz, &s, target_m, c.time_signal);
            c.input.apply(&mut x);
            self.fast.step(&mut net_state, &x, &mut y);
            c.output.invert(&mut y);
            s = features::next_state(&s, &y);
            out.push(s);
        }
        Ok(out)
    }
}
