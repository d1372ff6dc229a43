//! Throw planning: ballistics against closed forms, whole throws that land
//! on target within the limits, release events, CSV throws, errors.

#![allow(clippy::needless_range_loop)]

use ballista_host::robot::UrModel;
use ballista_host::throw::{plan_throw, Flight, ThrowError, ThrowSettings};
use nalgebra::{Point3, Vector3};

const HOME: [f64; 6] = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];

#[test]
fn vacuum_range_on_flat_ground_is_v_squared_sin_2theta_over_g() {
    let f = Flight::default();
    for (v, deg) in [(3.0, 45.0f64), (5.0, 30.0), (4.0, 60.0)] {
        let th = deg.to_radians();
        let v0 = Vector3::new(v * th.cos(), 0.0, v * th.sin());
        let (p, t) = f.landing(&Point3::origin(), &v0, 0.0).unwrap();
        let range = v * v * (2.0 * th).sin() / f.g_m_s2;
        assert!((p.x - range).abs() < 1e-12 && p.y.abs() < 1e-15);
        assert!((t - 2.0 * v * th.sin() / f.g_m_s2).abs() < 1e-12);
    }
}

#[test]
fn drag_model_matches_the_closed_form_fall_time_with_quadratic_drag() {
    // Dropped from rest: z(t) = h − (v_t²/g)·ln cosh(g t / v_t), v_t = √(g/k).
    let f = Flight {
        g_m_s2: 9.81,
        drag_per_m: 0.05,
    };
    let h = 20.0;
    let vt = (f.g_m_s2 / f.drag_per_m).sqrt();
    let expected = vt / f.g_m_s2 * (h * f.g_m_s2 / (vt * vt)).exp().acosh();
    let (_, t) = f
        .landing(&Point3::new(0.0, 0.0, h), &Vector3::zeros(), 0.0)
        .unwrap();
    assert!((t - expected).abs() < 1e-6, "{t} vs {expected}");
}

#[test]
fn speed_to_hit_lands_on_the_target_with_and_without_drag() {
    let p0 = Point3::new(0.3, 0.1, 0.8);
    let target = Point3::new(2.5, 1.0, 0.0);
    for drag in [0.0, 0.02] {
        let f = Flight {
            g_m_s2: 9.81,
            drag_per_m: drag,
        };
        let (v, dir) = f.speed_to_hit(&p0, &target, 40f64.to_radians()).unwrap();
        let (p, _) = f.landing(&p0, &(dir * v), 0.0).unwrap();
        assert!((p - target).norm() < 1e-5, "drag {drag}: landed at {p}");
    }
}

#[test]
fn planned_throw_lands_on_target_within_limits_and_releases_on_the_trajectory() {
    let robot = UrModel::Ur5e.robot();
    let target = Point3::new(0.9, 0.3, 0.0);
    let settings = ThrowSettings::default();
    let plan = plan_throw(&robot, &HOME, &target, &settings).unwrap();
    assert!(
        plan.landing_error_m < 1e-3,
        "landing error {} m",
        plan.landing_error_m
    );
    let release = plan.trajectory.release.clone().unwrap();
    let [t_w, t_r, t_end] = plan.phases_s;
    assert!(0.0 <= t_w && t_w < t_r && t_r < t_end);
    assert_eq!(release.t_s, t_r);
    assert!(t_r >= settings.lead_s);
    // Knots start at home and end at rest.
    let first = &plan.trajectory.knots[0];
    let last = plan.trajectory.knots.last().unwrap();
    for j in 0..6 {
        assert!((first.q[j] - HOME[j]).abs() < 1e-9);
        assert!(last.qd[j].abs() < 1e-9);
    }
    // The end on its whole µs, as the wire sends it.
    assert_eq!(last.t_s, t_end);
    assert_eq!(plan.trajectory.duration_s, t_end);
    assert!((t_r * 1e6 - (t_r * 1e6).round()).abs() < 1e-6, "{t_r}");
    // The release state sits exactly on a knot.
    let on = plan
        .trajectory
        .knots
        .iter()
        .find(|k| k.t_s == t_r)
        .expect("knot at release");
    for j in 0..6 {
        assert!((on.q[j] - release.q_rad[j]).abs() < 1e-12);
    }
    assert!(plan.limit_usage.velocity <= 1.0 + 1e-6);
    // Independent of the Jacobian: TCP velocity by central differences of FK
    // along the knots' motion gives the same landing point within 1 cm.
    let knots = &plan.trajectory.knots;
    let k = knots.iter().position(|k| k.t_s >= t_r).unwrap();
    let (a, b) = (&knots[k - 1], &knots[k + 1]);
    let pa = robot.fk_tcp(&a.q).unwrap().translation.vector;
    let pb = robot.fk_tcp(&b.q).unwrap().translation.vector;
    let v_fd = (pb - pa) / (b.t_s - a.t_s);
    let v = Vector3::from(plan.release_state.tcp_velocity_m_s);
    assert!((v_fd - v).norm() < 0.02 * v.norm(), "{v_fd} vs {v}");
}

