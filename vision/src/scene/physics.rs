//! Dropping objects into the bin with rapier3d until they come to rest.

use super::objects::{Bin, Shape};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// Simulation step, seconds (rapier's default 60 Hz).
pub const STEP_S: f64 = 1.0 / 60.0;
/// Speed below which a body counts as at rest, metres per second.
pub const REST_SPEED_M_S: f64 = 0.02;
/// Angular speed below which a body counts as at rest, radians per second.
pub const REST_ANGULAR_SPEED_RAD_S: f64 = 0.3;
/// Upper bound on steps when settling a pile (10 s of simulated time).
pub const MAX_SETTLE_STEPS: usize = 600;

/// A pile of rigid bodies resting on the table, optionally inside a bin.
pub struct PhysicsPile {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    pipeline: PhysicsPipeline,
    params: IntegrationParameters,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    ccd: CCDSolver,
    handles: Vec<Option<RigidBodyHandle>>,
}

fn to_rapier_pose(p: &Isometry3<f64>) -> Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

fn from_rapier_pose(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let q = p.rotation;
    Isometry3::from_parts(
        Translation3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z)),
        UnitQuaternion::from_quaternion(Quaternion::new(
            f64::from(q.w),
            f64::from(q.x),
            f64::from(q.y),
            f64::from(q.z),
        )),
    )
}

/// Sides of the prism that stands in for a bottle body in the simulation.
const BODY_PRISM_SIDES: usize = 24;

/// A prism along Y whose faces touch the cylinder of radius `r`.
///
/// rapier's round cylinders keep rolling on flat ground; a prism rests on a
/// face with its axis at exactly `r`, where the rendered cylinder would rest.
fn prism_y(half_height_m: f64, r: f64) -> SharedShape {
    let n = BODY_PRISM_SIDES;
    let r_vertex = r / (std::f64::consts::PI / n as f64).cos();
    let pts: Vec<Vector> = (0..n)
        .flat_map(|i| {
            let a = std::f64::consts::TAU * (i as f64 + 0.5) / n as f64;
            let (x, z) = ((r_vertex * a.cos()) as f32, (r_vertex * a.sin()) as f32);
            [
                Vector::new(x, -half_height_m as f32, z),
                Vector::new(x, half_height_m as f32, z),
            ]
        })
        .collect();
    SharedShape::convex_hull(&pts).expect("a prism is convex")
}

fn collider_for(shape: &Shape) -> ColliderBuilder {
    let builder = match shape {
        Shape::Bottle(b) => {
            let body = prism_y(b.body_length_m / 2.0, b.body_radius_m);
            let neck =
                SharedShape::cylinder((b.neck_length_m / 2.0) as f32, b.neck_radius_m as f32);
            let neck_y = b.body_length_m / 2.0 + b.neck_length_m / 2.0;
            ColliderBuilder::compound(vec![
                (Pose::IDENTITY, body),
                (
                    Pose::from_translation(Vector::new(0.0, neck_y as f32, 0.0)),
                    neck,
                ),
            ])
        }
        Shape::Cuboid { half_extents_m: h } => {
            ColliderBuilder::cuboid(h[0] as f32, h[1] as f32, h[2] as f32)
        }
    };
    builder.friction(0.6).restitution(0.05).density(300.0)
}

