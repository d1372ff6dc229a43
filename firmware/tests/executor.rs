//! Lifecycle, interpolation through the tick, validation at ingestion, speed
//! scaling and replacement.

#![allow(clippy::needless_range_loop)] // per-joint comparisons read clearest by index

mod common;

use ballista_firmware::{CommitError, ControllerConfig, Executor};
use ballista_shared::error::{ErrorCode, Reject};
use ballista_shared::message::{Event, HostMessage, Phase, StartTime};
use ballista_shared::units::{joint_vector, Interpolation, Knot};
use common::*;

/// Minimum-jerk rest-to-rest move: a quintic in time, so quintic Hermite
/// between exact samples must reproduce it everywhere (closed-form check).
fn min_jerk(amp: [f64; 6], duration_s: f64) -> impl Fn(f64) -> [[f64; 3]; 6] {
    move |t| {
        let tau = (t / duration_s).clamp(0.0, 1.0);
        let s = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
        let ds = (30.0 * tau.powi(2) - 60.0 * tau.powi(3) + 30.0 * tau.powi(4)) / duration_s;
        let dds = (60.0 * tau - 180.0 * tau.powi(2) + 120.0 * tau.powi(3)) / duration_s.powi(2);
        std::array::from_fn(|j| [f64::from(HOME[j]) + amp[j] * s, amp[j] * ds, amp[j] * dds])
    }
}

const AMP: [f64; 6] = [0.8, -0.5, 0.6, 0.4, -0.7, 1.0];

fn idle_executor() -> (Executor, Plant) {
    let mut exec = Executor::new(ControllerConfig::ur5e_default());
    let mut plant = Plant::at(&HOME);
    step(&mut exec, &mut plant, 0);
    (exec, plant)
}

#[test]
fn quintic_trajectory_follows_its_closed_form_between_and_exactly_at_knots() {
    let (mut exec, mut plant) = idle_executor();
    let f = min_jerk(AMP, 1.5);
    let knots = sampled(&f, 1_500_000, 40_000, Interpolation::Quintic);
    send(&mut exec, header(1, Interpolation::Quintic), &knots, 1000).unwrap();
    let t0 = 1000u64;
    let mut worst = [0.0f64; 3];
    for k in 0..1500u64 {
        let now = t0 + k * PERIOD_US;
        let sp = step(&mut exec, &mut plant, now);
        let reference = f((now - t0) as f64 * 1e-6);
        for j in 0..6 {
            worst[0] = worst[0].max((f64::from(sp.q_rad[j]) - reference[j][0]).abs());
            worst[1] = worst[1].max((f64::from(sp.qd_rad_s[j]) - reference[j][1]).abs());
            worst[2] = worst[2].max((f64::from(sp.qdd_rad_s2[j]) - reference[j][2]).abs());
        }
        if (now - t0).is_multiple_of(40_000) {
            let knot = &knots[((now - t0) / 40_000) as usize];
            assert_eq!(
                sp.q_rad, knot.q_rad,
                "exact position at knot t = {}",
                knot.t_us
            );
            assert_eq!(sp.qd_rad_s, knot.qd_rad_s, "exact velocity at knot");
            assert_eq!(sp.qdd_rad_s2, knot.qdd_rad_s2, "exact acceleration at knot");
        }
    }
    assert!(worst[0] < 2e-5, "position error {}", worst[0]);
    assert!(worst[1] < 2e-3, "velocity error {}", worst[1]);
    assert!(worst[2] < 5e-2, "acceleration error {}", worst[2]);
}

#[test]
fn cubic_and_linear_trajectories_pass_exactly_through_their_knots() {
    for interpolation in [Interpolation::Cubic, Interpolation::Linear] {
        let (mut exec, mut plant) = idle_executor();
        let f = min_jerk([0.2, -0.2, 0.1, 0.1, -0.1, 0.2], 1.0);
        let mut knots = sampled(&f, 1_000_000, 50_000, interpolation);
        if interpolation == Interpolation::Cubic {
            // The executor holds the last knot: it must be at rest exactly.
            knots
                .last_mut()
                .unwrap()
                .qd_rad_s
                .iter_mut()
                .for_each(|v| *v = 0.0);
        }
        send(&mut exec, header(2, interpolation), &knots, 1000).unwrap();
        for k in 0..=1000u64 {
            let sp = step(&mut exec, &mut plant, 1000 + k * PERIOD_US);
            if k % 50 == 0 {
                let knot = &knots[(k / 50) as usize];
                assert_eq!(
                    sp.q_rad, knot.q_rad,
                    "{interpolation:?} at t = {}",
                    knot.t_us
                );
            }
        }
    }
}

#[test]
fn lifecycle_runs_idle_armed_running_idle_and_reports_start_and_done() {
    let (mut exec, mut plant) = idle_executor();
    assert_eq!(exec.phase(), Phase::Idle);
    let knots = good_knots();
    let mut h = header(7, Interpolation::Quintic);
    h.start = StartTime::AtControllerTime(100_000);
    send(&mut exec, h, &knots, 1000).unwrap();
    assert_eq!(exec.phase(), Phase::Armed);
    let mut started_at = None;
    let mut done_at = None;
    for k in 2..1500u64 {
        let now = k * PERIOD_US;
        step(&mut exec, &mut plant, now);
        for e in events(&mut exec) {
            match e {
                Event::TrajectoryStarted {
                    trajectory_id: 7,
                    controller_time_us,
                } => {
                    assert_eq!(controller_time_us, 100_000);
                    started_at = Some(now);
                }
                Event::TrajectoryDone {
                    trajectory_id: 7,
                    controller_time_us,
                    goal_error_max_rad,
                } => {
                    assert!(goal_error_max_rad < 1e-4);
                    done_at = Some(controller_time_us);
                }
                other => panic!("unexpected {other:?}"),
            }
        }
        if now < 100_000 {
            assert_eq!(exec.phase(), Phase::Armed);
        }
    }
    assert_eq!(started_at, Some(100_000));
    // Last knot at 1 s path time; the ideal plant lags one tick.
    assert!(
        matches!(done_at, Some(t) if (1_100_000..=1_101_000).contains(&t)),
        "{done_at:?}"
    );
    assert_eq!(exec.phase(), Phase::Idle);
    assert_eq!(exec.free_slots(), 256);
}

