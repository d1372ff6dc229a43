//! Pre-processing (seed Ch. 4.3.2): raw recordings → demonstrations with the
//! implicit control signals (release) and throw targets.
//!
//! Each step is a function of its own; [`preprocess_recording`] chains them:
//! resample → split at the datum → smooth → thresholds → target → align →
//! time and release signals.

pub mod align;
pub mod derivative;
pub mod resample;
pub mod smooth;
pub mod split;
pub mod target;
pub mod threshold;

use crate::dataset::{DemoSummary, Demonstration, Rejection, State};
use crate::mocap::Recording;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
pub use split::DatumConfig;

/// Why pre-processing failed.
#[derive(Debug, thiserror::Error)]
pub enum PreprocessError {
    /// A configured body never appears in the recording.
    #[error("{recording}: body `{body}` is never observed")]
    MissingBody {
        /// Body name.
        body: String,
        /// Recording.
        recording: String,
    },
    /// A constant is out of range.
    #[error("invalid pre-processing configuration: {0}")]
    Config(String),
    /// Not enough free-flight samples to fit the bottle's trajectory.
    #[error("no usable free flight: {0}")]
    NoFlight(String),
    /// The fitted flight never comes down to the ground plane.
    #[error("fitted bottle flight does not reach the ground plane (z'' = {a_m_s2:.3} m/s²)")]
    NoGroundIntersection {
        /// Fitted vertical acceleration, m/s².
        a_m_s2: f64,
    },
    /// The effector never starts moving in the window.
    #[error("effector never exceeds the moving threshold")]
    NeverMoves,
    /// The bottle never separates from the effector in the window.
    #[error("bottle never separates from the effector (no release)")]
    NeverReleases,
    /// Release happens before the motion starts.
    #[error("release (sample {release}) before motion start (sample {start})")]
    ReleaseBeforeMotion {
        /// Release sample.
        release: usize,
        /// Motion start sample.
        start: usize,
    },
}

/// Every pre-processing constant. The defaults suit the simulator's presets;
/// on a real rig they are tuned by inspecting the `--plot` figure, as the seed did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PreprocessConfig {
    /// Rigid-body name of the effector stand-in (the hand tool).
    pub effector_body: String,
    /// Rigid-body name of the thrown bottle.
    pub bottle_body: String,
    /// Rigid-body name of the net that ends the ballistic segment.
    pub net_body: String,
    /// Resampling rate, Hz (seed: 100 Hz for centimetre precision at throwing speeds).
    pub rate_hz: f64,
    /// The start datum and split constants (Eq. 4.9).
    pub datum: DatumConfig,
    /// Rolling-average window, samples (removes the forward-fill sawtooth and marker noise).
    pub smoothing_window: usize,
    /// m: half-width of the derivative correlate (Eq. 4.11), samples.
    pub derivative_half_width: usize,
    /// v̄_moving: effector speed that marks the start of motion (Eq. 4.12), m/s.
    pub moving_speed_m_s: f64,
    /// ā_release: separation rate of bottle and effector that marks the release (Eq. 4.13), m/s.
    pub release_rate_m_s: f64,
    /// Ballista's release-onset refinement of f_release (see
    /// [`threshold::release_onset`]), off by default: `None` keeps the seed's
    /// Eq. 4.13 sample, which fires when the bottle is already some way out
    /// of the hand (20–45 ms late) but consistently; the onset is unbiased
    /// but scatters more, and the policies' throw error is lower on the
    /// seed's (BENCHMARKS.md). `{"release_onset": {}}` turns it on.
    pub release_onset: Option<ReleaseOnsetConfig>,
    /// v̄_freefall: separation rate that marks unfettered free fall (Eq. 4.14), m/s.
    pub free_fall_rate_m_s: f64,
    /// Throw direction along x: +1 throws go towards +x, so the net is passed
    /// once the bottle's x exceeds the net's (Eq. 4.15 is written for −1).
    pub net_direction: f64,
    /// Height of the ground plane in the capture frame, metres (targets lie on it).
    pub ground_z_m: f64,
    /// Fewest free-flight samples accepted for the target regression.
    pub min_flight_samples: usize,
    /// Samples kept after the release (the follow-through), seconds (Ballista's choice).
    pub follow_through_s: f64,
}

