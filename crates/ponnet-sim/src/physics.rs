//! The placing motion in rapier3d and its collision labels.
//!
//! Obstacles are dropped from 10–30 cm in random orientations and settle. The robot is a
//! finite-mass body (forearm, palm and two fingers holding the target from the side)
//! driven along a fixed extend-then-lower path by a force-limited velocity controller: it
//! pushes what is in the way instead of stopping. It lowers until the target touches the
//! furniture, meets resistance (resting on an obstacle) or is just above the surface, then
//! opens the gripper, lifts and retracts. A pair of objects collides damagingly when the
//! speed of one relative to the other at a contact point exceeds `v_dc` (the paper's
//! rule), typed AO, TO, OO or OD by the pair.

use ponnet_domain::CollisionType;
use rapier3d::parry::query::intersection_test;
use rapier3d::prelude::*;

use crate::bodies::{Body, ContactLog, DamagingContact};
use crate::geometry::{collider, collider_shape};
use crate::motion::{ArmResult, Phase};
use crate::scene::Scene;

/// What a collider is, for typing contacts: its [`Body`] without the obstacle's index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// Floor or walls.
    Floor,
    /// The furniture the target goes on.
    Destination,
    /// An obstacle.
    Obstacle,
    /// The held target.
    Target,
    /// The robot arm and hand.
    Arm,
}

impl From<Body> for Role {
    fn from(b: Body) -> Self {
        match b {
            Body::Room => Self::Floor,
            Body::Destination => Self::Destination,
            Body::Obstacle(_) => Self::Obstacle,
            Body::Target => Self::Target,
            Body::Arm => Self::Arm,
        }
    }
}

impl Role {
    /// Furniture or floor: what the target is lowered onto.
    fn supports(self) -> bool {
        matches!(self, Self::Destination | Self::Floor)
    }
}

/// The collision type of a contact between roles `a` and `b`, if it has one.
fn collision_type(a: Role, b: Role) -> Option<CollisionType> {
    use Role::*;
    match (a.min(b), a.max(b)) {
        (Obstacle, Arm) => Some(CollisionType::AO),
        (Obstacle, Target) => Some(CollisionType::TO),
        (Obstacle, Obstacle) => Some(CollisionType::OO),
        (Floor | Destination, Obstacle) => Some(CollisionType::OD),
        _ => None,
    }
}

/// Simulation settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicsConfig {
    /// Relative speed above which a contact is a damaging collision, m/s.
    pub v_dc: f32,
    /// Time step, s.
    pub dt: f32,
    /// Lowering and lifting speed, m/s.
    pub lower_speed: f32,
    /// Gap between the target's bottom and the surface while carrying, m.
    pub clearance: f32,
    /// Height of the target's bottom above the surface at release, m (a drop from more
    /// than ≈ 0.4 mm already reaches 0.1 m/s against a neighbour it slides along).
    pub release_gap: f32,
    /// The arm controller's force limit, N.
    pub max_force: f32,
    /// Where the hand starts, in front of the top's front edge, m.
    pub start_gap: f32,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            v_dc: 0.1,
            dt: 1.0 / 120.0,
            lower_speed: 0.04,
            clearance: 0.05,
            release_gap: 0.0003,
            max_force: 5.0,
            start_gap: 0.10,
        }
    }
}

/// Why a drawn scene is not a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Invalid {
    /// Obstacles still moving when settling ended.
    Unsettled,
    /// An obstacle fell off the top before the motion.
    ObstacleFell,
    /// Two bodies interpenetrate after settling.
    Interpenetration,
}

impl Invalid {
    /// All reasons.
    pub const ALL: [Invalid; 3] = [Self::Unsettled, Self::ObstacleFell, Self::Interpenetration];

    /// Name used in records and reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Unsettled => "unsettled",
            Self::ObstacleFell => "obstacle_fell",
            Self::Interpenetration => "interpenetration",
        }
    }
}

/// An obstacle's pose after settling, for rendering.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPose {
    /// Index into [`Scene::obstacles`].
    pub index: usize,
    /// World pose.
    pub pose: Pose,
}

