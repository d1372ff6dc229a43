//! Controlled stops off the path: a time-optimal, jerk-limited profile from
//! the current commanded state to rest, within each joint's acceleration and
//! jerk limits, computed by Ruckig (velocity interface, target velocity and
//! acceleration zero, joints time-synchronized so they come to rest
//! together).
//!
//! Ruckig's velocity-interface steps are driven here directly, as its target
//! calculator does for `ControlInterface::Velocity`: per joint a brake
//! pre-profile (acceleration back inside its limit) and step 1 (the
//! minimal-duration profile; a target at rest blocks no interval); the
//! earliest duration no joint blocks, which is the longest; step 2
//! stretches every other joint to it. Going through `TargetCalculator`
//! instead would link all of Ruckig's position-interface solvers and its
//! float-formatting error messages, for a runtime branch a stop never takes
//! (the board image was 172 KiB with them, 54.5 KiB without). Step 1 is
//! ported in `step1` for the target at rest, without rsruckig's six
//! candidate profiles and block per joint, whose copies were nine tenths of
//! a stop's cost on the board; step 2 in `step2`, to restore upstream
//! Ruckig's jerk bound.
//!
//! The trajectory is allocated once at init, sized to the DoF, and reused:
//! planning and sampling a stop allocate nothing (the counting-allocator
//! test in `tests/no_alloc.rs` proves it).

use ballista_shared::units::{JointLimit, MAX_JOINTS};
use rsruckig::profile::Profile;
use rsruckig::trajectory::Trajectory;
use rsruckig::util::DataArrayOrVec;

use crate::setpoint::JointState;

mod step1;
mod step2;

/// Ruckig's cap on a trajectory's duration, s (its `ErrorTrajectoryDuration`).
const DURATION_MAX_S: f64 = 7.6e3;

/// One joint's limits as the stop uses them (symmetric acceleration).
#[derive(Clone, Copy, Default)]
struct StopLimit {
    acceleration_max: f64,
    jerk_max: f64,
}

/// A planned stop, sampled each tick until it ends.
pub(crate) struct StopPlanner {
    limits: [StopLimit; MAX_JOINTS],
    trajectory: Trajectory<0>,
    position: DataArrayOrVec<f64, 0>,
    velocity: DataArrayOrVec<f64, 0>,
    acceleration: DataArrayOrVec<f64, 0>,
    duration_s: f64,
}

/// Ruckig found no stop profile (it should not, from a finite state with
/// positive limits); the caller holds position instead.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct StopFailed;

impl StopPlanner {
    /// A planner for one joint per entry of `limits` (at most `MAX_JOINTS`).
    pub fn new(limits: &[JointLimit]) -> Self {
        let dof = Some(limits.len().min(MAX_JOINTS));
        let mut stop_limits = [StopLimit::default(); MAX_JOINTS];
        for (s, l) in stop_limits.iter_mut().zip(limits) {
            *s = StopLimit {
                acceleration_max: f64::from(l.acceleration_max_rad_s2),
                jerk_max: f64::from(l.jerk_max_rad_s3),
            };
        }
        let mut planner = Self {
            limits: stop_limits,
            trajectory: Trajectory::new(dof),
            position: DataArrayOrVec::new(dof, 0.0),
            velocity: DataArrayOrVec::new(dof, 0.0),
            acceleration: DataArrayOrVec::new(dof, 0.0),
            duration_s: 0.0,
        };
        // Plan one stop now so that any lazily sized buffer is sized at init.
        let mut warm = JointState::default();
        if let Some(v) = warm.qd.first_mut() {
            *v = 0.5;
        }
        let _ = planner.plan(&warm);
        planner
    }