impl Default for PreprocessConfig {
    fn default() -> Self {
        Self {
            effector_body: "Effector".into(),
            bottle_body: "Bottle".into(),
            net_body: "Net".into(),
            rate_hz: 100.0,
            datum: DatumConfig::default(),
            smoothing_window: 9,
            derivative_half_width: 3,
            moving_speed_m_s: 0.25,
            release_rate_m_s: 0.4,
            release_onset: None,
            free_fall_rate_m_s: 1.0,
            net_direction: 1.0,
            ground_z_m: 0.0,
            min_flight_samples: 5,
            follow_through_s: 0.3,
        }
    }
}

/// Constants of the release-onset refinement ([`threshold::release_onset`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReleaseOnsetConfig {
    /// How far before the Eq. 4.13 detection the release may lie, samples.
    pub search_back: usize,
    /// Samples between the end of the held-offset baseline and the Eq. 4.13
    /// detection (at least `search_back`, so the baseline is all held).
    pub baseline_gap: usize,
    /// Samples averaged for the bottle's offset in the hand.
    pub baseline_samples: usize,
    /// First free-flight samples fitted for the back-extrapolation (drag
    /// bends the later flight away from the parabola).
    pub flight_samples: usize,
}

impl Default for ReleaseOnsetConfig {
    fn default() -> Self {
        Self {
            search_back: 8,
            baseline_gap: 10,
            baseline_samples: 20,
            flight_samples: 20,
        }
    }
}

/// Events found in one split window, in recording samples (for the figure).
#[derive(Debug, Clone, PartialEq)]
pub struct WindowTrace {
    /// The split window, recording samples.
    pub window: std::ops::Range<usize>,
    /// Motion start, if found.
    pub motion_start: Option<usize>,
    /// Release, if found.
    pub release: Option<usize>,
    /// Free-flight segment used for the regression.
    pub flight: Option<std::ops::Range<usize>>,
    /// Extrapolated target in the capture frame.
    pub target_m: Option<Vector3<f64>>,
}

/// What pre-processing one recording produced.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingResult {
    /// Demonstrations with their summaries.
    pub demos: Vec<(Demonstration, DemoSummary)>,
    /// Rejected windows.
    pub rejected: Vec<Rejection>,
    /// Capture time of recording sample 0, seconds.
    pub start_time_s: f64,
    /// Effector x per recording sample (smoothed), metres.
    pub effector_x_m: Vec<f64>,
    /// Per split window, its events.
    pub windows: Vec<WindowTrace>,
}

/// A demonstration cut from a window.
struct WindowDemo {
    states: Vec<State>,
    target_m: Vector3<f64>,
    origin_m: Vector3<f64>,
    /// Motion start within the window.
    start: usize,
    release_sample: usize,
}

