//! The release trigger against exact references: the timed instant to the
//! microsecond (with a start between ticks and with speed scaling), the
//! tolerance mode's first tick, gating and at-most-once.

#![allow(clippy::needless_range_loop)] // per-joint comparisons read clearest by index

mod common;

use ballista_firmware::{ControllerConfig, Executor, Setpoint};
use ballista_shared::error::ErrorCode;
use ballista_shared::message::{Event, HostMessage, StartTime};
use ballista_shared::units::{GripperState, Interpolation, ReleaseMode};
use common::*;

const DURATION_S: f64 = 1.0;
const AMP: [f64; 6] = [1.2, -0.6, 0.9, 0.5, -0.4, 0.8];

fn throw() -> impl Fn(f64) -> [[f64; 3]; 6] {
    rest_to_rest(HOME64, AMP, DURATION_S)
}

fn q_at(t_s: f64) -> Vec<f32> {
    throw()(t_s).iter().map(|x| x[0] as f32).collect()
}

struct Run {
    setpoints: Vec<(u64, Setpoint)>,
    events: Vec<Event>,
}

/// Runs a throw that starts at controller time `t0_us` (ticks at multiples
/// of 1 ms), with the plant offset by `offset` on joint 2.
fn run(t0_us: u64, scale: f32, release: ballista_shared::units::ReleaseEvent, offset: f32) -> Run {
    let mut exec = Executor::new(ControllerConfig::ur5e_default());
    let mut plant = Plant::at(&HOME);
    step(&mut exec, &mut plant, 0);
    exec.handle(0, HostMessage::SpeedScale { scale }, 0)
        .unwrap();
    let knots = sampled(throw(), 1_000_000, 10_000, Interpolation::Quintic);
    let mut h = header(1, Interpolation::Quintic);
    h.start = StartTime::AtControllerTime(t0_us);
    send(&mut exec, h, &knots, 1000).unwrap();
    exec.handle(
        0,
        HostMessage::ReleaseArm {
            trajectory_id: 1,
            release,
        },
        1000,
    )
    .unwrap();
    // The arm drifts off the path once the trajectory is accepted.
    plant.offset[2] = offset;
    let mut out = Run {
        setpoints: Vec::new(),
        events: Vec::new(),
    };
    for k in 1..4000u64 {
        let now = k * PERIOD_US;
        let sp = step(&mut exec, &mut plant, now);
        out.setpoints.push((now, sp));
        out.events.extend(events(&mut exec));
    }
    out
}

fn fired(run: &Run) -> Vec<&Event> {
    run.events
        .iter()
        .filter(|e| matches!(e, Event::ReleaseFired { .. }))
        .collect()
}

#[test]
fn timed_release_fires_at_t_r_minus_lead_to_the_microsecond() {
    // Start between ticks; release time and lead not multiples of a tick.
    let t0 = 20_337u64;
    let (t_r, lead) = (612_345u32, 15_111u32);
    let r = run(
        t0,
        1.0,
        release(t_r, &q_at(0.612345), 0.05, lead, ReleaseMode::Timed),
        0.0,
    );
    let expected = t0 + u64::from(t_r - lead);
    let armed: Vec<_> = r
        .setpoints
        .iter()
        .filter(|(_, sp)| sp.release_at_us.is_some())
        .collect();
    assert_eq!(
        armed.len(),
        1,
        "exactly one tick hands the instant to the timer"
    );
    let (tick, sp) = armed[0];
    assert_eq!(sp.release_at_us, Some(expected));
    assert!(
        tick + PERIOD_US <= expected && expected < tick + 2 * PERIOD_US,
        "announced on the tick before the period it falls in"
    );
    let f = fired(&r);
    assert_eq!(f.len(), 1);
    let Event::ReleaseFired {
        controller_time_us,
        path_time_us,
        q_cmd_rad,
        ..
    } = f[0]
    else {
        unreachable!()
    };
    assert_eq!(*controller_time_us, expected);
    assert_eq!(*path_time_us, t_r - lead);
    // Commanded state at that instant equals the closed-form path there.
    for (j, (&q, reference)) in q_cmd_rad
        .iter()
        .zip(q_at(f64::from(t_r - lead) * 1e-6))
        .enumerate()
    {
        assert!(
            (q - reference).abs() < 5e-5,
            "joint {j}: {q} vs {reference}"
        );
    }
    // The output is open from the next tick on.
    let after: Vec<_> = r.setpoints.iter().filter(|(t, _)| *t > expected).collect();
    assert!(after.iter().all(|(_, sp)| sp.gripper == GripperState::Open));
}