    /// Plans a stop from `from` (commanded state); returns its duration, s.
    pub fn plan(&mut self, from: &JointState) -> Result<f64, StopFailed> {
        // Ruckig's input validation formats messages (code size, and an
        // allocation); the stop's input is checked here instead: finite
        // current state, positive limits (checked with the config), target
        // velocity and acceleration zero.
        let finite = from
            .q
            .iter()
            .chain(&from.qd)
            .chain(&from.qdd)
            .all(|x| x.is_finite());
        if !finite {
            return Err(StopFailed);
        }
        let profiles = self.trajectory.profiles.first_mut().ok_or(StopFailed)?;

        // Step 1 per joint: brake into the acceleration limits, then the
        // minimal-duration profile to zero velocity and acceleration, kept
        // in the joint's profile. A target at rest blocks no interval, so a
        // joint's block is that profile's duration alone.
        let mut t_min = [0.0f64; MAX_JOINTS];
        for ((p, t), (l, ((&q, &qd), &qdd))) in profiles.iter_mut().zip(&mut t_min).zip(
            self.limits
                .iter()
                .zip(from.q.iter().zip(&from.qd).zip(&from.qdd)),
        ) {
            let (a_max, a_min, j_max) = (l.acceleration_max, -l.acceleration_max, l.jerk_max);
            let (q, qd, qdd) = (f64::from(q), f64::from(qd), f64::from(qdd));
            p.brake
                .get_velocity_brake_trajectory(qdd, a_max, a_min, j_max);
            p.set_boundary_for_velocity(q, qd, qdd, 0.0, 0.0);
            let Profile {
                brake,
                p: pos,
                v: vel,
                a: acc,
                ..
            } = p;
            brake.finalize(&mut pos[0], &mut vel[0], &mut acc[0]);
            *t = step1::min_profile_to_rest(p, a_max, a_min, j_max).ok_or(StopFailed)?;
        }

        // Synchronization: the earliest minimal duration that no joint
        // blocks, which with no interval blocked is the longest finite one
        // (a joint that needs longer blocks it). The first joint that has it
        // limits (Ruckig's sort picks the last); joints tied with it keep
        // their minimal profiles too, so which of them limits changes
        // nothing.
        let blocks = t_min.get(..profiles.len()).ok_or(StopFailed)?;
        let mut best: Option<(f64, usize)> = None;
        for (joint, &t) in blocks.iter().enumerate() {
            if t.is_finite() && best.is_none_or(|(t_best, _)| t > t_best) {
                best = Some((t, joint));
            }
        }
        let (t_sync, limiting) = best.ok_or(StopFailed)?;
        if t_sync > DURATION_MAX_S || blocks.iter().any(|&m| m > t_sync) {
            return Err(StopFailed);
        }

        // Step 2: the limiting joint keeps its minimal profile; every other
        // joint is stretched to the same duration.
        for (joint, ((p, &t), l)) in profiles
            .iter_mut()
            .zip(&t_min)
            .zip(&self.limits)
            .enumerate()
        {
            // A joint whose own minimal duration (its brake pre-profile
            // included) is the stop's keeps its minimal profile. (Ruckig
            // compares the duration less the brake pre-profile with it, so
            // a joint tied with the limiting one after a brake went to step
            // 2 at exactly its minimal duration, where step 2 finds no
            // profile, and the stop failed.)
            if joint == limiting || (t_sync - t).abs() < 2.0 * f64::EPSILON {
                continue;
            }
            let t_profile = t_sync - p.brake.duration - p.accel.duration;
            let (a_max, a_min, j_max) = (l.acceleration_max, -l.acceleration_max, l.jerk_max);
            if !step2::velocity_profile_of_duration(p, t_profile, a_max, a_min, j_max) {
                return Err(StopFailed);
            }
        }

        self.trajectory.duration = t_sync;
        if let Some(t) = self.trajectory.cumulative_times.first_mut() {
            *t = t_sync;
        }
        self.duration_s = t_sync;
        Ok(t_sync)
    }