/// The demonstration found in one window, or why there is none.
fn process_window(
    effector: &resample::BodyTrack,
    bottle: &resample::BodyTrack,
    net: &resample::BodyTrack,
    cfg: &PreprocessConfig,
    trace: &mut WindowTrace,
) -> Result<WindowDemo, PreprocessError> {
    let w = cfg.smoothing_window;
    let e = smooth::rolling_average_vec3(&effector.positions_m, w);
    let q = smooth::rolling_average_quat(&effector.orientations, w);
    let b = smooth::rolling_average_vec3(&bottle.positions_m, w);
    let net_x: Vec<f64> = smooth::rolling_average_vec3(&net.positions_m, w)
        .iter()
        .map(|p| p.x)
        .collect();
    let m = cfg.derivative_half_width;
    let rate = cfg.rate_hz;
    let moving = threshold::moving(&e, m, rate, cfg.moving_speed_m_s);
    let released = threshold::release(&b, &e, m, rate, cfg.release_rate_m_s);
    let free = threshold::free_fall(&b, &e, m, rate, cfg.free_fall_rate_m_s);
    let passed = threshold::passed_net(
        &b.iter().map(|p| p.x).collect::<Vec<_>>(),
        &net_x,
        cfg.net_direction,
    );
    let offset = trace.window.start;
    let start = align::motion_start(&moving).ok_or(PreprocessError::NeverMoves)?;
    trace.motion_start = Some(offset + start);
    let detected = released
        .iter()
        .position(|r| *r)
        .ok_or(PreprocessError::NeverReleases)?;
    trace.release = Some(offset + detected);
    let flight: Vec<usize> = (0..b.len()).filter(|&i| free[i] && !passed[i]).collect();
    // Only the first contiguous stretch is the ballistic segment.
    let flight: Vec<usize> = flight
        .iter()
        .enumerate()
        .take_while(|(k, &i)| i == flight[0] + k)
        .map(|(_, &i)| i)
        .collect();
    if flight.len() < cfg.min_flight_samples.max(3) {
        return Err(PreprocessError::NoFlight(format!(
            "{} free-flight samples before the net, need {}",
            flight.len(),
            cfg.min_flight_samples.max(3)
        )));
    }
    trace.flight = Some(offset + flight[0]..offset + flight[flight.len() - 1] + 1);
    let times: Vec<f64> = flight.iter().map(|&i| i as f64 / rate).collect();
    let points: Vec<Vector3<f64>> = flight.iter().map(|&i| b[i]).collect();
    let fit = target::FlightFit::fit(&times, &points)?;
    let target = fit.ground_hit(cfg.ground_z_m)?;
    trace.target_m = Some(target);
    let release = match &cfg.release_onset {
        Some(o) => threshold::release_onset(
            &b,
            &e,
            &q,
            &{
                let k = times.len().min(o.flight_samples.max(3));
                target::FlightFit::fit(&times[..k], &points[..k])?
            },
            rate,
            detected,
            o.search_back,
            o.baseline_gap.max(o.search_back),
            o.baseline_samples,
        ),
        None => detected,
    };
    trace.release = Some(offset + release);
    if release <= start {
        return Err(PreprocessError::ReleaseBeforeMotion { release, start });
    }
    let end = (release + (cfg.follow_through_s * rate).round() as usize + 1).min(e.len());
    let (aligned, origin) = align::align_to_start(&e[..end], start);
    let released: Vec<bool> = (start..end).map(|i| i >= release).collect();
    let release_signal = align::release_signal(&released);
    let states = (start..end)
        .map(|i| State {
            position_m: aligned[i],
            orientation: q[i],
            release: release_signal[i - start],
        })
        .collect();
    Ok(WindowDemo {
        states,
        target_m: target - origin,
        origin_m: origin,
        start,
        release_sample: release - start,
    })
}

impl PreprocessConfig {
    /// Checks every constant's range, naming the field (a negative time
    /// or a zero count would cut junk windows or none at all).
    pub fn check(&self) -> Result<(), PreprocessError> {
        let bad = |field: &str, v: f64, want: &str| {
            Err(PreprocessError::Config(format!(
                "{field} = {v:?} must be {want}"
            )))
        };
        if self.smoothing_window == 0 || self.derivative_half_width == 0 {
            return Err(PreprocessError::Config(
                "smoothing_window and derivative_half_width must be at least 1".into(),
            ));
        }
        if self.datum.steps == 0 {
            return Err(PreprocessError::Config(
                "datum.steps must be at least 1".into(),
            ));
        }
        if self.min_flight_samples == 0 {
            return Err(PreprocessError::Config(
                "min_flight_samples must be at least 1".into(),
            ));
        }
        for (field, v) in [
            ("datum.half_width_x_m", self.datum.half_width_x_m),
            ("datum.half_width_y_m", self.datum.half_width_y_m),
            ("moving_speed_m_s", self.moving_speed_m_s),
            ("release_rate_m_s", self.release_rate_m_s),
            ("free_fall_rate_m_s", self.free_fall_rate_m_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, "positive");
            }
        }
        for (field, v) in [
            ("datum.hold_s", self.datum.hold_s),
            ("datum.lead_s", self.datum.lead_s),
            ("follow_through_s", self.follow_through_s),
        ] {
            if !(v.is_finite() && (0.0..=60.0).contains(&v)) {
                return bad(field, v, "0..=60 s");
            }
        }
        for (field, v) in [
            ("datum.x_m", self.datum.x_m),
            ("datum.y_m", self.datum.y_m),
            ("ground_z_m", self.ground_z_m),
        ] {
            if !(v.is_finite() && v.abs() <= 1000.0) {
                return bad(field, v, "within ±1000 m");
            }
        }
        if !(self.net_direction == 1.0 || self.net_direction == -1.0) {
            return bad("net_direction", self.net_direction, "1 or -1");
        }
        Ok(())
    }
}

