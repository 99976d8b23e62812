//! The placing motion in rapier3d and its collision labels.
//!
//! Arm behaviour: the arm is kinematic and *stops on contact*, like a force-limited robot
//! arm: it carries the target forward at 0.25 m/s above the surface, and on any contact
//! stops and retracts; when the target is over the placing point it lowers at 0.04 m/s and
//! releases the target at its first contact (the surface, or whatever lies below), then
//! retracts. An unstoppable kinematic arm would eject objects at metres per second, which
//! no real robot does. Every contact's approach speed is measured from the velocities
//! *before* the step (collision detection runs at its start); a pair of objects collides
//! damagingly when that speed exceeds `v_dc` (0.1 m/s).

use std::collections::HashMap;

use rapier3d::prelude::*;

use crate::catalog::{ObjectKind, Shape};
use crate::scene::Scene;

/// What a collider is, for typing contacts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Role {
    /// Floor or walls.
    Floor = 0,
    /// The furniture the target goes on.
    Destination = 1,
    /// An obstacle.
    Obstacle = 2,
    /// The held target.
    Target = 3,
    /// The robot arm.
    Arm = 4,
}

impl Role {
    fn from_user_data(v: u128) -> Self {
        match v {
            1 => Self::Destination,
            2 => Self::Obstacle,
            3 => Self::Target,
            4 => Self::Arm,
            _ => Self::Floor,
        }
    }
}

/// The paper's collision types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CollisionType {
    /// Arm–obstacle.
    AO,
    /// Target–obstacle.
    TO,
    /// Obstacle–obstacle.
    OO,
    /// Obstacle–destination or floor.
    OD,
}

impl CollisionType {
    /// All four, in label order.
    pub const ALL: [CollisionType; 4] = [Self::AO, Self::TO, Self::OO, Self::OD];

    fn of(a: Role, b: Role) -> Option<Self> {
        use Role::*;
        match (a.min(b), a.max(b)) {
            (Obstacle, Arm) => Some(Self::AO),
            (Obstacle, Target) => Some(Self::TO),
            (Obstacle, Obstacle) => Some(Self::OO),
            (Floor | Destination, Obstacle) => Some(Self::OD),
            _ => None,
        }
    }
}

impl PartialOrd for Role {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Role {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (*self as u8).cmp(&(*other as u8))
    }
}

/// Simulation settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicsConfig {
    /// Approach speed above which a contact is a damaging collision, m/s.
    pub v_dc: f32,
    /// Time step, s.
    pub dt: f32,
    /// Arm speed while extending and retracting, m/s.
    pub arm_speed: f32,
    /// Lowering speed, m/s.
    pub lower_speed: f32,
    /// Gap between the target's bottom and the surface while carrying, m.
    pub clearance: f32,
    /// Distance the arm travels to the placing point, m.
    pub reach: f32,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            v_dc: 0.1,
            dt: 1.0 / 120.0,
            arm_speed: 0.25,
            lower_speed: 0.04,
            clearance: 0.06,
            reach: 0.35,
        }
    }
}

/// A body's pose after the simulation, for rendering.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPose {
    /// Which object.
    pub kind: ObjectKind,
    /// World pose.
    pub pose: Pose,
}

/// What happened.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Max approach speed per collision type during the motion (0 when none), m/s.
    pub max_speed: HashMap<CollisionType, f32>,
    /// Obstacles after settling, before the motion (what the camera sees).
    pub settled: Vec<BodyPose>,
    /// Max obstacle speed at the end of settling (should be ~0).
    pub settle_residual: f32,
    /// Where the arm stopped: `"placed"`, `"blocked"` (contact while extending).
    pub result: &'static str,
}

impl Outcome {
    /// Per-type label (max speed above `v_dc`).
    pub fn label(&self, t: CollisionType, v_dc: f32) -> bool {
        self.max_speed.get(&t).copied().unwrap_or(0.0) > v_dc
    }

    /// Any damaging collision.
    pub fn any(&self, v_dc: f32) -> bool {
        CollisionType::ALL.iter().any(|t| self.label(*t, v_dc))
    }
}

fn collider_for(shape: Shape) -> ColliderBuilder {
    match shape {
        Shape::Box(x, y, z) => ColliderBuilder::cuboid(x / 2.0, y / 2.0, z / 2.0),
        Shape::Cylinder(r, h) => {
            // A 16-sided prism: round cylinders keep rolling on a settled table.
            let pts: Vec<Vector> = (0..16)
                .flat_map(|i| {
                    let a = i as f32 * std::f32::consts::TAU / 16.0;
                    [
                        Vector::new(r * a.cos(), -h / 2.0, r * a.sin()),
                        Vector::new(r * a.cos(), h / 2.0, r * a.sin()),
                    ]
                })
                .collect();
            ColliderBuilder::convex_hull(&pts).expect("a prism is convex")
        }
    }
}

struct World {
    w: PhysicsWorld,
    obstacles: Vec<(RigidBodyHandle, ObjectKind)>,
}

