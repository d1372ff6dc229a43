//! `TRAJ.json` (the host's trajectory file) read for RTDE streaming and
//! resampled to the controller's cycle.
//!
//! ```json
//! {"duration_s": 1.2,
//!  "knots": [{"t_s": 0.0, "q": [..6], "qd": [..6], "qdd": [..6]}, ..],
//!  "release": {"t_s": 0.9, "q": [..6], "lead_s": 0.025, "tolerance_rad": 0.05}}
//! ```
//! Between knots: quintic Hermite when every knot has `qd` and `qdd`,
//! cubic Hermite with `qd` only, linear otherwise.

use std::path::Path;

use serde::Deserialize;
use thiserror::Error;

/// Joints of a UR arm.
pub const UR_DOF: usize = 6;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct KnotRecord {
    t_s: f64,
    q: Vec<f64>,
    #[serde(default)]
    qd: Option<Vec<f64>>,
    #[serde(default)]
    qdd: Option<Vec<f64>>,
}

/// The release as `ballista stream` documents it; the fields this client
/// does not use (the tool I/O fires at `t_s − lead_s`) are still parsed, so
/// that a misspelt one is an error rather than silently dropped.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)] // parsed for validation only
struct ReleaseRecord {
    t_s: f64,
    /// `q_rad` in the planner's files.
    #[serde(alias = "q_rad")]
    q: Vec<f64>,
    #[serde(default)]
    lead_s: Option<f64>,
    #[serde(default, alias = "qd_rad_s")]
    qd: Option<serde::de::IgnoredAny>,
    #[serde(default)]
    tolerance_rad: Option<serde::de::IgnoredAny>,
    #[serde(default)]
    mode: Option<serde::de::IgnoredAny>,
}

/// Keys a TRAJ.json may hold at its top level: the trajectory's, then the
/// report fields `ballista plan`, `move` and `throw` write beside them.
/// Every reader of the format refuses any other key.
pub const TOP_LEVEL_KEYS: [&str; 16] = [
    "duration_s",
    "knots",
    "release",
    "limit_usage",
    "gridpoints",
    "solve_time_us",
    "optimal_duration_s",
    "limit_scale",
    "flight_time_s",
    "landing_error_m",
    "phases_s",
    "predicted_landing_m",
    "release_state",
    "release_demo_t_s",
    "demo_duration_s",
    "stretched",
];

/// The file's trajectory keys ([`TOP_LEVEL_KEYS`] are checked before it is read).
#[derive(Debug, Deserialize)]
struct TrajectoryRecord {
    duration_s: f64,
    knots: Vec<KnotRecord>,
    #[serde(default)]
    release: Option<ReleaseRecord>,
}

/// What is wrong with a trajectory. Names the knot, joint and field.
#[derive(Debug, Error)]
pub enum TrajectoryError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not the expected JSON shape.
    #[error("not a trajectory file: {0}")]
    Json(#[from] serde_json::Error),
    /// A top-level key that is neither the trajectory's nor a planner report field.
    #[error("unknown field `{key}` at the top level (expected one of {})", TOP_LEVEL_KEYS.join(", "))]
    UnknownKey {
        /// The key.
        key: String,
    },
    /// Fewer than two knots.
    #[error("trajectory needs at least 2 knots, has {0}")]
    TooFewKnots(usize),
    /// A field has the wrong number of joints.
    #[error("{place}: {field} has {got} joints, a UR has 6")]
    WrongDof {
        /// "knot N" or "release".
        place: String,
        /// The field.
        field: &'static str,
        /// Its length.
        got: usize,
    },
    /// NaN or infinite.
    #[error("{place}: {field}[{joint}] is not finite")]
    NonFinite {
        /// "knot N" or "release".
        place: String,
        /// The field.
        field: &'static str,
        /// Joint (0 for scalars).
        joint: usize,
    },
    /// Times not starting at 0 and strictly increasing.
    #[error("knot {knot}: t_s {t_s} does not follow {previous_s} (times start at 0 and strictly increase)")]
    Time {
        /// Knot index.
        knot: usize,
        /// Its time, s.
        t_s: f64,
        /// Previous time, s.
        previous_s: f64,
    },
    /// `duration_s` differs from the last knot.
    #[error("duration_s {duration_s} differs from the last knot's t_s {last_s}")]
    Duration {
        /// Declared.
        duration_s: f64,
        /// Last knot.
        last_s: f64,
    },
    /// Release outside the trajectory or lead time negative.
    #[error("release: {0}")]
    Release(String),
}

