//! Hyperparameter sweep reproducing the seed's comparison (Ch. 4.4): model
//! size, epochs, learning rate and the time signal, each model trained and
//! evaluated on the same demonstration-wise split.

use crate::dataset::Demonstration;
use crate::eval::{evaluate, Evaluation};
use crate::plot::Panel;
use crate::policy::{train, Architecture, Policy, PolicyError, TrainConfig};
use serde::{Deserialize, Serialize};

/// The grid: every combination is trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepGrid {
    /// Architectures.
    pub architectures: Vec<Architecture>,
    /// Hidden sizes.
    pub hidden_units: Vec<usize>,
    /// Epoch counts.
    pub epochs: Vec<usize>,
    /// Learning rates.
    pub learning_rates: Vec<f64>,
    /// With / without the time signal.
    pub time_signal: Vec<bool>,
    /// AdamW weight decays (0: plain Adam).
    pub weight_decays: Vec<f64>,
}

/// One trained and evaluated model of the sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRow {
    /// Hyperparameters.
    pub config: TrainConfig,
    /// Train and validation metrics.
    pub evaluation: Evaluation,
    /// Training time, seconds.
    pub train_seconds: f64,
}

/// Every combination of the grid, based on `base` (split, seed, batch sizes per architecture).
pub fn configurations(grid: &SweepGrid, base: &TrainConfig) -> Vec<TrainConfig> {
    let mut out = Vec::new();
    for &architecture in &grid.architectures {
        for &hidden_units in &grid.hidden_units {
            for &epochs in &grid.epochs {
                for &learning_rate in &grid.learning_rates {
                    for &time_signal in &grid.time_signal {
                        for &weight_decay in &grid.weight_decays {
                            out.push(TrainConfig {
                                architecture,
                                hidden_units,
                                epochs,
                                learning_rate,
                                time_signal,
                                weight_decay,
                                batch_size: TrainConfig::defaults(architecture).batch_size,
                                ..base.clone()
                            });
                        }
                    }
                }
            }
        }
    }
    out
}

/// Trains and evaluates one configuration.
pub fn run_one(demos: &[Demonstration], cfg: &TrainConfig) -> Result<SweepRow, PolicyError> {
    train_and_evaluate(demos, cfg).map(|(_, row)| row)
}

/// Trains one configuration; returns the policy and its evaluation.
pub fn train_and_evaluate(
    demos: &[Demonstration],
    cfg: &TrainConfig,
) -> Result<(Policy, SweepRow), PolicyError> {
    let policy = train(demos, cfg, &mut |_| {})?;
    let by_name = |names: &[String]| -> Vec<&Demonstration> {
        demos.iter().filter(|d| names.contains(&d.name)).collect()
    };
    let t = &policy.file.training;
    let train_m = evaluate(&policy, &by_name(&t.train_demos))?;
    let val = by_name(&t.validation_demos);
    let validation = if val.is_empty() {
        None
    } else {
        Some(evaluate(&policy, &val)?)
    };
    let row = SweepRow {
        config: cfg.clone(),
        evaluation: Evaluation {
            train: train_m,
            validation,
        },
        train_seconds: t.seconds,
    };
    Ok((policy, row))
}

fn throw(row: &SweepRow, validation: bool) -> f64 {
    let m = if validation {
        row.evaluation
            .validation
            .as_ref()
            .unwrap_or(&row.evaluation.train)
    } else {
        &row.evaluation.train
    };
    m.mean_throw_error_m.unwrap_or(f64::INFINITY)
}

/// Best mean throw error per value of each hyperparameter, per architecture
/// and set (the seed's Fig. 4.7).
pub fn panels(rows: &[SweepRow]) -> Vec<Panel> {
    type Key = fn(&TrainConfig) -> String;
    let keys: [(&str, Key); 5] = [
        ("units", |c| c.hidden_units.to_string()),
        ("epochs", |c| c.epochs.to_string()),
        ("learning rate", |c| format!("{:e}", c.learning_rate)),
        ("time signal", |c| {
            if c.time_signal {
                "with".into()
            } else {
                "without".into()
            }
        }),
        ("weight decay", |c| format!("{}", c.weight_decay)),
    ];
    keys.iter()
        .map(|(title, key)| {
            let mut series = Vec::new();
            for arch in [Architecture::Feedforward, Architecture::Gru] {
                for validation in [false, true] {
                    let mut pts: Vec<(String, f64)> = Vec::new();
                    for r in rows.iter().filter(|r| r.config.architecture == arch) {
                        let k = key(&r.config);
                        let v = throw(r, validation);
                        match pts.iter_mut().find(|(c, _)| *c == k) {
                            Some(p) => p.1 = p.1.min(v),
                            None => pts.push((k, v)),
                        }
                    }
                    if !pts.is_empty() {
                        series.push((
                            format!("{arch:?} {}", if validation { "val" } else { "train" })
                                .to_lowercase(),
                            pts,
                        ));
                    }
                }
            }
            Panel {
                title: title.to_string(),
                series,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_expands_to_every_combination_with_architecture_batch_sizes() {
        let grid = SweepGrid {
            architectures: vec![Architecture::Feedforward, Architecture::Gru],
            hidden_units: vec![128, 256],
            epochs: vec![10],
            learning_rates: vec![1e-3, 1e-4],
            time_signal: vec![true, false],
            weight_decays: vec![0.0, 0.05],
        };
        let c = configurations(&grid, &TrainConfig::defaults(Architecture::Gru));
        assert_eq!(c.len(), 32);
        assert_eq!(c.iter().filter(|c| c.weight_decay == 0.05).count(), 16);
        assert!(c
            .iter()
            .filter(|c| c.architecture == Architecture::Feedforward)
            .all(|c| c.batch_size == 64));
        assert!(c
            .iter()
            .filter(|c| c.architecture == Architecture::Gru)
            .all(|c| c.batch_size == 32));
    }
}
