//! One geometry per object: the collider shape the physics simulates is the shape the camera
//! renders ([`Convex`] reads its planes back from the collider's shape), so picture and
//! physics cannot disagree.

use rapier3d::parry::shape::SharedShape;
use rapier3d::prelude::Vector;

use crate::catalog::Shape;

/// Sides of the prism that stands for a round cross-section.
pub const RING_SEGMENTS: usize = 20;

/// Hull points of rings `(radius, height from the bottom)`, centred on the bounding box.
fn ring_points(rings: &[(f32, f32)], height: f32) -> Vec<Vector> {
    let mut pts = Vec::with_capacity(rings.len() * RING_SEGMENTS);
    for &(r, y) in rings {
        for i in 0..RING_SEGMENTS {
            let a = i as f32 * std::f32::consts::TAU / RING_SEGMENTS as f32;
            pts.push(Vector::new(r * a.cos(), y - height / 2.0, r * a.sin()));
        }
    }
    pts
}

/// The collider shape of `shape` (boxes exact, round shapes as the hull of their rings).
pub fn collider_shape(shape: Shape) -> SharedShape {
    let hull = |rings: &[(f32, f32)]| {
        SharedShape::convex_hull(&ring_points(rings, shape.height()))
            .expect("rings of positive radius span a 3D hull")
    };
    match shape {
        Shape::Box(x, y, z) => SharedShape::cuboid(x / 2.0, y / 2.0, z / 2.0),
        Shape::Cylinder(r, h) => hull(&[(r, 0.0), (r, h)]),
        Shape::Revolved(rings) => hull(rings),
    }
}

/// A convex solid as the intersection of half-spaces `n·p ≤ d` in its local frame, for
/// exact ray casts.
#[derive(Debug, Clone, PartialEq)]
pub struct Convex {
    /// `(n, d)` per face, `n` unit and outward.
    pub planes: Vec<(Vector, f32)>,
    /// Bounding-sphere radius about the local origin.
    pub radius: f32,
}

/// Where a ray enters and leaves a [`Convex`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Ray parameter of the entry.
    pub t_in: f32,
    /// Outward normal at the entry (local frame).
    pub normal: Vector,
    /// Ray parameter of the exit.
    pub t_out: f32,
}

impl Convex {
    /// The planes of a cuboid or convex-polyhedron collider shape.
    pub fn of(shape: &SharedShape) -> Self {
        if let Some(c) = shape.as_cuboid() {
            let h = c.half_extents;
            let planes = vec![
                (Vector::X, h.x),
                (-Vector::X, h.x),
                (Vector::Y, h.y),
                (-Vector::Y, h.y),
                (Vector::Z, h.z),
                (-Vector::Z, h.z),
            ];
            return Self {
                planes,
                radius: h.length(),
            };
        }
        let poly = shape
            .as_convex_polyhedron()
            .expect("scene shapes are cuboids or convex hulls");
        let pts = poly.points();
        let adj = poly.vertices_adj_to_face();
        let planes = poly
            .faces()
            .iter()
            .map(|f| {
                let v = pts[adj[f.first_vertex_or_edge as usize] as usize];
                (f.normal, f.normal.dot(v))
            })
            .collect();
        let radius = pts.iter().map(|p| p.length()).fold(0.0, f32::max);
        Self { planes, radius }
    }

    /// The ray `o + t·d` (local frame) against the solid, for `t > 1e-4`.
    pub fn cast(&self, o: Vector, d: Vector) -> Option<RayHit> {
        // Bounding sphere first: most rays miss most solids.
        let b = o.dot(d);
        let c = o.length_squared() - self.radius * self.radius;
        let a = d.length_squared();
        if c > 0.0 && (b > 0.0 || b * b < a * c) {
            return None;
        }
        let (mut t_in, mut t_out, mut normal) = (f32::MIN, f32::MAX, Vector::ZERO);
        for &(n, dist) in &self.planes {
            let den = n.dot(d);
            let num = dist - n.dot(o);
            if den.abs() < 1e-12 {
                if num < 0.0 {
                    return None;
                }
                continue;
            }
            let t = num / den;
            if den < 0.0 {
                if t > t_in {
                    t_in = t;
                    normal = n;
                }
            } else if t < t_out {
                t_out = t;
            }
            if t_in > t_out {
                return None;
            }
        }
        (t_in > 1e-4 && t_in <= t_out).then_some(RayHit {
            t_in,
            normal,
            t_out,
        })
    }
}