#[test]
fn a_trajectory_longer_than_the_buffer_streams_as_slots_free() {
    let (mut exec, mut plant) = idle_executor();
    // 3 s at 5 ms per knot: 601 knots, more than twice the buffer.
    let knots = sampled(min_jerk(AMP, 3.0), 3_000_000, 5_000, Interpolation::Quintic);
    assert!(knots.len() > 2 * 256);
    exec.handle(
        0,
        HostMessage::TrajectoryBegin(header(3, Interpolation::Quintic)),
        0,
    )
    .unwrap();
    let mut sent = 0usize;
    let mut done = false;
    for k in 1..4000u64 {
        let now = k * PERIOD_US;
        // Like the host: send whatever the advertised credit allows.
        let free = usize::from(exec.free_slots());
        let remaining = knots.len() - sent;
        if remaining > 0 {
            let n = if remaining <= free {
                remaining
            } else {
                free / 4 * 4
            };
            if n > 0 {
                send_knots(&mut exec, 3, &knots[sent..sent + n], sent as u32, now).unwrap();
                sent += n;
                if sent == knots.len() {
                    let end = HostMessage::TrajectoryEnd {
                        trajectory_id: 3,
                        knot_count: sent as u32,
                    };
                    exec.handle(0, end, now).unwrap();
                }
            }
        }
        step(&mut exec, &mut plant, now);
        for e in events(&mut exec) {
            assert!(
                !matches!(e, Event::Underrun { .. }),
                "no underrun when the host keeps up"
            );
            done |= matches!(
                e,
                Event::TrajectoryDone {
                    trajectory_id: 3,
                    ..
                }
            );
        }
    }
    assert!(done);
    assert_eq!(sent, knots.len());
}

fn reject_code(knots: &[Knot], interpolation: Interpolation) -> ballista_shared::error::Reject {
    let (mut exec, mut plant) = idle_executor();
    let hold = step(&mut exec, &mut plant, 1000);
    let err = send(&mut exec, header(9, interpolation), knots, 2000).unwrap_err();
    // Nothing of it moves: idle, buffer empty, command unchanged.
    assert_eq!(exec.phase(), Phase::Idle);
    assert_eq!(exec.free_slots(), 256);
    for k in 0..50 {
        let sp = step(&mut exec, &mut plant, 3000 + k * PERIOD_US);
        assert_eq!(sp.q_rad, hold.q_rad);
    }
    err
}

fn good_knots() -> Vec<Knot> {
    sampled(
        min_jerk(AMP, 1.0),
        1_000_000,
        50_000,
        Interpolation::Quintic,
    )
}

#[test]
fn a_position_beyond_its_limit_is_refused_naming_knot_joint_value_and_limit() {
    let mut knots = good_knots();
    knots[5].q_rad[3] = 7.0;
    let r = reject_code(&knots, Interpolation::Quintic);
    assert_eq!(r.code, ErrorCode::PositionLimit);
    assert_eq!((r.knot, r.joint), (Some(5), Some(3)));
    assert_eq!(r.value, 7.0);
    assert_eq!(r.limit, 2.0 * std::f32::consts::PI);
}

#[test]
fn velocity_and_acceleration_beyond_limits_are_refused() {
    let mut knots = good_knots();
    knots[2].qd_rad_s[1] = -3.5;
    let r = reject_code(&knots, Interpolation::Quintic);
    assert_eq!(
        (r.code, r.knot, r.joint),
        (ErrorCode::VelocityLimit, Some(2), Some(1))
    );
    assert_eq!((r.value, r.limit), (-3.5, std::f32::consts::PI));

    let mut knots = good_knots();
    knots[8].qdd_rad_s2[4] = 16.0;
    let r = reject_code(&knots, Interpolation::Quintic);
    assert_eq!(
        (r.code, r.knot, r.joint),
        (ErrorCode::AccelerationLimit, Some(8), Some(4))
    );
    assert_eq!((r.value, r.limit), (16.0, 15.0));
}

#[test]
fn a_linear_segment_faster_than_the_limit_is_refused() {
    let mut knots = sampled(
        min_jerk([0.1; 6], 0.5),
        500_000,
        50_000,
        Interpolation::Linear,
    );
    knots[4].q_rad[0] += 0.5; // 0.5 rad in 50 ms: 10 rad/s
    let r = reject_code(&knots, Interpolation::Linear);
    assert_eq!(
        (r.code, r.knot, r.joint),
        (ErrorCode::VelocityLimit, Some(4), Some(0))
    );
    assert!(r.value > std::f32::consts::PI);
}

#[test]
fn a_jump_between_knots_that_each_respect_the_limits_is_refused() {
    for interpolation in [Interpolation::Cubic, Interpolation::Quintic] {
        let mut knots = sampled(min_jerk([0.1; 6], 0.5), 500_000, 50_000, interpolation);
        // Knot 4 keeps its (legal) velocity and acceleration but sits 0.5 rad
        // off the path: the Hermite segment into it runs at ≈ 15 rad/s.
        knots[4].q_rad[0] += 0.5;
        let r = reject_code(&knots, interpolation);
        assert_eq!(
            (r.code, r.knot, r.joint),
            (ErrorCode::VelocityLimit, Some(4), Some(0)),
            "{interpolation:?}"
        );
        assert!(r.value.abs() > std::f32::consts::PI, "{r:?}");
        // The unchanged trajectory is accepted (the check is not a blanket refusal).
        let good = sampled(min_jerk([0.1; 6], 0.5), 500_000, 50_000, interpolation);
        let (mut exec, _) = idle_executor();
        assert_eq!(
            send(&mut exec, header(9, interpolation), &good, 2000),
            Ok(())
        );
    }
}

#[test]
fn an_acceleration_between_knots_beyond_the_limit_is_refused() {
    for interpolation in [Interpolation::Cubic, Interpolation::Quintic] {
        let mut knots = sampled(min_jerk([0.1; 6], 0.5), 500_000, 50_000, interpolation);
        // 20 mrad off the path at knot 4: the segment into it stays below
        // 1.2 rad/s (limit π) but needs ≈ 46 rad/s² (limit 8) on the way.
        knots[4].q_rad[0] += 0.02;
        let r = reject_code(&knots, interpolation);
        assert_eq!(
            (r.code, r.knot, r.joint),
            (ErrorCode::AccelerationLimit, Some(4), Some(0)),
            "{interpolation:?}"
        );
        let config = ControllerConfig::ur5e_default();
        assert_eq!(r.limit, config.limits[0].acceleration_max_rad_s2);
        assert!(r.value > 4.0 * r.limit, "{r:?}");
        // 0.1 mrad off is within the limit and accepted.
        let mut near = sampled(min_jerk([0.1; 6], 0.5), 500_000, 50_000, interpolation);
        near[4].q_rad[0] += 1e-4;
        let (mut exec, _) = idle_executor();
        assert_eq!(
            send(&mut exec, header(9, interpolation), &near, 2000),
            Ok(())
        );
    }
}