fn fixed_box(w: &mut PhysicsWorld, center: Vector, half: Vector, role: Role) {
    w.insert(
        RigidBodyBuilder::fixed().translation(center),
        ColliderBuilder::cuboid(half.x, half.y, half.z)
            .friction(0.6)
            .restitution(0.05)
            .user_data(role as u128),
    );
}

/// Static geometry of a destination: its top (and shelf board / sofa backrest) as boxes
/// `(centre, half extents)`; shared by physics and renderer.
pub fn destination_boxes(scene: &Scene) -> Vec<(Vector, Vector)> {
    let d = scene.destination;
    let (sx, sz) = d.size;
    let t = 0.04;
    let mut boxes = vec![(
        Vector::new(0.0, d.height - t / 2.0, 0.0),
        Vector::new(sx / 2.0, t / 2.0, sz / 2.0),
    )];
    match (d.name, d.upper) {
        ("sofa", Some(h)) => boxes.push((
            Vector::new(0.0, d.height + h / 2.0, sz / 2.0 + 0.08),
            Vector::new(sx / 2.0, h / 2.0, 0.08),
        )),
        (_, Some(h)) => boxes.push((
            Vector::new(0.0, d.height + h + t / 2.0, 0.0),
            Vector::new(sx / 2.0, t / 2.0, sz / 2.0),
        )),
        _ => {}
    }
    boxes
}

fn build_world(scene: &Scene, cfg: &PhysicsConfig) -> World {
    let mut w = PhysicsWorld::default();
    w.integration_parameters.dt = cfg.dt;
    w.integration_parameters.contact_recycling = false;
    fixed_box(
        &mut w,
        Vector::new(0.0, -0.05, 0.0),
        Vector::new(6.0, 0.05, 6.0),
        Role::Floor,
    );
    for (c, h) in destination_boxes(scene) {
        fixed_box(&mut w, c, h, Role::Destination);
    }
    let top = scene.destination.height;
    let mut obstacles = Vec::new();
    for o in &scene.obstacles {
        let h = o.kind.shape.height();
        let body = RigidBodyBuilder::dynamic()
            .translation(Vector::new(o.x, top + h / 2.0 + 0.01, o.z))
            .rotation(Vector::new(0.0, o.yaw, 0.0))
            .can_sleep(false);
        let (handle, _) = w.insert(
            body,
            collider_for(o.kind.shape)
                .mass(o.kind.mass)
                .friction(0.6)
                .restitution(0.05)
                .user_data(Role::Obstacle as u128),
        );
        obstacles.push((handle, o.kind));
    }
    World { w, obstacles }
}

/// Velocity state saved before a step.
#[derive(Clone, Copy)]
struct Motion {
    linvel: Vector,
    angvel: Vector,
    com: Vector,
}

fn velocity_at(m: Option<&Motion>, p: Vector) -> Vector {
    m.map_or(Vector::ZERO, |m| m.linvel + m.angvel.cross(p - m.com))
}

/// Runs the step and records the max approach speed of every typed contact.
fn step_and_measure(
    w: &mut PhysicsWorld,
    kinematic: &HashMap<RigidBodyHandle, Vector>,
    max: &mut HashMap<CollisionType, f32>,
) -> bool {
    let dt = w.integration_parameters.dt;
    let mut before: HashMap<RigidBodyHandle, Motion> = HashMap::new();
    for (h, b) in w.bodies.iter() {
        if b.is_dynamic() {
            before.insert(
                h,
                Motion {
                    linvel: b.linvel(),
                    angvel: b.angvel(),
                    com: b.center_of_mass(),
                },
            );
        } else if let Some(v) = kinematic.get(&h) {
            before.insert(
                h,
                Motion {
                    linvel: *v,
                    angvel: Vector::ZERO,
                    com: b.translation(),
                },
            );
        }
    }
    w.step();
    let mut touched_robot = false;
    for pair in w.narrow_phase.contact_pairs() {
        let (Some(c1), Some(c2)) = (
            w.colliders.get(pair.collider1),
            w.colliders.get(pair.collider2),
        ) else {
            continue;
        };
        let (r1, r2) = (
            Role::from_user_data(c1.user_data),
            Role::from_user_data(c2.user_data),
        );
        let kind = CollisionType::of(r1, r2);
        let robot =
            matches!(r1, Role::Arm | Role::Target) || matches!(r2, Role::Arm | Role::Target);
        let (m1, m2) = (
            c1.parent().and_then(|h| before.get(&h)),
            c2.parent().and_then(|h| before.get(&h)),
        );
        for manifold in pair.manifolds() {
            let n = manifold.data.normal;
            for pt in &manifold.points {
                let p = c1.position().transform_point(pt.local_p1);
                let approach = (velocity_at(m1, p) - velocity_at(m2, p)).dot(n);
                // Speculative contacts stop bodies just before they touch.
                if pt.dist - approach.max(0.0) * dt > 0.002 {
                    continue;
                }
                if robot
                    && !(matches!(r1, Role::Arm | Role::Target)
                        && matches!(r2, Role::Arm | Role::Target))
                {
                    touched_robot = true;
                }
                if let Some(k) = kind {
                    let e = max.entry(k).or_insert(0.0);
                    *e = e.max(approach);
                }
            }
        }
    }
    touched_robot
}

