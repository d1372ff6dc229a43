//! The host's RTDE backend: stream a trajectory to a UR (or the simulated
//! robot) running `ballista_stream.script`, one servoj setpoint per
//! controller cycle, release on the planned cycle, stop on any safety event.

use std::path::Path;
use std::time::Duration;

use thiserror::Error;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::client::{ClientError, ClientEvent, ClientSession};
use crate::registers::{self, command, state};
use crate::robot_state::{robot_mode, runtime_state, safety_bits, safety_mode};
use crate::server::RTDE_PORT;
use crate::trajectory::{Trajectory, TrajectoryError};
use crate::types::Value;
use crate::variables::ControllerVersion;

/// How to stream.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamOptions {
    /// servoj lookahead_time, s (0.03-0.2).
    pub lookahead_s: f64,
    /// servoj gain (100-2000).
    pub gain: f64,
    /// How far the arm lags the streamed target, s: the release is brought
    /// forward by it. `None`: the lookahead time (the simulated robot's lag).
    pub tracking_delay_s: Option<f64>,
    /// Largest distance of any joint from the trajectory's start, rad.
    pub start_tolerance_rad: f64,
    /// Time the controller has to answer each setup step and the first package.
    pub reply_timeout_ms: u64,
    /// Cycles to hold the final setpoint before handing back (settling).
    pub settle_cycles: u32,
    /// Joint speed limits, rad/s, that the setpoints are checked against
    /// before connecting (the UR5e's 180°/s on every joint by default);
    /// positions are checked against ±2π, every UR joint's range.
    pub joint_speed_limit_rad_s: [f64; 6],
}

impl Default for StreamOptions {
    fn default() -> Self {
        Self {
            lookahead_s: 0.03,
            gain: 2000.0,
            tracking_delay_s: None,
            start_tolerance_rad: 0.05,
            reply_timeout_ms: 2_500,
            settle_cycles: 50,
            joint_speed_limit_rad_s: [std::f64::consts::PI; 6],
        }
    }
}

/// Interval at which [`check_limits`] samples the trajectory, s (the
/// e-series' 500 Hz servo rate, the finest a UR streams at).
pub const LIMIT_CHECK_DT_S: f64 = 0.002;
/// Relative excess over a speed limit tolerated between two check samples
/// (the finite difference of a limit-saturating plan stays well inside).
pub const SPEED_TOLERANCE: f64 = 0.05;

/// Checks the setpoints the trajectory streams, sampled every
/// [`LIMIT_CHECK_DT_S`], against ±2π and `speed_limit_rad_s`: the first
/// violation, before anything is sent. (The serial and TCP controllers check
/// their knots themselves; servoj would follow whatever it is given.)
pub fn check_limits(
    trajectory: &Trajectory,
    speed_limit_rad_s: &[f64; 6],
) -> Result<(), StreamError> {
    let q_max = std::f64::consts::TAU;
    let samples = trajectory.resample(LIMIT_CHECK_DT_S);
    let mut previous: Option<&[f64; 6]> = None;
    for (k, q) in samples.iter().enumerate() {
        let t_s = k as f64 * LIMIT_CHECK_DT_S;
        for j in 0..6 {
            if q[j].abs() > q_max {
                return Err(StreamError::Limit {
                    t_s,
                    joint: j,
                    quantity: "position",
                    value: q[j],
                    limit: q_max,
                });
            }
            if let Some(p) = previous {
                let v = (q[j] - p[j]) / LIMIT_CHECK_DT_S;
                if v.abs() > speed_limit_rad_s[j] * (1.0 + SPEED_TOLERANCE) {
                    return Err(StreamError::Limit {
                        t_s,
                        joint: j,
                        quantity: "speed",
                        value: v,
                        limit: speed_limit_rad_s[j],
                    });
                }
            }
        }
        previous = Some(q);
    }
    Ok(())
}