#[test]
fn non_finite_values_non_monotonic_times_and_wrong_dof_are_refused() {
    let mut knots = good_knots();
    knots[3].qd_rad_s[2] = f32::NAN;
    let r = reject_code(&knots, Interpolation::Quintic);
    assert_eq!(
        (r.code, r.knot, r.joint),
        (ErrorCode::NonFinite, Some(3), Some(2))
    );

    let mut knots = good_knots();
    knots[6].t_us = knots[5].t_us;
    let r = reject_code(&knots, Interpolation::Quintic);
    assert_eq!((r.code, r.knot), (ErrorCode::NonMonotonicTime, Some(6)));

    let mut knots = good_knots();
    knots[0].t_us = 10;
    assert_eq!(
        reject_code(&knots, Interpolation::Quintic).code,
        ErrorCode::NonMonotonicTime
    );

    let mut knots = good_knots();
    knots[4].q_rad.pop();
    let r = reject_code(&knots, Interpolation::Quintic);
    assert_eq!((r.code, r.knot), (ErrorCode::DofMismatch, Some(4)));

    let mut knots = good_knots();
    knots[1].qdd_rad_s2.clear();
    assert_eq!(
        reject_code(&knots, Interpolation::Quintic).code,
        ErrorCode::MissingDerivative
    );
}

#[test]
fn a_refusal_in_a_later_message_drops_the_whole_trajectory() {
    let (mut exec, mut plant) = idle_executor();
    step(&mut exec, &mut plant, 1000);
    let mut knots = good_knots();
    knots[9].q_rad[0] = 100.0;
    exec.handle(
        0,
        HostMessage::TrajectoryBegin(header(4, Interpolation::Quintic)),
        2000,
    )
    .unwrap();
    send_knots(&mut exec, 4, &knots[..8], 0, 2000).unwrap();
    assert_eq!(exec.free_slots(), 248);
    let r = send_knots(&mut exec, 4, &knots[8..], 8, 2000).unwrap_err();
    assert_eq!(
        (r.code, r.knot, r.joint),
        (ErrorCode::PositionLimit, Some(9), Some(0))
    );
    assert_eq!(exec.phase(), Phase::Idle);
    assert_eq!(exec.free_slots(), 256);
    // Its id is gone: later knots of it are unknown.
    let r = send_knots(&mut exec, 4, &knots[..4], 0, 3000).unwrap_err();
    assert_eq!(r.code, ErrorCode::UnknownTrajectory);
}

#[test]
fn a_first_knot_away_from_the_current_command_is_refused() {
    let mut knots = good_knots();
    for k in &mut knots {
        k.q_rad[0] += 0.2;
    }
    let r = reject_code(&knots, Interpolation::Quintic);
    assert_eq!(
        (r.code, r.knot, r.joint),
        (ErrorCode::Discontinuous, Some(0), Some(0))
    );
}

#[test]
fn out_of_order_knots_and_a_wrong_count_are_refused() {
    let (mut exec, mut plant) = idle_executor();
    let knots = good_knots();
    exec.handle(
        0,
        HostMessage::TrajectoryBegin(header(5, Interpolation::Quintic)),
        1000,
    )
    .unwrap();
    send_knots(&mut exec, 5, &knots[..4], 0, 1000).unwrap();
    let r = send_knots(&mut exec, 5, &knots[4..8], 5, 1000).unwrap_err();
    assert_eq!(r.code, ErrorCode::KnotOutOfOrder);
    // A refused out-of-order message leaves the trajectory as it was.
    send_knots(&mut exec, 5, &knots[4..], 4, 1000).unwrap();
    let r = exec
        .handle(
            0,
            HostMessage::TrajectoryEnd {
                trajectory_id: 5,
                knot_count: 3,
            },
            1000,
        )
        .unwrap_err();
    assert_eq!(r.code, ErrorCode::KnotCountMismatch);
    assert_eq!(exec.phase(), Phase::Idle);
    step(&mut exec, &mut plant, 2000);
}

#[test]
fn speed_scale_half_runs_the_trajectory_clock_at_half_rate() {
    let (mut exec, mut plant) = idle_executor();
    exec.handle(0, HostMessage::SpeedScale { scale: 0.5 }, 500)
        .unwrap();
    let f = min_jerk(AMP, 1.0);
    send(
        &mut exec,
        header(6, Interpolation::Quintic),
        &good_knots(),
        1000,
    )
    .unwrap();
    for k in 0..=2100u64 {
        let now = 1000 + k * PERIOD_US;
        let sp = step(&mut exec, &mut plant, now);
        let reference = f((now - 1000) as f64 * 0.5e-6);
        for j in 0..6 {
            assert!((f64::from(sp.q_rad[j]) - reference[j][0]).abs() < 2e-5);
            assert!((f64::from(sp.qd_rad_s[j]) - 0.5 * reference[j][1]).abs() < 2e-3);
        }
    }
    assert_eq!(exec.stats().trajectories_done, 1);
}

#[test]
fn speed_changes_and_stop_along_the_path_stay_within_acceleration_limits() {
    let (mut exec, mut plant) = idle_executor();
    let config = ControllerConfig::ur5e_default();
    // A slower move so that the path itself leaves acceleration headroom.
    let amp = [1.5, -1.5, 1.5, 1.5, -1.5, 1.5];
    let f = min_jerk(amp, 2.0);
    let knots = sampled(&f, 2_000_000, 20_000, Interpolation::Quintic);
    send(&mut exec, header(8, Interpolation::Quintic), &knots, 1000).unwrap();
    let mut stopped = false;
    let mut last_q = Vec::new();
    for k in 0..3000u64 {
        let now = 1000 + k * PERIOD_US;
        if k == 300 {
            exec.handle(0, HostMessage::SpeedScale { scale: 0.3 }, now)
                .unwrap();
        }
        if k == 700 {
            exec.handle(0, HostMessage::SpeedScale { scale: 1.0 }, now)
                .unwrap();
        }
        if k == 1000 {
            exec.handle(0, HostMessage::Stop, now).unwrap();
        }
        let sp = step(&mut exec, &mut plant, now);
        for j in 0..6 {
            let a_max = config.limits[j].acceleration_max_rad_s2;
            assert!(
                sp.qdd_rad_s2[j].abs() <= a_max * 1.001,
                "tick {k} joint {j}: {}",
                sp.qdd_rad_s2[j]
            );
        }
        // Along the path: every joint at the same normalized progress.
        let p: Vec<f64> = (0..6)
            .map(|j| (f64::from(sp.q_rad[j]) - f64::from(HOME[j])) / amp[j])
            .collect();
        assert!(
            p.iter().all(|x| (x - p[0]).abs() < 1e-4),
            "off the path at tick {k}: {p:?}"
        );
        for e in events(&mut exec) {
            if let Event::Stopped { .. } = e {
                stopped = true;
                assert!(sp.qd_rad_s.iter().all(|v| v.abs() < 1e-3));
            }
        }
        if stopped {
            if last_q.is_empty() {
                last_q = sp.q_rad.to_vec();
            }
            assert_eq!(sp.q_rad.to_vec(), last_q, "holds after the stop");
        }
    }
    assert!(stopped);
    assert_eq!(exec.phase(), Phase::Idle);
    assert_eq!(exec.stats().trajectories_done, 0);
}

