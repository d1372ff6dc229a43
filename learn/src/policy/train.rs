//! Training: demonstration-wise train/validation split, Huber loss, Adam,
//! best weights by validation loss.

use super::features::{self, Standardizer, OUTPUTS};
use super::net::{self, Architecture, Net};
use super::{candle_err, Policy, PolicyConfig, PolicyError, PolicyFile};
use crate::dataset::Demonstration;
use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Training hyperparameters (seed Table 4.1 for the ranges it explored).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Network type.
    pub architecture: Architecture,
    /// Units per hidden layer / in the GRU (seed: 128–1024 feedforward, 128–512 GRU).
    pub hidden_units: usize,
    /// Passes over the training set (seed: 20–100 feedforward, 300–1200 GRU).
    pub epochs: usize,
    /// Transitions (feedforward) or demonstrations (GRU) per batch (seed: 64, 32).
    pub batch_size: usize,
    /// Adam learning rate (seed: 1e-4 feedforward; 1e-3 or 1e-4 GRU).
    pub learning_rate: f64,
    /// Whether inputs carry the time signal t/f.
    pub time_signal: bool,
    /// Demonstrations held out for validation (seed: 5 of 50).
    pub validation_demos: usize,
    /// Seed of the split, initialisation, shuffling and noise.
    pub seed: u64,
    /// Huber loss threshold, in standardised units.
    pub huber_delta: f64,
    /// Gaussian noise added to the standardised state inputs during training
    /// (makes autoregressive runs recover from their own small errors).
    pub input_noise: f64,
    /// Decoupled weight decay of AdamW (0: plain Adam, the seed's optimiser).
    #[serde(default)]
    pub weight_decay: f64,
    /// Loss weight of the release channel relative to each pose channel
    /// (1: all eight outputs alike, the seed's loss). The release signal is
    /// one of eight outputs but decides where the throw leaves the hand.
    #[serde(default = "one")]
    pub release_weight: f64,
    /// Learning rate at the last epoch of a cosine schedule that starts at
    /// `learning_rate` (`None`: constant, the seed's schedule).
    #[serde(default)]
    pub final_learning_rate: Option<f64>,
    /// Also train on every training demonstration mirrored in the capture
    /// frame's xz plane ([`mirrored`]): doubles a small set, assuming the
    /// demonstrator throws alike to the left and to the right (true of the
    /// simulator; an approximation for a one-handed human). `false`: the
    /// seed's data only.
    #[serde(default)]
    pub mirror_y: bool,
    /// Which block of `validation_demos` demonstrations of the seeded
    /// permutation is held out: 0 the last block (the default split), 1 the
    /// one before it, … up to n / `validation_demos` − 1. `ballista learn
    /// crossval` trains one policy per block, so every demonstration is
    /// held out exactly once.
    #[serde(default)]
    pub fold: usize,
}

/// A demonstration mirrored in the xz plane: y of positions and target
/// negated, orientations reflected (R → M R M with M = diag(1, −1, 1), i.e.
/// quaternion (x, y, z, w) → (−x, y, −z, w)), release unchanged. The name
/// gets a `~mirror` suffix.
pub fn mirrored(d: &Demonstration) -> Demonstration {
    let flip = |v: &nalgebra::Vector3<f64>| nalgebra::Vector3::new(v.x, -v.y, v.z);
    Demonstration {
        name: format!("{}~mirror", d.name),
        rate_hz: d.rate_hz,
        target_m: flip(&d.target_m),
        states: d
            .states
            .iter()
            .map(|s| {
                let q = s.orientation.quaternion();
                crate::dataset::State {
                    position_m: flip(&s.position_m),
                    orientation: nalgebra::UnitQuaternion::new_unchecked(
                        nalgebra::Quaternion::new(q.w, -q.i, q.j, -q.k),
                    ),
                    release: s.release,
                }
            })
            .collect(),
    }
}

fn one() -> f64 {
    1.0
}

/// The learning rate of `epoch` (1-based) of `epochs`: `lr` throughout, or
/// a cosine from `lr` at the first epoch down to `final_lr` at the last.
pub fn scheduled_learning_rate(lr: f64, final_lr: Option<f64>, epoch: usize, epochs: usize) -> f64 {
    match final_lr {
        None => lr,
        Some(end) if epochs > 1 => {
            let phase = (epoch.saturating_sub(1)) as f64 / (epochs - 1) as f64;
            end + (lr - end) * 0.5 * (1.0 + (std::f64::consts::PI * phase.min(1.0)).cos())
        }
        Some(_) => lr,
    }
}