/// What happened.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Peak relative contact speed per collision type ([`CollisionType::ALL`] order), m/s.
    pub peak: [f32; 4],
    /// The same per phase of the motion ([`Phase::ALL`] order; see [`Outcome::phase_peak`]).
    pub phase_peak: [[f32; 4]; 5],
    /// Obstacles after settling, before the motion (what the camera sees).
    pub settled: Vec<BodyPose>,
    /// Max obstacle speed at the end of settling.
    pub settle_residual: f32,
    /// Whether the hand kept to its path or stalled.
    pub result: ArmResult,
    /// How far the most-displaced obstacle moved during the motion, m.
    pub max_displacement: f32,
    /// The oracle: the robot's swept path (arm, hand and target along the reference path)
    /// intersects a settled obstacle.
    pub swept_hit: bool,
    /// How far the target's bottom was above the destination's top when it was released, m
    /// (lowering ends at the release height, on the target's first support, or on a stall).
    pub release_height: f32,
    /// The fastest contact above `v_dc` of each type and pair of bodies, fastest first.
    pub contacts: Vec<DamagingContact>,
}

impl Outcome {
    /// Peak relative speed of type `t`.
    pub fn peak(&self, t: CollisionType) -> f32 {
        self.peak[t.index()]
    }

    /// Per-type label (peak speed above `v_dc`).
    pub fn label(&self, t: CollisionType, v_dc: f32) -> bool {
        self.peak(t) > v_dc
    }

    /// Any damaging collision.
    pub fn any(&self, v_dc: f32) -> bool {
        CollisionType::ALL.iter().any(|t| self.label(*t, v_dc))
    }

    /// Peak relative contact speeds of phase `phase` ([`CollisionType::ALL`] order), m/s.
    pub fn phase_peak(&self, phase: Phase) -> [f32; 4] {
        self.phase_peak[phase.index()]
    }

    /// The first phase in which a damaging collision happened.
    pub fn dc_phase(&self, v_dc: f32) -> Option<Phase> {
        Phase::ALL
            .into_iter()
            .find(|&p| self.phase_peak(p).iter().any(|&s| s > v_dc))
    }