#[test]
fn a_replacement_takes_over_at_its_time_after_a_continuity_check() {
    let (mut exec, mut plant) = idle_executor();
    let f = min_jerk(AMP, 1.0);
    let knots = sampled(&f, 1_000_000, 50_000, Interpolation::Quintic);
    send(&mut exec, header(10, Interpolation::Quintic), &knots, 1000).unwrap();
    for k in 0..100u64 {
        step(&mut exec, &mut plant, 1000 + k * PERIOD_US);
    }
    // Replacement joining at path time 500 ms: it continues from the first
    // trajectory's state there and returns to HOME over 1.2 s (one cubic
    // segment, within the acceleration limits).
    let at = f(0.5);
    let g = move |t: f64| -> [[f64; 3]; 6] {
        let d = 1.2;
        let tau = (t / d).clamp(0.0, 1.0);
        // Cubic Hermite from (q, v) to (HOME, 0): evaluated in closed form.
        std::array::from_fn(|j| {
            let (p0, v0, p1) = (at[j][0], at[j][1], f64::from(HOME[j]));
            let h00 = 2.0 * tau.powi(3) - 3.0 * tau.powi(2) + 1.0;
            let h10 = tau.powi(3) - 2.0 * tau.powi(2) + tau;
            let h01 = -2.0 * tau.powi(3) + 3.0 * tau.powi(2);
            let dh00 = (6.0 * tau.powi(2) - 6.0 * tau) / d;
            let dh10 = 3.0 * tau.powi(2) - 4.0 * tau + 1.0;
            let dh01 = (-6.0 * tau.powi(2) + 6.0 * tau) / d;
            [
                h00 * p0 + h10 * d * v0 + h01 * p1,
                dh00 * p0 + dh10 * v0 + dh01 * p1,
                0.0,
            ]
        })
    };
    let replacement = sampled(g, 1_200_000, 1_200_000, Interpolation::Cubic);
    let mut h = header(11, Interpolation::Cubic);
    h.replace_at_us = Some(500_000);
    // A discontinuous replacement is refused and the first one runs on.
    let mut bad = replacement.clone();
    bad[0].q_rad[2] += 0.05;
    let r = send(&mut exec, h.clone(), &bad, 101_000).unwrap_err();
    assert_eq!((r.code, r.joint), (ErrorCode::Discontinuous, Some(2)));
    assert_eq!(exec.phase(), Phase::Running);
    send(&mut exec, h, &replacement, 101_000).unwrap();
    let mut switched = false;
    for k in 100..2000u64 {
        let now = 1000 + k * PERIOD_US;
        let sp = step(&mut exec, &mut plant, now);
        let path = (now - 1000) as f64 * 1e-6;
        let reference = if path < 0.5 { f(path) } else { g(path - 0.5) };
        for j in 0..6 {
            assert!(
                (f64::from(sp.q_rad[j]) - reference[j][0]).abs() < 1e-4,
                "tick {k} joint {j}"
            );
        }
        for e in events(&mut exec) {
            if let Event::TrajectoryStarted {
                trajectory_id: 11,
                controller_time_us,
            } = e
            {
                assert_eq!(controller_time_us, 501_000);
                switched = true;
            }
        }
    }
    assert!(switched);
    assert_eq!(exec.stats().trajectories_done, 1);
    assert_eq!(exec.phase(), Phase::Idle);
}

#[test]
fn telemetry_is_decimated_to_the_configured_period() {
    let (mut exec, mut plant) = idle_executor();
    let config = ballista_shared::message::Config {
        telemetry_period_us: 10_000,
        watchdog_ms: 200,
        underrun_margin_knots: 0,
    };
    exec.handle(0, HostMessage::Configure(config), 500).unwrap();
    let mut samples = Vec::new();
    for k in 1..=1000u64 {
        step(&mut exec, &mut plant, k * PERIOD_US);
        if let Some(t) = exec.take_telemetry() {
            samples.push(t.controller_time_us);
        }
    }
    assert_eq!(samples.len(), 100);
    assert!(samples.windows(2).all(|w| w[1] - w[0] == 10_000));
    // Configure is refused while a trajectory is armed or running.
    send(
        &mut exec,
        header(12, Interpolation::Quintic),
        &good_knots(),
        1_001_000,
    )
    .unwrap();
    let r = exec
        .handle(0, HostMessage::Configure(Default::default()), 1_001_000)
        .unwrap_err();
    assert_eq!(r.code, ErrorCode::WrongPhase);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

    /// Any single out-of-limit value anywhere is refused, naming its knot,
    /// its joint and the limit; nothing is buffered.
    #[test]
    fn any_single_limit_violation_is_refused_and_named(
        knot in 0usize..21, joint in 0usize..6, field in 0usize..3, sign in proptest::bool::ANY, excess in 0.01f32..5.0,
    ) {
        let config = ControllerConfig::ur5e_default();
        let l = config.limits[joint];
        let mut knots = good_knots();
        let s = if sign { 1.0 } else { -1.0 };
        let (code, value, limit) = match field {
            0 => {
                let bound = if sign { l.position_max_rad } else { l.position_min_rad };
                (ErrorCode::PositionLimit, bound + s * excess, bound)
            }
            1 => (ErrorCode::VelocityLimit, s * (l.velocity_max_rad_s + excess), l.velocity_max_rad_s),
            _ => (ErrorCode::AccelerationLimit, s * (l.acceleration_max_rad_s2 + excess), l.acceleration_max_rad_s2),
        };
        match field {
            0 => knots[knot].q_rad[joint] = value,
            1 => knots[knot].qd_rad_s[joint] = value,
            _ => knots[knot].qdd_rad_s2[joint] = value,
        }
        let (mut exec, mut plant) = idle_executor();
        step(&mut exec, &mut plant, 1000);
        let r = send(&mut exec, header(30, Interpolation::Quintic), &knots, 2000).unwrap_err();
        // A first knot far off the current command is refused as a jump first.
        if !(knot == 0 && field == 0) {
            proptest::prop_assert_eq!(r.code, code);
            proptest::prop_assert_eq!((r.knot, r.joint), (Some(knot as u32), Some(joint as u8)));
            proptest::prop_assert_eq!((r.value, r.limit), (value, limit));
        }
        proptest::prop_assert_eq!(exec.phase(), Phase::Idle);
        proptest::prop_assert_eq!(exec.free_slots(), 256);
    }

    /// Any cubic or quintic segment shorter than half the servo period is
    /// refused, naming its knot, its length and the minimum, whatever its
    /// knots hold; nothing is buffered.
    #[test]
    fn any_segment_shorter_than_half_a_servo_period_is_refused_and_named(
        knot in 1usize..21, dt_us in 1u32..500, cubic in proptest::bool::ANY,
    ) {
        let mut knots = good_knots();
        knots[knot].t_us = knots[knot - 1].t_us + dt_us;
        let interpolation = if cubic { Interpolation::Cubic } else { Interpolation::Quintic };
        let (mut exec, mut plant) = idle_executor();
        step(&mut exec, &mut plant, 1000);
        let r = send(&mut exec, header(34, interpolation), &knots, 2000).unwrap_err();
        proptest::prop_assert_eq!(r.code, ErrorCode::SegmentTooShort);
        proptest::prop_assert_eq!((r.knot, r.joint), (Some(knot as u32), None));
        proptest::prop_assert_eq!((r.value, r.limit), (dt_us as f32, 500.0));
        proptest::prop_assert_eq!(exec.phase(), Phase::Idle);
        proptest::prop_assert_eq!(exec.free_slots(), 256);
    }
}

