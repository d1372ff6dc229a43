//! The `ballista` subcommands, run as a user would: the built binary, files
//! in a temporary directory, exit codes and messages.

#![allow(clippy::needless_range_loop, non_snake_case)]

mod common;

use std::path::PathBuf;
use std::process::{Command, Output};

use ballista_host::robot::UrModel;

fn ballista(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ballista"))
        .args(args)
        .output()
        .expect("run ballista")
}

fn ok_json(args: &[&str]) -> serde_json::Value {
    let out = ballista(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Runs `ballista args`, which must succeed, and reads the JSON it wrote to `file`.
fn ok_file_json(args: &[&str], file: &std::path::Path) -> serde_json::Value {
    let out = ballista(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", file.display()))
}

fn fails_with(args: &[&str], needle: &str) {
    let out = ballista(args);
    assert!(!out.status.success(), "{args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(needle),
        "{args:?}: expected `{needle}` in `{err}`"
    );
}

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir(&format!("cli-{name}"))
}

#[test]
fn fk_prints_base_T_flange_as_a_row_major_4x4_in_metres() {
    let v = ok_json(&["fk", "--robot", "ur5e", "--q", "0,0,0,0,0,0"]);
    let t = v["base_T_flange"].as_array().unwrap();
    assert_eq!(t.len(), 4);
    let dh = UrModel::Ur5e.dh();
    let expect = [dh.a2_m + dh.a3_m, -(dh.d4_m + dh.d6_m), dh.d1_m - dh.d5_m];
    for (r, e) in expect.iter().enumerate() {
        assert_eq!(t[r].as_array().unwrap().len(), 4);
        assert!((t[r][3].as_f64().unwrap() - e).abs() < 1e-12);
    }
    assert_eq!(t[3][3].as_f64().unwrap(), 1.0);
}

#[test]
fn fk_rejects_wrong_dof_nan_and_unknown_robots() {
    fails_with(&["fk", "--robot", "ur5e", "--q", "0,0,0,0,0"], "expected 6");
    fails_with(
        &["fk", "--robot", "ur5e", "--q", "0,0,nan,0,0,0"],
        "value 3 is not finite",
    );
    fails_with(
        &["fk", "--robot", "ur7", "--q", "0,0,0,0,0,0"],
        "unknown robot `ur7`",
    );
    fails_with(
        &["fk", "--robot", "ur5e", "--q", "0,0,0,1e300,0,0"],
        "--q: joint 3 at 1e300 rad is outside its limits [-6.283185307179586, 6.283185307179586]",
    );
    fails_with(
        &[
            "throw",
            "--robot",
            "ur5e",
            "--target",
            "0.9,0.3,0",
            "--from",
            "9,0,0,0,0,0",
        ],
        "start configuration: joint 0 at 9.0 rad is outside its limits",
    );
    fails_with(
        &[
            "throw",
            "--robot",
            "ur5e",
            "--csv",
            "t.csv",
            "--ground-z-m",
            "NaN",
        ],
        "--ground-z-m NaN must be a finite height",
    );
    fails_with(
        &["plan", "p.json", "--robot", "ur5e", "--tcp-speed-m-s", "0"],
        "--tcp-speed-m-s 0.0 must be a speed above 0",
    );
}

#[test]
fn ik_returns_solutions_that_reach_the_pose_and_the_nearest_to_the_seed() {
    let robot = UrModel::Ur10e.robot();
    let q = [0.4, -1.1, 1.3, -1.9, -1.4, 0.7];
    let p = robot.fk_tcp(&q).unwrap();
    let (t, r) = (p.translation.vector, p.rotation.quaternion());
    let pose = format!("{},{},{},{},{},{},{}", t.x, t.y, t.z, r.i, r.j, r.k, r.w);
    let v = ok_json(&[
        "ik",
        "--robot",
        "ur10e",
        "--pose",
        &pose,
        "--seed",
        "0.35,-1.0,1.2,-1.8,-1.3,0.6",
    ]);
    let sols = v["solutions"].as_array().unwrap();
    assert_eq!(sols.len(), 8);
    for s in sols {
        let s: Vec<f64> = serde_json::from_value(s.clone()).unwrap();
        let got = robot.fk_tcp(&s).unwrap();
        assert!((got.translation.vector - t).norm() < 1e-9);
    }
    let nearest: Vec<f64> = serde_json::from_value(v["nearest"].clone()).unwrap();
    for j in 0..6 {
        assert!((nearest[j] - q[j]).abs() < 1e-9);
    }
    fails_with(
        &["ik", "--robot", "ur10e", "--pose", "5,0,0,0,0,0,1"],
        "unreachable",
    );
}

#[test]
fn move_writes_a_trajectory_that_ends_at_the_target() {
    let dir = temp_dir("move");
    let file = dir.join("move.json");
    let args = [
        "move",
        "--robot",
        "ur5e",
        "--from",
        "0,-1.57,1.57,-1.57,-1.57,0",
        "--to",
        "0.5,-1.2,1.0,-1.2,-1.57,0.4",
        "-o",
        file.to_str().unwrap(),
    ];
    let traj: ballista_host::trajectory::Trajectory =
        serde_json::from_value(ok_file_json(&args, &file)).unwrap();
    let last = traj.knots.last().unwrap();
    assert!((last.t_s - traj.duration_s).abs() < 1e-12);
    assert!((last.q[3] + 1.2).abs() < 1e-9);
    fails_with(
        &[
            "move",
            "--robot",
            "ur5e",
            "--from",
            "0,0,0,0,0,0",
            "--to",
            "0,0,9,0,0,0",
        ],
        "joint 2",
    );
    // Approach: 5 cm back along the tool z axis of a grasp pose.
    let robot = UrModel::Ur5e.robot();
    let grasp = robot.fk_tcp(&[0.3, -1.3, 1.6, -1.8, -1.5, 0.2]).unwrap();
    let (t, r) = (grasp.translation.vector, grasp.rotation.quaternion());
    let pose = format!("{},{},{},{},{},{},{}", t.x, t.y, t.z, r.i, r.j, r.k, r.w);
    let v = ok_json(&[
        "move",
        "--robot",
        "ur5e",
        "--from",
        "0,-1.57,1.57,-1.57,-1.57,0",
        "--to-pose",
        &pose,
        "--standoff-m",
        "0.05",
    ]);
    let last = v["knots"].as_array().unwrap().last().unwrap().clone();
    let q: Vec<f64> = serde_json::from_value(last["q"].clone()).unwrap();
    let back = grasp.inverse() * robot.fk_tcp(&q).unwrap();
    assert!((back.translation.vector - nalgebra::Vector3::new(0.0, 0.0, -0.05)).norm() < 1e-9);
}

#[test]
fn throw_writes_knots_with_a_release_event_and_the_predicted_landing() {
    let dir = temp_dir("throw");
    let file = dir.join("traj.json");
    let v = ok_file_json(
        &[
            "throw",
            "--robot",
            "ur5e",
            "--target",
            "0.9,0.3,0",
            "-o",
            file.to_str().unwrap(),
        ],
        &file,
    );
    let landing: Vec<f64> = serde_json::from_value(v["predicted_landing_m"].clone()).unwrap();
    assert!((landing[0] - 0.9).abs() < 1e-3 && (landing[1] - 0.3).abs() < 1e-3);
    let traj: ballista_host::trajectory::Trajectory = serde_json::from_value(v).unwrap();
    let release = traj.release.unwrap();
    assert!(release.t_s > 0.0 && release.t_s < traj.duration_s);
    assert_eq!(release.q_rad.len(), 6);
    fails_with(
        &["throw", "--robot", "ur5e", "--target", "30,0,0"],
        "unreachable",
    );
    fails_with(
        &["throw", "--robot", "ur5e", "--target", "1,0"],
        "--target: expected 3",
    );
}

#[test]
fn plan_turns_path_json_into_traj_json() {
    let dir = temp_dir("plan");
    let path = dir.join("path.json");
    let traj = dir.join("traj.json");
    std::fs::write(
        &path,
        r#"{"waypoints": [[0,0,0,0,0,0],[0.5,-0.3,0.4,0.1,0,0.2],[1.0,0.2,-0.2,0.3,0.4,0.1]],
            "spline": "clamped-cubic",
            "vel_limits_rad_s": [2,2,2,3,3,3], "acc_limits_rad_s2": [5,5,5,8,8,8]}"#,
    )
    .unwrap();
    let v = ok_file_json(
        &[
            "plan",
            path.to_str().unwrap(),
            "--gridpoints",
            "500",
            "-o",
            traj.to_str().unwrap(),
        ],
        &traj,
    );
    assert_eq!(v["gridpoints"].as_u64(), Some(500));
    assert!(v["solve_time_us"].as_f64().unwrap() > 0.0);
    let duration = v["duration_s"].as_f64().unwrap();
    let knots = v["knots"].as_array().unwrap();
    assert!((knots.last().unwrap()["t_s"].as_f64().unwrap() - duration).abs() < 1e-12);
    for key in ["t_s", "q", "qd", "qdd"] {
        assert!(knots[1].get(key).is_some(), "knot lacks {key}");
    }
    // Limits from the robot preset, stretched to a prescribed duration.
    std::fs::write(
        &path,
        r#"{"waypoints": [[0,0,0,0,0,0],[1,1,1,1,1,1]], "spline": "linear"}"#,
    )
    .unwrap();
    let v = ok_json(&[
        "plan",
        path.to_str().unwrap(),
        "--robot",
        "ur5e",
        "--duration-s",
        "5",
    ]);
    assert!((v["duration_s"].as_f64().unwrap() - 5.0).abs() < 1e-9);
}

#[test]
fn plan_rejects_bad_paths_naming_the_cause() {
    let dir = temp_dir("plan-bad");
    let path = dir.join("path.json");
    let p = path.to_str().unwrap();
    std::fs::write(&path, r#"{"waypoints": [[0,0,0,0,0,0],[1,1,1,1,1]], "vel_limits_rad_s": [1,1,1,1,1,1], "acc_limits_rad_s2": [1,1,1,1,1,1]}"#).unwrap();
    fails_with(&["plan", p], "waypoint 1 has 5 joint values");
    std::fs::write(&path, r#"{"waypoints": [[0,0,0,0,0,0],[1,1,1,1,1,1]]}"#).unwrap();
    fails_with(&["plan", p], "vel_limits_rad_s missing");
    std::fs::write(&path, r#"{"waypoints": [[0,0,0,0,0,0],[1,1,1,1,1,1]], "vel_limits_rad_s": [1,1,0,1,1,1], "acc_limits_rad_s2": [1,1,1,1,1,1]}"#).unwrap();
    fails_with(&["plan", p], "joint 2 has unusable value 0");
    std::fs::write(&path, r#"{"waypoints": [[0,0,0,0,0,0],[1,1,1,1,1,1]], "vel_limits_rad_s": [1,1,1,1,1,1], "acc_limits_rad_s2": [1,1,1,1,1,1]}"#).unwrap();
    fails_with(
        &["plan", p, "--duration-s", "0.5"],
        "shorter than the time-optimal",
    );
    fails_with(
        &["plan", p, "--sd-start", "100"],
        "outside the controllable range",
    );
    std::fs::write(
        &path,
        r#"{"waypoints": [[0,0,0,0,0,0],[7,0,0,0,0,0]], "spline": "linear"}"#,
    )
    .unwrap();
    fails_with(&["plan", p, "--robot", "ur5e"], "position of joint 0");
    std::fs::write(
        &path,
        "{\"waypoints\": [[0,0,0,0,0,0],[1,1,1,1,1,1]], \"oops\": 1}",
    )
    .unwrap();
    fails_with(&["plan", p], "unknown field `oops`");
}

#[test]
fn throw_from_a_learned_csv_places_the_release_and_reports_the_landing() {
    let robot = UrModel::Ur5e.robot();
    let q0 = [0.0, -1.9, 1.8, -1.4, -1.57, 0.0];
    let q1 = [0.5, -1.2, 0.9, -1.0, -1.57, 0.3];
    let mut text = String::from("time_s,x,y,z,qx,qy,qz,qw,release\n");
    for k in 0..=150 {
        let t = k as f64 / 100.0;
        let w = (1.0 - (std::f64::consts::PI * t / 1.5).cos()) / 2.0;
        let q: Vec<f64> = (0..6).map(|j| q0[j] + (q1[j] - q0[j]) * w).collect();
        let p = robot.fk_tcp(&q).unwrap();
        let (v, r) = (p.translation.vector, p.rotation.quaternion());
        let release = if t >= 1.0 { 1.0 } else { 0.0 };
        text += &format!(
            "{t},{},{},{},{},{},{},{},{release}\n",
            v.x, v.y, v.z, r.i, r.j, r.k, r.w
        );
    }
    let dir = temp_dir("csv");
    let csv = dir.join("throw.csv");
    std::fs::write(&csv, &text).unwrap();
    let from = "0,-1.9,1.8,-1.4,-1.57,0";
    let v = ok_json(&[
        "throw",
        "--robot",
        "ur5e",
        "--csv",
        csv.to_str().unwrap(),
        "--from",
        from,
    ]);
    // Steps 0 → 1 between rows at 0.99 s and 1.00 s: the 0.5 crossing is at 0.995 s.
    assert!((v["release_demo_t_s"].as_f64().unwrap() - 0.995).abs() < 1e-9);
    assert!(v["release"]["t_s"].as_f64().unwrap() > 0.0);
    assert_eq!(v["predicted_landing_m"].as_array().unwrap().len(), 3);
    std::fs::write(&csv, text.replace("time_s,x", "t,x")).unwrap();
    fails_with(
        &["throw", "--robot", "ur5e", "--csv", csv.to_str().unwrap()],
        "expected header",
    );
}

#[test]
fn urdf_chains_work_through_fk_and_numeric_ik() {
    let dir = temp_dir("urdf");
    let urdf = dir.join("ur5e.urdf");
    std::fs::write(&urdf, common::ur5e_urdf()).unwrap();
    let u = urdf.to_str().unwrap();
    let q = "0.3,-1.2,1.4,-0.7,1.1,0.4";
    let ours = ok_json(&["fk", "--urdf", u, "--q", q]);
    let preset = ok_json(&["fk", "--robot", "ur5e", "--q", q]);
    for r in 0..3 {
        let a = ours["base_T_flange"][r][3].as_f64().unwrap();
        let b = preset["base_T_flange"][r][3].as_f64().unwrap();
        assert!((a - b).abs() < 1e-12);
    }
    let robot = UrModel::Ur5e.robot();
    let qv = [0.3, -1.2, 1.4, -0.7, 1.1, 0.4];
    let p = robot.fk_tcp(&qv).unwrap();
    let (t, rot) = (p.translation.vector, p.rotation.quaternion());
    let pose = format!(
        "{},{},{},{},{},{},{}",
        t.x, t.y, t.z, rot.i, rot.j, rot.k, rot.w
    );
    fails_with(&["ik", "--urdf", u, "--pose", &pose], "--seed is required");
    let v = ok_json(&[
        "ik",
        "--urdf",
        u,
        "--pose",
        &pose,
        "--seed",
        "0.25,-1.1,1.3,-0.6,1.0,0.3",
    ]);
    let sol: Vec<f64> = serde_json::from_value(v["solutions"][0].clone()).unwrap();
    for j in 0..6 {
        assert!((sol[j] - qv[j]).abs() < 1e-8, "{sol:?}");
    }
    fails_with(
        &["fk", "--urdf", u, "--tip-link", "l4", "--q", q],
        "4 moving joints",
    );
}

/// Bad input to the vision subcommands: refused before any work, with the
/// value or file named, and nothing written.
#[test]
fn vision_commands_refuse_bad_arguments_and_write_nothing() {
    let dir = temp_dir("vision-bad");
    let out = dir.join("scenes");
    let out_s = out.to_str().unwrap();
    fails_with(
        &[
            "scenes", "--count", "0", "--preset", "mix10", "--out", out_s,
        ],
        "--count 0 must be 1..=",
    );
    fails_with(
        &[
            "scenes", "--count", "1", "--orbit", "100000", "--out", out_s,
        ],
        "--orbit 100000 must be 0..=64",
    );
    fails_with(
        &[
            "scenes", "--count", "1", "--width", "8192", "--orbit", "64", "--out", out_s,
        ],
        "more than the 536870912 a pile's views may hold in memory",
    );
    fails_with(
        &[
            "scenes", "--count", "1", "--preset", "mix+5", "--out", out_s,
        ],
        "the count is not a number",
    );
    assert!(!out.exists(), "nothing may be written");
    // A folder that already holds files is left alone.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    fails_with(
        &[
            "scenes", "--count", "1", "--preset", "mix10", "--sensor", "ideal", "--width", "64",
            "--out", out_s,
        ],
        "not empty",
    );
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1);

    // `grasp`: a missing camera file is named once, with the OS's reason once.
    let missing = dir.join("nope.json");
    let run = ballista(&[
        "grasp",
        "--depth",
        "d.png",
        "--camera",
        missing.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
    assert!(err.contains("nope.json"), "{err}");
    for (args, needle) in [
        (vec!["--max", "0"], "--max 0 must be 1..=1000"),
        (
            vec!["--table", "t.png", "--detections", "b.json"],
            "--table (parcel mode) takes no --detections or --class",
        ),
        (
            vec!["--table", "t.png", "--gripper", "parallel"],
            "--table (parcel mode) is for the suction gripper",
        ),
    ] {
        let mut a = vec!["grasp", "--depth", "d.png", "--camera", "c.json"];
        a.extend(args);
        fails_with(&a, needle);
    }
    fails_with(
        &["validate-grasps", "--scenes", "18446744073709551615"],
        "must be at most 1000000",
    );
    fails_with(
        &["clear-parcels", "--runs", "18446744073709551615"],
        "--runs 18446744073709551615 must be 1..=10000",
    );
}

/// `validate-grasps --gripper` names the tools in its report, and only
/// `suction-parallel` adds the second tool.
#[test]
fn validate_grasps_reports_its_tools() {
    for (gripper, second) in [("suction", false), ("suction-parallel", true)] {
        let run = ballista(&[
            "validate-grasps",
            "--scenes",
            "4",
            "--width",
            "320",
            "--gripper",
            gripper,
            "--json",
        ]);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let r: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        assert!(r["gripper"]["suction"]["cup_radius_m"].is_f64(), "{r}");
        assert_eq!(
            r["second_tool"]["parallel"]["max_opening_m"].is_f64(),
            second,
            "{r}"
        );
        assert_eq!(r["second_tool"].is_null(), !second, "{r}");
        for class in ["bottle", "can"] {
            let n = r[class]["parallel_grasps"].as_u64().unwrap();
            assert!(
                n <= r[class]["classified_correctly"].as_u64().unwrap(),
                "{r}"
            );
            // The cup alone makes no parallel grasp; the second tool no bottle one.
            if !second || class == "bottle" {
                assert_eq!(n, 0, "{r}");
            }
        }
    }
}

/// The parallel gripper's 2-D pipeline (`--gripper parallel` with detections)
/// goes through the same approach check as the depth pipeline: a grasp
/// that clears the generated bin is valid, and the same grasp with the bin's
/// walls drawn in tight around the object is refused for the wall.
#[test]
fn parallel_grasps_from_boxes_are_checked_against_the_bin_walls() {
    let dir = temp_dir("vision-parallel");
    let out = dir.join("scenes");
    let run = ballista(&[
        "scenes",
        "--count",
        "1",
        "--preset",
        "mix10",
        "--seed",
        "3",
        "--width",
        "640",
        "--no-masks",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let scene = out.join("test/000000");
    let read = |name: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(scene.join(name)).unwrap()).unwrap()
    };
    let (info, objects) = (read("scene_gt_info.json"), read("scene_objects.json"));
    // The most visible object, boxed as a detector would.
    let (best, _) = info["0"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .map(|(i, v)| (i, v["visib_fract"].as_f64().unwrap()))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    let class = objects[best]["class"].as_str().unwrap().to_string();
    let dets = dir.join("boxes.json");
    std::fs::write(
        &dets,
        serde_json::json!({"detections": [{"class": class, "bbox_px": info["0"][best]["bbox_visib"]}]})
            .to_string(),
    )
    .unwrap();
    let depth = scene.join("depth/000000.png");
    let camera = scene.join("camera/000000.json");
    let grasps = |camera: &std::path::Path, dets: &std::path::Path, max: &str| {
        ok_json(&[
            "grasp",
            "--depth",
            depth.to_str().unwrap(),
            "--camera",
            camera.to_str().unwrap(),
            "--detections",
            dets.to_str().unwrap(),
            "--gripper",
            "parallel",
            "--max",
            max,
        ])["grasps"]
            .clone()
    };
    let grasp = |camera: &std::path::Path| grasps(camera, &dets, "3")[0].clone();
    // An image without a valid pixel, and a parcel box, are refused by name.
    let zeros = dir.join("zeros.png");
    ballista_vision::depth::DepthImage::empty(640, 400)
        .write_png(&zeros, 0.1)
        .unwrap();
    let parcel = dir.join("parcel.json");
    std::fs::write(
        &parcel,
        r#"{"detections": [{"class": "parcel", "bbox_px": [10, 10, 50, 50]}]}"#,
    )
    .unwrap();
    let (c, z, p) = (
        camera.to_str().unwrap(),
        zeros.to_str().unwrap(),
        parcel.to_str().unwrap(),
    );
    fails_with(
        &["grasp", "--depth", z, "--camera", c],
        "zeros.png: the depth image has no valid pixel",
    );
    fails_with(
        &[
            "grasp",
            "--depth",
            depth.to_str().unwrap(),
            "--camera",
            c,
            "--detections",
            p,
        ],
        "parcel.json: detection 0 is a parcel",
    );
    fails_with(
        &[
            "grasp",
            "--depth",
            depth.to_str().unwrap(),
            "--camera",
            c,
            "--table",
            z,
        ],
        "zeros.png: the table image has no valid pixel",
    );
    let free = grasp(&camera);
    assert_eq!(free["valid"], true, "{free}");
    assert_eq!(free["tool"], "parallel", "{free}");
    // A box over the whole 640 × 400 image first in the file (too wide to
    // grasp) does not push the valid grasp out of `--max 1`.
    let both = dir.join("both.json");
    std::fs::write(
        &both,
        serde_json::json!({"detections": [
            {"class": class, "bbox_px": [0, 0, 640, 400], "score": 0.2},
            {"class": class, "bbox_px": info["0"][best]["bbox_visib"], "score": 0.9},
        ]})
        .to_string(),
    )
    .unwrap();
    let first = grasps(&camera, &both, "1");
    assert_eq!(first.as_array().unwrap().len(), 1, "{first}");
    assert_eq!(first[0]["valid"], true, "{first}");
    // The bin shrunk to a 60 × 60 mm well centred under the grasp.
    let mut cam: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&camera).unwrap()).unwrap();
    let at = free["camera_T_grasp"]["translation_m"].clone();
    let bin = &mut cam["bin"];
    bin["camera_T_bin"]["translation_m"][0] = at[0].clone();
    bin["camera_T_bin"]["translation_m"][1] = at[1].clone();
    bin["inner_length_m"] = 0.06.into();
    bin["inner_width_m"] = 0.06.into();
    let tight = dir.join("tight.json");
    std::fs::write(&tight, cam.to_string()).unwrap();
    let walled = grasp(&tight);
    assert_eq!(walled["valid"], false, "{walled}");
    assert_eq!(
        walled["reason"], "gripper collides with a bin wall during approach",
        "{walled}"
    );
}

/// Motion and link arguments out of range are refused before any work,
/// naming the flag (they used to panic, hang, wrap or be ignored).
#[test]
fn motion_and_link_arguments_out_of_range_are_refused() {
    let f = "0,-1.57,1.57,-1.57,-1.57,0";
    for (args, needle) in [
        (
            vec![
                "move",
                "--robot",
                "ur5e",
                "--from",
                f,
                "--to",
                f,
                "--knot-rate-hz",
                "1e308",
            ],
            "--knot-rate-hz must be in (0, 10000]",
        ),
        (
            vec![
                "move",
                "--robot",
                "ur5e",
                "--from",
                f,
                "--to",
                f,
                "--standoff-m",
                "0.1",
            ],
            "--standoff-m applies to --to-pose only",
        ),
        (
            vec![
                "sim",
                "--tcp",
                "0",
                "--q0",
                "0,-1.57,9,-1.57,-1.57,0",
                "--duration-s",
                "1",
            ],
            "--q0: joint 2 at 9 rad is outside",
        ),
        (
            vec!["sim", "--tcp", "0", "--duration-s", "inf"],
            "--duration-s inf must be in",
        ),
        (
            vec![
                "sim",
                "--tcp",
                "0",
                "--controller-version",
                "5.1",
                "--duration-s",
                "0",
            ],
            "apply to --rtde only",
        ),
        (
            vec![
                "throw",
                "--robot",
                "ur5e",
                "--from",
                f,
                "--target",
                "0.9,0.3,0",
                "--ground-z-m",
                "0.2",
            ],
            "--ground-z-m applies to --csv throws only",
        ),
        (
            vec![
                "fk",
                "--robot",
                "ur5e",
                "--q",
                f,
                "--tool",
                "0,0,1e308,0,0,0",
            ],
            "--tool: offset 1e308 m is beyond ±10 m",
        ),
        (
            vec![
                "move",
                "--robot",
                "ur5e",
                "--from",
                f,
                "--to-pose",
                "0.4,0.1,0.3,1e308,0,0,1",
            ],
            "--to-pose: quaternion norm inf is not a rotation",
        ),
        (
            vec![
                "stream",
                "t.json",
                "--rtde",
                "127.0.0.1:1",
                "--log",
                "x.jsonl",
            ],
            "cannot be used with",
        ),
        (
            vec!["stream", "t.json", "--tcp", "127.0.0.1:1", "--gain", "500"],
            "apply to --rtde only",
        ),
        (
            vec!["stream", "t.json", "--tcp", "127.0.0.1:1", "--lead-ms", "0"],
            "--lead-ms 0 must be 1..=60000",
        ),
    ] {
        fails_with(&args, needle);
    }
}

/// The learning commands refuse an output folder that already holds files
/// before reading or training anything, and leave it as it was.
#[test]
fn learning_commands_refuse_an_output_folder_that_holds_files() {
    let dir = temp_dir("learn-busy");
    let busy = dir.join("busy");
    std::fs::create_dir_all(&busy).unwrap();
    std::fs::write(busy.join("keep.txt"), "mine").unwrap();
    let b = busy.to_str().unwrap();
    for args in [
        vec!["learn", "train", "no-such-dataset", "-o", b],
        vec!["learn", "crossval", "no-such-dataset", "-o", b],
        vec!["learn", "sweep", "no-such-dataset", "-o", b],
    ] {
        fails_with(&args, "the output folder is not empty");
    }
    assert_eq!(std::fs::read_dir(&busy).unwrap().count(), 1);
}

/// A demo whose throw cannot be planned leaves no output folder behind.
#[test]
fn a_demo_that_cannot_plan_leaves_nothing_behind() {
    let dir = temp_dir("demo-unplannable");
    let out = dir.join("demo-out");
    let unplannable = || {
        let run = ballista(&[
            "demo",
            "--virtual",
            "--target",
            "40,0,0",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!run.status.success());
        run
    };
    let run = unplannable();
    assert!(!out.exists(), "{}", String::from_utf8_lossy(&run.stderr));
    // In a folder of an earlier run, everything it holds is kept.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("stream-log.jsonl"), "{\"earlier\": true}\n").unwrap();
    unplannable();
    assert_eq!(
        std::fs::read_to_string(out.join("stream-log.jsonl")).unwrap(),
        "{\"earlier\": true}\n"
    );
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1);
}

/// The demo's camera step: the report holds the grasp the camera found,
/// close to the ground truth, and the depth image is written; without the
/// camera neither is there.
#[test]
fn the_demo_sees_picks_and_throws_and_reports_the_grasp() {
    let dir = temp_dir("demo-camera");
    for (flags, with_camera) in [(vec![], true), (vec!["--no-camera"], false)] {
        let out = dir.join(if with_camera { "camera" } else { "none" });
        let mut args = vec!["demo", "--virtual", "--out", out.to_str().unwrap()];
        args.extend(flags);
        let run = ballista(&args);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(out.join("camera_depth.png").exists(), with_camera);
        assert!(
            report["landing_error_m"].as_f64().unwrap() < 0.01,
            "{report}"
        );
        if !with_camera {
            assert!(report.get("pick").is_none());
            continue;
        }
        let pick = &report["pick"];
        assert_eq!(pick["bottles_in_bin"], 6);
        assert!(
            pick["grasp_position_error_mm"].as_f64().unwrap() < 2.0,
            "{pick}"
        );
        assert!(
            pick["grasp_rotation_error_deg"].as_f64().unwrap() < 0.5,
            "{pick}"
        );
        // The release comes after the pick on the trajectory's clock.
        let pick_us = pick["duration_s"].as_f64().unwrap() * 1e6;
        assert!(report["planned_release_path_time_us"].as_f64().unwrap() > pick_us);
        // A 16-bit depth image the vision tools read back: the tote's floor
        // lies 1.0 m below the camera.
        let depth =
            ballista_vision::depth::DepthImage::read_png(&out.join("camera_depth.png"), 0.1)
                .unwrap();
        let far_m = depth.data_m.iter().cloned().fold(0.0f32, f32::max);
        assert!((far_m - 1.0).abs() < 0.01, "{far_m}");
    }
}

/// `stream --log` naming the trajectory file is refused before anything is
/// written, and the file is kept.
#[test]
fn a_stream_log_that_is_the_trajectory_itself_is_refused() {
    let dir = temp_dir("stream-log-is-input");
    let traj = dir.join("t.json");
    let text = "{\"duration_s\": 0.0, \"knots\": [{\"t_s\": 0.0, \"q\": [0,0,0,0,0,0]}]}";
    std::fs::write(&traj, text).unwrap();
    let t = traj.to_str().unwrap();
    fails_with(
        &["stream", t, "--tcp", "127.0.0.1:1", "--log", t],
        "is the trajectory file itself",
    );
    assert_eq!(std::fs::read_to_string(&traj).unwrap(), text);
}

/// A sweep with one bad value in its grid trains nothing and writes no
/// folder; a simulated session whose ground truth cannot be written leaves
/// no session file either.
#[test]
fn learning_runs_that_cannot_finish_leave_nothing_behind() {
    let dir = temp_dir("learn-nothing");
    let s = |p: &str| dir.join(p).to_str().unwrap().to_string();
    let run = ballista(&[
        "demos",
        "simulate",
        "--preset",
        "seed-small",
        "--seed",
        "3",
        "--demos",
        "4",
        "-o",
        &s("session.csv"),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let run = ballista(&["demos", "preprocess", &s("session.csv"), "-o", &s("ds")]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    fails_with(
        &[
            "learn",
            "sweep",
            &s("ds"),
            "-o",
            &s("sweep"),
            "--arch",
            "feedforward",
            "--hidden",
            "4,0",
            "--epochs",
            "1",
            "--validation",
            "1",
        ],
        "hidden_units",
    );
    assert!(!dir.join("sweep").exists());
    fails_with(
        &["learn", "crossval", &s("ds"), "-o", &s("cv"), "--fold", "2"],
        "crossval runs every fold",
    );
    assert!(!dir.join("cv").exists());
    fails_with(
        &[
            "demos",
            "preprocess",
            &s("session.csv"),
            &s("session.csv"),
            "-o",
            &s("twice"),
        ],
        "is given twice",
    );
    let run = ballista(&[
        "demos",
        "simulate",
        "--preset",
        "seed-small",
        "--demos",
        "1",
        "-o",
        &s("lone.csv"),
        "--truth",
        "/proc/no-such-dir/truth.json",
    ]);
    assert!(!run.status.success());
    assert!(!dir.join("lone.csv").exists());
}

/// Standard output that cannot be written is an I/O error of the run (a
/// message, exit 1), not a panic; a reader that stops early ends the run
/// as SIGPIPE would (141).
#[test]
fn a_full_or_closed_standard_output_is_an_error_not_a_panic() {
    let dir = temp_dir("stdout");
    let path = dir.join("p.json");
    std::fs::write(&path, r#"{"waypoints":[[0,0,0,0,0,0],[1,1,1,1,1,1]]}"#).unwrap();
    let args = ["plan", path.to_str().unwrap(), "--robot", "ur5e"];
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_ballista"))
        .args(args)
        .stdout(full)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.starts_with("error: failed printing to stdout: No space left on device"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ballista"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(141), "{err}");
    assert!(err.is_empty(), "{err}");
}

/// The path parameter's scale in PATH.json does not change the plan: `s`
/// spanning 1e10 or 1e-10 gives the time-optimal motion of the default
/// chord-length parameter (a ṡ ceiling used to stretch the first to hours).
#[test]
fn a_path_parameter_of_any_scale_plans_the_same_motion() {
    let dir = temp_dir("plan-s-scale");
    let plan = |s: &str| {
        let path = dir.join("p.json");
        std::fs::write(
            &path,
            format!(
                r#"{{"waypoints":[[0,0,0,0,0,0],[0.5,0.5,0.5,0.5,0.5,0.5],[1,0,1,0,1,0]]{s}}}"#
            ),
        )
        .unwrap();
        ok_json(&["plan", path.to_str().unwrap(), "--robot", "ur5e"])["duration_s"]
            .as_f64()
            .unwrap()
    };
    let reference = plan("");
    assert!(reference > 0.1 && reference < 10.0, "{reference}");
    for s in [
        r#","s":[0,1e10,2e10]"#,
        r#","s":[0,1e-10,2e-10]"#,
        r#","s":[5,6,7]"#,
    ] {
        let d = plan(s);
        // Equal chords: the same gridpoints as the default parameter.
        assert!(
            (d - reference).abs() < 1e-9 * reference,
            "{s}: {d} vs {reference}"
        );
    }
}

/// A plan longer than the wire protocol's µs clock (4294.97 s) is refused
/// before anything is written.
#[test]
fn a_plan_longer_than_the_wire_clock_is_refused() {
    let dir = temp_dir("plan-too-long");
    let path = dir.join("p.json");
    std::fs::write(
        &path,
        r#"{"waypoints":[[0,-1.57,1.57,-1.57,-1.57,0],[0.5,-1.2,1,-1.2,-1.57,0.4]]}"#,
    )
    .unwrap();
    let out = dir.join("t.json");
    fails_with(
        &[
            "plan",
            path.to_str().unwrap(),
            "--robot",
            "ur5e",
            "--tcp-speed-m-s",
            "1e-5",
            "-o",
            out.to_str().unwrap(),
        ],
        "beyond the 4294.97 s the wire protocol's µs clock carries",
    );
    assert!(!out.exists());
}

/// `stream --rtde` checks the knots' own values as the serial controller
/// does, before it connects: a knot velocity beyond the joint speed limit
/// is refused, naming knot, joint and limit.
#[test]
fn stream_rtde_refuses_a_knot_beyond_the_joint_speed_limit() {
    let dir = temp_dir("rtde-knot-velocity");
    let traj = dir.join("t.json");
    let knot = |t: f64, qd0: f64| serde_json::json!({"t_s": t, "q": [0, 0, 0, 0, 0, 0], "qd": [qd0, 0, 0, 0, 0, 0]});
    std::fs::write(
        &traj,
        serde_json::json!({"duration_s": 0.2, "knots": [knot(0.0, 0.0), knot(0.1, 50.0), knot(0.2, 0.0)]})
            .to_string(),
    )
    .unwrap();
    fails_with(
        &["stream", traj.to_str().unwrap(), "--rtde", "127.0.0.1:1"],
        "refused before anything was sent: knot 1 (t = 0.1000 s), joint 0: velocity 50.0000 outside limit 3.1416",
    );
}

/// PATH.json may tighten the robot's limits but not widen them.
#[test]
fn path_limits_above_the_robots_are_refused() {
    let dir = temp_dir("path-limits");
    let path = dir.join("p.json");
    let write = |vel: f64| {
        std::fs::write(
            &path,
            serde_json::json!({
                "waypoints": [[0, 0, 0, 0, 0, 0], [1, 1, 1, 1, 1, 1]],
                "vel_limits_rad_s": [vel, 1, 1, 1, 1, 1],
            })
            .to_string(),
        )
        .unwrap();
    };
    write(100.0);
    fails_with(
        &["plan", path.to_str().unwrap(), "--robot", "ur5e"],
        "vel_limits_rad_s[0] = 100 rad/s is above the robot's limit 3.14159",
    );
    write(1.0);
    let plan = ok_json(&["plan", path.to_str().unwrap(), "--robot", "ur5e"]);
    // 1 rad on every joint at 1 rad/s takes more than a second.
    assert!(plan["duration_s"].as_f64().unwrap() > 1.0, "{plan}");
}
