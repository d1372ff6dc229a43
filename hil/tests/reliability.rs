//! The wire protocol's acceptance test: 10,000 messages each way between the
//! shared crate's `HostSession` and `ControllerSession`, over an in-memory
//! link that corrupts 1 % of frames, loses 2 %, duplicates and reorders 1 %,
//! arrive exactly once and in order.

use std::cell::RefCell;
use std::rc::Rc;

use ballista_hil::link::{FaultConfig, MemoryDuplex};
use ballista_hil::scheduler::{Next, Pace, Scheduler};
use ballista_shared::link::LinkConfig;
use ballista_shared::message::{Capabilities, Event};
use ballista_shared::session::{ControllerSession, HostEvent, HostSession, SessionEvent};
use ballista_shared::{ControllerMessage, HostMessage, MAX_FRAME_LEN, PROTOCOL_VERSION};

const MESSAGES: u32 = 10_000;

struct World {
    host: HostSession,
    controller: ControllerSession,
    link: MemoryDuplex,
    /// Indices the controller received, in order of delivery.
    at_controller: Vec<u32>,
    /// Indices the host received, in order of delivery.
    at_host: Vec<u32>,
    host_sent: u32,
    controller_sent: u32,
    connected: bool,
    opened: bool,
}

fn capabilities() -> Capabilities {
    Capabilities {
        protocol_version: PROTOCOL_VERSION,
        dof: 6,
        servo_period_us: 1_000,
        knot_capacity: 256,
        limits: heapless::Vec::new(),
        max_frame_len: MAX_FRAME_LEN as u16,
        stopped_velocity_rad_s: 0.01,
    }
}

fn host_step(w: &mut World, now: u64) {
    let mut rx = Vec::new();
    w.link.to_host.receive(now, &mut rx);
    let mut input = &rx[..];
    while !input.is_empty() {
        let (used, event) = w.host.receive(input, now);
        input = &input[used..];
        match event {
            Some(HostEvent::Connected(_)) => w.connected = true,
            Some(HostEvent::Message(ControllerMessage::Event(Event::Stopped {
                controller_time_us,
            }))) => w.at_host.push(controller_time_us as u32),
            Some(other) => panic!("unexpected at host: {other:?}"),
            None => {}
        }
    }
    while w.connected && w.host_sent < MESSAGES {
        let m = HostMessage::TrajectoryKnots {
            trajectory_id: 1,
            first_index: w.host_sent,
            knots: heapless::Vec::new(),
        };
        if w.host.send(m, 0).is_err() {
            break;
        }
        w.host_sent += 1;
    }
    let mut out = [0u8; MAX_FRAME_LEN];
    while let Some(n) = w.host.poll_transmit(now, &mut out) {
        w.link.to_controller.send(&out[..n], now);
    }
}

fn controller_step(w: &mut World, now: u64) {
    let mut rx = Vec::new();
    w.link.to_controller.receive(now, &mut rx);
    let mut input = &rx[..];
    while !input.is_empty() {
        let (used, event) = w.controller.receive(input, now);
        input = &input[used..];
        match event {
            Some(SessionEvent::Opened { .. }) => w.opened = true,
            Some(SessionEvent::Message {
                message: HostMessage::TrajectoryKnots { first_index, .. },
                ..
            }) => w.at_controller.push(first_index),
            Some(other) => panic!("unexpected at controller: {other:?}"),
            None => {}
        }
    }
    assert_eq!(w.controller.poll(now), None, "watchdog expired");
    while w.opened && w.controller_sent < MESSAGES {
        let m = ControllerMessage::Event(Event::Stopped {
            controller_time_us: u64::from(w.controller_sent),
        });
        if w.controller.send(m).is_err() {
            break;
        }
        w.controller_sent += 1;
    }
    let mut out = [0u8; MAX_FRAME_LEN];
    while let Some(n) = w.controller.poll_transmit(now, &mut out) {
        w.link.to_host.send(&out[..n], now);
    }
}

fn run(seed: u64) -> World {
    let mut host = HostSession::new(0xB0771E, 20_000, LinkConfig::default());
    host.connect().unwrap();
    let world = World {
        host,
        controller: ControllerSession::new(capabilities(), 2_000, LinkConfig::default()),
        link: MemoryDuplex::new(FaultConfig::hostile(), seed),
        at_controller: Vec::new(),
        at_host: Vec::new(),
        host_sent: 0,
        controller_sent: 0,
        connected: false,
        opened: false,
    };
    let world = Rc::new(RefCell::new(world));
    let mut sched: Scheduler<Rc<RefCell<World>>> = Scheduler::new(0, Pace::Virtual);
    sched.add(0, |w, now| {
        host_step(&mut w.borrow_mut(), now);
        Next::After(250)
    });
    sched.add(0, |w, now| {
        controller_step(&mut w.borrow_mut(), now);
        Next::After(1_000)
    });
    let mut handle = world.clone();
    let done = |w: &Rc<RefCell<World>>| {
        let w = w.borrow();
        !(w.at_controller.len() == MESSAGES as usize && w.at_host.len() == MESSAGES as usize)
    };
    let stopped_early = sched.run_while(&mut handle, 600_000_000, done);
    assert!(stopped_early, "not all messages arrived within 600 s");
    // Keep running: nothing more may be delivered (no late duplicates).
    let end = sched.now_us() + 2_000_000;
    sched.run_until(&mut handle, end);
    drop(sched);
    drop(handle);
    Rc::try_unwrap(world).ok().unwrap().into_inner()
}

#[test]
fn ten_thousand_messages_each_way_arrive_exactly_once_in_order_over_a_hostile_link() {
    let w = run(2026);
    let expected: Vec<u32> = (0..MESSAGES).collect();
    assert_eq!(w.at_controller, expected, "host → controller");
    assert_eq!(w.at_host, expected, "controller → host");
    // The link really was hostile, and the endpoints really recovered.
    for (name, c) in [
        ("to controller", w.link.to_controller.counters()),
        ("to host", w.link.to_host.counters()),
    ] {
        assert!(c.dropped > 100, "{name}: {c:?}");
        assert!(c.corrupted > 50, "{name}: {c:?}");
        assert!(c.duplicated > 50, "{name}: {c:?}");
        assert!(c.reordered > 50, "{name}: {c:?}");
    }
    let hs = w.host.link().stats();
    let cs = w.controller.stats();
    assert!(hs.retransmissions > 0 && cs.retransmissions > 0);
    assert!(hs.corrupt_frames() > 0 && cs.corrupt_frames() > 0);
    assert!(hs.duplicates + hs.out_of_order > 0 && cs.duplicates + cs.out_of_order > 0);
    println!("host: {hs}\ncontroller: {cs}");
}

#[test]
fn the_same_seed_gives_the_same_run() {
    let a = run(7);
    let b = run(7);
    assert_eq!(a.host.link().stats(), b.host.link().stats());
    assert_eq!(a.link.to_host.counters(), b.link.to_host.counters());
}