#[test]
fn a_telemetry_period_beyond_a_minute_is_refused_and_changes_nothing() {
    let (mut exec, _plant) = idle_executor();
    let before = exec.config().clone();
    for period in [u32::MAX, 60_000_001] {
        let config = ballista_shared::message::Config {
            telemetry_period_us: period,
            watchdog_ms: 900,
            underrun_margin_knots: 3,
        };
        let r = exec
            .handle(0, HostMessage::Configure(config), 500)
            .unwrap_err();
        assert_eq!(r.code, ErrorCode::InvalidParameter, "{period}");
        assert_eq!(r.limit, 60_000_000.0);
        assert_eq!(exec.config(), &before, "{period}");
    }
    // The longest allowed period works: one sample a minute.
    let config = ballista_shared::message::Config {
        telemetry_period_us: 60_000_000,
        watchdog_ms: 900,
        underrun_margin_knots: 3,
    };
    exec.handle(0, HostMessage::Configure(config), 500).unwrap();
    assert_eq!(exec.config().telemetry_period_us, 60_000_000);
}

/// One quintic segment of 0.5 s on joint 0, from HOME with speed `v0_rad_s`
/// and acceleration `a0_rad_s2` to `dp_rad` further at rest; the other
/// joints stay at HOME.
fn one_segment(v0_rad_s: f32, a0_rad_s2: f32, dp_rad: f32) -> Vec<Knot> {
    segment_on(0, 500_000, v0_rad_s, a0_rad_s2, dp_rad)
}

/// One quintic segment of `t_us` on `joint`, as [`one_segment`].
fn segment_on(joint: usize, t_us: u32, v0_rad_s: f32, a0_rad_s2: f32, dp_rad: f32) -> Vec<Knot> {
    let rest = joint_vector(&[0.0; 6]);
    let mut k0 = Knot {
        t_us: 0,
        q_rad: joint_vector(&HOME),
        qd_rad_s: rest.clone(),
        qdd_rad_s2: rest.clone(),
    };
    k0.qd_rad_s[joint] = v0_rad_s;
    k0.qdd_rad_s2[joint] = a0_rad_s2;
    let mut k1 = Knot {
        t_us,
        q_rad: joint_vector(&HOME),
        qd_rad_s: rest.clone(),
        qdd_rad_s2: rest,
    };
    k1.q_rad[joint] += dp_rad;
    vec![k0, k1]
}

/// Sends `knots` to an executor idle at HOME under `config`.
fn send_under(config: ControllerConfig, knots: &[Knot]) -> Result<(), Reject> {
    let mut exec = Executor::new(config);
    let mut plant = Plant::at(&HOME);
    step(&mut exec, &mut plant, 0);
    send(&mut exec, header(9, Interpolation::Quintic), knots, 1000)
}

#[test]
fn a_position_overshoot_between_sample_points_is_refused_at_its_peak() {
    // Leaving at 0.6 rad/s and −4 rad/s², ending 0.15 rad lower at rest:
    // the segment rises to 30.40 mrad above HOME at s = 0.186 of it; at the
    // eighths of the segment (where the check used to sample) it reaches
    // only 26.90 mrad. With the limit at 28.5 mrad, sampling passed it.
    let knots = one_segment(0.6, -4.0, -0.15);
    let mut config = ControllerConfig::ur5e_default();
    config.limits[0].position_max_rad = HOME[0] + 0.0285;
    let r = send_under(config.clone(), &knots).unwrap_err();
    assert_eq!(
        (r.code, r.knot, r.joint),
        (ErrorCode::PositionLimit, Some(1), Some(0))
    );
    assert!((r.value - 0.030_400).abs() < 2e-6, "{r:?}");
    assert_eq!(r.limit, HOME[0] + 0.0285);
    // Above the peak, it passes.
    config.limits[0].position_max_rad = HOME[0] + 0.0305;
    assert_eq!(send_under(config, &knots), Ok(()));
}

#[test]
fn a_speed_peak_between_sample_points_is_refused_at_its_peak() {
    // Leaving at −0.1 rad/s and 7 rad/s², back at the start at rest: the
    // speed peaks at 0.17429 rad/s at s = 0.183; at the eighths only
    // 0.15293. A limit of 0.155 rad/s (0.16275 with the 5 % allowance)
    // passed the sampled check.
    let knots = one_segment(-0.1, 7.0, 0.0);
    let mut config = ControllerConfig::ur5e_default();
    config.limits[0].velocity_max_rad_s = 0.155;
    let r = send_under(config.clone(), &knots).unwrap_err();
    assert_eq!(
        (r.code, r.knot, r.joint),
        (ErrorCode::VelocityLimit, Some(1), Some(0))
    );
    assert!((r.value - 0.174_286).abs() < 2e-5, "{r:?}");
    // A limit whose 5 % allowance covers the peak passes.
    config.limits[0].velocity_max_rad_s = 0.167;
    assert_eq!(send_under(config, &knots), Ok(()));
}