/// Runs the whole pipeline on one recording. `first_index` numbers the
/// demonstrations (`demo_000`, …) across several recordings.
pub fn preprocess_recording(
    recording: &Recording,
    cfg: &PreprocessConfig,
    first_index: usize,
) -> Result<RecordingResult, PreprocessError> {
    cfg.check()?;
    let bodies = [
        cfg.effector_body.as_str(),
        cfg.bottle_body.as_str(),
        cfg.net_body.as_str(),
    ];
    let grid = resample::resample_forward_fill(recording, &bodies, cfg.rate_hz)?;
    let (effector, bottle, net) = (&grid.tracks[0], &grid.tracks[1], &grid.tracks[2]);
    let windows = split::split_at_datum(&effector.positions_m, &cfg.datum, cfg.rate_hz);
    let mut result = RecordingResult {
        demos: Vec::new(),
        rejected: Vec::new(),
        start_time_s: grid.start_time_s,
        effector_x_m: smooth::rolling_average_vec3(&effector.positions_m, cfg.smoothing_window)
            .iter()
            .map(|p| p.x)
            .collect(),
        windows: Vec::new(),
    };
    for window in windows {
        let mut trace = WindowTrace {
            window: window.clone(),
            motion_start: None,
            release: None,
            flight: None,
            target_m: None,
        };
        let outcome = process_window(
            &effector.slice(window.clone()),
            &bottle.slice(window.clone()),
            &net.slice(window.clone()),
            cfg,
            &mut trace,
        );
        match outcome {
            Ok(WindowDemo {
                states,
                target_m,
                origin_m,
                start,
                release_sample,
            }) => {
                let name = format!("demo_{:03}", first_index + result.demos.len());
                let summary = DemoSummary {
                    name: name.clone(),
                    file: format!("{name}.csv"),
                    source: recording.source.clone(),
                    start_time_s: grid.time_s(window.start + start),
                    samples: states.len(),
                    release_sample,
                    target_m: target_m.into(),
                    origin_m: origin_m.into(),
                };
                let demo = Demonstration {
                    name,
                    rate_hz: cfg.rate_hz,
                    target_m,
                    states,
                };
                result.demos.push((demo, summary));
            }
            Err(e) => result.rejected.push(Rejection {
                source: recording.source.clone(),
                start_time_s: grid.time_s(window.start),
                reason: e.to_string(),
            }),
        }
        result.windows.push(trace);
    }
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::{simulate_session, Preset, SimulatorConfig};

    #[test]
    fn a_constant_out_of_range_is_refused_by_name() {
        assert!(PreprocessConfig::default().check().is_ok());
        let mut c = PreprocessConfig::default();
        c.datum.hold_s = -1.0;
        let e = c.check().unwrap_err().to_string();
        assert!(e.contains("datum.hold_s = -1.0 must be 0..=60 s"), "{e}");
        let c = PreprocessConfig {
            moving_speed_m_s: -1.0,
            ..Default::default()
        };
        assert!(c
            .check()
            .unwrap_err()
            .to_string()
            .contains("moving_speed_m_s"));
        let c = PreprocessConfig {
            net_direction: 0.0,
            ..Default::default()
        };
        assert!(c.check().unwrap_err().to_string().contains("net_direction"));
        let mut c = PreprocessConfig::default();
        c.datum.steps = 0;
        assert!(c.check().unwrap_err().to_string().contains("datum.steps"));
    }

    #[test]
    fn simulated_session_yields_every_demonstration_with_its_target_and_release() {
        let cfg = SimulatorConfig {
            demos: 4,
            ..SimulatorConfig::preset(Preset::SeedSmall, 3)
        };
        let session = simulate_session(&cfg);
        // The seed's Eq. 4.13 fires 15–50 ms after the true release; the
        // onset step finds it within 30 ms either side.
        let seed = PreprocessConfig::default();
        let onset = PreprocessConfig {
            release_onset: Some(ReleaseOnsetConfig::default()),
            ..PreprocessConfig::default()
        };
        for (pre, lag_range) in [(seed, 0.015..0.05), (onset, -0.03..0.03)] {
            let out = preprocess_recording(&session.recording, &pre, 0).unwrap();
            assert!(out.rejected.is_empty(), "{:?}", out.rejected);
            assert_eq!(out.demos.len(), 4);
            for ((demo, summary), truth) in out.demos.iter().zip(&session.truth) {
                let origin = Vector3::from(summary.origin_m);
                let target = demo.target_m + origin;
                let commanded = Vector3::new(
                    truth.commanded_target_m[0],
                    truth.commanded_target_m[1],
                    0.0,
                );
                // The regression ignores drag, so it overshoots the real landing a little.
                assert!(
                    (target - commanded).norm() < 0.25,
                    "target {target} vs commanded {commanded}"
                );
                let release_s = summary.start_time_s + summary.release_sample as f64 / 100.0;
                println!("release lag {:+.1} ms", (release_s - truth.release_s) * 1e3);
                assert!(
                    lag_range.contains(&(release_s - truth.release_s)),
                    "{release_s} vs {}",
                    truth.release_s
                );
                // Motion start detected once the wind-up reaches the moving speed: soon after it begins.
                assert!(
                    (0.0..0.12).contains(&(summary.start_time_s - truth.motion_start_s)),
                    "{} vs {}",
                    summary.start_time_s,
                    truth.motion_start_s
                );
                assert_eq!(demo.states[0].position_m, Vector3::zeros());
                assert_eq!(demo.states[summary.release_sample].release, 1.0);
                assert_eq!(demo.states[summary.release_sample - 1].release, 0.0);
            }
        }
    }

    #[test]
    fn a_session_without_the_net_body_is_rejected_by_name() {
        let cfg = SimulatorConfig {
            demos: 1,
            ..SimulatorConfig::preset(Preset::SeedSmall, 3)
        };
        let session = simulate_session(&cfg);
        let pc = PreprocessConfig {
            net_body: "Hoop".into(),
            ..Default::default()
        };
        let e = preprocess_recording(&session.recording, &pc, 0).unwrap_err();
        assert!(
            e.to_string().contains("body `Hoop` is never observed"),
            "{e}"
        );
    }

    #[test]
    fn a_throw_that_never_releases_is_rejected_with_the_reason() {
        let cfg = SimulatorConfig {
            demos: 1,
            ..SimulatorConfig::preset(Preset::SeedSmall, 3)
        };
        let session = simulate_session(&cfg);
        let pc = PreprocessConfig {
            release_rate_m_s: 100.0,
            ..Default::default()
        };
        let out = preprocess_recording(&session.recording, &pc, 0).unwrap();
        assert!(out.demos.is_empty());
        assert_eq!(out.rejected.len(), 1);
        assert!(
            out.rejected[0].reason.contains("no release"),
            "{:?}",
            out.rejected
        );
    }
}

