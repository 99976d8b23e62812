//! A small ray caster: one ray per pixel against analytic boxes and cylinders, Lambert
//! shading with a shadow ray, z-depth in metres. Exact intersections (no GJK), so depth
//! edges are clean and the same scene renders to the same bytes on every run.

use rapier3d::prelude::{Pose, Vector};

use crate::catalog::Shape;
use crate::physics::{BodyPose, destination_boxes};
use crate::scene::{CameraSpec, Scene};

/// One renderable primitive.
#[derive(Debug, Clone, Copy)]
pub struct Primitive {
    /// World pose (the primitive's local y is up).
    pub pose: Pose,
    /// Box half extents, or cylinder (radius, half height, —).
    pub shape: PrimShape,
    /// Albedo.
    pub color: [f32; 3],
    /// Surface pattern.
    pub pattern: Pattern,
}

/// Primitive geometry.
#[derive(Debug, Clone, Copy)]
pub enum PrimShape {
    /// Half extents.
    Box(Vector),
    /// Radius, half height.
    Cylinder(f32, f32),
}

/// Procedural texture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pattern {
    /// Plain colour.
    Plain,
    /// Horizontal label band around the middle.
    Stripe,
    /// Wood grain along x.
    Grain,
    /// Floor tiles.
    Checker,
}

fn intersect(p: &Primitive, o: Vector, d: Vector) -> Option<(f32, Vector)> {
    let lo = p.pose.inverse_transform_point(o);
    let ld = p.pose.inverse_transform_vector(d);
    let hit = match p.shape {
        PrimShape::Box(h) => {
            let (mut t0, mut t1, mut axis, mut sign) = (f32::MIN, f32::MAX, 0, -1.0f32);
            for a in 0..3 {
                let (oa, da, ha) = (lo[a], ld[a], h[a]);
                if da.abs() < 1e-12 {
                    if oa.abs() > ha {
                        return None;
                    }
                    continue;
                }
                let (mut ta, mut tb) = ((-ha - oa) / da, (ha - oa) / da);
                let s = if ta > tb {
                    std::mem::swap(&mut ta, &mut tb);
                    1.0
                } else {
                    -1.0
                };
                if ta > t0 {
                    t0 = ta;
                    axis = a;
                    sign = s;
                }
                t1 = t1.min(tb);
            }
            if t0 > t1 || t1 < 1e-4 || t0 < 1e-4 {
                return None;
            }
            let mut n = Vector::ZERO;
            n[axis] = sign;
            (t0, n)
        }
        PrimShape::Cylinder(r, hh) => {
            let mut best: Option<(f32, Vector)> = None;
            let a = ld.x * ld.x + ld.z * ld.z;
            if a > 1e-12 {
                let b = 2.0 * (lo.x * ld.x + lo.z * ld.z);
                let c = lo.x * lo.x + lo.z * lo.z - r * r;
                let disc = b * b - 4.0 * a * c;
                if disc >= 0.0 {
                    let t = (-b - disc.sqrt()) / (2.0 * a);
                    let y = lo.y + t * ld.y;
                    if t > 1e-4 && y.abs() <= hh {
                        let q = lo + ld * t;
                        best = Some((t, Vector::new(q.x, 0.0, q.z) / r));
                    }
                }
            }
            if ld.y.abs() > 1e-12 {
                for cap in [-hh, hh] {
                    let t = (cap - lo.y) / ld.y;
                    let q = lo + ld * t;
                    if t > 1e-4
                        && q.x * q.x + q.z * q.z <= r * r
                        && best.is_none_or(|(bt, _)| t < bt)
                    {
                        best = Some((t, Vector::new(0.0, cap.signum(), 0.0)));
                    }
                }
            }
            best?
        }
    };
    Some((hit.0, p.pose.transform_vector(hit.1)))
}

/// The rendered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// RGB bytes, row-major.
    pub rgb: Vec<u8>,
    /// z-depth in metres (0 = nothing hit).
    pub depth: Vec<f32>,
}

