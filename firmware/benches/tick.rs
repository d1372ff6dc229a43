//! Cost of one 6-DoF servo tick in steady state (a quintic trajectory
//! running, knots every 20 ms, release armed, telemetry every 8 ticks).
//!
//! - `cargo bench -p ballista-firmware --bench tick`: wall time per tick
//!   (median of batches), for a quick look.
//! - Instructions per tick, the figure BENCHMARKS.md quotes: run the bench
//!   binary with `--once` under callgrind, collecting only inside the two
//!   measured functions:
//!   `valgrind --tool=callgrind --toggle-collect='*measured_executor_ticks*'
//!   target/release/deps/tick-* --once` (and likewise
//!   `*measured_controller_ticks*`); Ir divided by [`TICKS`]. Knot ingestion
//!   (validation, segment check, buffering): `*measured_knot_ingestion*`,
//!   Ir divided by the 256 knots. The segment check's worst case:
//!   `*measured_worst_segment_checks*`, Ir divided by the 64 pairs. The
//!   tick that plans a stop (the costliest tick measured):
//!   `*measured_stop_planning_ticks*` (a slow sweep) and
//!   `*measured_fast_stop_planning_ticks*` (each joint near its limits),
//!   Ir divided by the 16 stops of each.

use std::hint::black_box;
use std::time::Instant;

use ballista_firmware::{Controller, ControllerConfig, Executor, KnotValidator, Measured};
use ballista_shared::link::LinkConfig;
use ballista_shared::message::{HostMessage, StartTime, TrajectoryHeader};
use ballista_shared::session::HostSession;
use ballista_shared::units::{
    joint_vector, Interpolation, Knot, ReleaseEvent, ReleaseMode, Tolerances,
};
use ballista_shared::MAX_FRAME_LEN;

#[path = "support/cosine.rs"]
mod cosine;
#[path = "support/worst_segment.rs"]
mod worst_segment;

/// Ticks per measured pass.
const TICKS: u64 = 4000;
const HOME: [f32; 6] = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];

/// 255 segments of 20 ms: a slow sinusoidal sweep on all six joints, from
/// rest at HOME to rest 0.5 rad further at 5.1 s (within every limit, also
/// between the knots).
fn knots() -> Vec<Knot> {
    (0..256u32)
        .map(|k| {
            let t = k as f32 * 0.02;
            let w = std::f32::consts::PI / 10.2;
            let last = k == 255;
            let q: Vec<f32> = HOME
                .iter()
                .map(|h| h + 0.5 * (w * t).sin() * (w * t).sin())
                .collect();
            let v = if last {
                0.0
            } else {
                0.5 * w * (2.0 * w * t).sin()
            };
            let a = 0.5 * 2.0 * w * w * (2.0 * w * t).cos();
            Knot {
                t_us: k * 20_000,
                q_rad: joint_vector(&q),
                qd_rad_s: joint_vector(&[v; 6]),
                qdd_rad_s2: joint_vector(&[a; 6]),
            }
        })
        .collect()
}

/// 255 segments of 10 ms, rest to rest from HOME in 2.55 s: each joint its
/// own cosine, out and back once or twice, up to 0.95 of its speed limit
/// (π rad/s) and 0.96 of its acceleration limit (8 to 15 rad/s²).
fn fast_knots() -> Vec<Knot> {
    // (amplitude rad, half periods in the 2.55 s)
    const JOINTS: [(f32, f32); 6] = [
        (0.62, 4.0),
        (2.3, 2.0),
        (0.75, 4.0),
        (1.1, 4.0),
        (2.3, 2.0),
        (1.0, 4.0),
    ];
    cosine::cosine_knots(&HOME, &JOINTS, 2.55, 10_000)
}

fn header(tolerances: Tolerances) -> TrajectoryHeader {
    TrajectoryHeader {
        trajectory_id: 1,
        dof: 6,
        interpolation: Interpolation::Quintic,
        start: StartTime::Immediately,
        tolerances,
        replace_at_us: None,
    }
}

fn messages() -> Vec<HostMessage> {
    messages_of(knots(), true)
}

/// A trajectory's messages: begin, the release (with `release`), its knots
/// in frames of 4, end.
fn messages_of(knots: Vec<Knot>, release: bool) -> Vec<HostMessage> {
    let tolerances = Tolerances {
        path_tolerance_rad: joint_vector(&[0.1; 6]),
        goal_tolerance_rad: joint_vector(&[0.01; 6]),
        goal_time_tolerance_us: 100_000,
    };
    let mut out = vec![HostMessage::TrajectoryBegin(header(tolerances))];
    out.extend(release.then(|| HostMessage::ReleaseArm {
        trajectory_id: 1,
        release: ReleaseEvent {
            // After the measured window: armed, checked every tick, not fired.
            t_us: 5_000_000,
            q_rad: knots[250].q_rad.clone(),
            tolerance_rad: joint_vector(&[0.05; 6]),
            lead_us: 10_000,
            mode: ReleaseMode::Timed,
        },
    }));
    for (i, chunk) in knots.chunks(4).enumerate() {
        out.push(HostMessage::TrajectoryKnots {
            trajectory_id: 1,
            first_index: (i * 4) as u32,
            knots: heapless::Vec::from_slice(chunk).unwrap(),
        });
    }
    out.push(HostMessage::TrajectoryEnd {
        trajectory_id: 1,
        knot_count: knots.len() as u32,
    });
    out
}