#[test]
fn timed_release_follows_the_speed_scaled_clock() {
    let t0 = 10_000u64;
    let (t_r, lead) = (500_001u32, 20_000u32);
    let r = run(
        t0,
        0.5,
        release(t_r, &q_at(0.500001), 0.05, lead, ReleaseMode::Timed),
        0.0,
    );
    // At half speed, path time p is reached at controller time t0 + 2p.
    let expected = t0 + 2 * u64::from(t_r - lead);
    let Event::ReleaseFired {
        controller_time_us, ..
    } = fired(&r)[0]
    else {
        unreachable!()
    };
    assert_eq!(*controller_time_us, expected);
}

#[test]
fn a_release_before_the_first_tick_of_a_trajectory_still_fires_on_time() {
    // Start 0.3 ms before a tick, release 0.1 ms after the start: the tick
    // two periods before announces it.
    let t0 = 99_700u64;
    let r = run(
        t0,
        1.0,
        release(100, &q_at(1e-4), 0.05, 0, ReleaseMode::Timed),
        0.0,
    );
    let Event::ReleaseFired {
        controller_time_us, ..
    } = fired(&r)[0]
    else {
        unreachable!()
    };
    assert_eq!(*controller_time_us, t0 + 100);
    let (tick, _) = r
        .setpoints
        .iter()
        .find(|(_, sp)| sp.release_at_us.is_some())
        .unwrap();
    assert_eq!(*tick, 98_000);
}

#[test]
fn release_never_fires_outside_tolerance_and_is_reported() {
    // The tolerance mode accepts q_r at any time, so its offset must keep
    // the whole measured path away from q_r: checked on the closed form.
    let q_r = q_at(0.6);
    for t in 0..=1000 {
        let mut q = q_at(f64::from(t) * 1e-3);
        q[2] += 0.3;
        assert!(q.iter().zip(&q_r).any(|(a, b)| (a - b).abs() > 0.05));
    }
    for (mode, offset) in [(ReleaseMode::Timed, 0.08), (ReleaseMode::Tolerance, 0.3)] {
        let r = run(
            10_000,
            1.0,
            release(600_000, &q_r, 0.05, 10_000, mode),
            offset,
        );
        assert!(fired(&r).is_empty(), "{mode:?} fired outside tolerance");
        assert!(r.setpoints.iter().all(|(_, sp)| sp.release_at_us.is_none()));
        assert!(r
            .setpoints
            .iter()
            .all(|(_, sp)| sp.gripper == GripperState::Closed));
        let gated: Vec<_> = r
            .events
            .iter()
            .filter_map(|e| match e {
                Event::ReleaseGated {
                    joint,
                    error_rad,
                    tolerance_rad,
                    ..
                } => Some((*joint, *error_rad, *tolerance_rad)),
                _ => None,
            })
            .collect();
        assert_eq!(gated.len(), 1, "{mode:?}");
        assert!(
            gated[0].1 > 0.05 && gated[0].2 == 0.05,
            "{mode:?}: {gated:?}"
        );
        if mode == ReleaseMode::Timed {
            assert_eq!(gated[0].0, 2, "the joint off the path");
        }
    }
}

#[test]
fn timed_release_within_tolerance_fires_despite_a_small_offset() {
    let r = run(
        10_000,
        1.0,
        release(600_000, &q_at(0.6), 0.05, 10_000, ReleaseMode::Timed),
        0.03,
    );
    assert_eq!(fired(&r).len(), 1);
}