    /// The highest peak over all types.
    pub fn max_peak(&self) -> f32 {
        self.peak.iter().copied().fold(0.0, f32::max)
    }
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

/// The floor slab `(centre, half extents)`.
pub const FLOOR: (Vector, Vector) = (Vector::new(0.0, -0.05, 0.0), Vector::new(6.0, 0.05, 6.0));

fn fixed_box(w: &mut PhysicsWorld, center: Vector, half: Vector, body: Body) {
    w.insert(
        RigidBodyBuilder::fixed().translation(center),
        ColliderBuilder::cuboid(half.x, half.y, half.z)
            .friction(0.6)
            .restitution(0.05)
            .user_data(body.user_data()),
    );
}

struct World {
    w: PhysicsWorld,
    obstacles: Vec<RigidBodyHandle>,
}

fn build_world(scene: &Scene, cfg: &PhysicsConfig) -> World {
    let mut w = PhysicsWorld::default();
    w.integration_parameters.dt = cfg.dt;
    w.integration_parameters.contact_recycling = false;
    fixed_box(&mut w, FLOOR.0, FLOOR.1, Body::Room);
    for (c, h) in destination_boxes(scene) {
        fixed_box(&mut w, c, h, Body::Destination);
    }
    let obstacles = scene
        .obstacles
        .iter()
        .enumerate()
        .map(|(index, o)| {
            let body = RigidBodyBuilder::dynamic()
                .pose(o.drop)
                .angular_damping(0.3) // stands for rolling resistance
                .can_sleep(false);
            w.insert(
                body,
                collider(o.kind.shape, o.mass)
                    .friction(o.friction)
                    .restitution(o.restitution)
                    .user_data(Body::Obstacle(index).user_data()),
            )
            .0
        })
        .collect();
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

/// Contacts after one step.
#[derive(Default)]
struct StepContacts {
    /// The target touches the furniture or the floor.
    target_supported: bool,
}

/// Runs the step and records the peak relative speed of every typed contact (velocities
/// from before the step: collision detection runs at its start), and in `log` each contact
/// faster than `v_dc`.
fn step_and_measure(
    w: &mut PhysicsWorld,
    peak: &mut [f32; 4],
    (log, v_dc): (&mut ContactLog, f32),
) -> StepContacts {
    let dt = w.integration_parameters.dt;
    let before: std::collections::HashMap<RigidBodyHandle, Motion> = w
        .bodies
        .iter()
        .filter(|(_, b)| b.is_dynamic())
        .map(|(h, b)| {
            (
                h,
                Motion {
                    linvel: b.linvel(),
                    angvel: b.angvel(),
                    com: b.center_of_mass(),
                },
            )
        })
        .collect();
    w.step();
    let mut out = StepContacts::default();
    for pair in w.narrow_phase.contact_pairs() {
        let (Some(c1), Some(c2)) = (
            w.colliders.get(pair.collider1),
            w.colliders.get(pair.collider2),
        ) else {
            continue;
        };
        let bodies = [c1.user_data, c2.user_data].map(Body::from_user_data);
        let [r1, r2] = bodies.map(Role::from);
        let kind = collision_type(r1, r2);
        let on_support =
            (r1 == Role::Target && r2.supports()) || (r2 == Role::Target && r1.supports());
        if kind.is_none() && !on_support {
            continue;
        }
        let (m1, m2) = (
            c1.parent().and_then(|h| before.get(&h)),
            c2.parent().and_then(|h| before.get(&h)),
        );
        for manifold in pair.manifolds() {
            let n = manifold.data.normal;
            for pt in &manifold.points {
                let p = c1.position().transform_point(pt.local_p1);
                let rel = velocity_at(m1, p) - velocity_at(m2, p);
                // Speculative contacts stop bodies just before they touch.
                if pt.dist - rel.dot(n).max(0.0) * dt > 0.002 {
                    continue;
                }
                out.target_supported |= on_support;
                if let Some(k) = kind {
                    let e = &mut peak[k.index()];
                    *e = e.max(rel.length());
                    if rel.length() > v_dc {
                        log.record(DamagingContact {
                            kind: k,
                            bodies,
                            point: [p.x, p.y, p.z],
                            speed: rel.length(),
                        });
                    }
                }
            }
        }
    }
    out
}

fn max_obstacle_speed(world: &World) -> f32 {
    world
        .obstacles
        .iter()
        .map(|h| {
            let b = &world.w.bodies[*h];
            b.linvel().length().max(0.05 * b.angvel().length())
        })
        .fold(0.0, f32::max)
}

/// Drops the obstacles and lets them settle; checks the scene is a valid sample.
fn settle(world: &mut World, scene: &Scene, cfg: &PhysicsConfig) -> Result<f32, Invalid> {
    let (mut still, need) = (0usize, (0.25 / cfg.dt) as usize);
    for _ in 0..(4.0 / cfg.dt) as usize {
        world.w.step();
        still = if max_obstacle_speed(world) < 0.01 {
            still + 1
        } else {
            0
        };
        if still >= need {
            break;
        }
    }
    let residual = max_obstacle_speed(world);
    if residual > 0.03 {
        return Err(Invalid::Unsettled);
    }
    let top = scene.destination.height;
    if world
        .obstacles
        .iter()
        .any(|h| world.w.bodies[*h].translation().y < top - 0.01)
    {
        return Err(Invalid::ObstacleFell);
    }
    for pair in world.w.narrow_phase.contact_pairs() {
        for m in pair.manifolds() {
            if m.points.iter().any(|p| p.dist < -0.005) {
                return Err(Invalid::Interpenetration);
            }
        }
    }
    for h in &world.obstacles {
        let b = &mut world.w.bodies[*h];
        b.set_linvel(Vector::ZERO, true);
        b.set_angvel(Vector::ZERO, true);
    }
    Ok(residual)
}

/// The robot's colliders in its body frame (origin at the held target's centre, +z
/// forward): `(local pose, shape, body, mass)`.
fn robot_parts(scene: &Scene) -> Vec<(Pose, SharedShape, Body, f32)> {
    let t = scene.target;
    let th = t.kind.shape.height();
    let (tw, tl) = t.kind.shape.footprint();
    let grip = th * 0.15;
    let finger = (0.008, (th * 0.3).max(0.015), (tl / 2.0).min(0.035) + 0.005);
    let mut parts = vec![(
        Pose::IDENTITY,
        collider_shape(t.kind.shape),
        Body::Target,
        t.mass,
    )];
    // A part of half-height `half` centred at `y`, raised to end 2 mm above the target's
    // bottom: on low targets (sponge, soap) the hand would otherwise meet the surface first.
    let above = |half: f32, y: f32| y.max(-th / 2.0 + half + 0.002);
    for s in [-1.0, 1.0] {
        parts.push((
            Pose::from_translation(Vector::new(
                s * (tw / 2.0 + finger.0 + 0.001),
                above(finger.1, grip),
                0.0,
            )),
            SharedShape::cuboid(finger.0, finger.1, finger.2),
            Body::Arm,
            0.05,
        ));
    }
    parts.push((
        Pose::from_translation(Vector::new(0.0, above(0.03, grip), -(tl / 2.0 + 0.017))),
        SharedShape::cuboid(tw / 2.0 + 0.017, 0.03, 0.015),
        Body::Arm,
        0.3,
    ));
    parts.push((
        Pose::from_translation(Vector::new(
            0.0,
            above(0.035, grip + 0.01),
            -(tl / 2.0 + 0.032 + 0.22),
        )),
        SharedShape::cuboid(0.045, 0.035, 0.22),
        Body::Arm,
        1.6,
    ));
    parts
}

/// The hand's path: start in front of the top at carry height, the point above the
/// placing point, and the release point.
struct Path {
    start: Vector,
    above: Vector,
    release: Vector,
}

fn path(scene: &Scene, cfg: &PhysicsConfig) -> Path {
    let th = scene.target.kind.shape.height();
    let (_, tl) = scene.target.kind.shape.footprint();
    let top = scene.destination.height;
    let place = scene.place_point();
    let fwd = scene.forward();
    let to_edge = (place.z + scene.destination.size.1 / 2.0) / fwd.z;
    let above = Vector::new(place.x, top + th / 2.0 + cfg.clearance, place.z);
    Path {
        start: above - fwd * (to_edge + cfg.start_gap + tl / 2.0),
        above,
        release: Vector::new(place.x, top + th / 2.0 + cfg.release_gap, place.z),
    }
}

/// Whether the robot, moved along the reference path in 1 cm steps, intersects a settled
/// obstacle (true geometry; the oracle rule of the difficulty report).
fn swept_path_hits(world: &World, scene: &Scene, cfg: &PhysicsConfig) -> bool {
    let p = path(scene, cfg);
    let rot = Rotation::from_rotation_y(scene.yaw);
    let parts = robot_parts(scene);
    let reach: f32 = parts
        .iter()
        .map(|(pose, s, _, _)| pose.translation.length() + s.compute_local_bounding_sphere().radius)
        .fold(0.0, f32::max);
    let mut stops = Vec::new();
    for (a, b) in [(p.start, p.above), (p.above, p.release)] {
        let n = ((b - a).length() / 0.01).ceil().max(1.0) as usize;
        stops.extend((0..=n).map(|i| a + (b - a) * (i as f32 / n as f32)));
    }
    world.obstacles.iter().any(|h| {
        let body = &world.w.bodies[*h];
        body.colliders().iter().any(|ch| {
            let c = &world.w.colliders[*ch];
            let r = c.shape().compute_local_bounding_sphere().radius;
            stops.iter().any(|&at| {
                if (at - c.position().translation).length() > reach + r {
                    return false;
                }
                let hand = Pose::from_parts(at, rot);
                parts.iter().any(|(local, s, _, _)| {
                    intersection_test(&(hand * *local), s.as_ref(), c.position(), c.shape())
                        .is_ok_and(|i| i.intersecting)
                })
            })
        })
    })
}

/// Drops and settles the obstacles, then performs the placing motion; an invalid scene
/// (see [`Invalid`]) is an error.
pub fn simulate(scene: &Scene, cfg: &PhysicsConfig) -> Result<Outcome, Invalid> {
    let mut world = build_world(scene, cfg);
    let settle_residual = settle(&mut world, scene, cfg)?;
    let settled: Vec<BodyPose> = world
        .obstacles
        .iter()
        .enumerate()
        .map(|(index, h)| BodyPose {
            index,
            pose: *world.w.bodies[*h].position(),
        })
        .collect();
    let swept_hit = swept_path_hits(&world, scene, cfg);

    let p = path(scene, cfg);
    let (robot, target_collider) = insert_robot(&mut world, scene, p.start);
    let mut arm = Controller {
        robot,
        reference: p.start,
        cfg,
        phase_peak: [[0f32; 4]; Phase::ALL.len()],
        log: ContactLog::default(),
    };
    let result = arm.extend_and_lower(&mut world, scene, &p);
    let release_height = arm.release_and_retract(&mut world, scene, target_collider, &p);
    let mut peak = [0f32; 4];
    for p in &arm.phase_peak {
        for (a, b) in peak.iter_mut().zip(p) {
            *a = a.max(*b);
        }
    }
    let max_displacement = settled
        .iter()
        .map(|b| {
            (world.w.bodies[world.obstacles[b.index]].translation() - b.pose.translation).length()
        })
        .fold(0.0, f32::max);
    Ok(Outcome {
        peak,
        phase_peak: arm.phase_peak,
        settled,
        settle_residual,
        result,
        max_displacement,
        swept_hit,
        release_height,
        contacts: arm.log.contacts(),
    })
}

/// The arm during the motion: the reference it follows, the peak speeds per phase and the
/// damaging contacts so far.
struct Controller<'a> {
    robot: RigidBodyHandle,
    reference: Vector,
    cfg: &'a PhysicsConfig,
    phase_peak: [[f32; 4]; Phase::ALL.len()],
    log: ContactLog,
}

impl Controller<'_> {
    /// Extends to above the placing point, then lowers until the release height, a
    /// contact of the target or a stall; [`ArmResult::Stalled`] when the extension lagged.
    fn extend_and_lower(&mut self, world: &mut World, scene: &Scene, p: &Path) -> ArmResult {
        let (cfg, dt) = (self.cfg, self.cfg.dt);
        let (fwd, speed) = (scene.forward(), scene.arm_speed);
        let mut result = ArmResult::Placed;
        let steps = ((p.above - p.start).length() / speed / dt).round() as usize;
        for _ in 0..steps {
            let (_, lag) = self.drive(world, fwd * speed, Phase::Extend);
            if lag > 0.05 {
                result = ArmResult::Stalled;
            }
        }
        let lower = Vector::new(0.0, -cfg.lower_speed, 0.0);
        let max_lower = ((p.above.y - p.release.y + 0.05) / cfg.lower_speed / dt) as usize;
        for _ in 0..max_lower {
            let (contacts, lag) = self.drive(world, lower, Phase::Lower);
            let y = world.w.bodies[self.robot].translation().y;
            if contacts.target_supported || y <= p.release.y || lag > 0.015 {
                break;
            }
        }
        result
    }

