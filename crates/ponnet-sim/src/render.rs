//! A small ray caster over the physics' own shapes ([`crate::geometry::Geometry`]): textured
//! Lambert + Blinn-Phong shading with a shadow ray, transparent glass, supersampled edges,
//! and the z-depth a structured-light sensor returns ([`SensorModel`]: σ ∝ z², disparity
//! quantisation, projector shadows, edge dropouts, holes on glass and highlights).
//! Deterministic: the same scene and seed render to the same bytes.

use ponnet_domain::SplitMix64;
use rapier3d::prelude::{Pose, SharedShape, Vector};

use crate::bodies::Body;
use crate::catalog::Material;
use crate::geometry::{Geometry, collider_shape};
use crate::physics::{BodyPose, FLOOR, destination_boxes};
use crate::scene::{CameraSpec, Draw, Pattern, Scene, Surface};

/// Glass surfaces a camera ray sees through (a hollow glass has two walls, and a ray may
/// cross from one wall piece into the next).
const GLASS_LAYERS: u32 = 3;

/// One renderable solid.
#[derive(Debug, Clone)]
pub struct Solid {
    /// World pose.
    pub pose: Pose,
    /// Geometry in the local frame.
    pub geometry: Geometry,
    /// Half height of the local bounding box (for label bands).
    pub half_height: f32,
    /// Look.
    pub surface: Surface,
    /// Can block light or the projector (the floor and walls bound the room and cannot).
    pub occluder: bool,
    /// The body it is part of (the instance mask's label).
    pub body: Body,
}

impl Solid {
    fn new(pose: Pose, shape: &SharedShape, surface: Surface, body: Body) -> Self {
        let aabb = shape.compute_local_aabb();
        Self {
            pose,
            geometry: Geometry::of(shape),
            half_height: (aabb.maxs.y - aabb.mins.y) / 2.0,
            surface,
            occluder: true,
            body,
        }
    }

    fn opaque(&self) -> bool {
        self.surface.material != Material::Glass
    }
}

/// The rendered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// RGB bytes, row-major.
    pub rgb: Vec<u8>,
    /// z-depth in metres (0 = no reading).
    pub depth: Vec<f32>,
    /// The instance mask: [`Body::mask_code`] of the body each pixel's centre ray meets
    /// first (through glass: the glass), 0 where it meets nothing.
    pub mask: Vec<u8>,
}

/// Everything the camera can see for a scene whose obstacles are at `obstacles`.
pub fn solids(scene: &Scene, obstacles: &[BodyPose]) -> Vec<Solid> {
    let mut out = room_solids(scene);
    out.extend(destination_solids(scene));
    out.extend(obstacles.iter().map(|b| {
        let o = &scene.obstacles[b.index];
        Solid::new(
            b.pose,
            &collider_shape(o.kind.shape),
            o.surface,
            Body::Obstacle(b.index),
        )
    }));
    out
}

/// A box at centre `c` with half extents `h`.
fn fixed(c: Vector, h: Vector, surface: Surface, body: Body) -> Solid {
    Solid::new(
        Pose::from_translation(c),
        &SharedShape::cuboid(h.x, h.y, h.z),
        surface,
        body,
    )
}

/// The floor and three walls (they cast no shadows).
fn room_solids(scene: &Scene) -> Vec<Solid> {
    let loc = scene.location;
    let floor_pattern = if loc.tiles {
        Pattern::Checker
    } else {
        Pattern::Grain
    };
    let wall = Surface::matte(loc.wall, Pattern::Plain);
    let mut out = vec![
        fixed(
            FLOOR.0,
            FLOOR.1,
            Surface::matte(loc.floor, floor_pattern),
            Body::Room,
        ),
        fixed(
            Vector::new(0.0, 1.5, 2.0),
            Vector::new(6.0, 1.5, 0.05),
            wall,
            Body::Room,
        ),
        fixed(
            Vector::new(-3.0, 1.5, 0.0),
            Vector::new(0.05, 1.5, 6.0),
            wall,
            Body::Room,
        ),
        fixed(
            Vector::new(3.0, 1.5, 0.0),
            Vector::new(0.05, 1.5, 6.0),
            wall,
            Body::Room,
        ),
    ];
    for room in &mut out {
        room.occluder = false;
    }
    out
}

