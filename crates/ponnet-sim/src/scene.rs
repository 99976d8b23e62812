//! A scene: furniture, dropped obstacles, the robot in front of the destination, the
//! placing point fixed relative to the robot, the head camera and the light, and how a
//! random one is drawn. Nothing steers the placing point towards or away from obstacles:
//! the collision rate comes from how cluttered the top is.

use ponnet_domain::SplitMix64;
use rapier3d::prelude::{Pose, Rotation, Vector};

use crate::catalog::{
    DESTINATIONS, DestinationKind, LOCATIONS, Location, Look, Material, OBSTACLES, ObjectKind,
    TARGETS,
};

/// Uniform and discrete draws on top of [`SplitMix64`].
pub trait Draw {
    /// Uniform in `[a, b)`.
    fn uniform(&mut self, a: f32, b: f32) -> f32;
    /// `true` with probability `p`.
    fn chance(&mut self, p: f32) -> bool {
        self.uniform(0.0, 1.0) < p
    }
    /// Uniform in a `(lo, hi)` range.
    fn within(&mut self, (a, b): (f32, f32)) -> f32 {
        self.uniform(a, b)
    }
    /// Approximately standard normal (a sum of four uniforms).
    fn normal(&mut self) -> f32 {
        (0..4).map(|_| self.uniform(-1.0, 1.0)).sum::<f32>() * 0.866
    }
}

impl Draw for SplitMix64 {
    fn uniform(&mut self, a: f32, b: f32) -> f32 {
        let u = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        a + (b - a) * u
    }
}

/// A procedural texture, in the object's local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pattern {
    /// One colour.
    Plain,
    /// A horizontal label band of the accent colour.
    Band,
    /// Accent dots.
    Dots,
    /// A printed cover: accent blocks and bars.
    Blocks,
    /// Wood grain.
    Grain,
    /// Floor tiles.
    Checker,
}

/// How one object instance looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    /// Base colour, linear RGB in [0, 1].
    pub albedo: [f32; 3],
    /// Second colour of the pattern.
    pub accent: [f32; 3],
    /// Texture.
    pub pattern: Pattern,
    /// Reflectance model.
    pub material: Material,
    /// Pattern phase and scale (so two labels of one kind differ).
    pub phase: f32,
}

fn hsv(h: f32, s: f32, v: f32) -> [f32; 3] {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let c = v * s;
    let x = c * (1.0 - (h6 % 2.0 - 1.0).abs());
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

impl Surface {
    /// A random instance look of the given family: any hue, saturation and value (glass
    /// is a light tint), a high-contrast accent.
    pub fn random(rng: &mut SplitMix64, look: Look, material: Material) -> Self {
        let albedo = if material == Material::Glass {
            hsv(
                rng.uniform(0.0, 1.0),
                rng.uniform(0.0, 0.5),
                rng.uniform(0.7, 1.0),
            )
        } else {
            hsv(
                rng.uniform(0.0, 1.0),
                rng.uniform(0.0, 0.9),
                rng.uniform(0.08, 0.95),
            )
        };
        let accent = hsv(rng.uniform(0.0, 1.0), rng.uniform(0.3, 1.0), {
            let v: f32 = albedo.iter().sum::<f32>() / 3.0;
            if v > 0.5 {
                rng.uniform(0.05, 0.35)
            } else {
                rng.uniform(0.6, 1.0)
            }
        });
        let pattern = match look {
            Look::Labelled => {
                [Pattern::Plain, Pattern::Band, Pattern::Band, Pattern::Dots][rng.below(4)]
            }
            Look::Printed => [
                Pattern::Blocks,
                Pattern::Blocks,
                Pattern::Band,
                Pattern::Plain,
            ][rng.below(4)],
            Look::Wooden => Pattern::Grain,
            Look::Plain => Pattern::Plain,
        };
        Self {
            albedo,
            accent,
            pattern,
            material,
            phase: rng.uniform(0.0, 1.0),
        }
    }

    /// A plain matte surface.
    pub fn matte(albedo: [f32; 3], pattern: Pattern) -> Self {
        Self {
            albedo,
            accent: albedo.map(|c| c * 0.8),
            pattern,
            material: Material::Matte,
            phase: 0.0,
        }
    }
}

/// One obstacle before dropping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstaclePlacement {
    /// Which obstacle.
    pub kind: ObjectKind,
    /// Pose it is dropped from (above the top, random 3D orientation).
    pub drop: Pose,
    /// Mass, kg (within the kind's range).
    pub mass: f32,
    /// Friction coefficient (within the material's range).
    pub friction: f32,
    /// Restitution (within the material's range).
    pub restitution: f32,
    /// How it looks.
    pub surface: Surface,
}

