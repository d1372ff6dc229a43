//! Monitors and stops: following error, goal tolerance, underrun and e-stop.
//! Off-path stops are jerk-limited and stay within every joint limit.

#![allow(clippy::needless_range_loop)] // per-joint comparisons read clearest by index

mod common;

use ballista_firmware::{ControllerConfig, Executor, Setpoint};
use ballista_shared::error::ErrorCode;
use ballista_shared::message::{Event, FaultKind, HostMessage, Phase};
use ballista_shared::units::{joint_vector, Interpolation};
use common::*;

const AMP: [f64; 6] = [2.0, -1.5, 1.8, 1.0, -1.2, 2.0];

fn fast_move() -> impl Fn(f64) -> [[f64; 3]; 6] {
    // Peak speeds near the limit (π rad/s on joint 0): a hard stop case.
    rest_to_rest(HOME64, AMP, 2.0)
}

/// Checks a run of setpoints against the limits: velocity, acceleration and
/// (by finite differences of the commanded acceleration) jerk.
fn assert_within_limits(setpoints: &[Setpoint], what: &str) {
    let config = ControllerConfig::ur5e_default();
    let dt = 1e-3f32;
    for (k, pair) in setpoints.windows(2).enumerate() {
        for j in 0..6 {
            let l = &config.limits[j];
            let (a, b) = (&pair[0], &pair[1]);
            assert!(b.q_rad[j] >= l.position_min_rad && b.q_rad[j] <= l.position_max_rad);
            assert!(
                b.qd_rad_s[j].abs() <= l.velocity_max_rad_s * 1.001,
                "{what} tick {k} joint {j} v {}",
                b.qd_rad_s[j]
            );
            assert!(
                b.qdd_rad_s2[j].abs() <= l.acceleration_max_rad_s2 * 1.001,
                "{what} tick {k} joint {j} a {}",
                b.qdd_rad_s2[j]
            );
            let jerk = (b.qdd_rad_s2[j] - a.qdd_rad_s2[j]) / dt;
            assert!(
                jerk.abs() <= l.jerk_max_rad_s3 * 1.01,
                "{what} tick {k} joint {j} jerk {jerk}"
            );
            // Position follows the commanded velocity: no jumps.
            let dq = b.q_rad[j] - a.q_rad[j];
            assert!(
                dq.abs() <= l.velocity_max_rad_s * dt * 1.01,
                "{what} tick {k} joint {j} jump {dq}"
            );
        }
    }
}

fn start_fast_move(tolerances: ballista_shared::units::Tolerances) -> (Executor, Plant) {
    let mut exec = Executor::new(ControllerConfig::ur5e_default());
    let mut plant = Plant::at(&HOME);
    step(&mut exec, &mut plant, 0);
    let knots = sampled(fast_move(), 2_000_000, 20_000, Interpolation::Quintic);
    let mut h = header(1, Interpolation::Quintic);
    h.tolerances = tolerances;
    send(&mut exec, h, &knots, 1000).unwrap();
    (exec, plant)
}

#[test]
fn following_error_beyond_path_tolerance_stops_within_limits_and_faults() {
    let tolerances = ballista_shared::units::Tolerances {
        path_tolerance_rad: joint_vector(&[0.02; 6]),
        ..Default::default()
    };
    let (mut exec, mut plant) = start_fast_move(tolerances);
    let mut trace = Vec::new();
    let mut fault = None;
    let mut stopped_at = None;
    for k in 1..3000u64 {
        let now = k * PERIOD_US;
        if k == 1000 {
            // Mid-motion, at peak speed, the arm is knocked off by 0.03 rad.
            plant.offset[3] = 0.03;
        }
        let sp = step(&mut exec, &mut plant, now);
        if k >= 990 {
            trace.push(sp);
        }
        for e in events(&mut exec) {
            match e {
                Event::Fault {
                    kind,
                    joint,
                    value,
                    limit,
                    ..
                } => fault = Some((kind, joint, value, limit, now)),
                Event::Stopped { controller_time_us } => stopped_at = Some(controller_time_us),
                _ => {}
            }
        }
    }
    let (kind, joint, value, limit, at) = fault.expect("a fault");
    assert_eq!((kind, joint, limit), (FaultKind::FollowingError, 3, 0.02));
    assert!((value - 0.03).abs() < 1e-3);
    assert_eq!(at, 1_000_000, "detected on the tick it happened");
    let stopped_at = stopped_at.expect("comes to rest");
    // From ~π rad/s at 10 rad/s² and 100 rad/s³ a stop takes about 0.4 s.
    assert!(
        stopped_at > at && stopped_at < at + 600_000,
        "stop took {} µs",
        stopped_at - at
    );
    assert_within_limits(&trace, "following-error stop");
    let last = trace.last().unwrap();
    assert!(last.qd_rad_s.iter().all(|&v| v == 0.0));
    assert_eq!(exec.phase(), Phase::Faulted);
    // Faulted: new trajectories are refused until reset.
    let r = exec
        .handle(
            0,
            HostMessage::TrajectoryBegin(header(2, Interpolation::Quintic)),
            3_000_000,
        )
        .unwrap_err();
    assert_eq!(r.code, ErrorCode::Faulted);
    exec.handle(0, HostMessage::ResetFault, 3_000_000).unwrap();
    assert_eq!(exec.phase(), Phase::Idle);
}