/// The destination's boxes, then its legs (or a solid base for the sofa: picture only).
fn destination_solids(scene: &Scene) -> Vec<Solid> {
    let dest = scene.destination;
    let color = dest.color.map(|v| v * dest.reflectance);
    let mut out = Vec::new();
    for (i, (c, h)) in destination_boxes(scene).into_iter().enumerate() {
        let pattern = if dest.grain && i == 0 {
            Pattern::Grain
        } else {
            Pattern::Plain
        };
        out.push(fixed(
            c,
            h,
            Surface::matte(color, pattern),
            Body::Destination,
        ));
    }
    let (sx, sz) = dest.size;
    let plain = Surface::matte(color, Pattern::Plain);
    if dest.name == "sofa" {
        out.push(fixed(
            Vector::new(0.0, dest.height / 2.0, 0.0),
            Vector::new(sx / 2.0, dest.height / 2.0 - 0.02, sz / 2.0),
            plain,
            Body::Destination,
        ));
        return out;
    }
    for (x, z) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
        out.push(fixed(
            Vector::new(
                x * (sx / 2.0 - 0.04),
                dest.height / 2.0,
                z * (sz / 2.0 - 0.04),
            ),
            Vector::new(0.025, dest.height / 2.0, 0.025),
            plain,
            Body::Destination,
        ));
    }
    out
}

fn texture(s: &Solid, world: Vector) -> [f32; 3] {
    let local = s.pose.inverse_transform_point(world);
    let f = &s.surface;
    let ph = f.phase;
    let accent = |on: bool| if on { f.accent } else { f.albedo };
    match f.pattern {
        Pattern::Plain => f.albedo,
        Pattern::Band => {
            let (lo, hi) = (-0.45 + 0.4 * ph, 0.05 + 0.4 * ph);
            let y = local.y / s.half_height.max(1e-3);
            accent(y > lo && y < hi)
        }
        Pattern::Dots => {
            let cell = 0.015 + 0.02 * ph;
            let (a, b) = (local.x / cell, (local.y + local.z) / cell);
            let (da, db) = (a - a.round(), b - b.round());
            accent(da * da + db * db < 0.12)
        }
        Pattern::Blocks => {
            let v = (local.x * (60.0 + 60.0 * ph) + ph * 9.0).sin()
                * ((local.z + local.y) * (45.0 + 50.0 * ph)).sin();
            accent(v > 0.25)
        }
        Pattern::Grain => {
            let g = 0.9 + 0.1 * (world.x * 60.0 + (world.z * 7.0).sin() * 2.0).sin();
            f.albedo.map(|c| c * g)
        }
        Pattern::Checker => {
            let c = ((world.x / 0.3).floor() + (world.z / 0.3).floor()) as i64;
            let g = if c.rem_euclid(2) == 0 { 1.0 } else { 0.8 };
            f.albedo.map(|c| c * g)
        }
    }
}

/// `s` against the ray `o + t·d` (`dd` = |d|²), with a world-space bounding-sphere
/// rejection before the local transform.
fn cast(s: &Solid, o: Vector, d: Vector, dd: f32) -> Option<crate::geometry::RayHit> {
    let oc = o - s.pose.translation;
    let b = oc.dot(d);
    let c = oc.length_squared() - s.geometry.radius * s.geometry.radius;
    if c > 0.0 && (b > 0.0 || b * b < dd * c) {
        return None;
    }
    s.geometry.cast(
        s.pose.inverse_transform_point(o),
        s.pose.inverse_transform_vector(d),
    )
}

/// The nearest hit along `o + t·d`: `(t, world normal, solid, exit t)`.
fn nearest(solids: &[Solid], o: Vector, d: Vector) -> Option<(f32, Vector, usize, f32)> {
    let mut best: Option<(f32, Vector, usize, f32)> = None;
    let dd = d.length_squared();
    for (i, s) in solids.iter().enumerate() {
        if let Some(h) = cast(s, o, d, dd)
            && best.is_none_or(|(bt, ..)| h.t_in < bt)
        {
            best = Some((h.t_in, s.pose.transform_vector(h.normal), i, h.t_out));
        }
    }
    best
}