impl ObstaclePlacement {
    /// Draws the physical properties and look of `kind`, dropped from `drop`.
    pub fn random(rng: &mut SplitMix64, kind: ObjectKind, drop: Pose) -> Self {
        Self {
            kind,
            drop,
            mass: rng.within(kind.mass),
            friction: rng.within(kind.material.friction()),
            restitution: rng.within(kind.material.restitution()),
            surface: Surface::random(rng, kind.look, kind.material),
        }
    }
}

/// The held object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetObject {
    /// Which target.
    pub kind: ObjectKind,
    /// Mass, kg.
    pub mass: f32,
    /// How it looks.
    pub surface: Surface,
}

/// The one light of a scene (plus ambient).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Light position relative to the placing point, m.
    pub offset: Vector,
    /// Diffuse intensity.
    pub intensity: f32,
    /// Ambient level.
    pub ambient: f32,
    /// Colour of the light (warm to cool).
    pub tint: [f32; 3],
}

/// The head camera: position, point looked at, image size and field of view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraSpec {
    /// Optical centre, world metres (its y is the camera height).
    pub eye: Vector,
    /// Point on the optical axis.
    pub look_at: Vector,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Horizontal field of view, degrees (an Xtion-like 58°: fx ≈ 577 at 640 px).
    pub hfov_deg: f32,
}

impl CameraSpec {
    /// Focal length in pixels (square pixels).
    pub fn focal(&self) -> f32 {
        (self.width as f32 / 2.0) / (self.hfov_deg.to_radians() / 2.0).tan()
    }

    /// Orthonormal camera axes: right, down, forward (image x, y, depth).
    pub fn axes(&self) -> (Vector, Vector, Vector) {
        let f = (self.look_at - self.eye).normalize();
        let r = f.cross(Vector::Y).normalize();
        let d = f.cross(r);
        (r, d, f)
    }

    /// Projects a world point to pixel coordinates and z-depth.
    pub fn project(&self, p: Vector) -> (f32, f32, f32) {
        let (r, d, f) = self.axes();
        let q = p - self.eye;
        let z = q.dot(f);
        let fl = self.focal();
        (
            fl * q.dot(r) / z + self.width as f32 / 2.0,
            fl * q.dot(d) / z + self.height as f32 / 2.0,
            z,
        )
    }
}

/// Everything needed to simulate and render one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Room.
    pub location: Location,
    /// Furniture (the top is centred on the origin, its front edge at `z = −depth/2`).
    pub destination: DestinationKind,
    /// Obstacles to drop.
    pub obstacles: Vec<ObstaclePlacement>,
    /// What the robot holds.
    pub target: TargetObject,
    /// Placing point `(x, z)` on the top.
    pub place: (f32, f32),
    /// Approach direction: rotation of the robot about the vertical, radians (0 = +z).
    pub yaw: f32,
    /// Hand speed while extending, m/s.
    pub arm_speed: f32,
    /// The light.
    pub light: Lighting,
    /// The head camera.
    pub camera: CameraSpec,
}