#[test]
fn throws_with_drag_still_land_on_target() {
    let robot = UrModel::Ur5e.robot();
    let settings = ThrowSettings {
        flight: Flight {
            g_m_s2: 9.81,
            drag_per_m: 0.03,
        },
        ..ThrowSettings::default()
    };
    let target = Point3::new(-0.5, 0.7, -0.1);
    let plan = plan_throw(&robot, &HOME, &target, &settings).unwrap();
    assert!(plan.landing_error_m < 1e-3, "{}", plan.landing_error_m);
}

#[test]
fn unreachable_targets_and_bad_input_are_rejected_with_reasons() {
    let robot = UrModel::Ur5e.robot();
    let s = ThrowSettings::default();
    let err = plan_throw(&robot, &HOME, &Point3::new(40.0, 0.0, 0.0), &s).unwrap_err();
    assert!(matches!(err, ThrowError::Unreachable { .. }), "{err}");
    assert!(err.to_string().contains("unreachable"));
    // Straight above the arm, out of every arc: said as such, not as an
    // infinite share of the speed limit.
    let err = plan_throw(&robot, &HOME, &Point3::new(0.05, 0.0, 30.0), &s).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, ThrowError::NoRelease { .. }), "{err}");
    assert!(
        text.contains("unreachable") && !text.contains("inf"),
        "{text}"
    );
    let err = plan_throw(&robot, &HOME, &Point3::new(f64::NAN, 0.0, 0.0), &s).unwrap_err();
    assert!(matches!(err, ThrowError::BadTarget(_)));
    let err = plan_throw(&robot, &HOME[..5], &Point3::new(1.5, 0.0, 0.0), &s).unwrap_err();
    assert!(err.to_string().contains("start configuration"), "{err}");
}

/// A synthetic "learned" throw: a cosine-ramped joint motion over 1.5 s at
/// 100 Hz written as TCP poses, release ramping 0 → 1 between 0.9 and 1.1 s.
fn demo_csv(robot: &ballista_host::robot::Robot) -> (String, impl Fn(f64) -> [f64; 6]) {
    let q0 = [0.0, -1.9, 1.8, -1.4, -1.57, 0.0];
    let q1 = [0.5, -1.2, 0.9, -1.0, -1.57, 0.3];
    let q_at = move |t: f64| -> [f64; 6] {
        let w = (1.0 - (std::f64::consts::PI * t / 1.5).cos()) / 2.0;
        std::array::from_fn(|j| q0[j] + (q1[j] - q0[j]) * w)
    };
    let mut text = String::from("time_s,x,y,z,qx,qy,qz,qw,release\n");
    for k in 0..=150 {
        let t = k as f64 / 100.0;
        let p = robot.fk_tcp(&q_at(t)).unwrap();
        let (v, r) = (p.translation.vector, p.rotation.quaternion());
        let release = ((t - 0.9) / 0.2).clamp(0.0, 1.0);
        text += &format!(
            "{t},{},{},{},{},{},{},{},{release}\n",
            v.x, v.y, v.z, r.i, r.j, r.k, r.w
        );
    }
    (text, q_at)
}