#[test]
fn tolerance_release_fires_on_the_first_tick_within_tolerance() {
    let t0 = 10_000u64;
    let q_r = q_at(0.6);
    let tol = 0.05f32;
    let r = run(
        t0,
        1.0,
        release(600_000, &q_r, tol, 0, ReleaseMode::Tolerance),
        0.0,
    );
    // Reference: the ideal plant measures at tick k the command of tick k−1,
    // i.e. the closed-form path at (k−1) ms after the start.
    let reference_tick = (t0 / PERIOD_US..)
        .map(|k| k * PERIOD_US)
        .find(|&now| {
            let measured_path_s = (now - PERIOD_US).saturating_sub(t0) as f64 * 1e-6;
            let q = q_at(measured_path_s);
            now > t0 && q.iter().zip(&q_r).all(|(a, b)| (a - b).abs() <= tol)
        })
        .unwrap();
    let Event::ReleaseFired {
        controller_time_us, ..
    } = fired(&r)[0]
    else {
        unreachable!()
    };
    assert_eq!(*controller_time_us, reference_tick);
    let (tick, sp) = r
        .setpoints
        .iter()
        .find(|(_, sp)| sp.release_at_us.is_some())
        .unwrap();
    assert_eq!(
        (*tick, sp.release_at_us, sp.gripper),
        (reference_tick, Some(reference_tick), GripperState::Open)
    );
}

#[test]
fn a_release_fires_at_most_once_even_when_the_state_recurs() {
    // Out and back: the tolerance window around q_r is entered twice.
    let mut exec = Executor::new(ControllerConfig::ur5e_default());
    let mut plant = Plant::at(&HOME);
    step(&mut exec, &mut plant, 0);
    let out_and_back = |t: f64| -> [[f64; 3]; 6] {
        let w = 2.0 * std::f64::consts::PI / 2.0;
        std::array::from_fn(|j| {
            let a = 0.5 * AMP[j];
            [
                HOME64[j] + a * (1.0 - (w * t).cos()),
                a * w * (w * t).sin(),
                a * w * w * (w * t).cos(),
            ]
        })
    };
    let knots = sampled(out_and_back, 2_000_000, 10_000, Interpolation::Quintic);
    send(&mut exec, header(1, Interpolation::Quintic), &knots, 1000).unwrap();
    let q_r: Vec<f32> = out_and_back(0.5).iter().map(|x| x[0] as f32).collect();
    let rel = release(500_000, &q_r, 0.05, 0, ReleaseMode::Tolerance);
    exec.handle(
        0,
        HostMessage::ReleaseArm {
            trajectory_id: 1,
            release: rel.clone(),
        },
        1000,
    )
    .unwrap();
    let again = exec.handle(
        0,
        HostMessage::ReleaseArm {
            trajectory_id: 1,
            release: rel,
        },
        1000,
    );
    assert_eq!(again.unwrap_err().code, ErrorCode::ReleaseAlreadyArmed);
    let mut timer_arms = 0;
    let mut fired_events = 0;
    for k in 1..2500u64 {
        let sp = step(&mut exec, &mut plant, k * PERIOD_US);
        timer_arms += usize::from(sp.release_at_us.is_some());
        fired_events += events(&mut exec)
            .iter()
            .filter(|e| matches!(e, Event::ReleaseFired { .. }))
            .count();
    }
    assert_eq!((timer_arms, fired_events), (1, 1));
}

