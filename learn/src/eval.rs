//! Evaluation against demonstrations (seed Ch. 4.3.5): each demonstration's
//! initial state and target are given to the policy, which runs
//! autoregressively for as many steps as the demonstration has; the pairs are
//! compared globally, step-wise and by the throw they imply.

use crate::dataset::{Demonstration, State};
use crate::policy::{Policy, PolicyError};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Gravity of the ballistic throw estimate, m/s².
pub const G_M_S2: f64 = 9.81;

/// Release threshold on the gripper signal.
pub const RELEASE_THRESHOLD: f64 = 0.5;

/// Metrics of one evaluation set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Demonstrations evaluated.
    pub demos: usize,
    /// Pearson correlation over the concatenated trajectories (all 8 features).
    pub pearson: f64,
    /// Cosine similarity over the concatenated trajectories.
    pub cosine_similarity: f64,
    /// Euclidean distance between the concatenated trajectories (mixed units).
    pub euclidean_distance: f64,
    /// Mean step-wise position error, metres.
    pub mean_position_error_m: f64,
    /// Mean step-wise quaternion angular distance, radians.
    pub mean_rotation_error_rad: f64,
    /// Mean binary cross-entropy of the generated release signal against the demonstration's.
    pub release_cross_entropy: f64,
    /// Mean throw error, metres; `None` (infinite) when any generated release never crosses 0.5.
    pub mean_throw_error_m: Option<f64>,
    /// Generated trajectories whose release crosses 0.5.
    pub valid_releases: usize,
    /// Throw error per demonstration, metres (`None`: no release).
    pub throw_errors_m: Vec<Option<f64>>,
    /// Generated release sample minus the demonstration's, per
    /// demonstration (`None` when either never releases).
    pub release_offsets_samples: Vec<Option<i64>>,
    /// Mean absolute release offset over the demonstrations where both
    /// release, samples (`None` when there are none).
    pub mean_abs_release_offset_samples: Option<f64>,
    /// Fraction of the squared Euclidean distance between the concatenated
    /// trajectories that is the release channel (what dominates the global
    /// metrics when the release comes a few samples early or late).
    pub release_share_of_squared_distance: f64,
}

/// First sample whose release signal reaches [`RELEASE_THRESHOLD`].
pub fn release_sample(states: &[State]) -> Option<usize> {
    states.iter().position(|s| s.release >= RELEASE_THRESHOLD)
}

/// Generated release sample minus the demonstration's (`None` when either never releases).
pub fn release_offset(demo: &[State], generated: &[State]) -> Option<i64> {
    Some(release_sample(generated)? as i64 - release_sample(demo)? as i64)
}

/// Share of the squared distance between two flattened trajectories
/// (8 features per step, release last) that is the release channel; 0 when
/// they are equal.
pub fn release_share(a: &[f64], b: &[f64]) -> f64 {
    let (mut all, mut release) = (0.0, 0.0);
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        let e = (x - y).powi(2);
        all += e;
        if k % 8 == 7 {
            release += e;
        }
    }
    if all > 0.0 {
        release / all
    } else {
        0.0
    }
}

/// Flattens states to [x, y, z, qx, qy, qz, qw, g] per step.
fn flatten(states: &[State]) -> Vec<f64> {
    states
        .iter()
        .flat_map(|s| {
            let q = s.orientation.quaternion();
            [
                s.position_m.x,
                s.position_m.y,
                s.position_m.z,
                q.i,
                q.j,
                q.k,
                q.w,
                s.release,
            ]
        })
        .collect()
}

/// Pearson's correlation coefficient of two equal-length vectors.
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// Cosine similarity of two equal-length vectors.
pub fn cosine_similarity(a: &[f64], b: &[f64]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na: f64 = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    let nb: f64 = b.iter().map(|x| x * x).sum::<f64>().sqrt();
    dot / (na * nb)
}

/// Euclidean distance of two equal-length vectors.
pub fn euclidean_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Angular distance between two orientations, radians (sign-invariant).
pub fn quaternion_distance_rad(
    a: &nalgebra::UnitQuaternion<f64>,
    b: &nalgebra::UnitQuaternion<f64>,
) -> f64 {
    2.0 * a.coords.dot(&b.coords).abs().min(1.0).acos()
}

/// Binary cross-entropy of prediction `p` for label `y` (p clamped to [1e-7, 1 − 1e-7]).
pub fn binary_cross_entropy(y: f64, p: f64) -> f64 {
    let p = p.clamp(1e-7, 1.0 - 1e-7);
    -(y * p.ln() + (1.0 - y) * (1.0 - p).ln())
}

