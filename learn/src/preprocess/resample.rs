//! Resampling bursty single-body observations onto a constant-rate grid by
//! forward fill (seed Eq. 4.8): each sample takes the latest observation of
//! each body at or before its time.

use super::PreprocessError;
use crate::mocap::Recording;
use nalgebra::{UnitQuaternion, Vector3};

/// Poses of one body at every sample of the grid.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BodyTrack {
    /// Position per sample, capture frame, metres.
    pub positions_m: Vec<Vector3<f64>>,
    /// Orientation per sample, capture frame.
    pub orientations: Vec<UnitQuaternion<f64>>,
}

impl BodyTrack {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.positions_m.len()
    }

    /// True when the track holds no sample.
    pub fn is_empty(&self) -> bool {
        self.positions_m.is_empty()
    }

    /// The samples `range` of this track.
    pub fn slice(&self, range: std::ops::Range<usize>) -> BodyTrack {
        BodyTrack {
            positions_m: self.positions_m[range.clone()].to_vec(),
            orientations: self.orientations[range].to_vec(),
        }
    }
}

/// All requested bodies on one constant-rate time grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Resampled {
    /// Capture time of sample 0, seconds: the first time every body has been seen.
    pub start_time_s: f64,
    /// Sampling rate, Hz.
    pub rate_hz: f64,
    /// One track per requested body, in the order requested.
    pub tracks: Vec<BodyTrack>,
}

impl Resampled {
    /// Number of samples on the grid.
    pub fn len(&self) -> usize {
        self.tracks.first().map_or(0, BodyTrack::len)
    }

    /// True when the grid holds no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Capture time of sample `k`, seconds.
    pub fn time_s(&self, k: usize) -> f64 {
        self.start_time_s + k as f64 / self.rate_hz
    }
}

/// Most samples one resampled recording may hold (an hour at 250 Hz is 0.9 M).
pub const MAX_RESAMPLED_SAMPLES: usize = 10_000_000;