#[test]
fn a_malformed_or_late_release_is_refused() {
    let mut exec = Executor::new(ControllerConfig::ur5e_default());
    let mut plant = Plant::at(&HOME);
    step(&mut exec, &mut plant, 0);
    let knots = sampled(throw(), 1_000_000, 10_000, Interpolation::Quintic);
    send(&mut exec, header(1, Interpolation::Quintic), &knots, 1000).unwrap();
    let arm = |exec: &mut Executor, r| {
        exec.handle(
            0,
            HostMessage::ReleaseArm {
                trajectory_id: 1,
                release: r,
            },
            1000,
        )
    };
    // After the last knot.
    let r = arm(
        &mut exec,
        release(1_500_000, &q_at(1.0), 0.05, 0, ReleaseMode::Timed),
    )
    .unwrap_err();
    assert_eq!(r.code, ErrorCode::InvalidRelease);
    // Lead longer than the release time.
    let r = arm(
        &mut exec,
        release(1_000, &q_at(0.0), 0.05, 2_000, ReleaseMode::Timed),
    )
    .unwrap_err();
    assert_eq!(r.code, ErrorCode::InvalidRelease);
    // Wrong DoF and a negative tolerance.
    let r = arm(
        &mut exec,
        release(500_000, &q_at(0.5)[..5], 0.05, 0, ReleaseMode::Timed),
    )
    .unwrap_err();
    assert_eq!(r.code, ErrorCode::InvalidRelease);
    let r = arm(
        &mut exec,
        release(500_000, &q_at(0.5), -0.1, 0, ReleaseMode::Timed),
    )
    .unwrap_err();
    assert_eq!((r.code, r.joint), (ErrorCode::InvalidRelease, Some(0)));
    // Already passed on the running trajectory.
    for k in 1..=600u64 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    let r = arm(
        &mut exec,
        release(500_000, &q_at(0.5), 0.05, 0, ReleaseMode::Timed),
    )
    .unwrap_err();
    assert_eq!(r.code, ErrorCode::InvalidRelease);
    // While a release is armed the gripper belongs to it; without one, not.
    arm(
        &mut exec,
        release(900_000, &q_at(0.9), 0.05, 0, ReleaseMode::Timed),
    )
    .unwrap();
    let r = exec
        .handle(
            0,
            HostMessage::Gripper {
                state: GripperState::Open,
            },
            1000,
        )
        .unwrap_err();
    assert_eq!(r.code, ErrorCode::WrongPhase);
}

#[test]
fn timed_release_stays_exact_while_the_speed_scale_slews() {
    let mut exec = Executor::new(ControllerConfig::ur5e_default());
    let mut plant = Plant::at(&HOME);
    step(&mut exec, &mut plant, 0);
    let knots = sampled(throw(), 1_000_000, 10_000, Interpolation::Quintic);
    send(&mut exec, header(1, Interpolation::Quintic), &knots, 1000).unwrap();
    let (t_r, lead) = (500_000u32, 7_777u32);
    let rel = release(t_r, &q_at(0.5), 0.2, lead, ReleaseMode::Timed);
    exec.handle(
        0,
        HostMessage::ReleaseArm {
            trajectory_id: 1,
            release: rel,
        },
        1000,
    )
    .unwrap();
    // Path time seen at each tick; the scale is slewing down around t_r.
    let mut path = Vec::new();
    let mut fired_at = None;
    for k in 1..3000u64 {
        let now = k * PERIOD_US;
        if k == 420 {
            exec.handle(0, HostMessage::SpeedScale { scale: 0.4 }, now)
                .unwrap();
        }
        step(&mut exec, &mut plant, now);
        path.push((now, exec.path_time_us()));
        for e in events(&mut exec) {
            if let Event::ReleaseFired {
                controller_time_us, ..
            } = e
            {
                fired_at = Some(controller_time_us);
            }
        }
    }
    let fired_at = fired_at.expect("fired");
    // Reference from the executor's own clock: the tick interval in which
    // path time crosses t_r − lead, interpolated linearly (the scale is
    // constant within that interval).
    let fire = u64::from(t_r - lead);
    let w = path
        .windows(2)
        .find(|w| u64::from(w[0].1) <= fire && fire < u64::from(w[1].1))
        .unwrap();
    let (t0, p0, p1) = (w[0].0, u64::from(w[0].1), u64::from(w[1].1));
    let reference = t0 as f64 + (fire - p0) as f64 * PERIOD_US as f64 / (p1 - p0) as f64;
    assert!(
        p1 - p0 < 1000,
        "the scale was below 1 there ({} µs per tick)",
        p1 - p0
    );
    assert!(
        (fired_at as f64 - reference).abs() <= 2.0,
        "fired at {fired_at}, path crossed at {reference}"
    );
}