impl TrainConfig {
    /// The seed's defaults for an architecture.
    pub fn defaults(architecture: Architecture) -> Self {
        match architecture {
            Architecture::Feedforward => Self {
                architecture,
                hidden_units: 256,
                epochs: 60,
                batch_size: 64,
                learning_rate: 1e-4,
                time_signal: true,
                validation_demos: 5,
                seed: 1,
                huber_delta: 1.0,
                input_noise: 0.05,
                weight_decay: 0.0,
                release_weight: 1.0,
                final_learning_rate: None,
                mirror_y: false,
                fold: 0,
            },
            Architecture::Gru => Self {
                architecture,
                hidden_units: 256,
                epochs: 300,
                batch_size: 32,
                learning_rate: 1e-3,
                time_signal: true,
                validation_demos: 5,
                seed: 1,
                huber_delta: 1.0,
                input_noise: 0.05,
                weight_decay: 0.0,
                release_weight: 1.0,
                final_learning_rate: None,
                mirror_y: false,
                fold: 0,
            },
        }
    }
}

/// Loss after one epoch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpochLoss {
    /// Epoch, from 1.
    pub epoch: usize,
    /// Mean training loss over the epoch's batches.
    pub train: f64,
    /// Validation loss (teacher forcing), if there is a validation set.
    pub validation: Option<f64>,
}

/// What a training run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingReport {
    /// Hyperparameters.
    pub config: TrainConfig,
    /// Names of the training demonstrations.
    pub train_demos: Vec<String>,
    /// Names of the validation demonstrations.
    pub validation_demos: Vec<String>,
    /// Epoch whose weights were kept.
    pub best_epoch: usize,
    /// Its validation loss (training loss when there is no validation set).
    pub best_loss: f64,
    /// Loss per epoch.
    pub history: Vec<EpochLoss>,
    /// Wall-clock training time, seconds.
    pub seconds: f64,
}

/// Splits demonstration indices into (train, validation), seeded: the
/// validation set is block `fold` of `validation` indices, counted from the
/// end of a seeded permutation (fold 0: its last `validation`). `None` when
/// the block does not fit (`(fold + 1) · validation > n`). At most n − 1
/// are held out, so something is left to train on.
pub fn split_demos(
    n: usize,
    validation: usize,
    seed: u64,
    fold: usize,
) -> Option<(Vec<usize>, Vec<usize>)> {
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ 0x5eed));
    let v = validation.min(n.saturating_sub(1));
    let end = n.checked_sub(fold.checked_mul(v)?)?;
    let start = end.checked_sub(v)?;
    if v == 0 && fold > 0 {
        return None;
    }
    let mut val: Vec<usize> = idx.drain(start..end).collect();
    let mut train = idx;
    train.sort_unstable();
    val.sort_unstable();
    Some((train, val))
}

/// Standardised (inputs, outputs) of each demonstration.
struct Sequences {
    xs: Vec<Vec<f32>>,
    ys: Vec<Vec<f32>>,
    lens: Vec<usize>,
}

fn sequences(
    demos: &[&Demonstration],
    time_signal: bool,
    input: &Standardizer,
    output: &Standardizer,
) -> Sequences {
    let mut s = Sequences {
        xs: Vec::new(),
        ys: Vec::new(),
        lens: Vec::new(),
    };
    for d in demos {
        let (xs, ys) = features::transitions(d, time_signal);
        s.lens.push(xs.len());
        s.xs.push(
            xs.into_iter()
                .flat_map(|mut x| {
                    input.apply(&mut x);
                    x
                })
                .collect(),
        );
        s.ys.push(
            ys.into_iter()
                .flat_map(|mut y| {
                    output.apply(&mut y);
                    y
                })
                .collect(),
        );
    }
    s
}

/// Element-wise Huber loss, weighted per output channel by `channels` (last
/// dimension, broadcast) and per step by `mask` (broadcast), normalised by
/// the total weight: with all weights 1 it is the plain mean.
fn huber(
    pred: &Tensor,
    target: &Tensor,
    mask: Option<&Tensor>,
    channels: &Tensor,
    delta: f64,
) -> candle_core::Result<Tensor> {
    let abs = (pred - target)?.abs()?;
    let quad = abs.clamp(0f32, delta as f32)?;
    let lin = (&abs - &quad)?;
    let el = ((quad.sqr()? * 0.5)? + (lin * delta)?)?.broadcast_mul(channels)?;
    let per_step = channels.sum_all()?;
    match mask {
        None => {
            let steps = (el.elem_count() / el.dim(el.rank() - 1)?) as f64;
            el.sum_all()?.broadcast_div(&(per_step * steps)?)
        }
        Some(m) => {
            let weighted = el.broadcast_mul(m)?.sum_all()?;
            weighted.broadcast_div(&(m.sum_all()? * per_step)?)
        }
    }
}

