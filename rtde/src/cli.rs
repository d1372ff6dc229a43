//! CLI glue for the `ballista` binary: the RTDE options of `ballista stream`
//! and `ballista sim`, as clap argument groups the host flattens in.

use std::net::SocketAddr;
use std::path::Path;

use ballista_hil::gripper::GripperConfig;
use ballista_hil::object::{ObjectConfig, TcpModel};
use ballista_hil::plant::PlantConfig;

use anyhow::Context;
use clap::Args;

use crate::hil_plant::HilPlant;
use crate::server::{RtdeServer, ServerConfig};
use crate::sim::SimulatedUr;

/// Controller version `ballista sim --rtde` reports unless told otherwise.
pub const DEFAULT_CONTROLLER_VERSION: &str = "5.15.0.0";
use crate::stream::{stream_rtde_trajectory, Report, StreamOptions};
use crate::trajectory::Trajectory;
use crate::variables::ControllerVersion;

/// The servoj options of `ballista stream TRAJ.json --rtde HOST[:PORT]`.
#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "RTDE (with --rtde)")]
pub struct ServojArgs {
    /// servoj lookahead_time, s (0.03-0.2).
    #[arg(long, default_value_t = 0.03)]
    pub lookahead_s: f64,
    /// servoj gain (100-2000).
    #[arg(long, default_value_t = 2000.0)]
    pub gain: f64,
    /// How far the arm lags the target, s (default: the lookahead time).
    #[arg(long)]
    pub tracking_delay_s: Option<f64>,
    /// Joint speed limit the setpoints are checked against before anything
    /// is sent, rad/s: one value for every joint or six (default the UR5e's
    /// 180°/s; a UR3's wrists take 6.283).
    #[arg(long, value_delimiter = ',', default_value = "3.141592653589793")]
    pub joint_speed_limit_rad_s: Vec<f64>,
}

impl ServojArgs {
    /// Whether any value differs from its default (the flags were given).
    pub fn given(&self) -> bool {
        self.lookahead_s != 0.03
            || self.gain != 2000.0
            || self.tracking_delay_s.is_some()
            || self.joint_speed_limit_rad_s != [std::f64::consts::PI]
    }

    /// Streams `traj` to the robot at `rtde` (`HOST[:PORT]`) and prints the report.
    pub fn stream(&self, traj: &Path, rtde: &str) -> anyhow::Result<Report> {
        let trajectory = Trajectory::from_file(traj)?;
        self.stream_trajectory(&trajectory, &traj.display().to_string(), rtde)
    }

    /// The joint speed limits, rad/s, one per joint.
    pub fn joint_speed_limits(&self) -> anyhow::Result<[f64; 6]> {
        let v = &self.joint_speed_limit_rad_s;
        let joint_speed_limit_rad_s: [f64; 6] = match v.len() {
            1 => [v[0]; 6],
            6 => core::array::from_fn(|j| v[j]),
            n => anyhow::bail!("--joint-speed-limit-rad-s: give 1 or 6 values, got {n}"),
        };
        if let Some(x) = joint_speed_limit_rad_s
            .iter()
            .find(|x| !(x.is_finite() && **x > 0.0))
        {
            anyhow::bail!("--joint-speed-limit-rad-s {x:?} must be positive");
        }
        Ok(joint_speed_limit_rad_s)
    }

    /// Streams `trajectory`, read from the file `name`, to the robot at
    /// `rtde` (`HOST[:PORT]`) and prints the report.
    pub fn stream_trajectory(
        &self,
        trajectory: &Trajectory,
        name: &str,
        rtde: &str,
    ) -> anyhow::Result<Report> {
        let joint_speed_limit_rad_s = self.joint_speed_limits()?;
        let options = StreamOptions {
            lookahead_s: self.lookahead_s,
            gain: self.gain,
            tracking_delay_s: self.tracking_delay_s,
            joint_speed_limit_rad_s,
            ..StreamOptions::default()
        };
        let report = stream_rtde_trajectory(trajectory, rtde, &options)
            .with_context(|| format!("streaming {name} to {rtde}"))?;
        println!("{}", summary(&report));
        Ok(report)
    }
}

