//! Kinematics specifications: UR's published tables, FK against
//! roboticstoolbox-python, IK round trips, error reporting.

#![allow(clippy::needless_range_loop)]

mod common;

use std::f64::consts::PI;

use ballista_host::kinematics::{wrap_variants, KinematicsError, NumericIk};
use ballista_host::robot::{tool_from_xyz_rpy, Joints, UrModel};
use ballista_host::urdf::load_urdf_str;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_q(rng: &mut ChaCha8Rng, span_rad: f64) -> Joints {
    std::array::from_fn(|_| rng.random_range(-span_rad..span_rad))
}

fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

#[test]
fn presets_use_universal_robots_published_dh_values() {
    // UR's own table: UR5 d1 = 0.089159 (roboticstoolbox has 0.089459).
    let ur5 = UrModel::Ur5.dh();
    assert_eq!(ur5.d1_m, 0.089159);
    assert_eq!((ur5.a2_m, ur5.a3_m), (-0.425, -0.39225));
    assert_eq!((ur5.d4_m, ur5.d5_m, ur5.d6_m), (0.10915, 0.09465, 0.0823));
    let ur5e = UrModel::Ur5e.dh();
    assert_eq!((ur5e.d1_m, ur5e.a3_m, ur5e.d6_m), (0.1625, -0.3922, 0.0996));
    let ur10e = UrModel::Ur10e.dh();
    assert_eq!((ur10e.a2_m, ur10e.a3_m), (-0.6127, -0.57155));
    let ur16e = UrModel::Ur16e.dh();
    assert_eq!((ur16e.a2_m, ur16e.a3_m), (-0.4784, -0.36));
    let ur3 = UrModel::Ur3.dh();
    assert_eq!((ur3.d1_m, ur3.a2_m, ur3.a3_m), (0.1519, -0.24365, -0.21325));
    for m in UrModel::ALL {
        assert_eq!(UrModel::from_name(m.name()), Some(m));
        let l = m.limits();
        assert_eq!(l.dof(), 6);
        assert!(l.vel_rad_s.iter().all(|v| *v > 1.0 && *v <= 2.0 * PI));
    }
}

#[test]
fn zero_configuration_is_the_arm_stretched_along_minus_x() {
    // Standard DH at q = 0: flange at (a2 + a3, −(d4 + d6), d1 − d5),
    // flange z axis along −y of the base.
    for m in UrModel::ALL {
        let dh = m.dh();
        let t = m.robot().fk_flange(&[0.0; 6]).unwrap();
        let p = t.translation.vector;
        assert!((p.x - (dh.a2_m + dh.a3_m)).abs() < 1e-15, "{m:?}");
        assert!((p.y + dh.d4_m + dh.d6_m).abs() < 1e-15, "{m:?}");
        assert!((p.z - (dh.d1_m - dh.d5_m)).abs() < 1e-15, "{m:?}");
        let z = t.rotation * nalgebra::Vector3::z();
        assert!((z - nalgebra::Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-15);
    }
}

#[test]
fn fk_jacobian_and_manipulability_match_roboticstoolbox() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut cases = Vec::new();
    let mut expected = Vec::new();
    for m in UrModel::ALL {
        let robot = m.robot();
        let rows: Vec<[f64; 3]> = m.dh().rows().iter().map(|&(a, d, al)| [a, d, al]).collect();
        for _ in 0..30 {
            let q = random_q(&mut rng, 2.0 * PI);
            cases.push(serde_json::json!({"dh": rows, "q": q}));
            let t = robot.fk_flange(&q).unwrap().to_homogeneous();
            let j = robot.jacobian(&q).unwrap();
            let mm = robot.manipulability(&q).unwrap();
            expected.push((m, q, t, j, mm));
        }
    }
    let reply = common::run_python("fk_rtb.py", &serde_json::json!({ "cases": cases }));
    let reply = reply["cases"].as_array().unwrap();
    assert_eq!(reply.len(), expected.len());
    for (r, (m, q, t, j, mm)) in reply.iter().zip(&expected) {
        for row in 0..4 {
            for col in 0..4 {
                let theirs = r["T"][row][col].as_f64().unwrap();
                assert!(
                    (theirs - t[(row, col)]).abs() < 1e-12,
                    "{m:?} q={q:?} T[{row}][{col}] ours {} rtb {theirs}",
                    t[(row, col)]
                );
            }
        }
        for row in 0..6 {
            for col in 0..6 {
                let theirs = r["J"][row][col].as_f64().unwrap();
                assert!(
                    (theirs - j[(row, col)]).abs() < 1e-12,
                    "{m:?} J[{row}][{col}]"
                );
            }
        }
        let theirs = r["m"].as_f64().unwrap();
        assert!(
            (theirs - mm).abs() < 1e-10,
            "{m:?} manipulability {mm} vs {theirs}"
        );
    }
}