#[test]
fn csv_throw_releases_where_the_signal_crosses_one_half() {
    use ballista_host::throw::{parse_throw_csv, plan_csv_throw, CsvThrowSettings};
    let robot = UrModel::Ur5e.robot();
    let (text, q_at) = demo_csv(&robot);
    let samples = parse_throw_csv(&text).unwrap();
    assert_eq!(samples.len(), 151);
    let plan = plan_csv_throw(&robot, &samples, &q_at(0.0), &CsvThrowSettings::default()).unwrap();
    assert!((plan.release_demo_t_s - 1.0).abs() < 1e-12);
    assert!(
        plan.stretched,
        "demo slower than the limits: stretched to its duration"
    );
    assert!((plan.trajectory.duration_s - 1.5).abs() < 1e-9);
    // The executed release pose is the demo's pose at t = 1.0 s.
    let demo_release = robot.fk_tcp(&q_at(1.0)).unwrap().translation.vector;
    let ours = Vector3::from(plan.release_state.tcp_m);
    assert!(
        (ours - demo_release).norm() < 1e-4,
        "{ours} vs {demo_release}"
    );
    // Landing prediction agrees with a finite-difference release velocity.
    let release = plan.trajectory.release.clone().unwrap();
    let knots = &plan.trajectory.knots;
    let k = knots.iter().position(|k| k.t_s >= release.t_s).unwrap();
    let (a, b) = (&knots[k - 1], &knots[k + 1]);
    let v_fd = (robot.fk_tcp(&b.q).unwrap().translation.vector
        - robot.fk_tcp(&a.q).unwrap().translation.vector)
        / (b.t_s - a.t_s);
    let (landing_fd, _) = Flight::default()
        .landing(&Point3::from(ours), &v_fd, 0.0)
        .unwrap();
    let landing = Point3::from(plan.predicted_landing_m);
    assert!(
        (landing - landing_fd).norm() < 0.01,
        "{landing} vs {landing_fd}"
    );
}

#[test]
fn csv_errors_name_line_and_column() {
    use ballista_host::throw::{parse_throw_csv, plan_csv_throw, CsvThrowError, CsvThrowSettings};
    let err = parse_throw_csv("t,x\n0,1\n").unwrap_err();
    assert!(matches!(err, CsvThrowError::Header { .. }));
    let text =
        "time_s,x,y,z,qx,qy,qz,qw,release\n0,0.5,0,0.3,1,0,0,0,0\n0.01,0.5,zz,0.3,1,0,0,0,0\n";
    let err = parse_throw_csv(text).unwrap_err();
    assert_eq!(err.to_string(), "line 3, column `y`: `zz` is not a number");
    // Rows beyond the wire's 4294.97 s are refused while parsing, before
    // anything is planned (a long demonstration used to exhaust memory).
    let text = "time_s,x,y,z,qx,qy,qz,qw,release\n1,0.5,0,0.3,1,0,0,0,0\n2,0.5,0,0.3,1,0,0,0,0\n5000,0.5,0,0.3,1,0,0,0,1\n";
    let err = parse_throw_csv(text).unwrap_err();
    assert!(
        matches!(err, CsvThrowError::TooLong { line: 4, .. }),
        "{err}"
    );
    assert!(
        err.to_string()
            .starts_with("line 4: time 5000 s is 4999 s after the first row"),
        "{err}"
    );
    let text =
        "time_s,x,y,z,qx,qy,qz,qw,release\n0,0.5,0,0.3,1,0,0,0,0\n0.01,0.5,0,0.3,1,0,0,0,1.5\n";
    assert!(parse_throw_csv(text)
        .unwrap_err()
        .to_string()
        .contains("release"));
    let robot = UrModel::Ur5e.robot();
    let (text, q_at) = demo_csv(&robot);
    let never: String = text
        .lines()
        .map(|l| match l.rsplit_once(',') {
            Some((head, _)) if !l.starts_with("time_s") => format!("{head},0.2\n"),
            _ => format!("{l}\n"),
        })
        .collect();
    let samples = parse_throw_csv(&never).unwrap();
    let err =
        plan_csv_throw(&robot, &samples, &q_at(0.0), &CsvThrowSettings::default()).unwrap_err();
    assert_eq!(err, CsvThrowError::NoRelease);

    // A pose out of reach on the CSV's line 42 (sample 40: the header is
    // line 1) is named by its line, not only by its 0-based index.
    let far: String = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 41 {
                let f: Vec<&str> = l.split(',').collect();
                format!("{},3.0,{}\n", f[0], f[2..].join(","))
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let samples = parse_throw_csv(&far).unwrap();
    assert_eq!(samples[40].line, 42);
    let err =
        plan_csv_throw(&robot, &samples, &q_at(0.0), &CsvThrowSettings::default()).unwrap_err();
    assert!(
        matches!(err, CsvThrowError::Follow { line: Some(42), .. }),
        "{err}"
    );
    assert!(
        err.to_string().starts_with("line 42: waypoint 40: "),
        "{err}"
    );
}
