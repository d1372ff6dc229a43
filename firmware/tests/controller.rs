//! The controller shell over an in-memory byte link, driven from the host
//! side by `ballista_shared::session::HostSession`: handshake, streaming with
//! credit, a throw with its release, refusals with detail, the watchdog.

#![allow(clippy::needless_range_loop)] // per-joint comparisons read clearest by index

mod common;

use ballista_firmware::{
    Controller, ControllerConfig, Executor, ExecutorAccess, Link, Measured, Setpoint,
};
use ballista_shared::error::ErrorCode;
use ballista_shared::link::LinkConfig;
use ballista_shared::message::{ControllerMessage, Event, HostMessage, Phase};
use ballista_shared::session::{HostEvent, HostSession};
use ballista_shared::units::{Interpolation, Knot, ReleaseMode};
use ballista_shared::MAX_FRAME_LEN;
use common::*;

struct Bench {
    ctrl: Controller,
    host: HostSession,
    plant: Plant,
    now_us: u64,
    received: Vec<ControllerMessage>,
    setpoints: Vec<Setpoint>,
}

impl Bench {
    fn new() -> Self {
        Self {
            ctrl: Controller::new(ControllerConfig::ur5e_default()),
            host: HostSession::new(0xBA11, 50_000, LinkConfig::default()),
            plant: Plant::at(&HOME),
            now_us: 0,
            received: Vec::new(),
            setpoints: Vec::new(),
        }
    }

    /// One servo period: bytes both ways, then the tick.
    fn tick(&mut self, host_alive: bool) {
        let mut buf = [0u8; MAX_FRAME_LEN];
        if host_alive {
            while let Some(n) = self.host.poll_transmit(self.now_us, &mut buf) {
                self.ctrl.receive(&buf[..n], self.now_us);
            }
        }
        let measured: Measured = self.plant.measured();
        let sp = self.ctrl.tick(self.now_us, &measured);
        self.plant.follow(&sp);
        self.setpoints.push(sp);
        while let Some(n) = self.ctrl.poll_transmit(self.now_us, &mut buf) {
            let mut rest = &buf[..n];
            while !rest.is_empty() {
                let (used, event) = self.host.receive(rest, self.now_us);
                rest = &rest[used..];
                match event {
                    Some(HostEvent::Message(m)) | Some(HostEvent::Foreign(m)) => {
                        self.received.push(m)
                    }
                    _ => {}
                }
            }
        }
        self.now_us += PERIOD_US;
    }

    fn connect(&mut self) {
        self.host.connect().unwrap();
        for _ in 0..20 {
            self.tick(true);
        }
        assert!(self.host.capabilities().is_some(), "handshake completes");
    }

    fn events(&self) -> Vec<&Event> {
        self.received
            .iter()
            .filter_map(|m| match m {
                ControllerMessage::Event(e) => Some(e),
                _ => None,
            })
            .collect()
    }

    /// Streams `knots` within the advertised credit, ticking as it goes.
    fn stream(&mut self, id: u32, knots: &[Knot]) {
        let mut sent = 0;
        while sent < knots.len() {
            let window = usize::from(self.host.link().knot_window());
            let n = window.min(4).min(knots.len() - sent);
            if n > 0 && self.host.link().unacked_len() < 16 {
                let msg = HostMessage::TrajectoryKnots {
                    trajectory_id: id,
                    first_index: sent as u32,
                    knots: heapless::Vec::from_slice(&knots[sent..sent + n]).unwrap(),
                };
                self.host.send(msg, n as u16).unwrap();
                sent += n;
            } else {
                self.tick(true);
            }
        }
        let end = HostMessage::TrajectoryEnd {
            trajectory_id: id,
            knot_count: sent as u32,
        };
        self.host.send(end, 0).unwrap();
    }
}

/// The streamed throw of these tests: `TrajectoryBegin` and `ReleaseArm`
/// for trajectory `id`, and its 301 knots (more than the buffer holds, so
/// credit must pace the host). The release is timed for 0.9 s, 12 ms lead.
fn throw(id: u32) -> ([HostMessage; 2], Vec<Knot>) {
    let f = rest_to_rest(HOME64, [1.0, -0.5, 0.8, 0.4, -0.3, 0.6], 1.5);
    let knots = sampled(&f, 1_500_000, 5_000, Interpolation::Quintic);
    let q_r: Vec<f32> = f(0.9).iter().map(|x| x[0] as f32).collect();
    let release = release(900_000, &q_r, 0.05, 12_000, ReleaseMode::Timed);
    let messages = [
        HostMessage::TrajectoryBegin(header(id, Interpolation::Quintic)),
        HostMessage::ReleaseArm {
            trajectory_id: id,
            release,
        },
    ];
    (messages, knots)
}