/// One readable paragraph about a run.
pub fn summary(r: &Report) -> String {
    let mut s = format!(
        "streamed {} setpoints at {:.0} Hz to controller {}; {} acknowledged, {} late cycles, max following error {:.4} rad",
        r.setpoints,
        1.0 / r.cycle_s,
        r.controller_version,
        r.acknowledged,
        r.late_cycles,
        r.max_following_error_rad
    );
    if let Some(rel) = &r.release {
        match rel.timing_error_s {
            Some(e) => s.push_str(&format!(
                "; release planned at {:.4} s (cycle {}), switched at {:.4} s ({:+.1} ms)",
                rel.planned_switch_s,
                rel.planned_cycle,
                rel.observed_switch_s.unwrap_or(f64::NAN),
                e * 1e3
            )),
            None => s.push_str("; release NOT observed"),
        }
    }
    s
}

/// The RTDE options of `ballista sim`: serve a simulated UR running the
/// streaming program instead of Ballista's own controller.
#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "RTDE")]
pub struct SimRtdeArgs {
    /// Serve a simulated UR on RTDE at ADDR (127.0.0.1:30004 when given
    /// without a value; loopback unless --allow-remote).
    #[arg(
        long = "rtde",
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = "127.0.0.1:30004"
    )]
    pub rtde: Option<SocketAddr>,
    /// Allow a non-loopback RTDE address.
    #[arg(long, requires = "rtde")]
    pub allow_remote: bool,
    /// Controller version the simulated UR reports, MAJOR.MINOR[.BUGFIX[.BUILD]]
    /// (with --rtde; default 5.15.0.0).
    #[arg(long, requires = "rtde")]
    pub controller_version: Option<String>,
}

/// What the simulated UR runs over: its arm, gripper and object.
pub struct SimulatedArm {
    /// Initial joint positions, rad.
    pub q0_rad: [f64; 6],
    /// Seed of the encoder noise and gripper jitter.
    pub seed: u64,
    /// The arm's dynamics.
    pub plant: PlantConfig,
    /// The gripper's timing.
    pub gripper: GripperConfig,
    /// The thrown object.
    pub object: ObjectConfig,
    /// Height of the landing plane, m.
    pub landing_plane_z_m: f64,
    /// Forward kinematics of the tool, for the object's release state.
    pub tcp_model: Box<dyn TcpModel + Send>,
}

