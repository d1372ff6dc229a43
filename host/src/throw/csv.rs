//! Learned Cartesian throws: a CSV of TCP poses with a release signal, the
//! format a learned policy produces, turned into a joint trajectory the
//! seed's way (IK, time-optimal parametrization, stretched to the demo's
//! duration) with the release placed where the signal crosses 0.5.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::Serialize;

use super::ballistic::{Flight, FlightError};
use super::plan::{tcp_state, ReleaseState};
use crate::path::follow::{follow_poses, FollowError, FollowSettings};
use crate::path::spline::{JointSpline, PathError, SplineKind};
use crate::robot::{Joints, Robot};
use crate::timing::{solve_within_limits_at_knots, TimingError, Toppra, VerifiedError};
use crate::trajectory::{
    verify_limits, LimitUsage, LimitViolation, Motion, ReleaseEvent, Trajectory,
};

/// The header every throw CSV starts with.
pub const HEADER: [&str; 9] = ["time_s", "x", "y", "z", "qx", "qy", "qz", "qw", "release"];

/// One row: time, TCP pose in the base frame, release signal in [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct ThrowSample {
    /// Time in seconds.
    pub t_s: f64,
    /// TCP pose in the base frame.
    pub base_T_tcp: Isometry3<f64>,
    /// Release signal (the gripper lets go where it crosses 0.5).
    pub release: f64,
    /// 1-based line of the CSV it was read from (0: not read from a file).
    pub line: usize,
}