/// One knot.
#[derive(Clone, Debug, PartialEq)]
pub struct Knot {
    /// Time from the start, s.
    pub t_s: f64,
    /// Positions, rad.
    pub q_rad: [f64; 6],
    /// Velocities, rad/s (when the file gives them).
    pub qd_rad_s: Option<[f64; 6]>,
    /// Accelerations, rad/s² (when the file gives them).
    pub qdd_rad_s2: Option<[f64; 6]>,
}

/// The planned release.
#[derive(Clone, Debug, PartialEq)]
pub struct Release {
    /// Planned release instant from the start, s.
    pub t_s: f64,
    /// Planned joints at release, rad.
    pub q_rad: [f64; 6],
    /// Actuator lead time (output switch to object free), s.
    pub lead_s: f64,
}

/// A validated six-joint trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// Knots in time order, the first at 0.
    pub knots: Vec<Knot>,
    /// The release, if the trajectory throws.
    pub release: Option<Release>,
}

fn vec6(place: &str, field: &'static str, v: &[f64]) -> Result<[f64; 6], TrajectoryError> {
    if v.len() != UR_DOF {
        return Err(TrajectoryError::WrongDof {
            place: place.into(),
            field,
            got: v.len(),
        });
    }
    if let Some(j) = v.iter().position(|x| !x.is_finite()) {
        return Err(TrajectoryError::NonFinite {
            place: place.into(),
            field,
            joint: j,
        });
    }
    Ok(core::array::from_fn(|i| v[i]))
}