#[test]
fn a_segment_that_comes_to_rest_at_a_position_limit_is_accepted() {
    // Two seconds from HOME to 1 rad further, at rest at the limit, in two
    // 1 s segments: the end is a stationary point exactly at the limit
    // (evaluated from that end, so no rounding puts it beyond).
    let amp = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let knots = sampled(
        min_jerk(amp, 2.0),
        2_000_000,
        1_000_000,
        Interpolation::Quintic,
    );
    let mut config = ControllerConfig::ur5e_default();
    config.limits[0].position_max_rad = knots.last().unwrap().q_rad[0];
    assert_eq!(send_under(config.clone(), &knots), Ok(()));
    // A hair lower and the last knot itself is over it.
    config.limits[0].position_max_rad -= 1e-4;
    let r = send_under(config, &knots).unwrap_err();
    assert_eq!((r.code, r.knot), (ErrorCode::PositionLimit, Some(2)));
}

#[test]
fn a_small_real_overshoot_on_a_long_segment_is_refused() {
    // Four seconds from HOME on joint 1, leaving at −0.02 rad/s and
    // +4 rad/s² for 3 rad further at rest: the segment first dips
    // 50.1 µrad below its start, at 5 ms. With the lower limit at the
    // start that is a real excursion beyond it, which an allowance sized
    // from the whole segment's terms (78 µrad) would have let through.
    let knots = segment_on(1, 4_000_000, -0.02, 4.0, 3.0);
    let mut config = ControllerConfig::ur5e_default();
    config.limits[1].position_min_rad = HOME[1];
    let r = send_under(config.clone(), &knots).unwrap_err();
    assert_eq!(
        (r.code, r.knot, r.joint),
        (ErrorCode::PositionLimit, Some(1), Some(1))
    );
    assert!((r.value - (HOME[1] - 50.13e-6)).abs() < 1e-6, "{r:?}");
    // With room for the dip it passes.
    config.limits[1].position_min_rad = HOME[1] - 60e-6;
    assert_eq!(send_under(config, &knots), Ok(()));
}

#[test]
fn a_speed_step_in_a_segment_shorter_than_half_a_servo_period_is_refused() {
    use ballista_shared::segment::{segment_acceleration_bound, segment_extremes, SegmentEnd};
    // From rest to 0.3 rad/s on joint 2 in 200 ms, then back to rest 1 µs
    // later (0.15 µrad on): a step of speed the servo would see whole.
    let rest = joint_vector(&[0.0; 6]);
    let moving = |t_us: u32, dq: f32, v: f32| {
        let mut k = Knot {
            t_us,
            q_rad: joint_vector(&HOME),
            qd_rad_s: rest.clone(),
            qdd_rad_s2: rest.clone(),
        };
        k.q_rad[2] += dq;
        k.qd_rad_s[2] = v;
        k
    };
    let step_after = |dt_us: u32| {
        vec![
            moving(0, 0.0, 0.0),
            moving(200_000, 0.05, 0.3),
            moving(200_000 + dt_us, 0.05 + 0.15e-6 * dt_us as f32, 0.0),
        ]
    };
    let knots = step_after(1);
    // The acceleration check alone would let it through: over 1 µs the f32
    // rounding allowance (6·|q|·ε/T²) exceeds the step's peak.
    let end = |k: &Knot| SegmentEnd {
        q_rad: k.q_rad[2],
        qd_rad_s: k.qd_rad_s[2],
        qdd_rad_s2: k.qdd_rad_s2[2],
    };
    let peak = segment_extremes(Interpolation::Quintic, 1e-6, end(&knots[1]), end(&knots[2]))
        .qdd_peak_rad_s2;
    let limit = ControllerConfig::ur5e_default().limits[2].acceleration_max_rad_s2;
    let bound = segment_acceleration_bound(limit, 1e-6, knots[1].q_rad[2], knots[2].q_rad[2]);
    assert!(peak > 1e5 && peak <= bound, "peak {peak}, bound {bound}");
    let (mut exec, mut plant) = idle_executor();
    step(&mut exec, &mut plant, 1000);
    let r = send(&mut exec, header(31, Interpolation::Quintic), &knots, 2000).unwrap_err();
    assert_eq!(
        (r.code, r.knot, r.value, r.limit),
        (ErrorCode::SegmentTooShort, Some(2), 1.0, 500.0)
    );
    assert_eq!(exec.phase(), Phase::Idle);
    assert_eq!(exec.free_slots(), 256);
    // At half a servo period the duration passes and the acceleration check
    // refuses the step by itself.
    let r = send(
        &mut exec,
        header(32, Interpolation::Quintic),
        &step_after(500),
        3000,
    )
    .unwrap_err();
    assert_eq!((r.code, r.knot), (ErrorCode::AccelerationLimit, Some(2)));
    // Linear segments change speed at their knots by design: not held to it.
    let linear: Vec<Knot> = step_after(1)
        .into_iter()
        .map(|k| Knot {
            qd_rad_s: Default::default(),
            qdd_rad_s2: Default::default(),
            ..k
        })
        .collect();
    assert_eq!(
        send(&mut exec, header(33, Interpolation::Linear), &linear, 4000),
        Ok(())
    );
}

// ----------------------------------------------------------------------
// Knot intake in three steps (a board's tick preempts the check)
// ----------------------------------------------------------------------

/// A trajectory of 301 knots being streamed: the first 256 fill the
/// buffer, which starts it, and 30 ticks later it runs with 6 slots free
/// (now 31 ms).
fn streaming() -> (Executor, Plant, Vec<Knot>) {
    let (mut exec, mut plant) = idle_executor();
    let knots = sampled(min_jerk(AMP, 1.5), 1_500_000, 5_000, Interpolation::Quintic);
    assert_eq!(knots.len(), 301);
    exec.handle(
        0,
        HostMessage::TrajectoryBegin(header(7, Interpolation::Quintic)),
        1000,
    )
    .unwrap();
    send_knots(&mut exec, 7, &knots[..256], 0, 1000).unwrap();
    for k in 1..=30 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    assert_eq!(exec.phase(), Phase::Running);
    assert_eq!(exec.free_slots(), 5);
    (exec, plant, knots)
}