    /// Duration of the planned stop, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The planned stop `t_s` seconds after it began (at rest past its end).
    pub fn sample(&mut self, t_s: f64, out: &mut JointState) {
        let mut section = None;
        self.trajectory.at_time(
            t_s.min(self.duration_s),
            &mut Some(&mut self.position),
            &mut Some(&mut self.velocity),
            &mut Some(&mut self.acceleration),
            &mut None,
            &mut section,
        );
        let done = t_s >= self.duration_s;
        for (((q, qd), qdd), ((&p, &v), &a)) in out
            .q
            .iter_mut()
            .zip(out.qd.iter_mut())
            .zip(out.qdd.iter_mut())
            .zip(
                self.position
                    .iter()
                    .zip(self.velocity.iter())
                    .zip(self.acceleration.iter()),
            )
        {
            *q = p as f32;
            *qd = if done { 0.0 } else { v as f32 };
            *qdd = if done { 0.0 } else { a as f32 };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballista_shared::units::JointLimit;

    fn limit(a: f32, j: f32) -> JointLimit {
        JointLimit {
            position_min_rad: -10.0,
            position_max_rad: 10.0,
            velocity_max_rad_s: 4.0,
            acceleration_max_rad_s2: a,
            jerk_max_rad_s3: j,
        }
    }

    /// Closed form of the time-optimal jerk-limited stop from (v0, a0 = 0):
    /// with v0 ≥ a²/j the deceleration saturates, T = v0/a + a/j; else
    /// T = 2·√(v0/j). The velocity is point-symmetric about T/2, so the
    /// distance is v0·T/2.
    fn reference(v0: f64, a: f64, j: f64) -> (f64, f64) {
        let t = if v0 >= a * a / j {
            v0 / a + a / j
        } else {
            2.0 * (v0 / j).sqrt()
        };
        (t, v0 * t / 2.0)
    }

    #[test]
    fn a_stop_matches_the_closed_form_time_optimal_profile() {
        for (v0, a, j) in [
            (3.0f32, 8.0f32, 80.0f32),
            (0.2, 10.0, 100.0),
            (-2.5, 15.0, 150.0),
        ] {
            let mut planner = StopPlanner::new(&[limit(a, j)]);
            let mut from = JointState::default();
            from.q[0] = 1.0;
            from.qd[0] = v0;
            let duration = planner.plan(&from).unwrap();
            let (t_ref, d_ref) = reference(f64::from(v0.abs()), f64::from(a), f64::from(j));
            assert!((duration - t_ref).abs() < 1e-6, "T {duration} vs {t_ref}");
            let mut end = JointState::default();
            planner.sample(duration, &mut end);
            let travelled = f64::from(end.q[0] - 1.0) * f64::from(v0.signum());
            assert!(
                (travelled - d_ref).abs() < 1e-5,
                "distance {travelled} vs {d_ref}"
            );
            assert_eq!(end.qd[0], 0.0);
        }
    }

    /// Six joints with different limits, each given (v0, a0) with a0 up to
    /// 1.5× its limit (so the brake pre-profile is exercised too).
    fn six_joint_case(seed: &[(f32, f32); 6]) -> ([JointLimit; 6], JointState) {
        let limits = [
            limit(8.0, 80.0),
            limit(8.0, 80.0),
            limit(10.0, 100.0),
            limit(15.0, 150.0),
            limit(15.0, 150.0),
            limit(15.0, 150.0),
        ];
        let mut from = JointState::default();
        for (i, ((&(v, a), l), q)) in seed.iter().zip(&limits).zip(&mut from.q).enumerate() {
            *q = 0.1 * i as f32 - 0.3;
            from.qd[i] = v;
            from.qdd[i] = a * 1.5 * l.acceleration_max_rad_s2;
        }
        (limits, from)
    }

    /// Ruckig's own target calculator, velocity interface, time-synchronized:
    /// the planner must produce the very same stop.
    fn ruckig_reference(limits: &[JointLimit], from: &JointState) -> Trajectory<0> {
        use rsruckig::calculator_target::TargetCalculator;
        use rsruckig::prelude::*;
        let dof = Some(limits.len());
        let mut input = InputParameter::<0>::new(dof);
        input.control_interface = ControlInterface::Velocity;
        input.synchronization = Synchronization::Time;
        for (i, l) in limits.iter().enumerate() {
            input.max_velocity[i] = f64::from(l.velocity_max_rad_s);
            input.max_acceleration[i] = f64::from(l.acceleration_max_rad_s2);
            input.max_jerk[i] = f64::from(l.jerk_max_rad_s3);
            input.current_position[i] = f64::from(from.q[i]);
            input.current_velocity[i] = f64::from(from.qd[i]);
            input.current_acceleration[i] = f64::from(from.qdd[i]);
            input.target_position[i] = f64::from(from.q[i]);
            input.target_velocity[i] = 0.0;
            input.target_acceleration[i] = 0.0;
        }
        let mut trajectory = Trajectory::new(dof);
        let result = TargetCalculator::<0>::new(dof)
            .calculate::<ThrowErrorHandler>(&input, &mut trajectory, 1e-3)
            .expect("Ruckig plans the stop");
        assert_eq!(result, RuckigResult::Working);
        trajectory
    }

    #[test]
    fn a_stretched_stop_stays_within_the_jerk_limit_where_rsruckigs_step_2_does_not() {
        // Joint 3 starts nearly at rest but accelerating towards zero
        // velocity; stretched to joint 5's longer stop, rsruckig's step 2
        // picks a two-phase profile with ~10× the jerk limit.
        let mut from = JointState::default();
        from.qd[3] = -0.031_854_432;
        from.qdd[3] = 9.923_087;
        from.qdd[5] = -12.309_326;
        let limits = six_joint_case(&[(0.0, 0.0); 6]).0;
        let jerk_max = f64::from(limits[3].jerk_max_rad_s3);
        let reference = ruckig_reference(&limits, &from);
        let theirs = reference.profiles[0][3]
            .j
            .iter()
            .fold(0.0f64, |m, j| m.max(j.abs()));
        assert!(theirs > 5.0 * jerk_max, "rsruckig's jerk {theirs}");

        let mut planner = StopPlanner::new(&limits);
        let duration = planner.plan(&from).unwrap();
        assert!((duration - reference.duration).abs() < 1e-12);
        let ours = planner.trajectory.profiles[0][3];
        let peak = ours.j.iter().fold(0.0f64, |m, j| m.max(j.abs()));
        assert!(peak <= jerk_max + 1e-9, "jerk {peak} of {jerk_max}");
        assert!((ours.brake.duration + ours.t_sum[6] - duration).abs() < 1e-12);
        assert!(ours.v[7].abs() < 1e-8 && ours.a[7].abs() < 1e-8);
    }

    #[test]
    fn joints_tied_in_their_stop_time_after_a_brake_pre_profile_stop_together() {
        // Two joints alike, each accelerating beyond its limit (a brake
        // pre-profile first): the joint that does not limit has the stop's
        // duration as its own minimal one, and keeps its minimal profile.
        let limits = [limit(8.0, 80.0), limit(8.0, 80.0)];
        let mut from = JointState::default();
        for j in 0..2 {
            from.qd[j] = -0.5;
            from.qdd[j] = 9.0;
        }
        let mut planner = StopPlanner::new(&limits);
        let duration = planner.plan(&from).unwrap();
        let mut single = StopPlanner::new(&limits[..1]);
        assert_eq!(duration.to_bits(), single.plan(&from).unwrap().to_bits());
        let (mut both, mut one) = (JointState::default(), JointState::default());
        for k in 0..=20 {
            let t = duration * f64::from(k) / 20.0;
            planner.sample(t, &mut both);
            single.sample(t, &mut one);
            assert_eq!(
                (both.q[0], both.qd[0], both.qdd[0]),
                (one.q[0], one.qd[0], one.qdd[0])
            );
            assert_eq!(
                (both.q[1], both.qd[1], both.qdd[1]),
                (one.q[0], one.qd[0], one.qdd[0])
            );
        }
    }

    proptest::proptest! {
        #[test]
        fn joints_alike_or_nearly_alike_stop_together(
            v0 in -3.0f32..3.0,
            a_ratio in 1.001f32..1.5,
            dv in proptest::prop_oneof![proptest::strategy::Just(0.0f32), -1e-5f32..1e-5],
        ) {
            // The second joint's speed equal, or a few ulp to 10 µrad/s
            // off: its minimal duration ties with the first's or falls a
            // hair short, and it is stretched by that hair.
            let limits = [limit(8.0, 80.0), limit(8.0, 80.0)];
            let mut from = JointState::default();
            from.qd[0] = v0;
            from.qd[1] = v0 + dv;
            from.qdd[0] = 8.0 * a_ratio * -v0.signum();
            from.qdd[1] = from.qdd[0];
            let mut planner = StopPlanner::new(&limits);
            let duration = planner.plan(&from);
            proptest::prop_assert!(duration.is_ok(), "from {:?}", from);
        }

        #[test]
        fn step_1_finds_the_profile_and_duration_rsruckigs_step_1_and_block_do(
            v0 in -4.0f64..4.0,
            a0 in -12.0f64..12.0,
            a_max in 2.0f64..20.0,
            jerk_ratio in 2.0f64..20.0,
            q0 in -3.0f64..3.0,
        ) {
            use rsruckig::block::Block;
            use rsruckig::velocity_third_step1::VelocityThirdOrderStep1;
            // After a brake pre-profile where |a0| exceeds the limit, as
            // the planner calls it.
            let (a_min, j_max) = (-a_max, a_max * jerk_ratio);
            let mut input = Profile::default();
            input.brake.get_velocity_brake_trajectory(a0, a_max, a_min, j_max);
            input.set_boundary_for_velocity(q0, v0, a0, 0.0, 0.0);
            let Profile { brake, p: pos, v: vel, a: acc, .. } = &mut input;
            brake.finalize(&mut pos[0], &mut vel[0], &mut acc[0]);

            let mut theirs = Block::default();
            let mut step1 = VelocityThirdOrderStep1::new(
                input.v[0], input.a[0], input.vf, input.af, a_max, a_min, j_max,
            );
            let mut ours = input;
            let found = step1.get_profile(&mut input, &mut theirs);
            let t_min = step1::min_profile_to_rest(&mut ours, a_max, a_min, j_max);
            proptest::prop_assert_eq!(t_min.is_some(), found);
            proptest::prop_assert!(theirs.a.is_none() && theirs.b.is_none());
            if let Some(t_min) = t_min {
                let p = &theirs.p_min;
                proptest::prop_assert_eq!(t_min.to_bits(), theirs.t_min.to_bits());
                proptest::prop_assert_eq!((ours.t, ours.t_sum, ours.j), (p.t, p.t_sum, p.j));
                proptest::prop_assert_eq!((ours.a, ours.v, ours.p), (p.a, p.v, p.p));
                proptest::prop_assert_eq!(ours.limits, p.limits);
                proptest::prop_assert_eq!(ours.direction, p.direction);
                proptest::prop_assert_eq!(ours.control_signs, p.control_signs);
            }
        }

        #[test]
        fn a_six_joint_stop_is_the_one_ruckigs_target_calculator_plans(
            seed in proptest::array::uniform6((-4.0f32..4.0, -1.0f32..1.0)),
        ) {
            let (limits, from) = six_joint_case(&seed);
            let reference = ruckig_reference(&limits, &from);
            let mut planner = StopPlanner::new(&limits);
            let duration = planner.plan(&from).unwrap();
            proptest::prop_assert!((duration - reference.duration).abs() < 1e-9,
                "T {} vs Ruckig {}", duration, reference.duration);
            // rsruckig 3.0.1's step 2 can return a stretched profile whose
            // jerk exceeds the limit (see `step2`); where it does, ours must
            // differ and stay within the limit, elsewhere it must agree.
            let ours_profiles = planner.trajectory.profiles.first().unwrap();
            let theirs_profiles = reference.profiles.first().unwrap();
            let over = |p: &Profile, l: &JointLimit| {
                p.j.iter().chain(&p.brake.j).any(|j| j.abs() > f64::from(l.jerk_max_rad_s3) + 1e-9)
            };
            let mut agree = [true; 6];
            for (i, ((ours_p, theirs_p), l)) in
                ours_profiles.iter().zip(theirs_profiles.iter()).zip(&limits).enumerate()
            {
                proptest::prop_assert!(!over(ours_p, l), "joint {} over its jerk limit", i);
                agree[i] = !over(theirs_p, l);
            }
            let mut ours = JointState::default();
            let mut theirs = [
                DataArrayOrVec::<f64, 0>::new(Some(6), 0.0),
                DataArrayOrVec::new(Some(6), 0.0),
                DataArrayOrVec::new(Some(6), 0.0),
            ];
            for k in 0..=20 {
                let t = duration * f64::from(k) / 20.0;
                planner.sample(t, &mut ours);
                let [p, v, a] = &mut theirs;
                reference.at_time(t, &mut Some(p), &mut Some(v), &mut Some(a), &mut None, &mut None);
                for i in (0..6).filter(|&i| agree[i]) {
                    proptest::prop_assert!((f64::from(ours.q[i]) - theirs[0][i]).abs() < 1e-5);
                    if k < 20 {
                        proptest::prop_assert!((f64::from(ours.qd[i]) - theirs[1][i]).abs() < 1e-5);
                        proptest::prop_assert!((f64::from(ours.qdd[i]) - theirs[2][i]).abs() < 1e-4);
                    }
                }
            }
        }

        #[test]
        fn a_six_joint_stop_ends_together_within_acceleration_and_jerk_limits(
            seed in proptest::array::uniform6((-4.0f32..4.0, -0.66f32..0.66)),
        ) {
            // a0 within the limits here (|a0| ≤ 0.99 a_max), so no brake.
            let (limits, from) = six_joint_case(&seed);
            let mut planner = StopPlanner::new(&limits);
            let duration = planner.plan(&from).unwrap();
            // No joint can stop sooner than its own minimal time, which for
            // a0 = 0 is the closed form; the slowest one sets the duration.
            let mut previous = from;
            let dt = 1e-4;
            let steps = (duration / dt).ceil() as u32;
            for k in 1..=steps + 5 {
                let mut now = JointState::default();
                planner.sample(f64::from(k) * dt, &mut now);
                for (i, l) in limits.iter().enumerate() {
                    let a_max = l.acceleration_max_rad_s2 * 1.0001;
                    let jerk = (now.qdd[i] - previous.qdd[i]) / dt as f32;
                    proptest::prop_assert!(now.qdd[i].abs() <= a_max.max(from.qdd[i].abs()),
                        "joint {} a {}", i, now.qdd[i]);
                    if k <= steps {
                        proptest::prop_assert!(jerk.abs() <= l.jerk_max_rad_s3 * 1.01,
                            "joint {} jerk {} at k {} of {} ({} -> {}), from {:?}", i, jerk, k, steps, previous.qdd[i], now.qdd[i], from);
                    }
                    if f64::from(k) * dt >= duration {
                        proptest::prop_assert_eq!(now.qd[i], 0.0);
                        proptest::prop_assert_eq!(now.qdd[i], 0.0);
                    }
                }
                previous = now;
            }
            // Time synchronization: every joint's profile (brake pre-profile
            // included) ends at the common duration, none earlier.
            let profiles = planner.trajectory.profiles.first().unwrap();
            for (i, p) in profiles.iter().enumerate() {
                let jerk_max = f64::from(limits[i].jerk_max_rad_s3) + 1e-9;
                proptest::prop_assert!(p.j.iter().chain(&p.brake.j).all(|j| j.abs() <= jerk_max),
                    "joint {} jerk {:?}", i, p.j);
                let end_s = p.brake.duration + p.t_sum[6];
                proptest::prop_assert!((end_s - duration).abs() < 1e-9,
                    "joint {} ends at {} of {}", i, end_s, duration);
            }
        }
    }
}