/// Where a ballistic flight from `p0` with `v0` meets the plane z = `ground_z_m`
/// (Eqs. 4.21–4.24), if it does.
pub fn ballistic_landing(
    p0: &Vector3<f64>,
    v0: &Vector3<f64>,
    ground_z_m: f64,
) -> Option<Vector3<f64>> {
    let disc = v0.z * v0.z + 2.0 * G_M_S2 * (p0.z - ground_z_m);
    if disc < 0.0 {
        return None;
    }
    let t = (v0.z + disc.sqrt()) / G_M_S2;
    if t < 0.0 {
        return None;
    }
    Some(Vector3::new(p0.x + v0.x * t, p0.y + v0.y * t, ground_z_m))
}

/// Half-width of the window of the release-state fit, samples (±6 at
/// 100 Hz: 120 ms). Chosen against the demonstration simulator's ground
/// truth (BENCHMARKS.md, "Release velocity estimate"): after forward-fill
/// resampling of bursty motion capture, a ±2 central difference keeps enough
/// sawtooth that the demonstrations' implied landings scatter by 0.038 m
/// around the best linear function of their targets; the ±6 quadratic fit
/// leaves 0.024–0.029 m.
pub const RELEASE_FIT_HALF_WIDTH: usize = 6;

/// Release position and velocity of a trajectory at sample `i`: a
/// least-squares quadratic in time fitted to each position coordinate over
/// the samples within ±[`RELEASE_FIT_HALF_WIDTH`] of `i` (clipped at the
/// ends), evaluated at `i` (a Savitzky–Golay estimate). `None` when fewer
/// than 3 samples fall in the window or `i` is out of range.
pub fn release_state(
    states: &[State],
    i: usize,
    rate_hz: f64,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    if i >= states.len() {
        return None;
    }
    let k = RELEASE_FIT_HALF_WIDTH;
    let (a, b) = (i.saturating_sub(k), (i + k).min(states.len() - 1));
    if b - a < 2 {
        return None;
    }
    // Normal equations of [1, t, t²] with t in seconds from sample i.
    let mut ata = Matrix3::zeros();
    let mut aty = Matrix3::zeros();
    for (j, s) in states.iter().enumerate().take(b + 1).skip(a) {
        let t = (j as f64 - i as f64) / rate_hz;
        let row = Vector3::new(1.0, t, t * t);
        ata += row * row.transpose();
        aty += row * s.position_m.transpose();
    }
    let c = ata.try_inverse()? * aty;
    Some((c.row(0).transpose(), c.row(1).transpose()))
}

/// The throw a trajectory implies: release at the first sample with
/// g ≥ 0.5, position and velocity there from [`release_state`], ballistic
/// landing on the target's ground plane. `None` when the release never
/// crosses 0.5.
pub fn implied_landing(states: &[State], rate_hz: f64, ground_z_m: f64) -> Option<Vector3<f64>> {
    let i = release_sample(states)?;
    let (p, v) = release_state(states, i, rate_hz)?;
    ballistic_landing(&p, &v, ground_z_m)
}

/// Generates a throw for every demonstration and compares them.
pub fn evaluate(policy: &Policy, demos: &[&Demonstration]) -> Result<Metrics, PolicyError> {
    let mut all_d = Vec::new();
    let mut all_g = Vec::new();
    let (mut pos, mut rot, mut ce, mut steps) = (0.0, 0.0, 0.0, 0usize);
    let mut throw_errors_m = Vec::with_capacity(demos.len());
    let mut release_offsets_samples = Vec::with_capacity(demos.len());
    for d in demos {
        let generated = policy.generate(&d.states[0], &d.target_m, d.states.len())?;
        release_offsets_samples.push(release_offset(&d.states, &generated));
        for (sd, sg) in d.states.iter().zip(&generated) {
            pos += (sd.position_m - sg.position_m).norm();
            rot += quaternion_distance_rad(&sd.orientation, &sg.orientation);
            ce += binary_cross_entropy(sd.release, sg.release);
            steps += 1;
        }
        all_d.extend(flatten(&d.states));
        all_g.extend(flatten(&generated));
        let ground = d.target_m.z;
        let error = match (
            implied_landing(&d.states, d.rate_hz, ground),
            implied_landing(&generated, d.rate_hz, ground),
        ) {
            (Some(a), Some(b)) => Some((a - b).norm()),
            _ => None,
        };
        throw_errors_m.push(error);
    }
    let n = steps.max(1) as f64;
    let valid_releases = throw_errors_m.iter().filter(|e| e.is_some()).count();
    let mean_throw_error_m = if valid_releases == demos.len() && !demos.is_empty() {
        Some(throw_errors_m.iter().flatten().sum::<f64>() / demos.len() as f64)
    } else {
        None
    };
    let offsets: Vec<f64> = release_offsets_samples
        .iter()
        .flatten()
        .map(|o| o.abs() as f64)
        .collect();
    let mean_abs_release_offset_samples =
        (!offsets.is_empty()).then(|| offsets.iter().sum::<f64>() / offsets.len() as f64);
    Ok(Metrics {
        demos: demos.len(),
        release_share_of_squared_distance: release_share(&all_d, &all_g),
        release_offsets_samples,
        mean_abs_release_offset_samples,
        pearson: pearson(&all_d, &all_g),
        cosine_similarity: cosine_similarity(&all_d, &all_g),
        euclidean_distance: euclidean_distance(&all_d, &all_g),
        mean_position_error_m: pos / n,
        mean_rotation_error_rad: rot / n,
        release_cross_entropy: ce / n,
        mean_throw_error_m,
        valid_releases,
        throw_errors_m,
    })
}