impl Trajectory {
    /// Reads and validates a `TRAJ.json` file.
    pub fn from_file(path: &Path) -> Result<Self, TrajectoryError> {
        let text = std::fs::read_to_string(path).map_err(|source| TrajectoryError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json(&text)
    }

    /// Parses and validates `TRAJ.json` text.
    pub fn from_json(text: &str) -> Result<Self, TrajectoryError> {
        let value: serde_json::Value = serde_json::from_str(text)?;
        if let Some(key) = value
            .as_object()
            .and_then(|m| m.keys().find(|k| !TOP_LEVEL_KEYS.contains(&k.as_str())))
        {
            return Err(TrajectoryError::UnknownKey { key: key.clone() });
        }
        let rec: TrajectoryRecord = serde_json::from_value(value)?;
        if rec.knots.len() < 2 {
            return Err(TrajectoryError::TooFewKnots(rec.knots.len()));
        }
        let mut knots = Vec::with_capacity(rec.knots.len());
        let mut prev = -1.0;
        for (i, k) in rec.knots.iter().enumerate() {
            let place = format!("knot {i}");
            let ok_time = k.t_s.is_finite() && if i == 0 { k.t_s == 0.0 } else { k.t_s > prev };
            if !ok_time {
                return Err(TrajectoryError::Time {
                    knot: i,
                    t_s: k.t_s,
                    previous_s: prev,
                });
            }
            prev = k.t_s;
            knots.push(Knot {
                t_s: k.t_s,
                q_rad: vec6(&place, "q", &k.q)?,
                qd_rad_s: k.qd.as_deref().map(|v| vec6(&place, "qd", v)).transpose()?,
                qdd_rad_s2: k
                    .qdd
                    .as_deref()
                    .map(|v| vec6(&place, "qdd", v))
                    .transpose()?,
            });
        }
        let last_s = prev;
        if !rec.duration_s.is_finite() || (rec.duration_s - last_s).abs() > 1e-6 {
            return Err(TrajectoryError::Duration {
                duration_s: rec.duration_s,
                last_s,
            });
        }
        let release = match rec.release {
            None => None,
            Some(r) => {
                if !(r.t_s.is_finite() && (0.0..=last_s).contains(&r.t_s)) {
                    return Err(TrajectoryError::Release(format!(
                        "t_s {} outside [0, {last_s}]",
                        r.t_s
                    )));
                }
                let lead_s = r.lead_s.unwrap_or(0.0);
                if !(lead_s.is_finite() && lead_s >= 0.0 && lead_s <= r.t_s) {
                    return Err(TrajectoryError::Release(format!(
                        "lead_s {lead_s} must be in [0, t_s = {}]",
                        r.t_s
                    )));
                }
                Some(Release {
                    t_s: r.t_s,
                    q_rad: vec6("release", "q", &r.q)?,
                    lead_s,
                })
            }
        };
        Ok(Self { knots, release })
    }

    /// Duration, s.
    pub fn duration_s(&self) -> f64 {
        self.knots.last().map_or(0.0, |k| k.t_s)
    }

    /// Joint positions at time `t_s` (clamped to the trajectory).
    pub fn position_at(&self, t_s: f64) -> [f64; 6] {
        let t = t_s.clamp(0.0, self.duration_s());
        let i = match self.knots.iter().rposition(|k| k.t_s <= t) {
            Some(i) if i + 1 < self.knots.len() => i,
            _ => return self.knots[self.knots.len() - 1].q_rad,
        };
        let (a, b) = (&self.knots[i], &self.knots[i + 1]);
        let h = b.t_s - a.t_s;
        let s = (t - a.t_s) / h;
        core::array::from_fn(
            |j| match (a.qd_rad_s, b.qd_rad_s, a.qdd_rad_s2, b.qdd_rad_s2) {
                (Some(va), Some(vb), Some(aa), Some(ab)) => {
                    quintic(s, h, a.q_rad[j], va[j], aa[j], b.q_rad[j], vb[j], ab[j])
                }
                (Some(va), Some(vb), _, _) => cubic(s, h, a.q_rad[j], va[j], b.q_rad[j], vb[j]),
                _ => a.q_rad[j] + s * (b.q_rad[j] - a.q_rad[j]),
            },
        )
    }

    /// One setpoint per controller cycle: sample k at k·dt, the last at or
    /// after the end (holding the final position).
    pub fn resample(&self, dt_s: f64) -> Vec<[f64; 6]> {
        let n = (self.duration_s() / dt_s - 1e-9).ceil().max(0.0) as usize;
        (0..=n).map(|k| self.position_at(k as f64 * dt_s)).collect()
    }
}

fn cubic(s: f64, h: f64, p0: f64, v0: f64, p1: f64, v1: f64) -> f64 {
    let (s2, s3) = (s * s, s * s * s);
    (2.0 * s3 - 3.0 * s2 + 1.0) * p0
        + (s3 - 2.0 * s2 + s) * h * v0
        + (-2.0 * s3 + 3.0 * s2) * p1
        + (s3 - s2) * h * v1
}

#[allow(clippy::too_many_arguments)]
fn quintic(s: f64, h: f64, p0: f64, v0: f64, a0: f64, p1: f64, v1: f64, a1: f64) -> f64 {
    let (s2, s3) = (s * s, s * s * s);
    let (s4, s5) = (s3 * s, s3 * s2);
    let h00 = 1.0 - 10.0 * s3 + 15.0 * s4 - 6.0 * s5;
    let h10 = s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5;
    let h20 = 0.5 * (s2 - 3.0 * s3 + 3.0 * s4 - s5);
    let h01 = 10.0 * s3 - 15.0 * s4 + 6.0 * s5;
    let h11 = -4.0 * s3 + 7.0 * s4 - 3.0 * s5;
    let h21 = 0.5 * (s3 - 2.0 * s4 + s5);
    h00 * p0 + h10 * h * v0 + h20 * h * h * a0 + h01 * p1 + h11 * h * v1 + h21 * h * h * a1
}

#[cfg(test)]
mod tests {
    use super::*;