#[cfg(test)]
mod motive_tests {
    use super::*;
    use crate::mocap::UpAxis;
    use crate::simulate::{simulate_session, Preset, SimulatorConfig};

    #[test]
    fn a_motive_export_of_a_session_preprocesses_like_the_stream() {
        let cfg = SimulatorConfig {
            demos: 2,
            max_burst_frames: 1,
            ..SimulatorConfig::preset(Preset::SeedSmall, 5)
        };
        let session = simulate_session(&cfg);
        let mut frames = session.recording.clone();
        for o in &mut frames.observations {
            o.time_s = (o.time_s * cfg.frame_rate_hz).floor() / cfg.frame_rate_hz;
        }
        let text = frames.to_motive_csv("t", cfg.frame_rate_hz);
        let back =
            Recording::parse_motive(std::path::Path::new("take.csv"), &text, UpAxis::Z).unwrap();
        assert_eq!(back.observations.len(), frames.observations.len());
        let pc = PreprocessConfig::default();
        let a = preprocess_recording(&session.recording, &pc, 0).unwrap();
        let b = preprocess_recording(&back, &pc, 0).unwrap();
        assert_eq!(a.demos.len(), 2);
        assert_eq!(b.demos.len(), 2);
        for ((da, _), (db, _)) in a.demos.iter().zip(&b.demos) {
            assert!(
                (da.target_m - db.target_m).norm() < 0.05,
                "{} vs {}",
                da.target_m,
                db.target_m
            );
        }
    }
}