    /// Releases the target (its own body, moving as the hand did), lifts, retracts and lets
    /// things come to rest; returns the release height above the support.
    fn release_and_retract(
        &mut self,
        world: &mut World,
        scene: &Scene,
        target_collider: Option<ColliderHandle>,
        p: &Path,
    ) -> f32 {
        let (cfg, dt) = (self.cfg, self.cfg.dt);
        let (fwd, speed) = (scene.forward(), scene.arm_speed);
        self.reference = release_target(world, scene, self.robot, target_collider).translation;
        let release_height = self.reference.y - (p.release.y - cfg.release_gap);
        self.hold(world, Vector::ZERO, Phase::Release, (0.3 / dt) as usize);
        let lift = Vector::new(0.0, cfg.lower_speed, 0.0);
        let lift_steps = (0.05 / cfg.lower_speed / dt) as usize;
        self.hold(world, lift, Phase::Retract, lift_steps);
        self.hold(world, -fwd * speed, Phase::Retract, (1.0 / dt) as usize);
        self.hold(world, Vector::ZERO, Phase::Rest, (1.0 / dt) as usize);
        release_height
    }

    /// One control step in `phase`: the reference moves at `v` and the arm follows it with
    /// a force-limited impulse. The step's contacts and the arm's lag behind the reference.
    fn drive(&mut self, world: &mut World, v: Vector, phase: Phase) -> (StepContacts, f32) {
        let dt = self.cfg.dt;
        self.reference += v * dt;
        let body = &mut world.w.bodies[self.robot];
        let error = self.reference - body.translation();
        let correction = (error * 4.0).clamp_length_max(0.01);
        let wanted = v + correction;
        let impulse =
            ((wanted - body.linvel()) * body.mass()).clamp_length_max(self.cfg.max_force * dt);
        body.apply_impulse(impulse, true);
        let lag = error.length();
        let peak = &mut self.phase_peak[phase.index()];
        let contacts = step_and_measure(&mut world.w, peak, (&mut self.log, self.cfg.v_dc));
        (contacts, lag)
    }