/// An executor 100 ticks into the trajectory.
fn running_executor() -> (Executor, Measured, u64) {
    running_executor_at(100)
}

/// An executor `ticks` ticks into the trajectory.
fn running_executor_at(ticks: u32) -> (Executor, Measured, u64) {
    running_executor_on(messages(), ticks)
}

/// An executor `ticks` ticks into the trajectory of `messages`.
fn running_executor_on(messages: Vec<HostMessage>, ticks: u32) -> (Executor, Measured, u64) {
    let mut exec = Executor::new(ControllerConfig::ur5e_default());
    let mut m = Measured {
        q_rad: joint_vector(&HOME),
        qd_rad_s: joint_vector(&[0.0; 6]),
    };
    exec.tick(0, &m);
    for msg in messages {
        exec.handle(0, msg, 0).unwrap();
    }
    let mut now = 0;
    for _ in 0..ticks {
        now += 1000;
        let sp = exec.tick(now, &m);
        m.q_rad = sp.q_rad;
        m.qd_rad_s = sp.qd_rad_s;
    }
    (exec, m, now)
}

/// Executors stopped by [`measured_stop_planning_ticks`]: at 100, 300, …
/// ticks into the sweep, each in its own state of speed and acceleration
/// (at most 0.154 rad/s, all six joints alike, no brake pre-profile: a
/// sample of ordinary stops, not a search for the costliest).
const STOPS: u32 = 16;

/// One tick of each executor with a measurement 0.5 rad off its command
/// (past the 0.1 rad path tolerance): a following-error fault, whose stop
/// the tick plans: the costliest tick measured; Ir divided by [`STOPS`].
#[inline(never)]
fn measured_stop_planning_ticks(stopped: &mut [(Executor, Measured, u64)]) {
    fault_each(stopped);
}

/// The same on [`fast_knots`], 100, 250, …, 2,350 ticks in: every joint in
/// its own state, up to 2.8 rad/s and near its acceleration limit.
#[inline(never)]
fn measured_fast_stop_planning_ticks(stopped: &mut [(Executor, Measured, u64)]) {
    // Not the same body as the other: the linker would fold the two.
    black_box("fast");
    fault_each(stopped);
}

fn fault_each(stopped: &mut [(Executor, Measured, u64)]) {
    for (exec, m, now) in stopped.iter_mut() {
        *now += 1000;
        m.q_rad[0] += 0.5;
        black_box(exec.tick(*now, black_box(m)));
    }
}

/// `TICKS` executor ticks; the measurement is the previous command (a move).
#[inline(never)]
fn measured_executor_ticks(exec: &mut Executor, m: &mut Measured, now: &mut u64) {
    for _ in 0..TICKS {
        *now += 1000;
        let sp = exec.tick(*now, m);
        m.q_rad = sp.q_rad;
        m.qd_rad_s = sp.qd_rad_s;
    }
}

/// A controller with an open session, 100 ticks into the trajectory.
fn running_controller() -> (Controller, HostSession, Measured, u64) {
    let mut ctrl = Controller::new(ControllerConfig::ur5e_default());
    let mut host = HostSession::new(1, 50_000, LinkConfig::default());
    let mut m = Measured {
        q_rad: joint_vector(&HOME),
        qd_rad_s: joint_vector(&[0.0; 6]),
    };
    let mut buf = [0u8; MAX_FRAME_LEN];
    host.connect().unwrap();
    let mut now = 0;
    let mut pending = messages().into_iter();
    for _ in 0..400 {
        now += 1000;
        if host.capabilities().is_some() && host.link().unacked_len() < 16 {
            if let Some(msg) = pending.next() {
                let knots = match &msg {
                    HostMessage::TrajectoryKnots { knots, .. } => knots.len() as u16,
                    _ => 0,
                };
                host.send(msg, knots).unwrap();
            }
        }
        while let Some(n) = host.poll_transmit(now, &mut buf) {
            ctrl.receive(&buf[..n], now);
        }
        let sp = ctrl.tick(now, &m);
        m.q_rad = sp.q_rad;
        m.qd_rad_s = sp.qd_rad_s;
        while let Some(n) = ctrl.poll_transmit(now, &mut buf) {
            let _ = host.receive(&buf[..n], now);
        }
    }
    assert!(
        pending.next().is_none(),
        "trajectory delivered before measuring"
    );
    (ctrl, host, m, now)
}