#[test]
fn closed_form_ik_round_trips_ten_thousand_random_poses_below_1e_9() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut checked = 0usize;
    let mut recovered = 0usize;
    for m in UrModel::ALL {
        let tool = tool_from_xyz_rpy([0.01, -0.02, 0.15], [0.1, -0.2, 0.3]);
        let robot = m.robot().with_tool(tool);
        let n = if m == UrModel::Ur5e { 10_000 } else { 1_500 };
        for _ in 0..n {
            let q = random_q(&mut rng, PI);
            let target = robot.fk_tcp(&q).unwrap();
            let solutions = robot.ik_all(&target).unwrap();
            assert!(!solutions.is_empty() && solutions.len() <= 8);
            for s in &solutions {
                let (e_m, e_rad) = pose_error(&robot.fk_tcp(s).unwrap(), &target);
                assert!(
                    e_m < 1e-9 && e_rad < 1e-9,
                    "{m:?} q={q:?} sol={s:?}: {e_m} m {e_rad} rad"
                );
            }
            // The configuration that produced the pose is one of them
            // (mod 2π), unless it sits at a wrist singularity.
            let wrist = q[4].sin().abs();
            if wrist > 1e-3 {
                let found = solutions.iter().any(|s| {
                    s.iter().zip(&q).all(|(a, b)| {
                        let d = (a - b).rem_euclid(2.0 * PI);
                        d.min(2.0 * PI - d) < 1e-6
                    })
                });
                assert!(found, "{m:?}: q={q:?} not among {solutions:?}");
                recovered += 1;
            }
            checked += 1;
        }
    }
    assert!(checked >= 10_000 && recovered > checked * 9 / 10);
}

#[test]
fn generic_poses_have_eight_solutions_and_wraps_stay_inside_limits() {
    let robot = UrModel::Ur5e.robot();
    let q = [0.3, -1.2, 1.4, -0.7, 1.1, 0.4];
    let solutions = robot.ik_all(&robot.fk_tcp(&q).unwrap()).unwrap();
    assert_eq!(solutions.len(), 8);
    let variants = wrap_variants(&solutions[0], &robot.limits);
    // Each joint in (−π, π] has exactly one other copy inside ±2π.
    assert_eq!(variants.len(), 64);
    for v in &variants {
        assert!(robot.limits.contains(v));
        let (e_m, e_rad) = pose_error(
            &robot.fk_tcp(v).unwrap(),
            &robot.fk_tcp(&solutions[0]).unwrap(),
        );
        assert!(e_m < 1e-9 && e_rad < 1e-9);
    }
}

#[test]
fn nearest_solution_to_a_seed_follows_the_seed_across_wraps() {
    let robot = UrModel::Ur5e.robot();
    let q = [5.0, -1.0, 1.2, -4.0, 1.0, -5.5]; // beyond ±π on three joints
    let target = robot.fk_tcp(&q).unwrap();
    let seed = [4.9, -1.1, 1.25, -3.9, 1.05, -5.4];
    let best = robot.ik_nearest(&target, &seed).unwrap();
    for (a, b) in best.iter().zip(&q) {
        assert!((a - b).abs() < 1e-9, "{best:?} vs {q:?}");
    }
}

#[test]
fn tight_joint_limits_drop_solutions_and_report_outside_limits() {
    let mut robot = UrModel::Ur5e.robot();
    let q = [0.3, -1.2, 1.4, -0.7, 1.1, 0.4];
    let target = robot.fk_tcp(&q).unwrap();
    robot.limits.lower_rad[4] = 2.0; // wrist 2 only in [2, 2π]
    robot.limits.upper_rad[4] = 3.0;
    assert_eq!(robot.ik_all(&target), Err(KinematicsError::OutsideLimits));
}