/// Half-extent of the placing area around the placing point (beyond the target's radius).
pub const AREA_MARGIN: f32 = 0.08;
/// Height of the placing area's box above the top, for the ROI.
pub const AREA_HEIGHT: f32 = 0.25;
/// How far the placing point lies behind the top's front edge (the robot's reach), m.
pub const PLACE_DEPTH: f32 = 0.22;
/// Hand speeds, m/s: the slow end of an HSR's arm, below the default `v_dc` (0.1 m/s) so
/// that a touch of the hand is not damaging by itself (the paper allows slight touches);
/// what a push sets off decides the label.
pub const ARM_SPEEDS: (f32, f32) = (0.05, 0.10);
/// Obstacles per m² of the cluttered zone.
pub const CLUTTER: (f32, f32) = (0.0, 30.0);
/// Half-width of the cluttered zone around the placing point, m.
pub const CLUTTER_HALF_WIDTH: f32 = 0.4;
/// Height range above the top that obstacles are dropped from, m.
pub const DROP_HEIGHT: (f32, f32) = (0.10, 0.30);

/// A uniformly random rotation (Shoemake).
pub fn random_rotation(rng: &mut SplitMix64) -> Rotation {
    let (u1, u2, u3) = (
        rng.uniform(0.0, 1.0),
        rng.uniform(0.0, std::f32::consts::TAU),
        rng.uniform(0.0, std::f32::consts::TAU),
    );
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    Rotation::from_xyzw(a * u2.sin(), a * u2.cos(), b * u3.sin(), b * u3.cos()).normalize()
}

/// Clutter around the placing point `px` on `destination`'s top: a density, then
/// obstacles dropped uniformly over the zone (up to 8 tries each for a clear spot).
fn drop_obstacles(
    rng: &mut SplitMix64,
    destination: &DestinationKind,
    px: f32,
) -> Vec<ObstaclePlacement> {
    let (sx, sz) = destination.size;
    let top = destination.height;
    let (x0, x1) = (
        (px - CLUTTER_HALF_WIDTH).max(-sx / 2.0),
        (px + CLUTTER_HALF_WIDTH).min(sx / 2.0),
    );
    let area = (x1 - x0) * sz;
    let n = (rng.within(CLUTTER) * area).round() as usize;
    let mut obstacles: Vec<ObstaclePlacement> = Vec::with_capacity(n);
    for _ in 0..n {
        let kind = OBSTACLES[rng.below(OBSTACLES.len())];
        let r = kind.shape.bounding_radius();
        let m = kind.shape.radius().min(0.06) + 0.01;
        let ceiling = destination
            .upper
            .filter(|_| destination.name == "shelf")
            .map_or(f32::MAX, |u| top + u - r - 0.01);
        for _try in 0..8 {
            let p = Vector::new(
                rng.uniform(x0 + m, x1 - m),
                (top + r + rng.within(DROP_HEIGHT))
                    .min(ceiling)
                    .max(top + r + 0.005),
                rng.uniform(-sz / 2.0 + m, sz / 2.0 - m),
            );
            let clear = obstacles.iter().all(|o| {
                (o.drop.translation - p).length() > o.kind.shape.bounding_radius() + r + 0.005
            });
            if clear {
                let rot = random_rotation(rng);
                obstacles.push(ObstaclePlacement::random(
                    rng,
                    kind,
                    Pose::from_parts(p, rot),
                ));
                break;
            }
        }
    }
    obstacles
}

impl Lighting {
    /// The location's light, its position, intensity, ambient level and tint jittered.
    fn random(rng: &mut SplitMix64, location: &Location) -> Self {
        Lighting {
            offset: Vector::from_array(location.light)
                + Vector::new(
                    rng.uniform(-0.8, 0.8),
                    rng.uniform(-0.3, 0.3),
                    rng.uniform(-0.8, 0.8),
                ),
            intensity: location.intensity * rng.uniform(0.6, 1.3),
            ambient: location.ambient * rng.uniform(0.6, 1.4),
            tint: {
                let k = rng.uniform(-1.0, 1.0);
                [1.0 + 0.12 * k, 1.0, 1.0 - 0.12 * k]
            },
        }
    }
}