/// Why a throw CSV was rejected or could not be executed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CsvThrowError {
    /// The header is not the expected one.
    #[error("line 1: expected header `{}`, got `{got}`", HEADER.join(","))]
    Header {
        /// The header found.
        got: String,
    },
    /// A row has the wrong number of fields.
    #[error("line {line}: expected 9 fields, got {got}")]
    FieldCount {
        /// 1-based line.
        line: usize,
        /// Fields found.
        got: usize,
    },
    /// A field is not a finite number or out of range.
    #[error("line {line}, column `{column}`: {problem}")]
    Field {
        /// 1-based line.
        line: usize,
        /// Column name.
        column: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// Time does not strictly increase.
    #[error("line {line}: time {t_s} s does not increase")]
    TimeNotIncreasing {
        /// 1-based line.
        line: usize,
        /// The time.
        t_s: f64,
    },
    /// Too few rows to form a motion.
    #[error("a throw needs at least 2 rows, got {0}")]
    TooShort(usize),
    /// The rows span more time than the wire protocol's µs clock carries.
    #[error("line {line}: time {t_s} s is {span_s} s after the first row, beyond the {max_s:.2} s a trajectory may last")]
    TooLong {
        /// 1-based line of the first row beyond the limit.
        line: usize,
        /// Its time.
        t_s: f64,
        /// Its distance from the first row's time.
        span_s: f64,
        /// The limit.
        max_s: f64,
    },
    /// The release signal never crosses 0.5 (the seed scores this as an
    /// infinite throw error).
    #[error("the release signal never crosses 0.5")]
    NoRelease,
    /// IK along the poses failed.
    #[error("{}{source}", line.map_or(String::new(), |l| format!("line {l}: ")))]
    Follow {
        /// 1-based CSV line of the pose it failed at, when known.
        line: Option<usize>,
        /// Why.
        source: FollowError,
    },
    /// Building the joint path failed.
    #[error("joint path: {0}")]
    Path(#[from] PathError),
    /// Time parametrization failed.
    #[error("time parametrization: {0}")]
    Timing(#[from] TimingError),
    /// No parametrization passed the dense limit check.
    #[error("time parametrization: {0}")]
    Verified(#[from] VerifiedError),
    /// The dense limit check failed.
    #[error("limit check: {0}")]
    Limits(#[from] LimitViolation),
    /// Ballistics failed.
    #[error("flight: {0}")]
    Flight(#[from] FlightError),
    /// The release comes sooner than the gripper can react.
    #[error("release at {t_r_s:.3} s is earlier than the gripper latency {lead_s:.3} s")]
    ReleaseTooEarly {
        /// Release time on the trajectory clock.
        t_r_s: f64,
        /// Gripper latency.
        lead_s: f64,
    },
}

/// Parses throw CSV text (header line first).
pub fn parse_throw_csv(text: &str) -> Result<Vec<ThrowSample>, CsvThrowError> {
    // Spreadsheet programs often save UTF-8 with a byte-order mark.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let header = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    let fields: Vec<&str> = header.split(',').map(str::trim).collect();
    if fields != HEADER {
        return Err(CsvThrowError::Header {
            got: header.to_string(),
        });
    }
    let mut out: Vec<ThrowSample> = Vec::new();
    for (index, l) in lines {
        let line = index + 1;
        let cells: Vec<&str> = l.split(',').map(str::trim).collect();
        if cells.len() != HEADER.len() {
            return Err(CsvThrowError::FieldCount {
                line,
                got: cells.len(),
            });
        }
        let mut v = [0.0; 9];
        for (k, cell) in cells.iter().enumerate() {
            let parsed: f64 = cell.parse().map_err(|_| CsvThrowError::Field {
                line,
                column: HEADER[k],
                problem: format!("`{cell}` is not a number"),
            })?;
            if !parsed.is_finite() {
                return Err(CsvThrowError::Field {
                    line,
                    column: HEADER[k],
                    problem: format!("{parsed} is not finite"),
                });
            }
            v[k] = parsed;
        }
        let q = Quaternion::new(v[7], v[4], v[5], v[6]);
        if q.norm() < 1e-6 {
            return Err(CsvThrowError::Field {
                line,
                column: "qw",
                problem: "quaternion has zero length".into(),
            });
        }
        if !(0.0..=1.0).contains(&v[8]) {
            return Err(CsvThrowError::Field {
                line,
                column: "release",
                problem: format!("{} outside [0, 1]", v[8]),
            });
        }
        if let Some(prev) = out.last() {
            if v[0] <= prev.t_s {
                return Err(CsvThrowError::TimeNotIncreasing { line, t_s: v[0] });
            }
        }
        if let Some(first) = out.first() {
            let max_s = f64::from(u32::MAX) * 1e-6;
            let span_s = v[0] - first.t_s;
            if span_s > max_s {
                return Err(CsvThrowError::TooLong {
                    line,
                    t_s: v[0],
                    span_s,
                    max_s,
                });
            }
        }
        out.push(ThrowSample {
            t_s: v[0],
            base_T_tcp: Isometry3::from_parts(
                Translation3::new(v[1], v[2], v[3]),
                UnitQuaternion::from_quaternion(q),
            ),
            release: v[8],
            line,
        });
    }
    if out.len() < 2 {
        return Err(CsvThrowError::TooShort(out.len()));
    }
    Ok(out)
}

/// Time where the release signal first rises through 0.5 (linear
/// interpolation between rows).
pub fn release_crossing_s(samples: &[ThrowSample]) -> Option<f64> {
    if samples.first()?.release >= 0.5 {
        return Some(samples[0].t_s);
    }
    samples.windows(2).find_map(|w| {
        let (a, b) = (&w[0], &w[1]);
        (a.release < 0.5 && b.release >= 0.5)
            .then(|| a.t_s + (0.5 - a.release) / (b.release - a.release) * (b.t_s - a.t_s))
    })
}

/// How a CSV throw is executed.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvThrowSettings {
    /// Gravity and drag for the landing prediction.
    pub flight: Flight,
    /// Height of the landing plane in the base frame, m.
    pub ground_z_m: f64,
    /// TOPP-RA gridpoints.
    pub gridpoints: usize,
    /// Knot rate of the output, Hz.
    pub knot_rate_hz: f64,
    /// Gripper actuation latency, s.
    pub lead_s: f64,
    /// Release tolerance per joint, rad.
    pub tolerance_rad: f64,
    /// IK-along-path tolerances.
    pub follow: FollowSettings,
}

impl Default for CsvThrowSettings {
    fn default() -> Self {
        CsvThrowSettings {
            flight: Flight::default(),
            ground_z_m: 0.0,
            gridpoints: 1000,
            knot_rate_hz: 500.0,
            lead_s: 0.03,
            tolerance_rad: 0.05,
            follow: FollowSettings::default(),
        }
    }
}

/// A CSV throw made executable.
#[derive(Debug, Clone, Serialize)]
pub struct CsvThrowPlan {
    /// Knots and release event.
    pub trajectory: Trajectory,
    /// Release time in the demonstration's clock, s.
    pub release_demo_t_s: f64,
    /// State at release.
    pub release_state: ReleaseState,
    /// Predicted landing point on the landing plane, m.
    pub predicted_landing_m: [f64; 3],
    /// Time-optimal duration, s.
    pub optimal_duration_s: f64,
    /// Demonstration duration, s.
    pub demo_duration_s: f64,
    /// Whether the motion was stretched to the demonstration's duration
    /// (false when the demonstration is faster than the limits allow).
    pub stretched: bool,
    /// Worst limit use on the 1 kHz check.
    pub limit_usage: LimitUsage,
}

/// Plans the joint trajectory of a CSV throw, IK seeded at `seed_q_rad`.
pub fn plan_csv_throw(
    robot: &Robot,
    samples: &[ThrowSample],
    seed_q_rad: &Joints,
    settings: &CsvThrowSettings,
) -> Result<CsvThrowPlan, CsvThrowError> {
    if samples.len() < 2 {
        return Err(CsvThrowError::TooShort(samples.len()));
    }
    let t_c = release_crossing_s(samples).ok_or(CsvThrowError::NoRelease)?;
    let poses: Vec<Isometry3<f64>> = samples.iter().map(|s| s.base_T_tcp).collect();
    let qs = follow_poses(robot, &poses, seed_q_rad, &settings.follow).map_err(|source| {
        CsvThrowError::Follow {
            line: source
                .waypoint()
                .and_then(|i| samples.get(i))
                .map(|s| s.line)
                .filter(|l| *l > 0),
            source,
        }
    })?;
    let t0 = samples[0].t_s;
    // Path parameter = demonstration time, so the spline keeps its pacing.
    let s: Vec<f64> = samples.iter().map(|x| x.t_s - t0).collect();
    let waypoints: Vec<Vec<f64>> = qs.iter().map(|q| q.to_vec()).collect();
    let path = JointSpline::new(&waypoints, Some(&s), SplineKind::ClampedCubic)?;
    let problem = Toppra {
        path: &path,
        vel_limits_rad_s: &robot.limits.vel_rad_s,
        acc_limits_rad_s2: &robot.limits.acc_rad_s2,
        tcp_speed: None,
        gridpoints: settings.gridpoints,
        sd_start: 0.0,
        sd_end: 0.0,
    };
    let solution = solve_within_limits_at_knots(
        &problem,
        &robot.limits,
        1000.0,
        Some(settings.knot_rate_hz),
        1e-6,
    )?
    .solution;
    let optimal = solution.parametrization.duration_s();
    let demo = s[s.len() - 1];
    let stretched = demo >= optimal;
    let motion = if stretched {
        solution.parametrization.stretched_to(demo)?
    } else {
        solution.parametrization
    };
    let limit_usage = verify_limits(&motion, &robot.limits, 1000.0, 1e-6)?;
    // On a whole µs, where the release knot goes (the wire's time unit).
    let t_r = crate::trajectory::whole_us_s(motion.time_at_s(t_c - t0));
    if t_r < settings.lead_s {
        return Err(CsvThrowError::ReleaseTooEarly {
            t_r_s: t_r,
            lead_s: settings.lead_s,
        });
    }
    let st = motion.sample(t_r);
    let q: Joints = std::array::from_fn(|j| st.q[j]);
    let qd: Joints = std::array::from_fn(|j| st.qd[j]);
    let (p, v) = tcp_state(robot, &q, &qd);
    let (landing, _) = settings.flight.landing(&p, &v, settings.ground_z_m)?;
    let release_event = ReleaseEvent {
        t_s: t_r,
        q_rad: q.to_vec(),
        qd_rad_s: qd.to_vec(),
        lead_s: settings.lead_s,
        tolerance_rad: settings.tolerance_rad,
    };
    let trajectory = Trajectory::with_release(&motion, settings.knot_rate_hz, release_event);
    Ok(CsvThrowPlan {
        trajectory,
        release_demo_t_s: t_c,
        release_state: ReleaseState {
            q_rad: q,
            qd_rad_s: qd,
            tcp_m: p.coords.into(),
            tcp_velocity_m_s: v.into(),
        },
        predicted_landing_m: landing.coords.into(),
        optimal_duration_s: optimal,
        demo_duration_s: demo,
        stretched,
        limit_usage,
    })
}