    fn knot(t: f64, q: f64, qd: f64, qdd: f64) -> String {
        format!(
            r#"{{"t_s": {t}, "q": [{q},0,0,0,0,0], "qd": [{qd},0,0,0,0,0], "qdd": [{qdd},0,0,0,0,0]}}"#
        )
    }

    #[test]
    fn quintic_reproduces_a_cubic_polynomial_exactly() {
        // q(t) = t³ on [0, 1]: qd = 3t², qdd = 6t; quintic Hermite is exact.
        let j = format!(
            r#"{{"duration_s": 1.0, "knots": [{}, {}]}}"#,
            knot(0.0, 0.0, 0.0, 0.0),
            knot(1.0, 1.0, 3.0, 6.0)
        );
        let tr = Trajectory::from_json(&j).unwrap();
        for k in 0..=10 {
            let t = k as f64 / 10.0;
            assert!((tr.position_at(t)[0] - t * t * t).abs() < 1e-12);
        }
        let s = tr.resample(0.002);
        assert_eq!(s.len(), 501);
        assert!((s[250][0] - 0.125).abs() < 1e-12);
    }

    #[test]
    fn a_misspelt_key_is_refused_and_the_planners_report_fields_are_not() {
        let knots = r#""knots": [{"t_s": 0, "q": [0,0,0,0,0,0]}, {"t_s": 1, "q": [0,0,0,0,0,0]}]"#;
        let release = r#"{"t_s": 0.5, "q_rad": [0,0,0,0,0,0], "qd_rad_s": [0,0,0,0,0,0], "tolerance_rad": 0.05, "lead_s": 0.02}"#;
        let ok = format!(
            r#"{{"duration_s": 1.0, {knots}, "release": {release}, "limit_usage": {{}}, "phases_s": [0.5, 0.5]}}"#
        );
        assert!(Trajectory::from_json(&ok).is_ok());
        for bad in [
            format!(r#"{{"duration_s": 1.0, {knots}, "relase": {release}}}"#),
            format!(r#"{{"duration_s": 1.0, {knots}, "release": {{"t_s": 0.5, "q": [0,0,0,0,0,0], "lead": 0.02}}}}"#),
            r#"{"duration_s": 1.0, "knots": [{"t_s": 0, "q": [0,0,0,0,0,0], "qdd_": [0,0,0,0,0,0]}]}"#.to_string(),
        ] {
            let e = Trajectory::from_json(&bad).unwrap_err().to_string();
            assert!(e.contains("unknown field"), "{e}");
        }
    }

    #[test]
    fn bad_files_name_the_knot_and_field() {
        let j = r#"{"duration_s": 1.0, "knots": [{"t_s": 0, "q": [0,0,0,0,0,0]}, {"t_s": 1, "q": [0,0,0,0,0]}]}"#;
        let e = Trajectory::from_json(j).unwrap_err().to_string();
        assert!(e.contains("knot 1") && e.contains("q has 5 joints"), "{e}");
        let j = r#"{"duration_s": 1.0, "knots": [{"t_s": 0, "q": [0,0,0,0,0,0]}, {"t_s": 0, "q": [0,0,0,0,0,0]}]}"#;
        assert!(matches!(
            Trajectory::from_json(j),
            Err(TrajectoryError::Time { knot: 1, .. })
        ));
        let j = r#"{"duration_s": 1.0, "knots": [{"t_s": 0, "q": [0,0,0,0,0,0]}, {"t_s": 1, "q": [0,0,0,0,0,0]}], "release": {"t_s": 2, "q": [0,0,0,0,0,0]}}"#;
        assert!(matches!(
            Trajectory::from_json(j),
            Err(TrajectoryError::Release(_))
        ));
    }
}