#[test]
fn unreachable_and_malformed_input_get_typed_errors() {
    let robot = UrModel::Ur5e.robot();
    let far = Isometry3::from_parts(Translation3::new(3.0, 0.0, 0.5), UnitQuaternion::identity());
    assert!(matches!(
        robot.ik_all(&far),
        Err(KinematicsError::Unreachable { .. })
    ));
    assert_eq!(
        robot.fk_flange(&[0.0; 5]),
        Err(KinematicsError::WrongDof {
            expected: 6,
            got: 5
        })
    );
    assert!(matches!(
        robot.fk_flange(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]),
        Err(KinematicsError::NotFinite { joint: 1, .. })
    ));
    let nan = Isometry3::from_parts(
        Translation3::new(f64::NAN, 0.0, 0.5),
        UnitQuaternion::identity(),
    );
    assert_eq!(robot.ik_all(&nan), Err(KinematicsError::PoseNotFinite));
}

/// The numeric IK of a chain without a closed form returns, of the ±2π
/// variants of its solution, the one nearest to the seed: no joint ends a
/// turn or more away from it.
#[test]
fn numeric_ik_nearest_takes_the_wrap_nearest_to_the_seed() {
    let urdf = load_urdf_str(&common::ur5e_urdf(), "base_link", "tool0").unwrap();
    let target = Isometry3::from_parts(
        Translation3::new(0.4, 0.2, 0.3),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(0.0, 1.0, 0.0, 0.0)),
    );
    let seed = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];
    let q = urdf.ik_nearest(&target, &seed).unwrap();
    let (e_m, e_rad) = pose_error(&urdf.fk_tcp(&q).unwrap(), &target);
    assert!(e_m < 1e-9 && e_rad < 1e-9);
    for j in 0..6 {
        assert!((q[j] - seed[j]).abs() <= PI + 1e-9, "joint {j}: {q:?}");
    }
}

#[test]
fn urdf_chain_matches_the_dh_preset_and_numeric_ik_converges() {
    let urdf = load_urdf_str(&common::ur5e_urdf(), "base_link", "tool0").unwrap();
    assert_eq!(urdf.dof(), 6);
    assert_eq!(urdf.limits.vel_rad_s, vec![2.5; 6]);
    let preset = UrModel::Ur5e.robot();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..200 {
        let q = random_q(&mut rng, PI);
        let (e_m, e_rad) = pose_error(&urdf.fk_flange(&q).unwrap(), &preset.fk_flange(&q).unwrap());
        assert!(e_m < 1e-12 && e_rad < 1e-12);
    }
    for _ in 0..50 {
        let q = random_q(&mut rng, 2.5);
        let target = urdf.fk_tcp(&q).unwrap();
        let seed: Joints = std::array::from_fn(|i| q[i] + rng.random_range(-0.2..0.2));
        let report = NumericIk::default().solve(&urdf, &target, &seed).unwrap();
        assert!(report.pos_err_m < 1e-10 && report.rot_err_rad < 1e-10);
        let (e_m, e_rad) = pose_error(&urdf.fk_tcp(&report.q_rad).unwrap(), &target);
        assert!(e_m < 1e-9 && e_rad < 1e-9);
    }
}

#[test]
fn urdf_errors_name_the_problem() {
    let text = common::ur5e_urdf();
    let err = load_urdf_str(&text, "base_link", "nowhere").unwrap_err();
    assert!(err.to_string().contains("nowhere"));
    let err = load_urdf_str(&text, "base_link", "l5").unwrap_err();
    assert!(err.to_string().contains("5 moving joints"), "{err}");
    let err = load_urdf_str("<robot", "a", "b").unwrap_err();
    assert!(err.to_string().contains("cannot parse"));
    let prismatic = text.replacen(
        r#"name="j3" type="revolute""#,
        r#"name="j3" type="prismatic""#,
        1,
    );
    let err = load_urdf_str(&prismatic, "base_link", "tool0").unwrap_err();
    assert!(err.to_string().contains("j3"), "{err}");
    // A rotation axis with NaN is named as such, not as a zero axis.
    let nan_axis = text.replacen(r#"<axis xyz="0 0 1"/>"#, r#"<axis xyz="0 0 NaN"/>"#, 1);
    let err = load_urdf_str(&nan_axis, "base_link", "tool0").unwrap_err();
    assert!(
        err.to_string()
            .contains("rotation axis [0, 0, NaN] is not finite"),
        "{err}"
    );
}