impl SimRtdeArgs {
    /// Serves `arm` on RTDE at `addr` until Ctrl-C or `duration_s`, then
    /// prints the release and the landing.
    pub fn serve(
        &self,
        addr: SocketAddr,
        arm: SimulatedArm,
        duration_s: Option<f64>,
    ) -> anyhow::Result<()> {
        let text = self
            .controller_version
            .as_deref()
            .unwrap_or(DEFAULT_CONTROLLER_VERSION);
        let version = ControllerVersion::parse(text).with_context(|| {
            format!(
                "controller version {:?} is not MAJOR.MINOR[.BUGFIX[.BUILD]]",
                text
            )
        })?;
        if let Some(j) = arm.q0_rad.iter().position(|q| !q.is_finite()) {
            anyhow::bail!("initial joint {j} is not finite");
        }
        let cycle_s = 1.0 / version.max_frequency_hz();
        let config = ServerConfig {
            bind: addr,
            allow_non_loopback: self.allow_remote,
            version,
            cycle_hz: version.max_frequency_hz(),
            pace: crate::server::Pace::RealTime,
        };
        let (plant, throw) = HilPlant::new(arm.plant, arm.q0_rad, arm.seed)?.with_throw(
            arm.gripper,
            arm.object,
            arm.landing_plane_z_m,
            arm.tcp_model,
            arm.seed.wrapping_add(1),
        );
        let robot = SimulatedUr::new(plant, cycle_s).on_release(move |r| {
            eprintln!(
                "gripper output switched at t = {:.4} s (setpoint {})",
                r.t_s, r.sequence
            );
        });
        let rt = tokio::runtime::Runtime::new()?;
        rt.block_on(async {
            let server = RtdeServer::start(config, Box::new(robot)).await?;
            println!(
                "simulated UR (controller {version}) serving RTDE on {}",
                server.local_addr()
            );
            println!(
                "connect with: ballista stream TRAJ.json --rtde {}",
                server.local_addr()
            );
            match duration_s {
                Some(s) => {
                    tokio::select! {
                        r = tokio::signal::ctrl_c() => r?,
                        () = tokio::time::sleep(std::time::Duration::from_secs_f64(s.max(0.0))) => {}
                    }
                }
                None => tokio::signal::ctrl_c().await?,
            }
            drop(server);
            anyhow::Ok(())
        })?;
        match throw.landing() {
            Some(Ok(l)) => println!(
                "object landed at ({:.3}, {:.3}, {:.3}) m after {:.3} s",
                l.p_m.x, l.p_m.y, l.p_m.z, l.flight_time_s
            ),
            Some(Err(e)) => println!("object released, flight: {e}"),
            None => println!("object not released"),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Stream {
        #[command(flatten)]
        args: ServojArgs,
    }

    #[derive(Parser)]
    struct Sim {
        #[command(flatten)]
        args: SimRtdeArgs,
    }

    fn arm() -> SimulatedArm {
        SimulatedArm {
            q0_rad: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
            seed: 1,
            plant: PlantConfig::ur5e(),
            gripper: GripperConfig::default(),
            object: ObjectConfig::empty_bottle(),
            landing_plane_z_m: 0.0,
            tcp_model: Box::new(|_: &[f64], _: &[f64]| ballista_hil::object::TcpState {
                base_T_tool: nalgebra::Isometry3::identity(),
                linear_velocity_m_s: nalgebra::Vector3::zeros(),
                angular_velocity_rad_s: nalgebra::Vector3::zeros(),
            }),
        }
    }

    #[test]
    fn servoj_arguments_default_to_ur_recommendations() {
        let s = Stream::parse_from(["ballista"]).args;
        assert_eq!(
            (s.lookahead_s, s.gain, s.tracking_delay_s),
            (0.03, 2000.0, None)
        );
    }

    #[test]
    fn rtde_without_a_value_is_loopback_30004_and_remote_needs_the_flag() {
        assert_eq!(Sim::parse_from(["ballista"]).args.rtde, None);
        let s = Sim::parse_from(["ballista", "--rtde"]).args;
        assert_eq!(s.rtde, Some("127.0.0.1:30004".parse().unwrap()));
        let remote = Sim::parse_from(["ballista", "--rtde", "0.0.0.0:30004"]).args;
        let addr = remote.rtde.unwrap();
        let e = format!("{:#}", remote.serve(addr, arm(), Some(0.0)).unwrap_err());
        assert!(e.contains("non-loopback"), "{e}");
    }

    #[test]
    fn a_bad_controller_version_is_named() {
        let s = Sim::parse_from(["ballista", "--rtde", "--controller-version", "five"]).args;
        let e = format!(
            "{:#}",
            s.serve(s.rtde.unwrap(), arm(), Some(0.0)).unwrap_err()
        );
        assert!(e.contains("\"five\""), "{e}");
    }

    #[test]
    fn missing_trajectory_file_is_named() {
        let s = Stream::parse_from(["ballista"]).args;
        let e = format!(
            "{:#}",
            s.stream(Path::new("/nonexistent/TRAJ.json"), "127.0.0.1:1")
                .unwrap_err()
        );
        assert!(e.contains("/nonexistent/TRAJ.json"), "{e}");
    }
}