#[test]
fn the_goal_tolerance_is_checked_within_the_goal_time() {
    let tolerances = ballista_shared::units::Tolerances {
        goal_tolerance_rad: joint_vector(&[0.01; 6]),
        goal_time_tolerance_us: 50_000,
        ..Default::default()
    };
    let (mut exec, mut plant) = start_fast_move(tolerances);
    let mut fault = None;
    for k in 1..2500u64 {
        if k == 1900 {
            plant.offset[5] = 0.02; // a joint that sags near the end
        }
        step(&mut exec, &mut plant, k * PERIOD_US);
        for e in events(&mut exec) {
            if let Event::Fault { kind, joint, .. } = e {
                fault = Some((kind, joint, k * PERIOD_US));
            }
            assert!(!matches!(e, Event::TrajectoryDone { .. }));
        }
    }
    let (kind, joint, at) = fault.unwrap();
    assert_eq!((kind, joint), (FaultKind::GoalTolerance, 5));
    // Last knot at 2.001 s; the deadline 50 ms later.
    assert!((2_051_000..=2_053_000).contains(&at), "{at}");
    assert_eq!(exec.phase(), Phase::Faulted);
}

#[test]
fn an_underrun_stops_within_limits_and_is_reported() {
    let mut exec = Executor::new(ControllerConfig::ur5e_default());
    let mut plant = Plant::at(&HOME);
    step(&mut exec, &mut plant, 0);
    // 8 s of knots every 10 ms: only the first 256 fit; the host then goes
    // quiet without TrajectoryEnd.
    let knots = sampled(
        rest_to_rest(HOME64, AMP, 8.0),
        8_000_000,
        10_000,
        Interpolation::Quintic,
    );
    exec.handle(
        0,
        HostMessage::TrajectoryBegin(header(1, Interpolation::Quintic)),
        0,
    )
    .unwrap();
    send_knots(&mut exec, 1, &knots[..256], 0, 0).unwrap();
    let mut trace = Vec::new();
    let mut underrun = None;
    let mut stopped = None;
    for k in 1..4000u64 {
        let sp = step(&mut exec, &mut plant, k * PERIOD_US);
        trace.push(sp);
        for e in events(&mut exec) {
            match e {
                Event::Underrun {
                    trajectory_id,
                    path_time_us,
                } => underrun = Some((trajectory_id, path_time_us)),
                Event::Stopped { controller_time_us } => stopped = Some(controller_time_us),
                _ => {}
            }
        }
    }
    let (id, path) = underrun.expect("underrun");
    assert_eq!(id, 1);
    // The last buffered knot is at 2.55 s of path time.
    assert!((2_550_000..=2_552_000).contains(&path), "{path}");
    assert!(stopped.is_some());
    assert_within_limits(&trace, "underrun stop");
    assert_eq!(exec.phase(), Phase::Idle);
    assert_eq!(exec.stats().underruns, 1);
}

#[test]
fn estop_holds_the_measured_position_immediately() {
    let (mut exec, mut plant) = start_fast_move(Default::default());
    for k in 1..800u64 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    let measured = plant.measured();
    exec.handle(0, HostMessage::EStop, 800_000).unwrap();
    assert_eq!(exec.phase(), Phase::Faulted);
    let sp = step(&mut exec, &mut plant, 800_000);
    assert_eq!(sp.q_rad, measured.q_rad);
    assert!(sp.qd_rad_s.iter().chain(&sp.qdd_rad_s2).all(|&x| x == 0.0));
    for k in 801..900u64 {
        assert_eq!(
            step(&mut exec, &mut plant, k * PERIOD_US).q_rad,
            measured.q_rad
        );
    }
    assert!(events(&mut exec)
        .iter()
        .any(|e| matches!(e, Event::Stopped { .. })));
}

#[test]
fn a_non_finite_measurement_while_moving_faults_and_stops() {
    let (mut exec, mut plant) = start_fast_move(Default::default());
    let mut trace = Vec::new();
    for k in 1..2000u64 {
        if k == 700 {
            plant.offset[1] = f32::NAN;
        }
        if k == 701 {
            plant.offset[1] = 0.0;
        }
        let sp = step(&mut exec, &mut plant, k * PERIOD_US);
        if k >= 690 {
            trace.push(sp);
        }
    }
    let e = events(&mut exec);
    assert!(e.iter().any(|e| matches!(
        e,
        Event::Fault {
            kind: FaultKind::InvalidMeasurement,
            ..
        }
    )));
    assert_within_limits(&trace, "stop after a bad measurement");
    assert_eq!(exec.phase(), Phase::Faulted);
}