/// One controller tick (executor, watchdog, events and telemetry handed to
/// the session); framing and transmission happen outside, per tick.
#[inline(never)]
fn measured_controller_tick(ctrl: &mut Controller, m: &mut Measured, now: u64) {
    let sp = ctrl.tick(now, m);
    m.q_rad = sp.q_rad;
    m.qd_rad_s = sp.qd_rad_s;
}

fn controller_ticks(
    ctrl: &mut Controller,
    host: &mut HostSession,
    m: &mut Measured,
    now: &mut u64,
) {
    let mut buf = [0u8; MAX_FRAME_LEN];
    for _ in 0..TICKS {
        *now += 1000;
        while let Some(n) = host.poll_transmit(*now, &mut buf) {
            ctrl.receive(&buf[..n], *now);
        }
        measured_controller_tick(ctrl, m, *now);
        while let Some(n) = ctrl.poll_transmit(*now, &mut buf) {
            let _ = host.receive(&buf[..n], *now);
        }
    }
}

/// Validates and buffers the 256 knots of [`knots`] (64 frames of 4) into
/// a fresh executor: the cost of ingestion per knot, segment check included.
#[inline(never)]
fn measured_knot_ingestion(exec: &mut Executor, messages: Vec<HostMessage>) {
    for msg in messages {
        black_box(exec.handle(0, black_box(msg), 0)).unwrap();
    }
}

/// Pairs checked by [`measured_worst_segment_checks`].
const WORST_PAIRS: usize = 64;

/// Checks [`WORST_PAIRS`] times the two knots of
/// [`worst_segment::worst_segment`] with a
/// fresh `KnotValidator`: an upper bound of the segment check's worst case
/// per knot (Ir divided by the pairs).
#[inline(never)]
fn measured_worst_segment_checks(limits: &[ballista_shared::units::JointLimit], pair: &[Knot; 2]) {
    for _ in 0..WORST_PAIRS {
        let mut v = KnotValidator::new(6, limits, Interpolation::Quintic, 1000);
        black_box(v.check(black_box(&pair[0]))).unwrap();
        black_box(v.check(black_box(&pair[1]))).unwrap();
    }
}

fn main() {
    let once = std::env::args().any(|a| a == "--once");
    let (mut exec, mut m, mut now) = running_executor();
    if once {
        let mut fresh = Executor::new(ControllerConfig::ur5e_default());
        fresh.tick(
            0,
            &Measured {
                q_rad: joint_vector(&HOME),
                qd_rad_s: joint_vector(&[0.0; 6]),
            },
        );
        measured_knot_ingestion(&mut fresh, messages());
        assert_eq!(fresh.stats().faults, 0);
        let config = ControllerConfig::ur5e_default();
        measured_worst_segment_checks(&config.limits, &worst_segment::worst_segment(&HOME));
        measured_executor_ticks(&mut exec, &mut m, &mut now);
        assert_eq!(exec.stats().faults, 0);
        let mut stopped: Vec<_> = (0..STOPS)
            .map(|i| running_executor_at(100 + 200 * i))
            .collect();
        measured_stop_planning_ticks(&mut stopped);
        let mut fast: Vec<_> = (0..STOPS)
            .map(|i| running_executor_on(messages_of(fast_knots(), false), 100 + 150 * i))
            .collect();
        measured_fast_stop_planning_ticks(&mut fast);
        for (exec, _, _) in stopped.iter().chain(&fast) {
            assert_eq!((exec.stats().faults, exec.stats().off_path_stops), (1, 1));
            assert_eq!(exec.phase(), ballista_shared::message::Phase::Stopping);
        }
        let (mut ctrl, mut host, mut m, mut now) = running_controller();
        controller_ticks(&mut ctrl, &mut host, &mut m, &mut now);
        assert_eq!(
            ctrl.executor().phase(),
            ballista_shared::message::Phase::Running
        );
        black_box(&ctrl);
        return;
    }
    let mut samples = Vec::new();
    for _ in 0..15 {
        let (mut exec, mut m, mut now) = running_executor();
        let start = Instant::now();
        measured_executor_ticks(&mut exec, &mut m, &mut now);
        samples.push(start.elapsed().as_nanos() as f64 / TICKS as f64);
        black_box(&exec);
    }
    samples.sort_by(|a, b| a.total_cmp(b));
    println!(
        "executor tick (6 DoF, quintic, steady state): median {:.0} ns over {} batches of {TICKS}",
        samples[samples.len() / 2],
        samples.len()
    );
}