impl Scene {
    /// Draws a random scene of the given image size.
    pub fn random(rng: &mut SplitMix64, width: u32, height: u32) -> Self {
        let location = LOCATIONS[rng.below(LOCATIONS.len())];
        let destination = DESTINATIONS[rng.below(DESTINATIONS.len())];
        let kind = TARGETS[rng.below(TARGETS.len())];
        let target = TargetObject {
            kind,
            mass: rng.within(kind.mass),
            surface: Surface::random(rng, kind.look, kind.material),
        };
        let (sx, sz) = destination.size;
        let tr = kind.shape.radius();
        // The robot stands in front of the top; the placing point is fixed relative to it.
        let px = rng.uniform(-sx / 2.0 + tr + 0.08, sx / 2.0 - tr - 0.08);
        let pz = -sz / 2.0 + PLACE_DEPTH.min(sz - tr - 0.05) + rng.uniform(-0.015, 0.015);
        let yaw = rng.uniform(-0.07, 0.07);
        let obstacles = drop_obstacles(rng, &destination, px);
        let light = Lighting::random(rng, &location);
        let mut scene = Self {
            location,
            destination,
            obstacles,
            target,
            place: (px, pz),
            yaw,
            arm_speed: rng.within(ARM_SPEEDS),
            light,
            camera: CameraSpec {
                eye: Vector::ZERO,
                look_at: Vector::ZERO,
                width,
                height,
                hfov_deg: 58.0,
            },
        };
        scene.place_camera(rng);
        scene
    }

    /// The head camera on the robot: above and behind the hand, at an HSR-like height
    /// (torso lift), with a little pose noise; moved back if the area leaves the frame.
    fn place_camera(&mut self, rng: &mut SplitMix64) {
        let top = self.destination.height;
        let cam_h = (top + 0.55).clamp(0.95, 1.35) + rng.uniform(-0.02, 0.02);
        let mut back = 0.75 + rng.uniform(-0.03, 0.03);
        let side = rng.uniform(-0.03, 0.03);
        let (fwd, right) = (self.forward(), self.right());
        let place = self.place_point();
        for _ in 0..20 {
            self.camera.eye = Vector::new(place.x, cam_h, place.z) - fwd * back + right * side;
            self.camera.look_at = place;
            if self.roi().is_some() {
                break;
            }
            back += 0.1;
        }
    }

    /// The approach direction (horizontal unit vector).
    pub fn forward(&self) -> Vector {
        Vector::new(self.yaw.sin(), 0.0, self.yaw.cos())
    }

    /// The robot's right (horizontal unit vector).
    pub fn right(&self) -> Vector {
        Vector::new(self.yaw.cos(), 0.0, -self.yaw.sin())
    }

    /// World-space centre of the placing point on the top.
    pub fn place_point(&self) -> Vector {
        Vector::new(self.place.0, self.destination.height, self.place.1)
    }

    /// The placing area in the image (x, y, w, h): a square centred on the projection of the
    /// placing point (so the ROI centre *is* the placing point), just large enough to hold
    /// the projected placing-area box; `None` if it is not entirely inside the frame.
    pub fn roi(&self) -> Option<(u32, u32, u32, u32)> {
        let half = self.target.kind.shape.radius() + AREA_MARGIN;
        let c = self.place_point();
        let (cu, cv, cz) = self.camera.project(c);
        if cz <= 0.05 {
            return None;
        }
        let mut r = 0f32;
        for dx in [-half, half] {
            for dz in [-half, half] {
                for dy in [0.0, AREA_HEIGHT] {
                    let (u, v, z) = self.camera.project(c + Vector::new(dx, dy, dz));
                    if z <= 0.05 {
                        return None;
                    }
                    r = r.max((u - cu).abs()).max((v - cv).abs());
                }
            }
        }
        let side = (2.0 * r).ceil();
        let (left, top) = ((cu - side / 2.0).round(), (cv - side / 2.0).round());
        let (w, h) = (self.camera.width as f32, self.camera.height as f32);
        (left >= 0.0 && top >= 0.0 && left + side <= w && top + side <= h && side >= 4.0)
            .then_some((left as u32, top as u32, side as u32, side as u32))
    }
}