/// Whether an opaque occluder lies between `from` and `to`.
fn occluded(solids: &[Solid], from: Vector, to: Vector) -> bool {
    let d = to - from;
    let dd = d.length_squared();
    solids
        .iter()
        .filter(|s| s.occluder && s.opaque())
        .any(|s| cast(s, from, d, dd).is_some_and(|h| h.t_in < 1.0))
}

/// What one camera ray sees: colour, the surface depth, whether glass was in front, the
/// hit point and solid, and the strength of a specular highlight.
struct Sample {
    color: [f32; 3],
    glass_depth: Option<f32>,
    t: f32,
    point: Vector,
    solid: usize,
    highlight: f32,
}

fn trace(
    scene: &Scene,
    solids: &[Solid],
    o: Vector,
    d: Vector,
    light: Vector,
    bounces: u32,
) -> Option<Sample> {
    let (t, n, k, t_out) = nearest(solids, o, d)?;
    let s = &solids[k];
    let p = o + d * t;
    let n = if n.dot(d) > 0.0 { -n } else { n };
    let to_light = light - p;
    let l = to_light.normalize();
    let view = -d.normalize();
    let lit = !occluded(solids, p + n * 1e-3, light);
    let li = scene.light;
    let (kd, ks, shine) = match s.surface.material {
        Material::Matte => (1.0, 0.0, 1.0),
        Material::Fabric => (0.9, 0.0, 1.0),
        Material::Glossy => (1.0, 0.25, 40.0),
        Material::Metal => (0.45, 0.9, 90.0),
        Material::Glass => (0.0, 0.9, 120.0),
    };
    let spec = if lit {
        ks * n.dot((l + view).normalize()).max(0.0).powf(shine) * li.intensity
    } else {
        0.0
    };
    let albedo = texture(s, p);
    let diffuse = if lit {
        n.dot(l).max(0.0) * li.intensity
    } else {
        0.0
    };
    let mut color = [0f32; 3];
    for c in 0..3 {
        let tint = if s.surface.material == Material::Metal {
            albedo[c]
        } else {
            1.0
        };
        color[c] = (kd * albedo[c] * (li.ambient + diffuse) + spec * tint) * li.tint[c];
    }
    if s.surface.material == Material::Glass && bounces > 0 {
        // Seen through: what lies behind, tinted, plus a faint reflection and the highlight.
        let behind = trace(scene, solids, o + d * (t_out + 1e-4), d, light, bounces - 1);
        let back = behind.as_ref().map_or([0.0; 3], |b| b.color);
        for c in 0..3 {
            color[c] = 0.8 * back[c] * albedo[c] + 0.05 + spec * li.tint[c];
        }
        return Some(Sample {
            color,
            glass_depth: Some(behind.as_ref().map_or(0.0, |b| b.t)),
            t,
            point: p,
            solid: k,
            highlight: spec,
        });
    }
    Some(Sample {
        color,
        glass_depth: None,
        t,
        point: p,
        solid: k,
        highlight: spec,
    })
}

/// How the depth channel is produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorModel {
    /// The exact z-depth of the first surface (glass included).
    Exact,
    /// A structured-light sensor (Xtion/Kinect-like): σ = 1.2 mm·z² before disparity
    /// quantisation to 1/8 px (75 mm baseline), projector shadows, dropouts at depth edges,
    /// holes on glass (or the depth behind it) and saturated highlights, random holes.
    StructuredLight,
}

const BASELINE: f32 = 0.075;

fn to_byte(v: f32) -> u8 {
    (v.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0).round() as u8
}