    /// `steps` control steps at `v`.
    fn hold(&mut self, world: &mut World, v: Vector, phase: Phase, steps: usize) {
        for _ in 0..steps {
            self.drive(world, v, phase);
        }
    }
}

/// The robot at `start`: one body, rotations locked, no gravity (the controller holds it
/// up), with its parts; returns it and the collider of the held target.
fn insert_robot(
    world: &mut World,
    scene: &Scene,
    start: Vector,
) -> (RigidBodyHandle, Option<ColliderHandle>) {
    let rot = Rotation::from_rotation_y(scene.yaw);
    let robot = world.w.insert_body(
        RigidBodyBuilder::dynamic()
            .pose(Pose::from_parts(start, rot))
            .lock_rotations()
            .gravity_scale(0.0)
            .can_sleep(false),
    );
    let mut target_collider = None;
    for (local, shape, body, mass) in robot_parts(scene) {
        let part = if body == Body::Target {
            collider(scene.target.kind.shape, mass)
        } else {
            ColliderBuilder::new(shape).mass(mass)
        };
        let mut part = part
            .position(local)
            .friction(0.6)
            .restitution(0.05)
            .user_data(body.user_data());
        if body == Body::Arm {
            // The gripper opens at release: hand and fingers never touch the released target.
            part = part.collision_groups(InteractionGroups::new(
                Group::GROUP_1,
                Group::ALL ^ RELEASED,
                InteractionTestMode::And,
            ));
        }
        let h = world.w.insert_collider(part, Some(robot));
        if body == Body::Target {
            target_collider = Some(h);
        }
    }
    (robot, target_collider)
}

/// The collision group of the released target (the arm's colliders filter it out).
const RELEASED: Group = Group::GROUP_2;

/// Releases the target: its collider leaves the robot and becomes a body of its own at the
/// hand's pose, moving with the hand's velocity. Returns the hand's pose.
fn release_target(
    world: &mut World,
    scene: &Scene,
    robot: RigidBodyHandle,
    target_collider: Option<ColliderHandle>,
) -> Pose {
    let (hand_pose, hand_vel) = {
        let b = &world.w.bodies[robot];
        (*b.position(), b.linvel())
    };
    if let Some(h) = target_collider {
        world.w.remove_collider(h);
        let t = scene.target;
        world.w.insert(
            RigidBodyBuilder::dynamic()
                .pose(hand_pose)
                .linvel(hand_vel)
                .can_sleep(false),
            collider(t.kind.shape, t.mass)
                .friction(0.6)
                .restitution(0.05)
                .user_data(Body::Target.user_data())
                .collision_groups(InteractionGroups::new(
                    RELEASED,
                    Group::ALL,
                    InteractionTestMode::And,
                )),
        );
    }
    hand_pose
}