#[test]
fn ticks_between_a_knot_check_and_its_commit_keep_it_valid() {
    let (mut exec, mut plant, knots) = streaming();
    let intake = exec.prepare_knots(7, 256, 4).unwrap();
    // Ticks that consume knots and move the arm meanwhile (what the
    // board's SysTick does while its main loop checks).
    for k in 31..=60 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    let free_before = exec.free_slots();
    assert!(free_before > 5, "the ticks consumed knots");
    let checked = intake.check(&knots[256..260]);
    assert!(checked.is_ok(), "{checked:?}");
    exec.commit_knots(&intake, checked, &knots[256..260], 60 * PERIOD_US)
        .unwrap();
    assert_eq!(exec.free_slots(), free_before - 4);
    // The rest arrives the usual way, as room frees, and the trajectory
    // completes.
    let mut k = 61;
    let mut sent = 260;
    while sent < knots.len() {
        let n = 4.min(knots.len() - sent);
        if usize::from(exec.free_slots()) >= n {
            send_knots(
                &mut exec,
                7,
                &knots[sent..sent + n],
                sent as u32,
                k * PERIOD_US,
            )
            .unwrap();
            sent += n;
        } else {
            step(&mut exec, &mut plant, k * PERIOD_US);
            k += 1;
        }
    }
    exec.handle(
        0,
        HostMessage::TrajectoryEnd {
            trajectory_id: 7,
            knot_count: knots.len() as u32,
        },
        k * PERIOD_US,
    )
    .unwrap();
    for k in k..1700 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    let ev = events(&mut exec);
    assert!(
        ev.iter().any(|e| matches!(
            e,
            Event::TrajectoryDone {
                trajectory_id: 7,
                ..
            }
        )),
        "{ev:?}"
    );
    assert!(
        !ev.iter().any(|e| matches!(e, Event::Underrun { .. })),
        "{ev:?}"
    );
}

#[test]
fn a_knot_check_prepared_before_an_estop_commits_nothing_and_the_retry_is_refused() {
    let (mut exec, _plant, knots) = streaming();
    let intake = exec.prepare_knots(7, 256, 4).unwrap();
    let checked = intake.check(&knots[256..260]);
    assert!(checked.is_ok(), "{checked:?}");
    // An e-stop lands between the check and its commit: the trajectory is
    // dropped.
    exec.handle(0, HostMessage::EStop, 31 * PERIOD_US).unwrap();
    let free = exec.free_slots();
    assert_eq!(
        exec.commit_knots(&intake, checked, &knots[256..260], 31 * PERIOD_US),
        Err(CommitError::Stale)
    );
    assert_eq!(exec.free_slots(), free, "nothing buffered");
    assert_eq!(exec.phase(), Phase::Faulted);
    // Prepared again, the knots name a trajectory that is gone.
    let again = exec.prepare_knots(7, 256, 4).unwrap_err();
    assert_eq!(again.code, ErrorCode::UnknownTrajectory);
}

#[test]
fn a_knot_check_prepared_for_a_trajectory_since_begun_again_is_stale() {
    let (mut exec, mut plant) = idle_executor();
    let knots = sampled(
        min_jerk(AMP, 1.5),
        1_500_000,
        20_000,
        Interpolation::Quintic,
    );
    let begin = |exec: &mut Executor| {
        exec.handle(
            0,
            HostMessage::TrajectoryBegin(header(7, Interpolation::Quintic)),
            2000,
        )
        .unwrap();
        send_knots(exec, 7, &knots[..8], 0, 2000).unwrap();
    };
    begin(&mut exec);
    let intake = exec.prepare_knots(7, 8, 4).unwrap();
    // The armed trajectory is stopped and another with the same id begins
    // and takes its first 8 knots: the same id, index and room, but not
    // the trajectory the check was prepared for.
    exec.handle(0, HostMessage::Stop, 2000).unwrap();
    step(&mut exec, &mut plant, 2000);
    begin(&mut exec);
    let checked = intake.check(&knots[8..12]);
    assert!(checked.is_ok(), "{checked:?}");
    assert_eq!(
        exec.commit_knots(&intake, checked, &knots[8..12], 2000),
        Err(CommitError::Stale)
    );
    // Prepared anew, the same knots go in.
    let intake = exec.prepare_knots(7, 8, 4).unwrap();
    let checked = intake.check(&knots[8..12]);
    exec.commit_knots(&intake, checked, &knots[8..12], 2000)
        .unwrap();
}

#[test]
fn a_refused_knot_check_drops_the_trajectory_at_commit() {
    let (mut exec, _plant, knots) = streaming();
    let mut bad = knots[256..260].to_vec();
    bad[2].qd_rad_s[3] = 9.0;
    let intake = exec.prepare_knots(7, 256, 4).unwrap();
    let checked = intake.check(&bad);
    let reject = *checked.as_ref().unwrap_err();
    assert_eq!((reject.knot, reject.joint), (Some(258), Some(3)));
    assert_eq!(
        exec.commit_knots(&intake, checked, &bad, 31 * PERIOD_US),
        Err(CommitError::Refused(reject))
    );
    // Moving, so a controlled stop off the path; its knots are gone.
    assert_eq!(exec.phase(), Phase::Stopping);
    assert_eq!(exec.free_slots(), 256);
}

#[test]
fn a_replacement_check_prepared_before_its_switch_time_is_stale_after_it() {
    let (mut exec, mut plant) = idle_executor();
    let knots = sampled(
        min_jerk(AMP, 1.0),
        1_000_000,
        50_000,
        Interpolation::Quintic,
    );
    send(&mut exec, header(10, Interpolation::Quintic), &knots, 1000).unwrap();
    for k in 1..=100u64 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    let mut h = header(11, Interpolation::Quintic);
    h.replace_at_us = Some(150_000);
    exec.handle(0, HostMessage::TrajectoryBegin(h), 100 * PERIOD_US)
        .unwrap();
    // Knot 0 of the replacement is to join the running trajectory at
    // 150 ms; its check is prepared, and the switch time passes before the
    // commit, with nothing buffered: the replacement underruns and goes.
    let intake = exec.prepare_knots(11, 0, 1).unwrap();
    for k in 101..=160u64 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    assert!(events(&mut exec).iter().any(|e| matches!(
        e,
        Event::Underrun {
            trajectory_id: 11,
            ..
        }
    )));
    let joined = sampled(min_jerk(AMP, 1.0), 150_000, 150_000, Interpolation::Quintic);
    let checked = intake.check(&joined[1..]);
    let free = exec.free_slots();
    assert_eq!(
        exec.commit_knots(&intake, checked, &joined[1..], 160 * PERIOD_US),
        Err(CommitError::Stale)
    );
    assert_eq!(exec.free_slots(), free);
    assert_eq!(
        exec.prepare_knots(11, 0, 1).unwrap_err().code,
        ErrorCode::UnknownTrajectory
    );
    assert_eq!(exec.phase(), Phase::Running, "the first trajectory runs on");
}