/// Train and validation metrics of one policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// On the training demonstrations.
    pub train: Metrics,
    /// On the held-out demonstrations (`None` without any).
    pub validation: Option<Metrics>,
}

fn fmt_throw(m: &Metrics) -> String {
    match m.mean_throw_error_m {
        Some(e) => format!("{e:.4}"),
        None => "inf".into(),
    }
}

/// A table row: label and how to format a set's value.
type Row = (&'static str, fn(&Metrics) -> String);

/// The seed-style table (one row per metric, a column per set).
pub fn table(e: &Evaluation) -> String {
    let cols: Vec<(&str, &Metrics)> = std::iter::once(("train", &e.train))
        .chain(e.validation.as_ref().map(|v| ("validation", v)))
        .collect();
    let mut out = format!("{:<34}", "metric");
    for (name, _) in &cols {
        out.push_str(&format!("{name:>12}"));
    }
    out.push('\n');
    let rows: [Row; 12] = [
        ("demonstrations", |m| m.demos.to_string()),
        ("pearson", |m| format!("{:.4}", m.pearson)),
        ("cosine similarity", |m| {
            format!("{:.4}", m.cosine_similarity)
        }),
        ("euclidean distance", |m| {
            format!("{:.3}", m.euclidean_distance)
        }),
        ("mean position error (m)", |m| {
            format!("{:.4}", m.mean_position_error_m)
        }),
        ("mean rotation error (rad)", |m| {
            format!("{:.4}", m.mean_rotation_error_rad)
        }),
        ("release cross-entropy", |m| {
            format!("{:.4}", m.release_cross_entropy)
        }),
        ("mean throw error (m)", fmt_throw),
        ("valid releases", |m| {
            format!("{}/{}", m.valid_releases, m.demos)
        }),
        ("mean |release offset| (samples)", |m| {
            m.mean_abs_release_offset_samples
                .map_or("–".into(), |o| format!("{o:.2}"))
        }),
        ("release share of distance²", |m| {
            format!("{:.3}", m.release_share_of_squared_distance)
        }),
        ("max throw error (m)", |m| {
            m.throw_errors_m
                .iter()
                .map(|e| e.unwrap_or(f64::INFINITY))
                .fold(0.0f64, f64::max)
                .to_string()
                .chars()
                .take(6)
                .collect()
        }),
    ];
    for (name, f) in rows {
        out.push_str(&format!("{name:<34}"));
        for (_, m) in &cols {
            out.push_str(&format!("{:>12}", f(m)));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn global_metrics_match_hand_computed_values() {
        let a = [1.0, 2.0, 3.0];
        let b = [2.0, 4.0, 6.5];
        // Pearson of a perfectly linear pair is 1; here slightly below.
        assert!((pearson(&a, &[2.0, 4.0, 6.0]) - 1.0).abs() < 1e-12);
        let expected = (1.0f64 * 2.0 + 2.0 * 4.0 + 3.0 * 6.5)
            / (14.0f64.sqrt() * (4.0f64 + 16.0 + 42.25).sqrt());
        assert!((cosine_similarity(&a, &b) - expected).abs() < 1e-12);
        assert!((euclidean_distance(&a, &b) - (1.0f64 + 4.0 + 12.25).sqrt()).abs() < 1e-12);
        assert!((pearson(&a, &[3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
    }

    #[test]
    fn quaternion_distance_is_the_rotation_angle_and_sign_invariant() {
        let a = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2);
        let b = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5);
        assert!((quaternion_distance_rad(&a, &b) - 0.3).abs() < 1e-9);
        let minus_b = UnitQuaternion::new_unchecked(-b.into_inner());
        assert!((quaternion_distance_rad(&a, &minus_b) - 0.3).abs() < 1e-9);
    }

    #[test]
    fn cross_entropy_is_zero_for_certain_correct_predictions() {
        assert!(binary_cross_entropy(1.0, 1.0) < 1e-6);
        assert!((binary_cross_entropy(1.0, 0.5) - std::f64::consts::LN_2).abs() < 1e-12);
        assert!(binary_cross_entropy(0.0, 1.0) > 15.0);
    }

    #[test]
    fn ballistic_landing_matches_the_closed_form() {
        // From 1 m up at 3 m/s horizontal, 0 vertical: t = sqrt(2/9.81).
        let hit = ballistic_landing(
            &Vector3::new(0.0, 0.0, 1.0),
            &Vector3::new(3.0, 0.5, 0.0),
            0.0,
        )
        .unwrap();
        let t = (2.0 / 9.81f64).sqrt();
        assert!((hit - Vector3::new(3.0 * t, 0.5 * t, 0.0)).norm() < 1e-12);
        // Below the ground plane, moving down: no intersection ahead.
        assert!(ballistic_landing(
            &Vector3::new(0.0, 0.0, -1.0),
            &Vector3::new(1.0, 0.0, -1.0),
            0.0
        )
        .is_none());
    }

    #[test]
    fn a_trajectory_that_never_releases_has_no_throw() {
        let s = |x: f64, g: f64| State {
            position_m: Vector3::new(x, 0.0, 1.0),
            orientation: UnitQuaternion::identity(),
            release: g,
        };
        let held = [s(0.0, 0.0), s(0.01, 0.2), s(0.02, 0.49)];
        assert!(implied_landing(&held, 100.0, 0.0).is_none());
        let thrown: Vec<State> = (0..8)
            .map(|i| s(0.01 * i as f64, if i >= 3 { 1.0 } else { 0.0 }))
            .collect();
        // Release at sample 3 moving 1 m/s along x from 1 m height.
        let hit = implied_landing(&thrown, 100.0, 0.0).unwrap();
        assert!(
            (hit.x - (0.03 + (2.0 / 9.81f64).sqrt())).abs() < 1e-9,
            "{hit}"
        );
    }

    #[test]
    fn release_state_recovers_a_parabola_exactly_also_at_the_end() {
        // x(t) = 0.5 + 2 t + 3 t², z(t) = 1 − t: a quadratic fit is exact.
        let at = |j: usize| {
            let t = j as f64 / 100.0;
            State {
                position_m: Vector3::new(0.5 + 2.0 * t + 3.0 * t * t, 0.0, 1.0 - t),
                orientation: UnitQuaternion::identity(),
                release: 0.0,
            }
        };
        let states: Vec<State> = (0..20).map(at).collect();
        for i in [10, 19, 0] {
            let t = i as f64 / 100.0;
            let (p, v) = release_state(&states, i, 100.0).unwrap();
            assert!((p - at(i).position_m).norm() < 1e-9, "{i}: {p}");
            assert!(
                (v - Vector3::new(2.0 + 6.0 * t, 0.0, -1.0)).norm() < 1e-7,
                "{i}: {v}"
            );
        }
        assert!(release_state(&states, 20, 100.0).is_none());
        assert!(release_state(&states[..2], 1, 100.0).is_none());
    }

    #[test]
    fn release_offset_and_share_on_a_late_release() {
        let s = |g: f64| State {
            position_m: Vector3::new(0.1, 0.0, 0.0),
            orientation: UnitQuaternion::identity(),
            release: g,
        };
        let step = |at: usize| -> Vec<State> {
            (0..10)
                .map(|i| s(if i >= at { 1.0 } else { 0.0 }))
                .collect()
        };
        let (demo, late) = (step(4), step(6));
        assert_eq!(release_offset(&demo, &late), Some(2));
        assert_eq!(release_offset(&late, &demo), Some(-2));
        assert_eq!(release_offset(&demo, &step(11)), None);
        // Only the release channel differs: all of the squared distance.
        assert!((release_share(&flatten(&demo), &flatten(&late)) - 1.0).abs() < 1e-12);
        assert_eq!(release_share(&flatten(&demo), &flatten(&demo)), 0.0);
        // A position error of 1 m on one step beside the two release samples: 2/3.
        let mut moved = late.clone();
        moved[0].position_m.x += 1.0;
        assert!((release_share(&flatten(&demo), &flatten(&moved)) - 2.0 / 3.0).abs() < 1e-12);
    }
}
