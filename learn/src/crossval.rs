//! K-fold cross-validation of one training configuration: the data set's
//! seeded permutation is cut into blocks of `validation_demos`
//! demonstrations, and one policy is trained per block with that block held
//! out ([`TrainConfig::fold`]), so every demonstration is a validation
//! demonstration exactly once. With 5 held-out demonstrations of 50 (the
//! seed's protocol) one split's figures depend heavily on which 5 they are;
//! the mean over the 10 folds does not.

use crate::dataset::Demonstration;
use crate::eval::Metrics;
use crate::policy::{Policy, PolicyError, TrainConfig};
use crate::sweep::train_and_evaluate;
use serde::{Deserialize, Serialize};

/// One fold's validation figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldResult {
    /// Fold index (0: the default split).
    pub fold: usize,
    /// The held-out demonstrations.
    pub validation_demos: Vec<String>,
    /// Metrics on the held-out demonstrations.
    pub validation: Metrics,
    /// Metrics on the training demonstrations (without mirrored copies).
    pub train: Metrics,
    /// Training time, seconds.
    pub train_seconds: f64,
}

/// Mean and population standard deviation over the folds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Mean.
    pub mean: f64,
    /// Standard deviation over the folds.
    pub std: f64,
    /// Smallest fold value.
    pub min: f64,
    /// Largest fold value.
    pub max: f64,
}

impl Spread {
    /// Of a non-empty sample.
    pub fn of(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        Some(Self {
            mean,
            std,
            min: v.iter().cloned().fold(f64::INFINITY, f64::min),
            max: v.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// The whole cross-validation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrossValidation {
    /// The configuration every fold was trained with (`fold` aside).
    pub config: TrainConfig,
    /// Per fold.
    pub folds: Vec<FoldResult>,
    /// Validation cosine similarity over the folds.
    pub cosine_similarity: Spread,
    /// Validation mean throw error over the folds, metres; `None` when a
    /// fold has a validation throw that never releases (infinite error).
    pub mean_throw_error_m: Option<Spread>,
    /// Held-out throws whose generated release crosses 0.5, over all folds.
    pub valid_releases: usize,
    /// Held-out throws over all folds.
    pub validation_throws: usize,
}

/// Number of folds of `validation` demonstrations that `n` demonstrations hold.
pub fn fold_count(n: usize, validation: usize) -> usize {
    if validation == 0 || n <= validation {
        0
    } else {
        n / validation
    }
}

/// How many folds a run of `folds` (all when `None`) trains on `n`
/// demonstrations with `validation` held out each, or why it cannot.
pub fn folds_to_run(
    n: usize,
    validation: usize,
    folds: Option<usize>,
) -> Result<usize, PolicyError> {
    let available = fold_count(n, validation);
    let k = folds.unwrap_or(available);
    if k == 0 || k > available {
        return Err(PolicyError::Training(format!(
            "{k} folds of {validation} held-out demonstrations do not fit in {n} demonstrations (at most {available})"
        )));
    }
    Ok(k)
}

/// Trains and evaluates `folds` folds (all of them when `None`) of `base`;
/// `on_fold` sees each result and its policy as they come (to print or
/// save them; an error stops the run).
pub fn run(
    demos: &[Demonstration],
    base: &TrainConfig,
    folds: Option<usize>,
    on_fold: &mut dyn FnMut(&FoldResult, &Policy) -> Result<(), PolicyError>,
) -> Result<CrossValidation, PolicyError> {
    let k = folds_to_run(demos.len(), base.validation_demos, folds)?;
    let mut out = Vec::with_capacity(k);
    for fold in 0..k {
        let cfg = TrainConfig {
            fold,
            ..base.clone()
        };
        let (policy, row) = train_and_evaluate(demos, &cfg)?;
        let validation = row
            .evaluation
            .validation
            .ok_or_else(|| PolicyError::Training(format!("fold {fold} has no validation set")))?;
        let r = FoldResult {
            fold,
            validation_demos: policy.file.training.validation_demos.clone(),
            validation,
            train: row.evaluation.train,
            train_seconds: row.train_seconds,
        };
        on_fold(&r, &policy)?;
        out.push(r);
    }
    let cos: Vec<f64> = out.iter().map(|f| f.validation.cosine_similarity).collect();
    let throws: Option<Vec<f64>> = out
        .iter()
        .map(|f| f.validation.mean_throw_error_m)
        .collect();
    Ok(CrossValidation {
        config: base.clone(),
        cosine_similarity: Spread::of(&cos).expect("at least one fold"),
        mean_throw_error_m: throws.as_deref().and_then(Spread::of),
        valid_releases: out.iter().map(|f| f.validation.valid_releases).sum(),
        validation_throws: out.iter().map(|f| f.validation.demos).sum(),
        folds: out,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fold_counts() {
        assert_eq!(fold_count(50, 5), 10);
        assert_eq!(fold_count(52, 5), 10);
        assert_eq!(fold_count(5, 5), 0);
        assert_eq!(fold_count(6, 5), 1);
        assert_eq!(fold_count(6, 0), 0);
    }

    #[test]
    fn every_demonstration_is_held_out_once_and_too_many_folds_are_refused() {
        let d = crate::policy::train::tests::synthetic(6);
        let base = TrainConfig {
            hidden_units: 8,
            epochs: 2,
            validation_demos: 2,
            ..TrainConfig::defaults(crate::policy::Architecture::Gru)
        };
        let cv = run(&d, &base, None, &mut |_, _| Ok(())).unwrap();
        assert_eq!(cv.folds.len(), 3);
        let mut held: Vec<String> = cv
            .folds
            .iter()
            .flat_map(|f| f.validation_demos.clone())
            .collect();
        held.sort();
        assert_eq!(held, ["d0", "d1", "d2", "d3", "d4", "d5"]);
        assert_eq!(cv.validation_throws, 6);
        assert!(cv.cosine_similarity.mean.is_finite());
        assert!(matches!(
            run(&d, &base, Some(4), &mut |_, _| Ok(())),
            Err(PolicyError::Training(_))
        ));
    }

    #[test]
    fn folds_that_do_not_fit_are_refused_before_any_training() {
        assert_eq!(folds_to_run(50, 5, None).unwrap(), 10);
        assert_eq!(folds_to_run(50, 5, Some(3)).unwrap(), 3);
        for (n, v, f) in [
            (50, 5, Some(11)),
            (50, 5, Some(0)),
            (5, 5, None),
            (50, 0, None),
        ] {
            let e = folds_to_run(n, v, f).unwrap_err();
            assert!(e.to_string().contains("do not fit"), "{e}");
        }
    }

    #[test]
    fn spread_of_a_sample() {
        let s = Spread::of(&[1.0, 3.0]).unwrap();
        assert_eq!((s.mean, s.std, s.min, s.max), (2.0, 1.0, 1.0, 3.0));
        assert!(Spread::of(&[]).is_none());
    }
}