/// Per-channel loss weights: 1 for the pose step, `release` for the gripper.
fn channel_weights(release: f64, dev: &Device) -> candle_core::Result<Tensor> {
    let mut w = [1.0f32; OUTPUTS];
    w[OUTPUTS - 1] = release as f32;
    Tensor::from_slice(&w, OUTPUTS, dev)
}

/// Adds noise to the state part of standardised inputs (not time, not target).
fn add_noise(x: &mut [f32], width: usize, time_signal: bool, sigma: f64, rng: &mut ChaCha8Rng) {
    if sigma <= 0.0 {
        return;
    }
    let normal = Normal::new(0.0, sigma).expect("finite sigma");
    let first = usize::from(time_signal);
    for row in x.chunks_mut(width) {
        for v in &mut row[first..first + 8] {
            *v += normal.sample(rng) as f32;
        }
    }
}

/// A padded batch of sequences: inputs (B, T, F), outputs (B, T, 8), mask (B, T, 1).
fn batch(seq: &Sequences, which: &[usize], width: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>, usize) {
    let t_max = which.iter().map(|&i| seq.lens[i]).max().unwrap_or(0);
    let b = which.len();
    let mut x = vec![0.0f32; b * t_max * width];
    let mut y = vec![0.0f32; b * t_max * OUTPUTS];
    let mut m = vec![0.0f32; b * t_max];
    for (k, &i) in which.iter().enumerate() {
        let n = seq.lens[i];
        x[k * t_max * width..k * t_max * width + n * width].copy_from_slice(&seq.xs[i]);
        y[k * t_max * OUTPUTS..k * t_max * OUTPUTS + n * OUTPUTS].copy_from_slice(&seq.ys[i]);
        m[k * t_max..k * t_max + n]
            .iter_mut()
            .for_each(|v| *v = 1.0);
    }
    (x, y, m, t_max)
}

/// Copies of every variable, by name.
type Snapshot = Vec<(String, Tensor)>;

fn snapshot(varmap: &VarMap) -> candle_core::Result<Snapshot> {
    let data = varmap.data().lock().expect("varmap lock");
    data.iter()
        .map(|(k, v)| Ok((k.clone(), v.as_tensor().copy()?)))
        .collect()
}

fn restore(varmap: &VarMap, saved: &[(String, Tensor)]) -> candle_core::Result<()> {
    let data = varmap.data().lock().expect("varmap lock");
    for (k, t) in saved {
        data[k].set(t)?;
    }
    Ok(())
}

/// Mean unit quaternion (sign-aligned average, normalised) of the first states.
fn mean_initial_orientation(demos: &[&Demonstration]) -> [f64; 4] {
    let first = demos[0].states[0].orientation.coords;
    let mut sum = nalgebra::Vector4::zeros();
    for d in demos {
        let c = d.states[0].orientation.coords;
        sum += if c.dot(&first) < 0.0 { -c } else { c };
    }
    let q = sum.normalize();
    [q[0], q[1], q[2], q[3]]
}

impl TrainConfig {
    /// Checks the configuration for a data set of `demos` demonstrations
    /// before any work ([`train`] calls it first; a sweep checks every
    /// configuration of its grid with it before it trains any).
    pub fn check(&self, demos: usize) -> Result<(), PolicyError> {
        if demos < 2 {
            return Err(PolicyError::Training(format!(
                "need at least 2 demonstrations, got {}",
                demos
            )));
        }
        if !(self.release_weight.is_finite() && self.release_weight > 0.0)
            || self
                .final_learning_rate
                .is_some_and(|l| !(l.is_finite() && l > 0.0))
        {
            return Err(PolicyError::Training(
                "release_weight and final_learning_rate must be positive".into(),
            ));
        }
        if self.hidden_units == 0
            || self.batch_size == 0
            || self.epochs == 0
            || !self.learning_rate.is_finite()
            || self.learning_rate <= 0.0
        {
            return Err(PolicyError::Training(
                "hidden_units, batch_size, epochs and learning_rate must be positive".into(),
            ));
        }
        if self.hidden_units > MAX_HIDDEN_UNITS || self.epochs > MAX_EPOCHS {
            return Err(PolicyError::Training(format!(
                "hidden_units {} and epochs {} must be at most {MAX_HIDDEN_UNITS} and {MAX_EPOCHS}",
                self.hidden_units, self.epochs
            )));
        }
        for (name, v) in [
            ("input_noise", self.input_noise),
            ("weight_decay", self.weight_decay),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(PolicyError::Training(format!(
                    "{name} must be finite and ≥ 0, got {v:?}"
                )));
            }
        }
        if !(self.huber_delta.is_finite() && self.huber_delta > 0.0) {
            return Err(PolicyError::Training(format!(
                "huber_delta must be positive, got {:?}",
                self.huber_delta
            )));
        }
        if self.validation_demos >= demos {
            return Err(PolicyError::Training(format!(
                "{} held-out demonstrations leave none of the {} to train on",
                self.validation_demos, demos
            )));
        }
        Ok(())
    }
}