#[test]
fn a_replacement_that_cuts_off_an_armed_release_reports_it_gated() {
    let mut exec = Executor::new(ControllerConfig::ur5e_default());
    let mut plant = Plant::at(&HOME);
    step(&mut exec, &mut plant, 0);
    let knots = sampled(throw(), 1_000_000, 10_000, Interpolation::Quintic);
    send(&mut exec, header(1, Interpolation::Quintic), &knots, 0).unwrap();
    exec.handle(
        0,
        HostMessage::ReleaseArm {
            trajectory_id: 1,
            release: release(800_000, &q_at(0.8), 0.05, 0, ReleaseMode::Timed),
        },
        0,
    )
    .unwrap();
    for k in 1..100u64 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    // The same path from 0.5 s on, without a release, replacing at 0.5 s.
    let rest = |t: f64| throw()(t + 0.5);
    let replacement = sampled(rest, 500_000, 10_000, Interpolation::Quintic);
    let mut h = header(2, Interpolation::Quintic);
    h.replace_at_us = Some(500_000);
    send(&mut exec, h, &replacement, 100_000).unwrap();
    let mut all = Vec::new();
    let mut opened = false;
    for k in 100..2000u64 {
        let sp = step(&mut exec, &mut plant, k * PERIOD_US);
        opened |= sp.release_at_us.is_some() || sp.gripper == GripperState::Open;
        all.extend(events(&mut exec));
    }
    assert!(!opened, "the cut-off release must not fire");
    assert!(
        all.iter().any(|e| matches!(
            e,
            Event::ReleaseGated {
                trajectory_id: 1,
                ..
            }
        )),
        "{all:?}"
    );
    assert!(!all.iter().any(|e| matches!(e, Event::ReleaseFired { .. })));
    assert_eq!(exec.stats().releases_gated, 1);
}

#[test]
fn a_speed_scale_that_arrives_after_a_release_was_announced_waits_a_tick() {
    // Start at 99.7 ms, release 0.1 ms later: the tick at 98 ms announces
    // it for 99.8 ms, timed with scale 1. A new scale arriving before the
    // trajectory starts must not apply before that instant.
    let mut exec = Executor::new(ControllerConfig::ur5e_default());
    let mut plant = Plant::at(&HOME);
    step(&mut exec, &mut plant, 0);
    let knots = sampled(throw(), 1_000_000, 10_000, Interpolation::Quintic);
    let mut h = header(1, Interpolation::Quintic);
    h.start = StartTime::AtControllerTime(99_700);
    send(&mut exec, h, &knots, 1000).unwrap();
    exec.handle(
        0,
        HostMessage::ReleaseArm {
            trajectory_id: 1,
            release: release(100, &q_at(1e-4), 0.05, 0, ReleaseMode::Timed),
        },
        1000,
    )
    .unwrap();
    for k in 1..=98u64 {
        let sp = step(&mut exec, &mut plant, k * PERIOD_US);
        assert_eq!(sp.release_at_us.is_some(), k == 98, "tick {k}");
    }
    exec.handle(0, HostMessage::SpeedScale { scale: 0.5 }, 98_500)
        .unwrap();
    step(&mut exec, &mut plant, 99_000);
    assert_eq!(exec.speed_scale(), 1.0, "held for the announced release");
    step(&mut exec, &mut plant, 100_000);
    // 300 µs of path at scale 1 since the start; the new scale slews from here.
    assert_eq!(exec.path_time_us(), 300);
    let mut last = 1.0;
    for k in 101..400u64 {
        step(&mut exec, &mut plant, k * PERIOD_US);
        assert!(exec.speed_scale() <= last, "tick {k}");
        last = exec.speed_scale();
    }
    assert!(last < 1.0);
}