fn obstacle_poses(world: &World) -> Vec<BodyPose> {
    world
        .obstacles
        .iter()
        .map(|(h, kind)| BodyPose {
            kind: *kind,
            pose: *world.w.bodies[*h].position(),
        })
        .collect()
}

fn max_obstacle_speed(world: &World) -> f32 {
    world
        .obstacles
        .iter()
        .map(|(h, _)| world.w.bodies[*h].linvel().length())
        .fold(0.0, f32::max)
}

/// Drops and settles the obstacles, then performs the placing motion.
pub fn simulate(scene: &Scene, cfg: &PhysicsConfig) -> Outcome {
    let mut world = build_world(scene, cfg);
    // Settle: until every obstacle is still for 0.1 s (at most 3 s).
    let mut still = 0;
    for _ in 0..(3.0 / cfg.dt) as usize {
        world.w.step();
        still = if max_obstacle_speed(&world) < 0.005 {
            still + 1
        } else {
            0
        };
        if still * 12 >= (1.0 / cfg.dt) as usize {
            break;
        }
    }
    let settled = obstacle_poses(&world);
    let settle_residual = max_obstacle_speed(&world);
    for (h, _) in &world.obstacles {
        let b = &mut world.w.bodies[*h];
        b.set_linvel(Vector::ZERO, true);
        b.set_angvel(Vector::ZERO, true);
    }

    // The robot: target held at the front of a forearm pointing back toward the robot (−z).
    let top = scene.destination.height;
    let t = scene.target;
    let th = t.shape.height();
    let (_, tz) = t.shape.footprint();
    let carry_y = top + th / 2.0 + cfg.clearance;
    let (px, pz) = scene.place;
    let start = Vector::new(px, carry_y, pz - cfg.reach);
    let kin_types = ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED;
    let (target_h, _) = world.w.insert(
        RigidBodyBuilder::kinematic_position_based()
            .translation(start)
            .can_sleep(false),
        collider_for(t.shape)
            .mass(t.mass)
            .friction(0.6)
            .restitution(0.05)
            .user_data(Role::Target as u128)
            .active_collision_types(kin_types),
    );
    let arm_len = 0.45;
    // The forearm grips the target's upper part, so the target touches the surface first.
    let arm_offset = Vector::new(0.0, th / 2.0, -(tz / 2.0 + arm_len / 2.0));
    let (arm_h, _) = world.w.insert(
        RigidBodyBuilder::kinematic_position_based()
            .translation(start + arm_offset)
            .can_sleep(false),
        ColliderBuilder::cuboid(0.04, 0.015, arm_len / 2.0)
            .user_data(Role::Arm as u128)
            .active_collision_types(kin_types),
    );

    let mut max = HashMap::new();
    let dt = cfg.dt;
    let mut pos = start;
    let mut holding = true;
    let mut result = "placed";
    let move_robot = |world: &mut World,
                      vel: Vector,
                      holding: bool,
                      pos: &mut Vector,
                      max: &mut HashMap<CollisionType, f32>| {
        *pos += vel * dt;
        let mut kin = HashMap::from([(arm_h, vel)]);
        world.w.bodies[arm_h].set_next_kinematic_translation(*pos + arm_offset);
        if holding {
            world.w.bodies[target_h].set_next_kinematic_translation(*pos);
            kin.insert(target_h, vel);
        }
        step_and_measure(&mut world.w, &kin, max)
    };
    // Extend.
    let steps = (cfg.reach / cfg.arm_speed / dt).round() as usize;
    for _ in 0..steps {
        if move_robot(
            &mut world,
            Vector::new(0.0, 0.0, cfg.arm_speed),
            true,
            &mut pos,
            &mut max,
        ) {
            result = "blocked";
            break;
        }
    }
    // Lower until the first contact, then release.
    if result == "placed" {
        for _ in 0..((cfg.clearance + 0.5) / cfg.lower_speed / dt) as usize {
            if move_robot(
                &mut world,
                Vector::new(0.0, -cfg.lower_speed, 0.0),
                true,
                &mut pos,
                &mut max,
            ) {
                break;
            }
        }
        let b = &mut world.w.bodies[target_h];
        b.set_body_type(RigidBodyType::Dynamic, true);
        b.set_linvel(Vector::ZERO, true);
        holding = false;
        // Pause, then lift the hand a little so it does not drag the target.
        for _ in 0..(0.2 / dt) as usize {
            move_robot(&mut world, Vector::ZERO, holding, &mut pos, &mut max);
        }
    }
    // Retract.
    for _ in 0..(0.4 / dt) as usize {
        move_robot(
            &mut world,
            Vector::new(0.0, 0.0, -cfg.arm_speed),
            holding,
            &mut pos,
            &mut max,
        );
    }
    // Let things fall and settle.
    for _ in 0..(1.0 / dt) as usize {
        move_robot(&mut world, Vector::ZERO, holding, &mut pos, &mut max);
    }
    Outcome {
        max_speed: max,
        settled,
        settle_residual,
        result,
    }
}