/// The throw `id` started, fired its release at exactly its instant and
/// completed, without an underrun.
fn assert_thrown(events: &[&Event], id: u32) {
    let t0 = events
        .iter()
        .find_map(|e| match e {
            Event::TrajectoryStarted {
                trajectory_id,
                controller_time_us,
            } if *trajectory_id == id => Some(*controller_time_us),
            _ => None,
        })
        .expect("started");
    let fired = events.iter().find_map(|e| match e {
        Event::ReleaseFired {
            trajectory_id,
            controller_time_us,
            ..
        } if *trajectory_id == id => Some(*controller_time_us),
        _ => None,
    });
    assert_eq!(fired, Some(t0 + 900_000 - 12_000));
    assert!(events
        .iter()
        .any(|e| matches!(e, Event::TrajectoryDone { trajectory_id, .. } if *trajectory_id == id)));
    assert!(!events.iter().any(|e| matches!(e, Event::Underrun { .. })));
}

#[test]
fn handshake_then_a_streamed_throw_reports_release_and_done() {
    let mut b = Bench::new();
    b.connect();
    let caps = b.host.capabilities().unwrap().clone();
    assert_eq!(
        (caps.dof, caps.knot_capacity, caps.servo_period_us),
        (6, 256, 1000)
    );
    // The host's pre-stream check needs the controller's "at rest".
    assert_eq!(
        caps.stopped_velocity_rad_s,
        ControllerConfig::ur5e_default().stopped_velocity_rad_s
    );
    let (messages, knots) = throw(21);
    for m in messages {
        b.host.send(m, 0).unwrap();
    }
    b.stream(21, &knots);
    for _ in 0..2500 {
        b.tick(true);
    }
    assert_thrown(&b.events(), 21);
    assert!(b
        .received
        .iter()
        .any(|m| matches!(m, ControllerMessage::Telemetry(_))));
    assert_eq!(b.ctrl.executor().phase(), Phase::Idle);
}

#[test]
fn a_refused_trajectory_comes_back_as_rejected_with_its_detail() {
    let mut b = Bench::new();
    b.connect();
    let mut knots = sampled(
        rest_to_rest(HOME64, [0.2; 6], 1.0),
        1_000_000,
        50_000,
        Interpolation::Quintic,
    );
    knots[6].qd_rad_s[4] = 9.0;
    b.host
        .send(
            HostMessage::TrajectoryBegin(header(22, Interpolation::Quintic)),
            0,
        )
        .unwrap();
    b.stream(22, &knots);
    for _ in 0..50 {
        b.tick(true);
    }
    let rejects: Vec<_> = b
        .received
        .iter()
        .filter_map(|m| match m {
            ControllerMessage::Rejected { reject, .. } => Some(*reject),
            _ => None,
        })
        .collect();
    assert_eq!(rejects[0].code, ErrorCode::VelocityLimit);
    assert_eq!(
        (rejects[0].knot, rejects[0].joint, rejects[0].value),
        (Some(6), Some(4), 9.0)
    );
    assert_eq!(b.ctrl.executor().phase(), Phase::Idle);
    assert!(b.setpoints.iter().all(|sp| sp.q_rad.as_slice() == HOME));
}

#[test]
fn host_silence_trips_the_watchdog_and_stops_within_limits() {
    let mut b = Bench::new();
    b.connect();
    let knots = sampled(
        rest_to_rest(HOME64, [2.0, -1.5, 1.8, 1.0, -1.2, 2.0], 2.0),
        2_000_000,
        20_000,
        Interpolation::Quintic,
    );
    b.host
        .send(
            HostMessage::TrajectoryBegin(header(23, Interpolation::Quintic)),
            0,
        )
        .unwrap();
    b.stream(23, &knots);
    for _ in 0..800 {
        b.tick(true);
    }
    assert_eq!(b.ctrl.executor().phase(), Phase::Running);
    let silent_from = b.setpoints.len();
    // The host stops sending anything (no heartbeats either).
    for _ in 0..1500 {
        b.tick(false);
    }
    assert!(!b.ctrl.session().is_open(), "the session closes");
    assert_eq!(b.ctrl.executor().phase(), Phase::Idle);
    assert_eq!(b.ctrl.executor().stats().off_path_stops, 1);
    let config = ControllerConfig::ur5e_default();
    let trace = &b.setpoints[silent_from..];
    let moving_until = trace
        .iter()
        .rposition(|sp| sp.qd_rad_s.iter().any(|&v| v != 0.0))
        .unwrap();
    // Default watchdog 200 ms, then a stop of about 0.4 s.
    assert!((200..800).contains(&moving_until), "{moving_until}");
    for pair in trace.windows(2) {
        for j in 0..6 {
            let l = &config.limits[j];
            assert!(pair[1].qdd_rad_s2[j].abs() <= l.acceleration_max_rad_s2 * 1.001);
            let jerk = (pair[1].qdd_rad_s2[j] - pair[0].qdd_rad_s2[j]) / 1e-3;
            assert!(jerk.abs() <= l.jerk_max_rad_s3 * 1.01);
        }
    }
}