impl PhysicsPile {
    /// An empty table (plane z = 0) with an optional bin on it.
    pub fn new(bin: Option<&Bin>) -> Self {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let ground = bodies.insert(RigidBodyBuilder::fixed().build());
        colliders.insert_with_parent(
            ColliderBuilder::cuboid(5.0, 5.0, 0.5)
                .translation(Vector::new(0.0, 0.0, -0.5))
                .friction(0.6)
                .build(),
            ground,
            &mut bodies,
        );
        if let Some(bin) = bin {
            for (c, h) in bin.walls() {
                colliders.insert_with_parent(
                    ColliderBuilder::cuboid(h[0] as f32, h[1] as f32, h[2] as f32)
                        .translation(Vector::new(c.x as f32, c.y as f32, c.z as f32))
                        .friction(0.4)
                        .build(),
                    ground,
                    &mut bodies,
                );
            }
        }
        Self {
            bodies,
            colliders,
            pipeline: PhysicsPipeline::new(),
            params: IntegrationParameters::default(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            ccd: CCDSolver::new(),
            handles: Vec::new(),
        }
    }

    /// Adds a body at `world_T_object`; returns its index (stable across removals).
    pub fn add(&mut self, shape: &Shape, world_T_object: &Isometry3<f64>) -> usize {
        let body = RigidBodyBuilder::dynamic()
            .pose(to_rapier_pose(world_T_object))
            .linear_damping(0.5)
            .angular_damping(4.0)
            .build();
        let h = self.bodies.insert(body);
        self.colliders
            .insert_with_parent(collider_for(shape).build(), h, &mut self.bodies);
        self.handles.push(Some(h));
        self.handles.len() - 1
    }

    /// Removes body `index` (a picked object); the rest wake up.
    pub fn remove(&mut self, index: usize) {
        if let Some(h) = self.handles.get_mut(index).and_then(Option::take) {
            self.remove_body(h);
        }
    }

    /// Removes a body with its colliders and wakes the rest, which may have
    /// rested on it.
    fn remove_body(&mut self, h: RigidBodyHandle) {
        self.bodies.remove(
            h,
            &mut self.islands,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            true,
        );
        for (_, b) in self.bodies.iter_mut() {
            b.wake_up(true);
        }
    }

    /// Gives body `index` a velocity change (a failed pick disturbing it), metres per second.
    pub fn nudge(&mut self, index: usize, dv_m_s: Vector3<f64>) {
        if let Some(Some(h)) = self.handles.get(index) {
            let b = &mut self.bodies[*h];
            let m = b.mass();
            b.apply_impulse(
                Vector::new(dv_m_s.x as f32, dv_m_s.y as f32, dv_m_s.z as f32) * m,
                true,
            );
        }
    }

    /// Moves a kinematic tool through `waypoints` (positions of its tip, world
    /// frame, metres) at `speed_m_s` and then takes it away. The tool is a
    /// vertical capsule of radius `radius_m` rising `shaft_m` above its tip, so
    /// whatever it meets on the way (the parcel it pushes, a neighbour, a body
    /// resting on the parcel) is pushed by contact, not moved by hand. Returns
    /// the steps taken.
    pub fn push_with_tool(
        &mut self,
        waypoints: &[Point3<f64>],
        radius_m: f64,
        shaft_m: f64,
        speed_m_s: f64,
    ) -> usize {
        let Some(first) = waypoints.first() else {
            return 0;
        };
        let half = (shaft_m / 2.0).max(0.0);
        let centre = |tip: &Point3<f64>| {
            let c = tip.coords + Vector3::z() * (half + radius_m);
            Vector::new(c.x as f32, c.y as f32, c.z as f32)
        };
        let tool = self.bodies.insert(
            RigidBodyBuilder::kinematic_position_based()
                .translation(centre(first))
                .build(),
        );
        self.colliders.insert_with_parent(
            ColliderBuilder::capsule_z(half as f32, radius_m as f32)
                .friction(0.3)
                .build(),
            tool,
            &mut self.bodies,
        );
        let step_m = (speed_m_s * STEP_S).max(1e-4);
        let mut steps = 0;
        for pair in waypoints.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            let n = (((b - a).norm() / step_m).ceil() as usize).max(1);
            for i in 1..=n {
                let p = a + (b - a) * (i as f64 / n as f64);
                self.bodies[tool].set_next_kinematic_translation(centre(&p));
                self.step();
                steps += 1;
            }
        }
        self.remove_body(tool);
        steps
    }

    /// One simulation step.
    pub fn step(&mut self) {
        self.pipeline.step(
            Vector::new(0.0, 0.0, -9.81),
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    /// True when every body is asleep or slower than [`REST_SPEED_M_S`].
    pub fn at_rest(&self) -> bool {
        self.handles.iter().flatten().all(|h| {
            let b = &self.bodies[*h];
            b.is_sleeping()
                || (f64::from(b.linvel().length()) < REST_SPEED_M_S
                    && f64::from(b.angvel().length()) < REST_ANGULAR_SPEED_RAD_S)
        })
    }

    /// Steps until the pile is at rest (at least `min_steps`, at most
    /// [`MAX_SETTLE_STEPS`]); returns the steps taken and whether it came to rest.
    pub fn settle(&mut self, min_steps: usize) -> (usize, bool) {
        for i in 0..MAX_SETTLE_STEPS {
            self.step();
            if i + 1 >= min_steps && self.at_rest() {
                return (i + 1, true);
            }
        }
        (MAX_SETTLE_STEPS, false)
    }

    /// Pose of body `index`, `None` once removed.
    pub fn pose(&self, index: usize) -> Option<Isometry3<f64>> {
        let h = self.handles.get(index)?.as_ref()?;
        Some(from_rapier_pose(self.bodies[*h].position()))
    }

    /// Number of bodies ever added (removed ones included).
    pub fn len(&self) -> usize {
        self.handles.len()
    }

    /// True when no body was ever added.
    pub fn is_empty(&self) -> bool {
        self.handles.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 160 × 24 × 100 mm box standing on its narrow face falls onto a broad
    /// face when the tool pushes its top across.
    #[test]
    fn a_push_at_the_top_of_a_box_on_edge_tips_it_over() {
        let mut pile = PhysicsPile::new(None);
        let h = [0.08, 0.012, 0.05];
        let i = pile.add(
            &Shape::Cuboid { half_extents_m: h },
            &Isometry3::translation(0.0, 0.0, h[2]),
        );
        assert!(pile.settle(10).1);
        let up_local = |p: &PhysicsPile| (p.pose(i).unwrap().rotation * Vector3::y()).z.abs();
        assert!(up_local(&pile) < 0.01);
        let y0 = -h[1] - 0.01 - 0.008;
        let steps = pile.push_with_tool(
            &[
                Point3::new(0.0, y0, 0.15),
                Point3::new(0.0, y0, 0.09),
                Point3::new(0.0, y0 + 0.06, 0.09),
            ],
            0.01,
            0.15,
            0.15,
        );
        assert!(steps > 10);
        pile.settle(10);
        // Lying on a 160 × 100 face now: its thin axis is vertical.
        assert!(up_local(&pile) > 0.99, "{}", up_local(&pile));
        assert!(pile.pose(i).unwrap().translation.z < 0.02);
    }
}