/// Everything the camera can see for a scene whose obstacles are at `obstacles`.
pub fn primitives(scene: &Scene, obstacles: &[BodyPose]) -> Vec<Primitive> {
    let loc = scene.location;
    let dest = scene.destination;
    let b = |c: Vector, h: Vector, color: [f32; 3], pattern| Primitive {
        pose: Pose::from_translation(c),
        shape: PrimShape::Box(h),
        color,
        pattern,
    };
    let mut out = vec![
        b(
            Vector::new(0.0, -0.05, 0.0),
            Vector::new(6.0, 0.05, 6.0),
            loc.floor,
            if loc.tiles {
                Pattern::Checker
            } else {
                Pattern::Grain
            },
        ),
        b(
            Vector::new(0.0, 1.5, 2.0),
            Vector::new(6.0, 1.5, 0.05),
            loc.wall,
            Pattern::Plain,
        ),
        b(
            Vector::new(-3.0, 1.5, 0.0),
            Vector::new(0.05, 1.5, 6.0),
            loc.wall,
            Pattern::Plain,
        ),
        b(
            Vector::new(3.0, 1.5, 0.0),
            Vector::new(0.05, 1.5, 6.0),
            loc.wall,
            Pattern::Plain,
        ),
    ];
    let shade = |c: [f32; 3]| c.map(|v| v * dest.reflectance);
    for (i, (c, h)) in destination_boxes(scene).into_iter().enumerate() {
        out.push(b(
            c,
            h,
            shade(dest.color),
            if dest.grain && i == 0 {
                Pattern::Grain
            } else {
                Pattern::Plain
            },
        ));
    }
    // Legs (or a solid base for the sofa), render only.
    let (sx, sz) = dest.size;
    let leg = |x: f32, z: f32| {
        b(
            Vector::new(x, dest.height / 2.0, z),
            Vector::new(0.025, dest.height / 2.0, 0.025),
            shade(dest.color),
            Pattern::Plain,
        )
    };
    if dest.name == "sofa" {
        out.push(b(
            Vector::new(0.0, dest.height / 2.0, 0.0),
            Vector::new(sx / 2.0, dest.height / 2.0 - 0.02, sz / 2.0),
            shade(dest.color),
            Pattern::Plain,
        ));
    } else {
        for (x, z) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            out.push(leg(x * (sx / 2.0 - 0.04), z * (sz / 2.0 - 0.04)));
        }
    }
    for o in obstacles {
        let pattern = if o.kind.striped {
            Pattern::Stripe
        } else {
            Pattern::Plain
        };
        let shape = match o.kind.shape {
            Shape::Box(x, y, z) => PrimShape::Box(Vector::new(x / 2.0, y / 2.0, z / 2.0)),
            Shape::Cylinder(r, h) => PrimShape::Cylinder(r, h / 2.0),
        };
        out.push(Primitive {
            pose: o.pose,
            shape,
            color: o.kind.color,
            pattern,
        });
    }
    out
}

fn texture(p: &Primitive, world: Vector) -> [f32; 3] {
    let local = p.pose.inverse_transform_point(world);
    let f = match p.pattern {
        Pattern::Plain => 1.0,
        Pattern::Stripe => {
            let h = match p.shape {
                PrimShape::Box(h) => h.y,
                PrimShape::Cylinder(_, hh) => hh,
            };
            if local.y.abs() < 0.35 * h { 0.55 } else { 1.0 }
        }
        Pattern::Grain => 0.9 + 0.1 * (world.x * 60.0 + (world.z * 7.0).sin() * 2.0).sin(),
        Pattern::Checker => {
            let c = ((world.x / 0.3).floor() + (world.z / 0.3).floor()) as i64;
            if c.rem_euclid(2) == 0 { 1.0 } else { 0.8 }
        }
    };
    p.color.map(|c| c * f)
}

fn nearest(prims: &[Primitive], o: Vector, d: Vector) -> Option<(f32, Vector, usize)> {
    let mut best: Option<(f32, Vector, usize)> = None;
    for (i, p) in prims.iter().enumerate() {
        if let Some((t, n)) = intersect(p, o, d) {
            if best.is_none_or(|(bt, _, _)| t < bt) {
                best = Some((t, n, i));
            }
        }
    }
    best
}

/// Renders RGB and z-depth of `prims` from `camera`, with the light of `scene`'s location.
pub fn render(scene: &Scene, prims: &[Primitive], camera: &CameraSpec) -> Rendered {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let (r, dn, f) = camera.axes();
    let fl = camera.focal();
    let loc = scene.location;
    let light = scene.place_point() + Vector::from_array(loc.light);
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![0f32; w * h];
    for v in 0..h {
        for u in 0..w {
            let x = (u as f32 + 0.5 - w as f32 / 2.0) / fl;
            let y = (v as f32 + 0.5 - h as f32 / 2.0) / fl;
            // Unnormalised: the hit parameter t is the z-depth.
            let d = r * x + dn * y + f;
            let i = v * w + u;
            let Some((t, n, k)) = nearest(prims, camera.eye, d) else {
                continue;
            };
            depth[i] = t;
            let p = camera.eye + d * t;
            let n = if n.dot(d) > 0.0 { -n } else { n };
            let to_light = light - p;
            let dist = to_light.length();
            let l = to_light / dist;
            let lit = n.dot(l).max(0.0);
            let shadow = nearest(prims, p + n * 1e-3, l).is_some_and(|(ts, _, _)| ts < dist);
            let diffuse = if shadow { 0.0 } else { lit * loc.intensity };
            let albedo = texture(&prims[k], p);
            for c in 0..3 {
                let value = albedo[c] * (loc.ambient + diffuse);
                rgb[i * 3 + c] = (value.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0).round() as u8;
            }
        }
    }
    Rendered { rgb, depth }
}