/// The release as the controller executed it.
#[derive(Clone, Debug, PartialEq)]
pub struct ReleaseReport {
    /// Cycle (from the trajectory start) the host planned the output switch.
    pub planned_cycle: u64,
    /// Planned switch time from the start, s (`t_r − lead + delay`).
    pub planned_switch_s: f64,
    /// Controller time from the start when the output was seen switched, s.
    pub observed_switch_s: Option<f64>,
    /// Observed − planned, s (positive: late).
    pub timing_error_s: Option<f64>,
}

/// What a streaming run did.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// The controller's version.
    pub controller_version: String,
    /// Controller cycle, s.
    pub cycle_s: f64,
    /// Setpoints sent.
    pub setpoints: u64,
    /// Setpoints the program acknowledged (last sequence seen).
    pub acknowledged: i64,
    /// Controller time of the trajectory's first cycle, s.
    pub start_timestamp_s: f64,
    /// Largest |actual − streamed| joint distance seen, rad.
    pub max_following_error_rad: f64,
    /// Cycles in which the program saw no new setpoint (the host was late).
    pub late_cycles: u64,
    /// The release, if the trajectory had one.
    pub release: Option<ReleaseReport>,
}

/// Why streaming did not start or did not finish.
#[derive(Debug, Error)]
pub enum StreamError {
    /// The trajectory file is bad.
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    /// `HOST[:PORT]` did not parse.
    #[error("bad address {0:?} (expected HOST[:PORT])")]
    Address(String),
    /// No connection.
    #[error("cannot connect to the RTDE interface at {addr}: {source}")]
    Connect {
        /// Address.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// The socket failed mid-run.
    #[error("RTDE connection lost: {0}")]
    Io(#[from] std::io::Error),
    /// The protocol went wrong.
    #[error(transparent)]
    Protocol(#[from] ClientError),
    /// The controller refused protocol 2.
    #[error("the controller does not speak RTDE protocol 2")]
    ProtocolVersion,
    /// No reply in time.
    #[error("no reply from the controller within {ms} ms while {what}")]
    Timeout {
        /// What we waited for.
        what: &'static str,
        /// How long.
        ms: u64,
    },
    /// Options out of range.
    #[error("option {0}")]
    Options(String),
    /// The streamed setpoints would leave the arm's limits.
    #[error(
        "the setpoint at t = {t_s:.3} s asks joint {joint} for {quantity} {value:?}, \
         beyond the limit {limit}; nothing was sent"
    )]
    Limit {
        /// Time of the setpoint, s.
        t_s: f64,
        /// Joint (0-based).
        joint: usize,
        /// `position` (rad) or `speed` (rad/s).
        quantity: &'static str,
        /// The value asked for.
        value: f64,
        /// The limit.
        limit: f64,
    },
    /// The robot is not in a state to move.
    #[error("the robot is not ready to move: {0}")]
    NotReady(String),
    /// The robot stopped during the run.
    #[error("streaming stopped after {after_cycles} cycles: {reason}")]
    RobotStopped {
        /// Why.
        reason: String,
        /// Cycles streamed before.
        after_cycles: u64,
    },
}

/// The output recipe the backend reads (the order [`sample`] expects).
fn output_recipe() -> Vec<String> {
    let mut v: Vec<String> = [
        "timestamp",
        "actual_q",
        "robot_mode",
        "safety_mode",
        "safety_status_bits",
        "runtime_state",
        "actual_digital_output_bits",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    v.push(format!("output_int_register_{}", registers::REG_STATE));
    v.push(format!("output_int_register_{}", registers::REG_ACK));
    v.push("target_q".into());
    v
}

struct Sample {
    timestamp_s: f64,
    actual_q: [f64; 6],
    robot_mode: i32,
    safety_mode: i32,
    safety_bits: u32,
    runtime_state: u32,
    digital_out: u64,
    program_state: i32,
    ack: i32,
}

fn sample(values: &[Value]) -> Option<Sample> {
    use Value::*;
    match values {
        [Double(t), Vector6d(q), Int32(rm), Int32(sm), Uint32(sb), Uint32(rs), Uint64(dout), Int32(ps), Int32(ack), Vector6d(_)] => {
            Some(Sample {
                timestamp_s: *t,
                actual_q: *q,
                robot_mode: *rm,
                safety_mode: *sm,
                safety_bits: *sb,
                runtime_state: *rs,
                digital_out: *dout,
                program_state: *ps,
                ack: *ack,
            })
        }
        _ => None,
    }
}

/// Why the robot cannot move now, if it cannot.
fn blocker(s: &Sample) -> Option<String> {
    if s.robot_mode != robot_mode::RUNNING {
        return Some(format!(
            "robot_mode is {} ({}); power on and release the brakes",
            robot_mode::name(s.robot_mode),
            s.robot_mode
        ));
    }
    let stop_bits = safety_bits::PROTECTIVE_STOPPED
        | safety_bits::SAFEGUARD_STOPPED
        | safety_bits::SYSTEM_EMERGENCY_STOPPED
        | safety_bits::ROBOT_EMERGENCY_STOPPED
        | safety_bits::EMERGENCY_STOPPED
        | safety_bits::VIOLATION
        | safety_bits::FAULT;
    if !(s.safety_mode == safety_mode::NORMAL || s.safety_mode == safety_mode::REDUCED)
        || s.safety_bits & stop_bits != 0
    {
        let stops = if s.safety_bits
            & (safety_bits::EMERGENCY_STOPPED
                | safety_bits::ROBOT_EMERGENCY_STOPPED
                | safety_bits::SYSTEM_EMERGENCY_STOPPED)
            != 0
        {
            " (emergency stop)"
        } else if s.safety_bits & safety_bits::PROTECTIVE_STOPPED != 0 {
            " (protective stop)"
        } else {
            ""
        };
        return Some(format!(
            "safety_mode is {} ({}){stops}, safety_status_bits 0x{:x}",
            safety_mode::name(s.safety_mode),
            s.safety_mode,
            s.safety_bits
        ));
    }
    if s.runtime_state != runtime_state::PLAYING {
        return Some(format!(
            "no program is running (runtime_state {}); load and start urscript/ballista_stream.script",
            s.runtime_state
        ));
    }
    None
}

/// Asks the program to stop (best effort: the link may already be gone).
async fn stop(link: &mut Link, recipe_id: u8, seq: i32, q: &[f64; 6], la: f64, g: f64) {
    if let Ok(b) = link
        .session
        .inputs(recipe_id, &input_values(command::STOP, seq, -1, q, la, g))
    {
        let _ = link.send(b).await;
    }
}

/// One package of the streaming input recipe (`registers::input_recipe`).
fn input_values(
    cmd: i32,
    seq: i32,
    release_seq: i32,
    q: &[f64; 6],
    lookahead_s: f64,
    gain: f64,
) -> Vec<Value> {
    let mut v = vec![
        Value::Int32(cmd),
        Value::Int32(seq),
        Value::Int32(release_seq),
    ];
    v.extend(q.iter().map(|x| Value::Double(*x)));
    v.push(Value::Double(lookahead_s));
    v.push(Value::Double(gain));
    v
}

/// Parses `HOST[:PORT]` (port 30004 by default).
pub fn parse_address(addr: &str) -> Result<String, StreamError> {
    if addr.is_empty() {
        return Err(StreamError::Address(addr.into()));
    }
    if addr.starts_with('[') || addr.matches(':').count() == 1 {
        let (host, port) = addr
            .rsplit_once(':')
            .ok_or_else(|| StreamError::Address(addr.into()))?;
        port.parse::<u16>()
            .map_err(|_| StreamError::Address(addr.into()))?;
        if host.is_empty() {
            return Err(StreamError::Address(addr.into()));
        }
        return Ok(addr.to_string());
    }
    if addr.contains(':') {
        return Ok(format!("[{addr}]:{RTDE_PORT}"));
    }
    Ok(format!("{addr}:{RTDE_PORT}"))
}

struct Link {
    stream: TcpStream,
    session: ClientSession,
    pending: std::collections::VecDeque<ClientEvent>,
    buf: Vec<u8>,
    timeout_ms: u64,
}

impl Link {
    async fn send(&mut self, bytes: Vec<u8>) -> Result<(), StreamError> {
        self.stream.write_all(&bytes).await?;
        Ok(())
    }

    async fn next_event(&mut self, what: &'static str) -> Result<ClientEvent, StreamError> {
        loop {
            if let Some(e) = self.pending.pop_front() {
                if let ClientEvent::Text(_) = e {
                    continue;
                }
                return Ok(e);
            }
            let read = tokio::time::timeout(
                Duration::from_millis(self.timeout_ms),
                self.stream.read(&mut self.buf),
            )
            .await
            .map_err(|_| StreamError::Timeout {
                what,
                ms: self.timeout_ms,
            })??;
            if read == 0 {
                return Err(StreamError::Io(std::io::Error::new(
                    std::io::ErrorKind::UnexpectedEof,
                    format!("controller closed the connection while {what}"),
                )));
            }
            let events = self.session.feed(&self.buf[..read])?;
            self.pending.extend(events);
        }
    }

    async fn next_sample(&mut self) -> Result<Sample, StreamError> {
        loop {
            if let ClientEvent::Data(v) = self.next_event("waiting for an output package").await? {
                return sample(&v).ok_or(StreamError::Protocol(ClientError::Unexpected(
                    "output package of another shape".into(),
                )));
            }
        }
    }
}

/// Streams `trajectory` to the controller at `addr` (HOST:PORT).
pub async fn stream_trajectory(
    addr: &str,
    trajectory: &Trajectory,
    options: &StreamOptions,
) -> Result<Report, StreamError> {
    let la = options.lookahead_s;
    if !(crate::servoj::LOOKAHEAD_RANGE_S.0..=crate::servoj::LOOKAHEAD_RANGE_S.1).contains(&la) {
        return Err(StreamError::Options(format!(
            "lookahead_s {la} outside [0.03, 0.2]"
        )));
    }
    let g = options.gain;
    if !(crate::servoj::GAIN_RANGE.0..=crate::servoj::GAIN_RANGE.1).contains(&g) {
        return Err(StreamError::Options(format!(
            "gain {g} outside [100, 2000]"
        )));
    }
    let delay_s = options.tracking_delay_s.unwrap_or(la);
    if !(delay_s.is_finite() && delay_s >= 0.0) {
        return Err(StreamError::Options(format!(
            "tracking_delay_s {delay_s} must be ≥ 0"
        )));
    }
    check_limits(trajectory, &options.joint_speed_limit_rad_s)?;
    let stream = TcpStream::connect(addr)
        .await
        .map_err(|source| StreamError::Connect {
            addr: addr.into(),
            source,
        })?;
    stream.set_nodelay(true)?;
    let mut link = Link {
        stream,
        session: ClientSession::new(),
        pending: Default::default(),
        buf: vec![0; 8192],
        timeout_ms: options.reply_timeout_ms,
    };
    let b = link.session.request_protocol()?;
    link.send(b).await?;
    match link.next_event("negotiating the protocol").await? {
        ClientEvent::ProtocolAccepted(true) => {}
        _ => return Err(StreamError::ProtocolVersion),
    }
    let b = link.session.request_version()?;
    link.send(b).await?;
    let version = match link.next_event("asking the controller version").await? {
        ClientEvent::Version(v) => v,
        e => return Err(ClientError::Unexpected(format!("{e:?}")).into()),
    };
    let cycle_hz = ControllerVersion::max_frequency_hz(&version);
    let dt_s = 1.0 / cycle_hz;
    let names = output_recipe();
    let b = link.session.setup_outputs(&names, cycle_hz)?;
    link.send(b).await?;
    link.next_event("setting up outputs").await?;
    let b = link.session.setup_inputs(&registers::input_recipe())?;
    link.send(b).await?;
    let recipe_id = match link.next_event("setting up inputs").await? {
        ClientEvent::InputsReady { recipe_id, .. } => recipe_id,
        e => return Err(ClientError::Unexpected(format!("{e:?}")).into()),
    };
    let b = link.session.start()?;
    link.send(b).await?;
    loop {
        match link.next_event("starting").await? {
            ClientEvent::Started(true) => break,
            ClientEvent::Started(false) => {
                return Err(StreamError::NotReady(
                    "the controller refused to start RTDE".into(),
                ))
            }
            _ => {}
        }
    }

    let samples = trajectory.resample(dt_s);
    let n = samples.len() as u64;
    let release_plan = trajectory.release.as_ref().map(|r| {
        let switch_s = (r.t_s - r.lead_s + delay_s).max(0.0);
        let cycle = ((switch_s / dt_s).round() as u64).min(n - 1);
        (cycle, switch_s)
    });
    // Check the robot before anything moves.
    let mut first = link.next_sample().await?;
    if let Some(why) = blocker(&first) {
        return Err(StreamError::NotReady(why));
    }
    if first.program_state != state::IDLE && first.program_state != state::STREAMING {
        // Reset a stopped or watchdog-tripped program and wait until it is idle.
        for _ in 0..100 {
            let v = input_values(command::IDLE, first.ack, -1, &samples[0], la, g);
            let b = link.session.inputs(recipe_id, &v)?;
            link.send(b).await?;
            first = link.next_sample().await?;
            if first.program_state == state::IDLE {
                break;
            }
        }
        if first.program_state != state::IDLE {
            return Err(StreamError::NotReady(format!(
                "ballista_stream.script stays in state {} after CMD_IDLE",
                first.program_state
            )));
        }
    }
    let start_q = samples[0];
    if let Some((j, d)) = first
        .actual_q
        .iter()
        .zip(start_q)
        .map(|(a, b)| (a - b).abs())
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .filter(|(_, d)| *d > options.start_tolerance_rad)
    {
        return Err(StreamError::NotReady(format!(
            "joint {j} is {d:.4} rad from the trajectory's start (tolerance {} rad); move to the start first",
            options.start_tolerance_rad
        )));
    }
    let base_seq = first.ack.max(0);
    // Sequence base + 1 + k carries sample k; the program fires on release_seq.
    let release_seq = release_plan.map_or(-1, |(c, _)| base_seq + 1 + c as i32);

    let mut report = Report {
        controller_version: version.to_string(),
        cycle_s: dt_s,
        setpoints: 0,
        acknowledged: 0,
        start_timestamp_s: 0.0,
        max_following_error_rad: 0.0,
        late_cycles: 0,
        release: release_plan.map(|(c, s)| ReleaseReport {
            planned_cycle: c,
            planned_switch_s: s,
            observed_switch_s: None,
            timing_error_s: None,
        }),
    };
    let gripper_bit = 1u64 << registers::GRIPPER_DO;
    // The trajectory runs on the controller's clock: sample k belongs to
    // the cycle at t0 + k·dt, the cycle after the first package. Each
    // package answers with the sample for the next cycle, so a late host
    // skips samples instead of stretching the motion, and the release (a
    // sequence number) fires on its planned cycle.
    let t0_s = first.timestamp_s + dt_s;
    report.start_timestamp_s = t0_s;
    let last_k = n - 1 + u64::from(options.settle_cycles);
    let mut k: u64 = 0;
    let mut last_ack = first.ack;
    loop {
        // Settling repeats the last sample under fresh sequence numbers, so
        // the program's watchdog stays quiet.
        let idx = k.min(n - 1) as usize;
        let seq = base_seq + 1 + k as i32;
        let v = input_values(command::STREAM, seq, release_seq, &samples[idx], la, g);
        let b = link.session.inputs(recipe_id, &v)?;
        link.send(b).await?;
        report.setpoints += 1;
        if k >= last_k {
            break;
        }
        let s = link.next_sample().await?;
        if let Some(why) = blocker(&s) {
            stop(&mut link, recipe_id, s.ack, &samples[idx], la, g).await;
            return Err(StreamError::RobotStopped {
                reason: why,
                after_cycles: report.setpoints,
            });
        }
        if s.program_state == state::WATCHDOG || s.program_state == state::STOPPED {
            return Err(StreamError::RobotStopped {
                reason: format!(
                    "ballista_stream.script stopped (state {}): setpoints arrived too late or servoj refused them",
                    s.program_state
                ),
                after_cycles: report.setpoints,
            });
        }
        if s.ack > base_seq {
            if s.ack == last_ack {
                report.late_cycles += 1;
            }
            let applied = ((s.ack - base_seq - 1) as usize).min(samples.len() - 1);
            let err = s
                .actual_q
                .iter()
                .zip(samples[applied])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            report.max_following_error_rad = report.max_following_error_rad.max(err);
        }
        last_ack = s.ack;
        report.acknowledged = i64::from(s.ack - base_seq);
        if let Some(r) = &mut report.release {
            if r.observed_switch_s.is_none() && s.digital_out & gripper_bit != 0 {
                // The package reports the cycle that switched the output.
                let t = s.timestamp_s - t0_s;
                r.observed_switch_s = Some(t);
                r.timing_error_s = Some(t - r.planned_cycle as f64 * dt_s);
            }
        }
        let next = ((s.timestamp_s - t0_s) / dt_s).round() + 1.0;
        k = (next.max(0.0) as u64).max(k + 1).min(last_k);
    }
    let v = input_values(
        command::IDLE,
        last_ack,
        -1,
        &samples[samples.len() - 1],
        la,
        g,
    );
    let b = link.session.inputs(recipe_id, &v)?;
    link.send(b).await?;
    let b = link.session.pause()?;
    link.send(b).await?;
    Ok(report)
}

/// `ballista stream TRAJ.json --rtde HOST[:PORT]`: reads the file, streams
/// it and returns the report.
pub fn stream_rtde(
    traj_path: &Path,
    addr: &str,
    options: &StreamOptions,
) -> anyhow::Result<Report> {
    stream_rtde_trajectory(&Trajectory::from_file(traj_path)?, addr, options)
}

/// Streams a trajectory already read to the robot at `addr` (`HOST[:PORT]`)
/// on a runtime of its own and returns the report.
pub fn stream_rtde_trajectory(
    trajectory: &Trajectory,
    addr: &str,
    options: &StreamOptions,
) -> anyhow::Result<Report> {
    let addr = parse_address(addr)?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    Ok(rt.block_on(stream_trajectory(&addr, trajectory, options))?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn setpoints_beyond_the_limits_are_refused_before_connecting() {
        let traj = |q1: f64, t1: f64| {
            Trajectory::from_json(&format!(
                r#"{{"duration_s": {t1}, "knots": [{{"t_s": 0, "q": [0,0,0,0,0,0]}}, {{"t_s": {t1}, "q": [{q1},0,0,0,0,0]}}]}}"#
            ))
            .unwrap()
        };
        let limit = [std::f64::consts::PI; 6];
        // 1 rad in 1 s is fine; 3 rad in 0.5 s is 6 rad/s; 7 rad is past 2π.
        assert!(check_limits(&traj(1.0, 1.0), &limit).is_ok());
        match check_limits(&traj(3.0, 0.5), &limit) {
            Err(StreamError::Limit {
                joint: 0,
                quantity: "speed",
                value,
                ..
            }) => {
                assert!((value - 6.0).abs() < 1e-6, "{value}")
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            check_limits(&traj(7.0, 10.0), &limit),
            Err(StreamError::Limit {
                quantity: "position",
                ..
            })
        ));
        // The stream refuses before it tries to connect (port 1 is closed).
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let e = rt
            .block_on(stream_trajectory(
                "127.0.0.1:1",
                &traj(3.0, 0.5),
                &StreamOptions::default(),
            ))
            .unwrap_err();
        assert!(matches!(e, StreamError::Limit { .. }), "{e}");
    }

    #[test]
    fn addresses_default_to_port_30004() {
        assert_eq!(parse_address("192.168.1.5").unwrap(), "192.168.1.5:30004");
        assert_eq!(
            parse_address("ur5e.local:30005").unwrap(),
            "ur5e.local:30005"
        );
        assert_eq!(parse_address("::1").unwrap(), "[::1]:30004");
        assert!(parse_address("host:notaport").is_err());
        assert!(parse_address("").is_err());
    }
}
