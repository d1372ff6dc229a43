//! Sessions: handshake, ownership against a second host, watchdog, close,
//! and credit-bounded sending — over perfect in-memory pipes.

use ballista_shared::link::{LinkConfig, SendError};
use ballista_shared::message::*;
use ballista_shared::session::*;
use ballista_shared::units::*;
use ballista_shared::{ErrorCode, MAX_FRAME_LEN};

fn caps() -> Capabilities {
    Capabilities {
        protocol_version: PROTOCOL_VERSION,
        dof: 6,
        servo_period_us: 1000,
        knot_capacity: 256,
        limits: JointLimits::new(),
        max_frame_len: MAX_FRAME_LEN as u16,
        stopped_velocity_rad_s: 0.01,
    }
}

fn host_to_ctrl(h: &mut HostSession, c: &mut ControllerSession, now: u64) -> Vec<SessionEvent> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let mut events = Vec::new();
    while let Some(n) = h.poll_transmit(now, &mut buf) {
        let mut rest = &buf[..n];
        while !rest.is_empty() {
            let (used, ev) = c.receive(rest, now);
            rest = &rest[used..];
            events.extend(ev);
        }
    }
    events
}

fn ctrl_to_host(c: &mut ControllerSession, h: &mut HostSession, now: u64) -> Vec<HostEvent> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let mut events = Vec::new();
    while let Some(n) = c.poll_transmit(now, &mut buf) {
        let mut rest = &buf[..n];
        while !rest.is_empty() {
            let (used, ev) = h.receive(rest, now);
            rest = &rest[used..];
            events.extend(ev);
        }
    }
    events
}

fn connected(nonce: u32) -> (HostSession, ControllerSession) {
    let mut h = HostSession::new(nonce, 50_000, LinkConfig::default());
    let mut c = ControllerSession::new(caps(), 200, LinkConfig::default());
    h.connect().unwrap();
    let ev = host_to_ctrl(&mut h, &mut c, 0);
    assert!(matches!(ev[..], [SessionEvent::Opened { .. }]), "{ev:?}");
    let ev = ctrl_to_host(&mut c, &mut h, 10);
    assert_eq!(ev, vec![HostEvent::Connected(caps())]);
    (h, c)
}

#[test]
fn handshake_opens_a_session_with_the_controllers_capabilities() {
    let (h, c) = connected(42);
    assert!(c.is_open());
    assert_ne!(c.session_id(), 0);
    assert_eq!(h.capabilities(), Some(&caps()));
    assert_eq!(h.link().session_id(), c.session_id());
}

#[test]
fn messages_of_the_session_reach_the_controller_in_order() {
    let (mut h, mut c) = connected(1);
    h.send(HostMessage::SpeedScale { scale: 0.5 }, 0).unwrap();
    h.send(HostMessage::Stop, 0).unwrap();
    let ev = host_to_ctrl(&mut h, &mut c, 100);
    let msgs: Vec<_> = ev
        .into_iter()
        .map(|e| match e {
            SessionEvent::Message { message, .. } => message,
            other => panic!("unexpected {other:?}"),
        })
        .collect();
    assert_eq!(
        msgs,
        vec![HostMessage::SpeedScale { scale: 0.5 }, HostMessage::Stop]
    );
}

#[test]
fn a_second_host_cannot_take_over_an_open_session() {
    let (_h, mut c) = connected(1);
    let mut intruder = HostSession::new(2, 50_000, LinkConfig::default());
    intruder.connect().unwrap();
    let ev = host_to_ctrl(&mut intruder, &mut c, 1000);
    assert!(ev.is_empty(), "the intruder's Hello reaches nobody: {ev:?}");
    let ev = ctrl_to_host(&mut c, &mut intruder, 1000);
    assert!(
        ev.iter().any(|e| matches!(
            e,
            HostEvent::Message(ControllerMessage::Rejected { reject, .. })
                if reject.code == ErrorCode::SessionBusy
        )),
        "{ev:?}"
    );
    assert!(intruder.capabilities().is_none());
}

#[test]
fn a_frame_of_a_stale_session_is_refused_with_wrong_session() {
    let (mut h, mut c) = connected(1);
    // The controller restarts its session numbering: a new session opens
    // after the old one closed, and the old host keeps talking.
    h.send(HostMessage::Close, 0).unwrap();
    let ev = host_to_ctrl(&mut h, &mut c, 100);
    assert_eq!(ev, vec![SessionEvent::Closed]);
    let mut h2 = HostSession::new(7, 50_000, LinkConfig::default());
    h2.connect().unwrap();
    let ev = host_to_ctrl(&mut h2, &mut c, 200);
    assert!(matches!(ev[..], [SessionEvent::Opened { .. }]));
    ctrl_to_host(&mut c, &mut h2, 200);
    h.send(HostMessage::Stop, 0).unwrap();
    assert!(host_to_ctrl(&mut h, &mut c, 300).is_empty());
    let ev = ctrl_to_host(&mut c, &mut h, 300);
    assert!(
        ev.iter().any(|e| matches!(e, HostEvent::Message(ControllerMessage::Rejected { reject, .. }) | HostEvent::Foreign(ControllerMessage::Rejected { reject, .. }) if reject.code == ErrorCode::WrongSession)),
        "{ev:?}"
    );
}

