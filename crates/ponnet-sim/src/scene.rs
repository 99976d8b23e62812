//! A scene: where the furniture, obstacles, target, placing point and camera are, and how a
//! random one is drawn (the paper's procedure: a location, a destination, obstacles dropped
//! and settled, a placing area, a head camera that sees it).

use ponnet_data::SplitMix64;
use rapier3d::prelude::Vector;

use crate::catalog::{
    DESTINATIONS, DestinationKind, LOCATIONS, Location, OBSTACLES, ObjectKind, TARGETS,
};

/// Uniform and discrete draws on top of [`SplitMix64`].
pub trait Draw {
    /// Uniform in `[a, b)`.
    fn uniform(&mut self, a: f32, b: f32) -> f32;
    /// `true` with probability `p`.
    fn chance(&mut self, p: f32) -> bool {
        self.uniform(0.0, 1.0) < p
    }
}

impl Draw for SplitMix64 {
    fn uniform(&mut self, a: f32, b: f32) -> f32 {
        let u = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        a + (b - a) * u
    }
}

/// An obstacle before dropping: kind, drop position on the top, yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstaclePlacement {
    /// Which obstacle.
    pub kind: ObjectKind,
    /// Position `(x, z)` on the top.
    pub x: f32,
    /// See `x`.
    pub z: f32,
    /// Rotation about the vertical, radians.
    pub yaw: f32,
}

/// How the placing point was chosen (kept in the extras).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlacingMode {
    /// As far from the obstacles as possible.
    Free,
    /// Anywhere on the top.
    Uniform,
    /// Close to a chosen obstacle.
    NearObstacle,
}

impl PlacingMode {
    /// Name used in the extras.
    pub fn name(self) -> &'static str {
        match self {
            Self::Free => "free",
            Self::Uniform => "uniform",
            Self::NearObstacle => "near_obstacle",
        }
    }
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
    /// Furniture.
    pub destination: DestinationKind,
    /// Obstacles to drop.
    pub obstacles: Vec<ObstaclePlacement>,
    /// What the robot holds.
    pub target: ObjectKind,
    /// Placing point `(x, z)` on the top.
    pub place: (f32, f32),
    /// How it was chosen.
    pub mode: PlacingMode,
    /// The head camera.
    pub camera: CameraSpec,
}

/// Half-extent of the placing area around the placing point (beyond the target's radius).
pub const AREA_MARGIN: f32 = 0.08;
/// Height of the placing area's box above the top, for the ROI.
pub const AREA_HEIGHT: f32 = 0.25;

impl Scene {
    /// Draws a random scene of the given image size.
    pub fn random(rng: &mut SplitMix64, width: u32, height: u32) -> Self {
        let location = LOCATIONS[rng.below(LOCATIONS.len())];
        let destination = DESTINATIONS[rng.below(DESTINATIONS.len())];
        let target = TARGETS[rng.below(TARGETS.len())];
        let (sx, sz) = destination.size;
        let n = rng.below(8); // 0..=7 obstacles
        let obstacles: Vec<ObstaclePlacement> = (0..n)
            .map(|_| {
                let kind = OBSTACLES[rng.below(OBSTACLES.len())];
                let m = kind.shape.radius() + 0.02;
                ObstaclePlacement {
                    kind,
                    x: rng.uniform(-sx / 2.0 + m, sx / 2.0 - m),
                    z: rng.uniform(-sz / 2.0 + m, sz / 2.0 - m),
                    yaw: rng.uniform(0.0, std::f32::consts::TAU),
                }
            })
            .collect();
        let (mode, place) = choose_place(rng, &destination, &obstacles, &target);
        let mut scene = Self {
            location,
            destination,
            obstacles,
            target,
            place,
            mode,
            camera: CameraSpec {
                eye: Vector::ZERO,
                look_at: Vector::ZERO,
                width,
                height,
                hfov_deg: 58.0,
            },
        };
        // The head camera behind the placing point, at HSR-like heights; moved back until the
        // whole placing area is inside the frame.
        let top = destination.height;
        let cam_h = rng.uniform(
            (top + 0.35).max(0.9),
            (top + 0.65).min(1.35).max((top + 0.35).max(0.9) + 0.05),
        );
        let mut back = rng.uniform(0.45, 0.75);
        let side = rng.uniform(-0.1, 0.1);
        for _ in 0..20 {
            scene.camera.eye = Vector::new(place.0 + side, cam_h, place.1 - back);
            scene.camera.look_at = Vector::new(place.0, top, place.1);
            if scene.roi().is_some() {
                break;
            }
            back += 0.1;
        }
        scene
    }

    /// World-space centre of the placing point on the top.
    pub fn place_point(&self) -> Vector {
        Vector::new(self.place.0, self.destination.height, self.place.1)
    }

    /// The placing area in the image (x, y, w, h): a square centred on the projection of the
    /// placing point (so the ROI centre *is* the placing point), just large enough to hold
    /// the projected placing-area box; `None` if it is not entirely inside the frame.
    pub fn roi(&self) -> Option<(u32, u32, u32, u32)> {
        let half = self.target.shape.radius() + AREA_MARGIN;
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
            .then(|| (left as u32, top as u32, side as u32, side as u32))
    }
}

/// Placing point: free 15 % / uniform 15 % / near an obstacle 70 % (≈ 45 % DC).
fn choose_place(
    rng: &mut SplitMix64,
    dest: &DestinationKind,
    obstacles: &[ObstaclePlacement],
    target: &ObjectKind,
) -> (PlacingMode, (f32, f32)) {
    let (sx, sz) = dest.size;
    let m = target.shape.radius() + 0.03;
    let (hx, hz) = (sx / 2.0 - m, (sz / 2.0 - m).max(0.01));
    let uniform = |rng: &mut SplitMix64| (rng.uniform(-hx, hx), rng.uniform(-hz, hz));
    let roll = rng.uniform(0.0, 1.0);
    if obstacles.is_empty() || roll < 0.15 {
        // The candidate farthest from every obstacle.
        let best = (0..24)
            .map(|_| uniform(rng))
            .map(|p| {
                let d = obstacles
                    .iter()
                    .map(|o| {
                        ((o.x - p.0).powi(2) + (o.z - p.1).powi(2)).sqrt() - o.kind.shape.radius()
                    })
                    .fold(f32::MAX, f32::min);
                (d, p)
            })
            .fold((f32::MIN, (0.0, 0.0)), |a, b| if b.0 > a.0 { b } else { a });
        (PlacingMode::Free, best.1)
    } else if roll < 0.30 {
        (PlacingMode::Uniform, uniform(rng))
    } else {
        let o = obstacles[rng.below(obstacles.len())];
        let reach = o.kind.shape.radius() + target.shape.radius() + 0.06;
        let (a, r) = (
            rng.uniform(0.0, std::f32::consts::TAU),
            rng.uniform(0.0, reach),
        );
        (
            (PlacingMode::NearObstacle),
            (
                (o.x + r * a.cos()).clamp(-hx, hx),
                (o.z + r * a.sin()).clamp(-hz, hz),
            ),
        )
    }
}