#[test]
fn configure_changes_the_watchdog_and_the_telemetry_rate() {
    let mut b = Bench::new();
    b.connect();
    let config = ballista_shared::message::Config {
        telemetry_period_us: 0,
        watchdog_ms: 1000,
        underrun_margin_knots: 0,
    };
    b.host.send(HostMessage::Configure(config), 0).unwrap();
    for _ in 0..10 {
        b.tick(true);
    }
    assert_eq!(b.ctrl.executor().config().watchdog_ms, 1000);
    b.received.clear();
    // 500 ms of silence: still open under the longer watchdog.
    for _ in 0..500 {
        b.tick(false);
    }
    assert!(b.ctrl.session().is_open());
    assert!(
        !b.received
            .iter()
            .any(|m| matches!(m, ControllerMessage::Telemetry(_))),
        "telemetry off"
    );
}

/// The executor as a board's main loop reaches it when the tick runs from
/// the timer interrupt: every short hold of the executor takes `HOLD_US`
/// of time, and the ticks that came due run before it, so they fall
/// between a knot message's look-up, check and commit.
struct Preempted {
    exec: Executor,
    plant: Plant,
    now_us: u64,
    next_tick_us: u64,
    in_receive: bool,
    ticks_in_receive: u32,
}

/// Time one hold of the executor takes in [`Preempted`], µs.
const HOLD_US: u64 = 350;

impl Preempted {
    fn run_due_ticks(&mut self) {
        while self.next_tick_us <= self.now_us {
            let sp = self.exec.tick(self.next_tick_us, &self.plant.measured());
            self.plant.follow(&sp);
            self.next_tick_us += PERIOD_US;
            self.ticks_in_receive += u32::from(self.in_receive);
        }
    }
}

impl ExecutorAccess for Preempted {
    fn with<R>(&mut self, f: impl FnOnce(&mut Executor) -> R) -> R {
        self.now_us += HOLD_US;
        self.run_due_ticks();
        f(&mut self.exec)
    }
}

#[test]
fn a_throw_streamed_while_ticks_preempt_ingestion_fires_and_completes_as_planned() {
    let mut p = Preempted {
        exec: Executor::new(ControllerConfig::ur5e_default()),
        plant: Plant::at(&HOME),
        now_us: 0,
        next_tick_us: 0,
        in_receive: false,
        ticks_in_receive: 0,
    };
    let mut link = Link::new(&ControllerConfig::ur5e_default());
    let mut host = HostSession::new(0xBA12, 50_000, LinkConfig::default());
    let mut received = Vec::new();
    let mut buf = [0u8; MAX_FRAME_LEN];
    // One pass of a board's main loop: bytes in (ticks preempt them), the
    // link's poll, bytes out; then idle to the next tick.
    let mut pass = |p: &mut Preempted, host: &mut HostSession, link: &mut Link| {
        while let Some(n) = host.poll_transmit(p.now_us, &mut buf) {
            p.in_receive = true;
            let now_us = p.now_us;
            link.receive(p, &buf[..n], now_us);
            p.in_receive = false;
        }
        let now_us = p.now_us;
        link.poll(p, now_us);
        while let Some(n) = link.poll_transmit(p, now_us, &mut buf) {
            let mut rest = &buf[..n];
            while !rest.is_empty() {
                let (used, event) = host.receive(rest, now_us);
                rest = &rest[used..];
                if let Some(HostEvent::Message(m)) = event {
                    received.push(m);
                }
            }
        }
        p.now_us = p.now_us.max(p.next_tick_us);
        p.run_due_ticks();
    };
    host.connect().unwrap();
    for _ in 0..20 {
        pass(&mut p, &mut host, &mut link);
    }
    assert!(host.capabilities().is_some(), "handshake completes");
    let (messages, knots) = throw(31);
    for m in messages {
        host.send(m, 0).unwrap();
    }
    let mut sent = 0;
    while sent < knots.len() {
        let n = usize::from(host.link().knot_window())
            .min(4)
            .min(knots.len() - sent);
        if n > 0 && host.link().unacked_len() < 16 {
            let msg = HostMessage::TrajectoryKnots {
                trajectory_id: 31,
                first_index: sent as u32,
                knots: heapless::Vec::from_slice(&knots[sent..sent + n]).unwrap(),
            };
            host.send(msg, n as u16).unwrap();
            sent += n;
        } else {
            pass(&mut p, &mut host, &mut link);
        }
    }
    host.send(
        HostMessage::TrajectoryEnd {
            trajectory_id: 31,
            knot_count: sent as u32,
        },
        0,
    )
    .unwrap();
    for _ in 0..2500 {
        pass(&mut p, &mut host, &mut link);
    }
    // Ticks ran inside receive calls, between the steps of knot intake.
    assert!(p.ticks_in_receive > 50, "{}", p.ticks_in_receive);
    assert!(
        !received
            .iter()
            .any(|m| matches!(m, ControllerMessage::Rejected { .. })),
        "nothing refused"
    );
    let events: Vec<&Event> = received
        .iter()
        .filter_map(|m| match m {
            ControllerMessage::Event(e) => Some(e),
            _ => None,
        })
        .collect();
    assert_thrown(&events, 31);
    assert_eq!(p.exec.phase(), Phase::Idle);
    assert_eq!(p.exec.stats().trajectories_done, 1);
}