#[test]
fn a_command_sent_as_a_datagram_is_refused_as_unsequenced() {
    let (mut h, mut c) = connected(1);
    let id = c.session_id();
    let frame = |message: HostMessage| {
        let mut out = [0u8; MAX_FRAME_LEN];
        let n = ballista_shared::frame::encode_frame(
            &ballista_shared::Envelope {
                session_id: id,
                seq: 0,
                ack: 1,
                credit: 0,
                body: ballista_shared::Body::Datagram(message),
            },
            &mut out,
        )
        .unwrap();
        out[..n].to_vec()
    };
    // A Stop (or any command) as a datagram never reaches the executor ...
    let (_, ev) = c.receive(&frame(HostMessage::Stop), 1_000);
    assert_eq!(ev, None);
    let ev = ctrl_to_host(&mut c, &mut h, 1_000);
    assert!(
        ev.iter().any(|e| matches!(e, HostEvent::Message(ControllerMessage::Rejected { reject, .. }) if reject.code == ErrorCode::Unsequenced)),
        "{ev:?}"
    );
    // ... while a heartbeat and a clock request may come that way.
    let (_, ev) = c.receive(&frame(HostMessage::Heartbeat), 2_000);
    assert_eq!(ev, None);
    let (_, ev) = c.receive(&frame(HostMessage::ClockRequest { host_send_us: 5 }), 2_000);
    assert_eq!(ev, None);
    let ev = ctrl_to_host(&mut c, &mut h, 2_000);
    assert!(
        !ev.iter()
            .any(|e| matches!(e, HostEvent::Message(ControllerMessage::Rejected { .. }))),
        "{ev:?}"
    );
    assert!(c.is_open());
}

#[test]
fn the_watchdog_closes_a_silent_session() {
    let (_h, mut c) = connected(1);
    assert_eq!(c.poll(150_000), None);
    assert_eq!(c.poll(210_001), Some(SessionEvent::WatchdogExpired));
    assert!(!c.is_open());
}

#[test]
fn the_watchdog_still_fires_after_the_clock_goes_back() {
    let (mut h, mut c) = connected(1);
    // The last frame arrives late on the old time base ...
    h.send(HostMessage::Heartbeat, 0).unwrap();
    host_to_ctrl(&mut h, &mut c, 5_000_000);
    // ... then the clock restarts near zero and the host falls silent.
    assert_eq!(c.poll(1_000), None);
    assert_eq!(c.poll(150_000), None);
    assert_eq!(c.poll(201_001), Some(SessionEvent::WatchdogExpired));
    assert!(!c.is_open());
}

#[test]
fn heartbeats_keep_the_session_alive() {
    let (mut h, mut c) = connected(1);
    for t in (0..2_000_000u64).step_by(10_000) {
        host_to_ctrl(&mut h, &mut c, t);
        ctrl_to_host(&mut c, &mut h, t);
        assert_eq!(c.poll(t), None, "at {t} µs");
    }
    assert!(c.is_open());
}

#[test]
fn a_wrong_protocol_version_is_refused() {
    use ballista_shared::frame::{encode_frame, Body, Envelope};
    let mut c = ControllerSession::new(caps(), 200, LinkConfig::default());
    let env = Envelope {
        session_id: 0,
        seq: 0,
        ack: 0,
        credit: 0,
        body: Body::Reliable(HostMessage::Hello {
            protocol_version: PROTOCOL_VERSION + 1,
            host_nonce: 3,
        }),
    };
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(&env, &mut buf).unwrap();
    let (_, ev) = c.receive(&buf[..n], 0);
    assert_eq!(ev, None);
    assert!(!c.is_open());
    let mut h = HostSession::new(3, 50_000, LinkConfig::default());
    let ev = ctrl_to_host(&mut c, &mut h, 0);
    assert!(ev.iter().any(|e| matches!(e, HostEvent::Message(ControllerMessage::Rejected { reject, .. }) if reject.code == ErrorCode::UnsupportedVersion)), "{ev:?}");
}

#[test]
fn knots_are_never_sent_beyond_the_advertised_credit() {
    let (mut h, mut c) = connected(1);
    c.set_credit(3);
    c.send(ControllerMessage::Closed).unwrap();
    ctrl_to_host(&mut c, &mut h, 100);
    assert_eq!(h.link().peer_credit(), 3);
    let knots = |n: usize| HostMessage::TrajectoryKnots {
        trajectory_id: 1,
        first_index: 0,
        knots: (0..n)
            .map(|i| Knot {
                t_us: i as u32,
                q_rad: joint_vector(&[0.0; 6]),
                qd_rad_s: JointVector::new(),
                qdd_rad_s2: JointVector::new(),
            })
            .collect(),
    };
    h.send(knots(2), 2).unwrap();
    assert_eq!(h.send(knots(2), 2), Err(SendError::NoCredit));
    h.send(knots(1), 1).unwrap();
    assert_eq!(h.link().knot_window(), 0);
}

#[test]
fn clock_requests_are_answered_with_controller_time() {
    let (mut h, mut c) = connected(1);
    for i in 0..8u64 {
        let t0 = 1_000_000 + i * 10_000;
        h.request_clock(t0).unwrap();
        host_to_ctrl(&mut h, &mut c, t0 + 3_000_000 + 100);
        // Controller clock = host + 3 s; the reply travels 100 µs each way.
        let mut buf = [0u8; MAX_FRAME_LEN];
        while let Some(n) = c.poll_transmit(t0 + 3_000_100, &mut buf) {
            let mut rest = &buf[..n];
            while !rest.is_empty() {
                let (used, _) = h.receive(rest, t0 + 200);
                rest = &rest[used..];
            }
        }
    }
    let fit = h.clock().expect("enough samples");
    assert!((fit.offset_us - 3_000_000.0).abs() < 1.0, "{fit:?}");
}