/// Resamples `bodies` of `recording` at `rate_hz` by forward fill.
///
/// The grid starts at the first instant every body has been observed (earlier
/// samples would have nothing to fill from) and ends at the last observation.
pub fn resample_forward_fill(
    recording: &Recording,
    bodies: &[&str],
    rate_hz: f64,
) -> Result<Resampled, PreprocessError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(PreprocessError::Config(format!(
            "rate_hz must be positive, got {rate_hz}"
        )));
    }
    let per_body: Vec<Vec<usize>> = bodies
        .iter()
        .map(|b| {
            recording
                .observations
                .iter()
                .enumerate()
                .filter(|(_, o)| o.body == *b)
                .map(|(i, _)| i)
                .collect()
        })
        .collect();
    for (b, idx) in bodies.iter().zip(&per_body) {
        if idx.is_empty() {
            return Err(PreprocessError::MissingBody {
                body: b.to_string(),
                recording: recording.source.clone(),
            });
        }
    }
    let obs = &recording.observations;
    let start_time_s = per_body
        .iter()
        .map(|idx| obs[idx[0]].time_s)
        .fold(f64::NEG_INFINITY, f64::max);
    let end_time_s = obs.last().map_or(start_time_s, |o| o.time_s);
    // A tiny tolerance keeps an observation exactly on a grid point from being missed by rounding.
    let eps_s = 1e-9;
    let samples = ((end_time_s - start_time_s) * rate_hz + eps_s).floor() + 1.0;
    if !(samples.is_finite() && samples <= MAX_RESAMPLED_SAMPLES as f64) {
        // Name the longest silence: a mistyped time stamp shows up as one.
        let gap = obs
            .windows(2)
            .map(|w| (w[1].time_s - w[0].time_s, w[0].time_s))
            .max_by(|a, b| a.0.total_cmp(&b.0));
        return Err(PreprocessError::Config(format!(
            "{}: {:e} s from the first to the last observation at {rate_hz} Hz is {samples:e} \
             samples, more than {MAX_RESAMPLED_SAMPLES}{}",
            recording.source,
            end_time_s - start_time_s,
            gap.map_or(String::new(), |(g, t)| format!(
                "; the longest gap, {g:e} s after t = {t} s, looks like a wrong time stamp"
            ))
        )));
    }
    let n = samples as usize;
    let mut tracks = Vec::with_capacity(bodies.len());
    for idx in &per_body {
        let mut track = BodyTrack {
            positions_m: Vec::with_capacity(n),
            orientations: Vec::with_capacity(n),
        };
        let mut at = 0;
        for k in 0..n {
            let t = start_time_s + k as f64 / rate_hz + eps_s;
            while at + 1 < idx.len() && obs[idx[at + 1]].time_s <= t {
                at += 1;
            }
            let o = &obs[idx[at]];
            track.positions_m.push(o.position_m);
            track.orientations.push(o.orientation);
        }
        tracks.push(track);
    }
    Ok(Resampled {
        start_time_s,
        rate_hz,
        tracks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::Observation;

    fn obs(t: f64, body: &str, x: f64) -> Observation {
        Observation {
            time_s: t,
            body: body.into(),
            position_m: Vector3::new(x, 0.0, 0.0),
            orientation: UnitQuaternion::identity(),
        }
    }

    #[test]
    fn forward_fill_holds_the_latest_observation_of_each_body() {
        // Bursts: A at 0.000, 0.001, 0.002; B at 0.013; A at 0.031; B at 0.032.
        let rec = Recording::new(
            "r",
            vec![
                obs(0.000, "A", 1.0),
                obs(0.001, "A", 2.0),
                obs(0.002, "A", 3.0),
                obs(0.013, "B", 10.0),
                obs(0.031, "A", 4.0),
                obs(0.032, "B", 20.0),
            ],
        );
        let r = resample_forward_fill(&rec, &["A", "B"], 100.0).unwrap();
        // Grid starts when B is first seen (0.013) and ends at 0.032: 0.013, 0.023, 0.033 > end.
        assert_eq!(r.len(), 2);
        assert!((r.start_time_s - 0.013).abs() < 1e-12);
        let xa: Vec<f64> = r.tracks[0].positions_m.iter().map(|p| p.x).collect();
        let xb: Vec<f64> = r.tracks[1].positions_m.iter().map(|p| p.x).collect();
        assert_eq!(xa, vec![3.0, 3.0]);
        assert_eq!(xb, vec![10.0, 10.0]);
    }

    #[test]
    fn observation_on_a_grid_point_is_used_at_that_point() {
        let rec = Recording::new(
            "r",
            vec![
                obs(0.0, "A", 0.0),
                obs(0.01, "A", 1.0),
                obs(0.02, "A", 2.0),
                obs(0.035, "A", 3.0),
            ],
        );
        let r = resample_forward_fill(&rec, &["A"], 100.0).unwrap();
        let xa: Vec<f64> = r.tracks[0].positions_m.iter().map(|p| p.x).collect();
        assert_eq!(xa, vec![0.0, 1.0, 2.0, 2.0]);
    }

    #[test]
    fn a_missing_body_is_an_error_naming_it() {
        let rec = Recording::new("session.csv", vec![obs(0.0, "A", 0.0)]);
        let e = resample_forward_fill(&rec, &["A", "Bottle"], 100.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "session.csv: body `Bottle` is never observed"
        );
    }

    #[test]
    fn a_mistyped_time_stamp_is_an_error_naming_the_gap_not_an_abort() {
        for t in [1e9, 1e308] {
            let rec = Recording::new(
                "session.csv",
                vec![obs(0.0, "A", 0.0), obs(0.01, "A", 1.0), obs(t, "A", 2.0)],
            );
            let e = resample_forward_fill(&rec, &["A"], 100.0)
                .unwrap_err()
                .to_string();
            assert!(e.contains("session.csv"), "{e}");
            assert!(e.contains("after t = 0.01 s"), "{e}");
        }
        // A high rate over a sane span is refused the same way.
        let rec = Recording::new("r", vec![obs(0.0, "A", 0.0), obs(10.0, "A", 1.0)]);
        assert!(resample_forward_fill(&rec, &["A"], 1e7).is_err());
    }
}