#[test]
fn after_an_estop_no_trajectory_begins_before_the_next_measurement() {
    let (mut exec, mut plant) = idle_executor();
    exec.handle(0, HostMessage::EStop, 2000).unwrap();
    exec.handle(0, HostMessage::ResetFault, 2000).unwrap();
    // The e-stop's next measurement becomes the held command: until it
    // comes, a first knot has nothing to be checked against.
    let begin = HostMessage::TrajectoryBegin(header(12, Interpolation::Quintic));
    let r = exec.handle(0, begin.clone(), 2000).unwrap_err();
    assert_eq!(r.code, ErrorCode::WrongPhase);
    // The arm drifted 0.2 rad on joint 0 meanwhile: that is the command now.
    plant.offset[0] = 0.2;
    step(&mut exec, &mut plant, 3000);
    exec.handle(0, begin, 3000).unwrap();
    let at_old = knot(0, &HOME, &[0.0; 6], &[0.0; 6]);
    let intake = exec.prepare_knots(12, 0, 1).unwrap();
    let r = intake.check(&[at_old]).unwrap_err();
    assert_eq!((r.code, r.joint), (ErrorCode::Discontinuous, Some(0)));
}

#[test]
fn a_message_stamped_before_the_last_tick_counts_from_the_last_tick() {
    let (mut exec, mut plant) = idle_executor();
    for k in 1..=50u64 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    // Stamped at 30 ms by a shell whose tick ran on to 50 ms meanwhile: a
    // start at 40 ms lies in the executor's past.
    let mut h = header(13, Interpolation::Quintic);
    h.start = StartTime::AtControllerTime(40_000);
    let r = exec
        .handle(0, HostMessage::TrajectoryBegin(h), 30_000)
        .unwrap_err();
    assert_eq!((r.code, r.limit), (ErrorCode::StartInPast, 50_000.0));
}

#[test]
fn the_first_knot_is_checked_against_the_held_command() {
    let (mut exec, _plant) = idle_executor();
    exec.handle(
        0,
        HostMessage::TrajectoryBegin(header(8, Interpolation::Quintic)),
        1000,
    )
    .unwrap();
    let mut far = knot(0, &HOME, &[0.0; 6], &[0.0; 6]);
    far.q_rad[1] += 0.5;
    let intake = exec.prepare_knots(8, 0, 1).unwrap();
    let reject = intake.check(&[far]).unwrap_err();
    assert_eq!(reject.code, ErrorCode::Discontinuous);
    assert_eq!((reject.knot, reject.joint), (Some(0), Some(1)));
}

#[test]
fn a_check_commits_only_the_intake_it_was_made_for() {
    let (mut exec, mut plant, knots) = streaming();
    let first = exec.prepare_knots(7, 256, 4).unwrap();
    let second = exec.prepare_knots(7, 256, 4).unwrap();
    // The same trajectory, index and count: interchangeable.
    let checked = first.check(&knots[256..260]);
    exec.commit_knots(&second, checked, &knots[256..260], 31 * PERIOD_US)
        .unwrap();
    // A check made for knot 256 cannot commit knots 260..264.
    let stale = first.check(&knots[256..260]);
    for k in 31..=60 {
        step(&mut exec, &mut plant, k * PERIOD_US);
    }
    let next = exec.prepare_knots(7, 260, 4).unwrap();
    let free = exec.free_slots();
    assert_eq!(
        exec.commit_knots(&next, stale, &knots[260..264], 60 * PERIOD_US),
        Err(CommitError::Stale)
    );
    assert_eq!(exec.free_slots(), free);
}

/// An executor built in place (as the board builds it in its static), in
/// memory filled with a pattern first, runs a trajectory tick for tick as
/// one from `new` does, telemetry and events included. And it refuses an
/// invalid configuration with the same typed error as `try_new`.
#[test]
fn an_executor_built_in_place_in_dirty_memory_behaves_as_a_new_one() {
    use std::mem::MaybeUninit;
    let mut slot: Box<MaybeUninit<Executor>> = Box::new(MaybeUninit::uninit());
    // SAFETY: any byte pattern may be written into a MaybeUninit.
    unsafe {
        std::ptr::write_bytes(
            slot.as_mut_ptr().cast::<u8>(),
            0xA5,
            std::mem::size_of::<Executor>(),
        )
    };
    let in_place = Executor::init(&mut slot, ControllerConfig::ur5e_default()).unwrap();
    let mut new = Executor::new(ControllerConfig::ur5e_default());
    let (mut plant_a, mut plant_b) = (Plant::at(&HOME), Plant::at(&HOME));
    let knots = good_knots();
    let telemetry = ballista_shared::message::Config {
        telemetry_period_us: 8_000,
        watchdog_ms: 200,
        underrun_margin_knots: 0,
    };
    for (exec, plant) in [(&mut *in_place, &mut plant_a), (&mut new, &mut plant_b)] {
        step(exec, plant, 0);
        exec.handle(0, HostMessage::Configure(telemetry.clone()), 0)
            .unwrap();
        send(exec, header(3, Interpolation::Quintic), &knots, 1000).unwrap();
    }
    let mut telemetry_seen = 0;
    for k in 1..1300u64 {
        let now = k * PERIOD_US;
        let a = step(in_place, &mut plant_a, now);
        let b = step(&mut new, &mut plant_b, now);
        assert_eq!(a, b, "tick {k}");
        assert_eq!(events(in_place), events(&mut new), "tick {k}");
        let t = in_place.take_telemetry();
        telemetry_seen += usize::from(t.is_some());
        assert_eq!(t, new.take_telemetry(), "tick {k}");
    }
    assert_eq!(in_place.stats(), new.stats());
    assert!(telemetry_seen > 100);
    assert_eq!(in_place.stats().trajectories_done, 1);
    // SAFETY: `init` returned Ok; dropped once (a MaybeUninit never drops
    // its contents: the planner's buffers would leak).
    unsafe { slot.assume_init_drop() };

    let mut bad = ControllerConfig::ur5e_default();
    bad.servo_period_us = 0;
    let mut slot: MaybeUninit<Executor> = MaybeUninit::uninit();
    assert_eq!(
        Executor::init(&mut slot, bad.clone()).err(),
        Executor::try_new(bad).err()
    );
}