/// Renders RGB and depth of `solids` from `camera` with `scene`'s light; `rng` drives the
/// sensor's noise (unused with [`SensorModel::Exact`]).
pub fn render(
    scene: &Scene,
    solids: &[Solid],
    camera: &CameraSpec,
    sensor: SensorModel,
    rng: &mut SplitMix64,
) -> Rendered {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let (r, dn, f) = camera.axes();
    let fl = camera.focal();
    let light = scene.place_point() + scene.light.offset;
    let projector = camera.eye + r * BASELINE;
    let ray = |u: f32, v: f32| {
        // Unnormalised: the hit parameter t is the z-depth.
        r * ((u - w as f32 / 2.0) / fl) + dn * ((v - h as f32 / 2.0) / fl) + f
    };
    let mut color = vec![[0f32; 3]; w * h];
    let mut depth = vec![0f32; w * h];
    let mut ids = vec![usize::MAX; w * h];
    let structured = sensor == SensorModel::StructuredLight;
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let Some(s) = trace(
                scene,
                solids,
                camera.eye,
                ray(u as f32 + 0.5, v as f32 + 0.5),
                light,
                GLASS_LAYERS,
            ) else {
                continue;
            };
            color[i] = s.color;
            ids[i] = s.solid;
            depth[i] = if !structured {
                s.t
            } else if let Some(behind) = s.glass_depth {
                // Glass: mostly no return, else the surface behind it.
                if rng.chance(0.7) { 0.0 } else { behind }
            } else if s.highlight > 0.6
                || occluded(solids, s.point + (projector - s.point) * 1e-3, projector)
            {
                0.0
            } else {
                s.t
            };
        }
    }
    // Supersample pixels on object boundaries (4 rays each).
    let mut rgb = vec![0u8; w * h * 3];
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let edge = (u + 1 < w && ids[i + 1] != ids[i]) || (v + 1 < h && ids[i + w] != ids[i]);
            let c = if edge {
                let mut acc = [0f32; 3];
                for (du, dv) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                    let s = trace(
                        scene,
                        solids,
                        camera.eye,
                        ray(u as f32 + du, v as f32 + dv),
                        light,
                        GLASS_LAYERS,
                    );
                    let c = s.map_or([0.0; 3], |s| s.color);
                    for k in 0..3 {
                        acc[k] += c[k] / 4.0;
                    }
                }
                acc
            } else {
                color[i]
            };
            for k in 0..3 {
                rgb[i * 3 + k] = to_byte(c[k]);
            }
        }
    }
    if structured {
        sensor_noise(&mut depth, w, h, fl, rng);
    }
    let mask = ids
        .iter()
        .map(|&s| solids.get(s).map_or(0, |s| s.body.mask_code()))
        .collect();
    Rendered { rgb, depth, mask }
}

/// Edge dropouts, random holes, z²-growing noise and disparity quantisation.
fn sensor_noise(depth: &mut [f32], w: usize, h: usize, fl: f32, rng: &mut SplitMix64) {
    let exact = depth.to_vec();
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let z = exact[i];
            if z <= 0.0 {
                continue;
            }
            let jump = [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|&(du, dv)| {
                    let (x, y) = (u as i64 + du, v as i64 + dv);
                    x >= 0
                        && y >= 0
                        && (x as usize) < w
                        && (y as usize) < h
                        && (exact[y as usize * w + x as usize] - z).abs() > 0.03
                });
            if jump && rng.chance(0.5) {
                depth[i] = 0.0;
            }
        }
    }
    let scale = w as f32 / 640.0;
    for _ in 0..rng.below(5) {
        let (cu, cv) = (rng.uniform(0.0, w as f32), rng.uniform(0.0, h as f32));
        let rad = rng.uniform(2.0, 8.0) * scale;
        let (u0, u1) = (
            (cu - rad).max(0.0) as usize,
            ((cu + rad) as usize + 1).min(w),
        );
        let (v0, v1) = (
            (cv - rad).max(0.0) as usize,
            ((cv + rad) as usize + 1).min(h),
        );
        for v in v0..v1 {
            for u in u0..u1 {
                if (u as f32 - cu).powi(2) + (v as f32 - cv).powi(2) <= rad * rad {
                    depth[v * w + u] = 0.0;
                }
            }
        }
    }
    // Disparity in 1/8 px at the sensor's own 640 px focal length.
    let fb = fl / scale * BASELINE;
    for z in depth.iter_mut().filter(|z| **z > 0.0) {
        let noisy = (*z + 0.0012 * *z * *z * rng.normal()).max(0.05);
        let disparity = (fb / noisy * 8.0).round() / 8.0;
        *z = if disparity > 0.0 { fb / disparity } else { 0.0 };
    }
}