/// Most units per hidden layer [`train`] accepts.
pub const MAX_HIDDEN_UNITS: usize = 4096;
/// Most epochs [`train`] accepts.
pub const MAX_EPOCHS: usize = 1_000_000;

/// Trains a policy on `demos`; `on_epoch` sees every epoch's losses.
pub fn train(
    demos: &[Demonstration],
    cfg: &TrainConfig,
    on_epoch: &mut dyn FnMut(&EpochLoss),
) -> Result<Policy, PolicyError> {
    let started = std::time::Instant::now();
    cfg.check(demos.len())?;
    if let Some(d) = demos.iter().find(|d| d.states.len() < 2) {
        return Err(PolicyError::Training(format!(
            "demonstration {} has fewer than 2 samples",
            d.name
        )));
    }
    let rate_hz = demos[0].rate_hz;
    let (train_idx, val_idx) = split_demos(demos.len(), cfg.validation_demos, cfg.seed, cfg.fold)
        .ok_or_else(|| {
        PolicyError::Training(format!(
            "fold {} of {} held-out demonstrations does not fit in {} demonstrations",
            cfg.fold,
            cfg.validation_demos,
            demos.len()
        ))
    })?;
    let mirrors: Vec<Demonstration> = if cfg.mirror_y {
        train_idx.iter().map(|&i| mirrored(&demos[i])).collect()
    } else {
        Vec::new()
    };
    let train_set: Vec<&Demonstration> = train_idx
        .iter()
        .map(|&i| &demos[i])
        .chain(mirrors.iter())
        .collect();
    let val_set: Vec<&Demonstration> = val_idx.iter().map(|&i| &demos[i]).collect();
    let width = features::inputs(cfg.time_signal);
    let raw: Vec<features::Transitions> = train_set
        .iter()
        .map(|d| features::transitions(d, cfg.time_signal))
        .collect();
    let input = Standardizer::fit(
        raw.iter().flat_map(|(x, _)| x.iter().map(|r| r.as_slice())),
        width,
        1e-3,
    );
    let output = Standardizer::fit(
        raw.iter().flat_map(|(_, y)| y.iter().map(|r| r.as_slice())),
        OUTPUTS,
        1e-6,
    );
    let train_seq = sequences(&train_set, cfg.time_signal, &input, &output);
    let val_seq = sequences(&val_set, cfg.time_signal, &input, &output);

    let (varmap, net) = net::build(cfg.architecture, width, cfg.hidden_units, OUTPUTS, cfg.seed)
        .map_err(candle_err("building the network"))?;
    let params = ParamsAdamW {
        lr: cfg.learning_rate,
        beta1: 0.9,
        beta2: 0.999,
        eps: 1e-7,
        weight_decay: cfg.weight_decay,
    };
    let mut opt = AdamW::new(varmap.all_vars(), params).map_err(candle_err("optimiser"))?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_add(17));
    let dev = Device::Cpu;
    let mut history = Vec::with_capacity(cfg.epochs);
    let mut best: Option<(usize, f64, Snapshot)> = None;
    let ce = |c: &str| candle_err(c.to_string());
    let channels = channel_weights(cfg.release_weight, &dev).map_err(ce("loss weights"))?;

    // Feedforward: every transition of the training set, shuffled.
    let flat_x: Vec<f32> = train_seq.xs.concat();
    let flat_y: Vec<f32> = train_seq.ys.concat();
    let n_rows = flat_x.len() / width;
    let val_loss = |net: &Net| -> Result<Option<f64>, PolicyError> {
        if val_seq.lens.is_empty() {
            return Ok(None);
        }
        let loss = match cfg.architecture {
            Architecture::Feedforward => {
                let (x, y) = (val_seq.xs.concat(), val_seq.ys.concat());
                let n = x.len() / width;
                let xt = Tensor::from_vec(x, (n, width), &dev).map_err(ce("validation batch"))?;
                let yt = Tensor::from_vec(y, (n, OUTPUTS), &dev).map_err(ce("validation batch"))?;
                huber(
                    &net.forward(&xt).map_err(ce("forward"))?,
                    &yt,
                    None,
                    &channels,
                    cfg.huber_delta,
                )
            }
            Architecture::Gru => {
                let all: Vec<usize> = (0..val_seq.lens.len()).collect();
                let (x, y, m, t) = batch(&val_seq, &all, width);
                let b = all.len();
                let xt =
                    Tensor::from_vec(x, (b, t, width), &dev).map_err(ce("validation batch"))?;
                let yt =
                    Tensor::from_vec(y, (b, t, OUTPUTS), &dev).map_err(ce("validation batch"))?;
                let mt = Tensor::from_vec(m, (b, t, 1), &dev).map_err(ce("validation batch"))?;
                huber(
                    &net.forward(&xt).map_err(ce("forward"))?,
                    &yt,
                    Some(&mt),
                    &channels,
                    cfg.huber_delta,
                )
            }
        };
        Ok(Some(
            loss.and_then(|l| l.to_scalar::<f32>())
                .map_err(ce("validation loss"))? as f64,
        ))
    };

    for epoch in 1..=cfg.epochs {
        opt.set_learning_rate(scheduled_learning_rate(
            cfg.learning_rate,
            cfg.final_learning_rate,
            epoch,
            cfg.epochs,
        ));
        let mut sum = 0.0;
        let mut batches = 0usize;
        match cfg.architecture {
            Architecture::Feedforward => {
                let mut order: Vec<usize> = (0..n_rows).collect();
                order.shuffle(&mut rng);
                for chunk in order.chunks(cfg.batch_size) {
                    let mut x: Vec<f32> = chunk
                        .iter()
                        .flat_map(|&r| flat_x[r * width..(r + 1) * width].iter().copied())
                        .collect();
                    let y: Vec<f32> = chunk
                        .iter()
                        .flat_map(|&r| flat_y[r * OUTPUTS..(r + 1) * OUTPUTS].iter().copied())
                        .collect();
                    add_noise(&mut x, width, cfg.time_signal, cfg.input_noise, &mut rng);
                    let xt =
                        Tensor::from_vec(x, (chunk.len(), width), &dev).map_err(ce("batch"))?;
                    let yt =
                        Tensor::from_vec(y, (chunk.len(), OUTPUTS), &dev).map_err(ce("batch"))?;
                    let loss = huber(
                        &net.forward(&xt).map_err(ce("forward"))?,
                        &yt,
                        None,
                        &channels,
                        cfg.huber_delta,
                    )
                    .map_err(ce("loss"))?;
                    opt.backward_step(&loss).map_err(ce("backward"))?;
                    sum += loss.to_scalar::<f32>().map_err(ce("loss"))? as f64;
                    batches += 1;
                }
            }
            Architecture::Gru => {
                let mut order: Vec<usize> = (0..train_seq.lens.len()).collect();
                order.shuffle(&mut rng);
                for chunk in order.chunks(cfg.batch_size) {
                    let (mut x, y, m, t) = batch(&train_seq, chunk, width);
                    add_noise(&mut x, width, cfg.time_signal, cfg.input_noise, &mut rng);
                    let b = chunk.len();
                    let xt = Tensor::from_vec(x, (b, t, width), &dev).map_err(ce("batch"))?;
                    let yt = Tensor::from_vec(y, (b, t, OUTPUTS), &dev).map_err(ce("batch"))?;
                    let mt = Tensor::from_vec(m, (b, t, 1), &dev).map_err(ce("batch"))?;
                    let loss = huber(
                        &net.forward(&xt).map_err(ce("forward"))?,
                        &yt,
                        Some(&mt),
                        &channels,
                        cfg.huber_delta,
                    )
                    .map_err(ce("loss"))?;
                    opt.backward_step(&loss).map_err(ce("backward"))?;
                    sum += loss.to_scalar::<f32>().map_err(ce("loss"))? as f64;
                    batches += 1;
                }
            }
        }
        let e = EpochLoss {
            epoch,
            train: sum / batches.max(1) as f64,
            validation: val_loss(&net)?,
        };
        let score = e.validation.unwrap_or(e.train);
        if !score.is_finite() {
            return Err(PolicyError::Training(format!(
                "loss diverged at epoch {epoch} ({score})"
            )));
        }
        if best.as_ref().is_none_or(|(_, b, _)| score < *b) {
            best = Some((epoch, score, snapshot(&varmap).map_err(ce("snapshot"))?));
        }
        on_epoch(&e);
        history.push(e);
    }
    let (best_epoch, best_loss, saved) = best.expect("at least one epoch");
    restore(&varmap, &saved).map_err(ce("restoring the best weights"))?;
    let mut lens: Vec<usize> = train_set.iter().map(|d| d.states.len()).collect();
    lens.sort_unstable();
    let config = PolicyConfig {
        architecture: cfg.architecture,
        hidden_units: cfg.hidden_units,
        time_signal: cfg.time_signal,
        rate_hz,
        input,
        output,
        typical_samples: lens[lens.len() / 2],
        initial_orientation: mean_initial_orientation(&train_set),
    };
    let training = TrainingReport {
        config: cfg.clone(),
        // The data set's names (mirrored copies are implied by the config).
        train_demos: train_idx.iter().map(|&i| demos[i].name.clone()).collect(),
        validation_demos: val_set.iter().map(|d| d.name.clone()).collect(),
        best_epoch,
        best_loss,
        history,
        seconds: started.elapsed().as_secs_f64(),
    };
    Policy::new(PolicyFile { config, training }, varmap)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::dataset::State;
    use nalgebra::{UnitQuaternion, Vector3};

    /// Synthetic throws: the hand moves along x at a speed set by the target,
    /// releases at a fixed step. Simple enough for a tiny net in a few epochs.
    pub(crate) fn synthetic(n: usize) -> Vec<Demonstration> {
        (0..n)
            .map(|k| {
                let target_x = 1.5 + 0.3 * k as f64 / n as f64;
                let speed = target_x; // m/s
                let states = (0..30)
                    .map(|i| State {
                        position_m: Vector3::new(
                            speed * i as f64 / 100.0,
                            0.0,
                            0.02 * i as f64 / 30.0,
                        ),
                        orientation: UnitQuaternion::from_euler_angles(
                            0.0,
                            0.3 * i as f64 / 30.0,
                            0.1,
                        ),
                        release: if i >= 20 { 1.0 } else { 0.0 },
                    })
                    .collect();
                Demonstration {
                    name: format!("d{k}"),
                    rate_hz: 100.0,
                    target_m: Vector3::new(target_x, 0.0, -1.0),
                    states,
                }
            })
            .collect()
    }

    #[test]
    fn split_is_demonstration_wise_and_seeded() {
        let (t, v) = split_demos(10, 3, 4, 0).unwrap();
        assert_eq!(t.len(), 7);
        assert_eq!(v.len(), 3);
        assert!(t.iter().all(|i| !v.contains(i)));
        assert_eq!(split_demos(10, 3, 4, 0), Some((t, v)));
    }

    #[test]
    fn folds_hold_out_every_demonstration_exactly_once() {
        let mut seen = vec![0usize; 10];
        for fold in 0..5 {
            let (t, v) = split_demos(10, 2, 7, fold).unwrap();
            assert_eq!((t.len(), v.len()), (8, 2));
            assert!(t.iter().all(|i| !v.contains(i)));
            v.iter().for_each(|&i| seen[i] += 1);
        }
        assert!(seen.iter().all(|&c| c == 1), "{seen:?}");
        assert_eq!(split_demos(10, 2, 7, 5), None);
        assert_eq!(split_demos(10, 0, 7, 1), None);
        // Fold 0 is the default split.
        assert_eq!(split_demos(10, 2, 7, 0).unwrap().1.len(), 2);
    }

    #[test]
    fn a_fold_that_does_not_fit_is_a_training_error() {
        let d = synthetic(6);
        let cfg = TrainConfig {
            validation_demos: 2,
            fold: 3,
            ..TrainConfig::defaults(Architecture::Gru)
        };
        match train(&d, &cfg, &mut |_| {}) {
            Err(PolicyError::Training(m)) => assert!(m.contains("fold 3"), "{m}"),
            other => panic!("{:?}", other.map(|_| ())),
        }
    }

    #[test]
    fn flags_out_of_range_are_training_errors_naming_them_not_panics() {
        let d = synthetic(4);
        let base = TrainConfig::defaults(Architecture::Feedforward);
        for (cfg, needle) in [
            (
                TrainConfig {
                    input_noise: f64::NAN,
                    ..base.clone()
                },
                "input_noise",
            ),
            (
                TrainConfig {
                    input_noise: -1.0,
                    ..base.clone()
                },
                "input_noise",
            ),
            (
                TrainConfig {
                    weight_decay: -5.0,
                    ..base.clone()
                },
                "weight_decay",
            ),
            (
                TrainConfig {
                    epochs: usize::MAX,
                    ..base.clone()
                },
                "epochs",
            ),
            (
                TrainConfig {
                    hidden_units: 100_000,
                    ..base.clone()
                },
                "hidden_units",
            ),
            (
                TrainConfig {
                    validation_demos: 4,
                    ..base.clone()
                },
                "none of the 4",
            ),
        ] {
            match train(&d, &cfg, &mut |_| {}) {
                Err(PolicyError::Training(m)) => assert!(m.contains(needle), "{m}"),
                other => panic!("{needle}: {:?}", other.map(|_| ())),
            }
        }
    }

    #[test]
    fn a_mirrored_demonstration_reflects_positions_target_and_orientation() {
        let d = &synthetic(1)[0];
        let m = mirrored(d);
        assert_eq!(m.states.len(), d.states.len());
        assert_eq!(
            m.target_m,
            nalgebra::Vector3::new(d.target_m.x, -d.target_m.y, d.target_m.z)
        );
        let flip = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, -1.0, 1.0));
        for (a, b) in d.states.iter().zip(&m.states) {
            assert_eq!(b.position_m, flip * a.position_m);
            assert_eq!(b.release, a.release);
            // R' = M R M, a proper rotation.
            let expect = flip * a.orientation.to_rotation_matrix().matrix() * flip;
            assert!((b.orientation.to_rotation_matrix().matrix() - expect).norm() < 1e-12);
        }
        // Mirroring twice gives the original back.
        assert_eq!(mirrored(&m).states, d.states);
    }

    fn learns(arch: Architecture, epochs: usize, lr: f64, bound: f64) {
        let demos = synthetic(8);
        let cfg = TrainConfig {
            hidden_units: 32,
            epochs,
            learning_rate: lr,
            validation_demos: 2,
            input_noise: 0.0,
            batch_size: if arch == Architecture::Gru { 4 } else { 32 },
            ..TrainConfig::defaults(arch)
        };
        let mut first = None;
        let policy = train(&demos, &cfg, &mut |e| {
            first.get_or_insert(e.validation.unwrap());
        })
        .unwrap();
        let report = &policy.file.training;
        assert!(
            report.best_loss < bound,
            "{arch:?}: best validation loss {} (first {:?})",
            report.best_loss,
            first
        );
        assert!(report.best_loss < first.unwrap() / 4.0);
        // Best weights are kept: the reported loss is the minimum of the history.
        let min = report
            .history
            .iter()
            .filter_map(|e| e.validation)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(report.best_loss, min);
    }

    #[test]
    fn tiny_feedforward_learns_a_synthetic_throw() {
        learns(Architecture::Feedforward, 40, 3e-3, 0.05);
    }

    #[test]
    fn tiny_gru_learns_a_synthetic_throw() {
        learns(Architecture::Gru, 60, 1e-2, 0.05);
    }

    #[test]
    fn a_saved_policy_whose_description_is_broken_is_refused_naming_the_field() {
        let cfg = TrainConfig {
            hidden_units: 4,
            epochs: 1,
            validation_demos: 1,
            ..TrainConfig::defaults(Architecture::Feedforward)
        };
        let policy = train(&synthetic(3), &cfg, &mut |_| {}).unwrap();
        let dir = std::env::temp_dir().join(format!("ballista-policy-{}", std::process::id()));
        policy.save(&dir).unwrap();
        let path = dir.join(super::super::CONFIG_FILE);
        let good = std::fs::read_to_string(&path).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
        v["config"]["input"]["std"] = serde_json::json!([1.0]);
        std::fs::write(&path, v.to_string()).unwrap();
        let e = super::super::Policy::load(&dir).unwrap_err().to_string();
        assert!(
            e.contains("policy.json") && e.contains("config.input"),
            "{e}"
        );
        let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
        v["config"]["rate_hz"] = serde_json::json!(0.0);
        std::fs::write(&path, v.to_string()).unwrap();
        let e = super::super::Policy::load(&dir).unwrap_err().to_string();
        assert!(e.contains("config.rate_hz"), "{e}");
        // The intact file loads, and generation refuses absurd requests.
        std::fs::write(&path, &good).unwrap();
        let p = super::super::Policy::load(&dir).unwrap();
        let s0 = p.default_initial_state();
        let far = nalgebra::Vector3::new(1e308, 0.0, 0.0);
        assert!(p.generate(&s0, &far, 10).is_err());
        assert!(p
            .generate(&s0, &nalgebra::Vector3::new(1.5, 0.0, -1.0), usize::MAX)
            .is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn saved_policy_generates_the_same_throw_after_loading() {
        let demos = synthetic(4);
        let cfg = TrainConfig {
            hidden_units: 8,
            epochs: 2,
            validation_demos: 1,
            ..TrainConfig::defaults(Architecture::Gru)
        };
        let policy = train(&demos, &cfg, &mut |_| {}).unwrap();
        let dir = tempfile::tempdir().unwrap();
        policy.save(dir.path()).unwrap();
        let back = super::super::Policy::load(dir.path()).unwrap();
        let s0 = demos[0].states[0];
        let a = policy.generate(&s0, &demos[0].target_m, 20).unwrap();
        let b = back.generate(&s0, &demos[0].target_m, 20).unwrap();
        assert_eq!(a, b);
        assert_eq!(
            back.file.training.validation_demos,
            policy.file.training.validation_demos
        );
        assert_eq!(back.file.config.input.mean, policy.file.config.input.mean);
    }

    #[test]
    fn too_few_demonstrations_is_a_training_error() {
        let e = train(
            &synthetic(1),
            &TrainConfig::defaults(Architecture::Gru),
            &mut |_| {},
        )
        .unwrap_err();
        assert!(e.to_string().contains("at least 2 demonstrations"), "{e}");
    }

    #[test]
    fn cosine_schedule_runs_from_the_rate_to_the_final_rate() {
        assert_eq!(scheduled_learning_rate(1e-3, None, 7, 300), 1e-3);
        assert!((scheduled_learning_rate(1e-3, Some(1e-5), 1, 300) - 1e-3).abs() < 1e-12);
        assert!((scheduled_learning_rate(1e-3, Some(1e-5), 300, 300) - 1e-5).abs() < 1e-12);
        let mid = scheduled_learning_rate(1e-3, Some(1e-5), 150, 299);
        assert!((mid - 0.5 * (1e-3 + 1e-5)).abs() < 1e-9, "{mid}");
        let rates: Vec<f64> = (1..=50)
            .map(|e| scheduled_learning_rate(1e-3, Some(1e-5), e, 50))
            .collect();
        assert!(rates.windows(2).all(|w| w[1] < w[0]));
    }

    #[test]
    fn release_weight_scales_the_release_channel_of_the_loss() {
        let dev = Device::Cpu;
        // Two steps; an error of 0.5 in channel 0 of step 0 and of 0.5 in
        // the release channel of step 1 (quadratic part of the Huber loss).
        let mut p = vec![0.0f32; 2 * OUTPUTS];
        p[0] = 0.5;
        p[OUTPUTS + OUTPUTS - 1] = 0.5;
        let pred = Tensor::from_vec(p, (2, OUTPUTS), &dev).unwrap();
        let target = Tensor::zeros((2, OUTPUTS), candle_core::DType::F32, &dev).unwrap();
        let loss = |w: f64, mask: Option<&Tensor>| {
            let c = channel_weights(w, &dev).unwrap();
            huber(&pred, &target, mask, &c, 1.0)
                .unwrap()
                .to_scalar::<f32>()
                .unwrap() as f64
        };
        let each = 0.5 * 0.25;
        // Weight 1: the plain mean over 16 elements.
        assert!((loss(1.0, None) - 2.0 * each / 16.0).abs() < 1e-7);
        // Weight 3: the release error counts three times, over 2 × (7 + 3).
        assert!((loss(3.0, None) - 4.0 * each / 20.0).abs() < 1e-7);
        // A mask dropping step 1 removes the release error alone.
        let m = Tensor::from_vec(vec![1.0f32, 0.0], (2, 1), &dev).unwrap();
        assert!((loss(3.0, Some(&m)) - each / 10.0).abs() < 1e-7);
    }

    #[test]
    fn invalid_release_weight_or_final_rate_is_a_training_error() {
        for cfg in [
            TrainConfig {
                release_weight: 0.0,
                ..TrainConfig::defaults(Architecture::Gru)
            },
            TrainConfig {
                final_learning_rate: Some(f64::NAN),
                ..TrainConfig::defaults(Architecture::Gru)
            },
        ] {
            let e = train(&synthetic(4), &cfg, &mut |_| {}).unwrap_err();
            assert!(e.to_string().contains("must be positive"), "{e}");
        }
    }
}