#[test]
fn stop_while_waiting_for_the_goal_ends_the_trajectory() {
    let tolerances = ballista_shared::units::Tolerances {
        goal_tolerance_rad: joint_vector(&[0.001; 6]),
        goal_time_tolerance_us: 0, // wait indefinitely
        ..Default::default()
    };
    let (mut exec, mut plant) = start_fast_move(tolerances);
    plant.offset[0] = 0.0;
    for k in 1..2100u64 {
        if k == 1500 {
            plant.offset[0] = 0.01; // never within the goal tolerance
        }
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    assert_eq!(exec.phase(), Phase::Running, "still waiting for the goal");
    exec.handle(0, HostMessage::Stop, 2_100_000).unwrap();
    step(&mut exec, &mut plant, 2_100_000);
    assert_eq!(exec.phase(), Phase::Idle);
    assert!(events(&mut exec)
        .iter()
        .any(|e| matches!(e, Event::Stopped { .. })));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

    /// Wherever along a fast move the fault strikes, the stop stays within
    /// velocity, acceleration and jerk limits and comes to rest.
    #[test]
    fn a_fault_anywhere_stops_within_limits(at_tick in 5u64..1990, joint in 0usize..6) {
        let tolerances = ballista_shared::units::Tolerances {
            path_tolerance_rad: joint_vector(&[0.02; 6]),
            ..Default::default()
        };
        let (mut exec, mut plant) = start_fast_move(tolerances);
        let mut trace = Vec::new();
        for k in 1..(at_tick + 900) {
            if k == at_tick {
                plant.offset[joint] = 0.05;
            }
            let sp = step(&mut exec, &mut plant, k * PERIOD_US);
            if k + 5 >= at_tick {
                trace.push(sp);
            }
        }
        assert_within_limits(&trace, "fault stop");
        proptest::prop_assert_eq!(exec.phase(), Phase::Faulted);
        proptest::prop_assert!(trace.last().unwrap().qd_rad_s.iter().all(|&v| v == 0.0));
    }
}

#[test]
fn a_clock_that_goes_back_faults_and_the_stop_still_ends() {
    let (mut exec, mut plant) = start_fast_move(Default::default());
    for k in 1..700u64 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    // Start a controlled stop, then set the clock back by 600 ms in the
    // middle of it (a wrapped tick counter does this, by much more).
    exec.handle(0, HostMessage::Stop, 700_000).unwrap();
    let before = events(&mut exec);
    let mut trace = Vec::new();
    let mut now = 700_000u64;
    for _ in 0..50 {
        now += PERIOD_US;
        trace.push(step(&mut exec, &mut plant, now));
    }
    now -= 600_000;
    for _ in 0..3000 {
        trace.push(step(&mut exec, &mut plant, now));
        now += PERIOD_US;
    }
    let e = events(&mut exec);
    assert!(
        e.iter().any(|e| matches!(
            e,
            Event::Fault {
                kind: FaultKind::ClockWentBack,
                value,
                ..
            } if *value == 600_000.0
        )),
        "{before:?} {e:?}"
    );
    assert!(
        e.iter().any(|e| matches!(e, Event::Stopped { .. })),
        "{e:?}"
    );
    assert_eq!(exec.phase(), Phase::Faulted);
    assert_within_limits(&trace, "stop across a clock step back");
    let last = trace.last().unwrap();
    assert!(last.qd_rad_s.iter().all(|&v| v == 0.0), "{last:?}");
}

#[test]
fn a_clock_that_goes_back_during_an_off_path_stop_does_not_freeze_it() {
    let (mut exec, mut plant) = start_fast_move(Default::default());
    for k in 1..700u64 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    // Off the path: a following-error fault is the usual cause; a host
    // that disappears is another. Here the measurement goes bad once.
    plant.offset[1] = f32::NAN;
    step(&mut exec, &mut plant, 700_000);
    plant.offset[1] = 0.0;
    assert_eq!(exec.phase(), Phase::Stopping);
    let mut trace = Vec::new();
    let mut now = 700_000u64 - 400_000;
    for _ in 0..3000 {
        now += PERIOD_US;
        trace.push(step(&mut exec, &mut plant, now));
    }
    assert_eq!(exec.phase(), Phase::Faulted);
    assert!(events(&mut exec).iter().any(|e| matches!(
        e,
        Event::Fault {
            kind: FaultKind::ClockWentBack,
            ..
        }
    )));
    assert_within_limits(&trace, "off-path stop across a clock step back");
    assert!(trace.last().unwrap().qd_rad_s.iter().all(|&v| v == 0.0));
}
