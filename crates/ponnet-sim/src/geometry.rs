//! One geometry per object: the collider shape the physics simulates is the shape the camera
//! renders ([`Geometry`] reads its convex pieces back from the collider's shape), so picture
//! and physics cannot disagree.

use std::cell::RefCell;

use rapier3d::parry::shape::{Compound, CompoundFlags, SharedShape};
use rapier3d::prelude::{ColliderBuilder, MassProperties, Pose, Vector};

use crate::catalog::{HANDLE_REACH, Shape, widest};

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

/// The convex hull of `points`.
fn hull(points: &[Vector]) -> SharedShape {
    SharedShape::convex_hull(points).expect("rings of positive radius span a 3D hull")
}

thread_local! {
    /// Each shape's collider and unit-density mass properties, built once per thread.
    static COLLIDERS: RefCell<Vec<(Shape, SharedShape, MassProperties)>> =
        const { RefCell::new(Vec::new()) };
}

/// The collider shape of `shape` and its mass properties at unit density, computed once per
/// shape and thread instead of once per world (a vessel has a dozen hulls).
fn cached(shape: Shape) -> (SharedShape, MassProperties) {
    COLLIDERS.with_borrow_mut(|cache| {
        if let Some((_, s, m)) = cache.iter().find(|(k, ..)| *k == shape) {
            return (s.clone(), *m);
        }
        let s = build_shape(shape);
        let m = s.mass_properties(1.0);
        cache.push((shape, s.clone(), m));
        (s, m)
    })
}

/// The collider shape of `shape`: boxes exact, closed round shapes as the hull of their
/// rings, vessels as a compound of convex pieces.
pub fn collider_shape(shape: Shape) -> SharedShape {
    cached(shape).0
}

/// A collider of `shape` weighing `mass` kg: the same mass properties as rapier's
/// `ColliderBuilder::mass`, from the cached unit-density ones.
pub fn collider(shape: Shape, mass: f32) -> ColliderBuilder {
    let (s, mut props) = cached(shape);
    props.set_mass(mass, true);
    ColliderBuilder::new(s).mass_properties(props)
}

/// Builds what [`collider_shape`] returns.
fn build_shape(shape: Shape) -> SharedShape {
    let height = shape.height();
    match shape {
        Shape::Box(x, y, z) => SharedShape::cuboid(x / 2.0, y / 2.0, z / 2.0),
        Shape::Cylinder(r, h) => hull(&ring_points(&[(r, 0.0), (r, h)], height)),
        Shape::Revolved(rings) => hull(&ring_points(rings, height)),
        Shape::Vessel {
            rings,
            wall,
            handle,
        } => {
            // The cuts between wall pieces are interior: a vessel rolling or sliding on its
            // side must not catch on them.
            SharedShape::new(Compound::with_flags(
                vessel_pieces(rings, wall, handle, height),
                CompoundFlags::FIX_INTERNAL_EDGES,
                None,
            ))
        }
    }
}

/// A vessel's convex pieces: the floor, one wall piece per two sides of the
/// [`RING_SEGMENTS`]-gon (the hull of their outer and inner ring points) and, with `handle`,
/// a handle of three bars on +x.
fn vessel_pieces(
    rings: &[(f32, f32)],
    wall: f32,
    handle: bool,
    height: f32,
) -> Vec<(Pose, SharedShape)> {
    let bottom = rings[0].0;
    let mut pieces = vec![(
        Pose::IDENTITY,
        hull(&ring_points(&[(bottom, 0.0), (bottom, wall)], height)),
    )];
    // One piece per two sides of the polygon: the outside is the polygon of a closed round
    // shape, the inside has half as many sides (walls up to 5 % of the radius thicker
    // midway), and half as many pieces touch what the vessel stands on.
    let angle = |i: usize| i as f32 * std::f32::consts::TAU / RING_SEGMENTS as f32;
    for i in (0..RING_SEGMENTS).step_by(2) {
        let mut pts = Vec::with_capacity(rings.len() * 5);
        for &(r, y) in rings {
            let y = y - height / 2.0;
            for a in [angle(i), angle(i + 1), angle(i + 2)] {
                pts.push(Vector::new(r * a.cos(), y, r * a.sin()));
            }
            for a in [angle(i), angle(i + 2)] {
                pts.push(Vector::new((r - wall) * a.cos(), y, (r - wall) * a.sin()));
            }
        }
        pieces.push((Pose::IDENTITY, hull(&pts)));
    }
    if handle {
        // Bars 8 mm thick and 12 mm wide over the middle 60 % of the height, joined to the
        // wall's midline.
        let r = widest(rings);
        let (half_t, half_w, half_span) = (0.004, 0.006, 0.3 * height);
        let outer = r + HANDLE_REACH - half_t;
        pieces.push((
            Pose::from_translation(Vector::new(outer, 0.0, 0.0)),
            SharedShape::cuboid(half_t, half_span, half_w),
        ));
        let inner = r - wall / 2.0;
        for y in [-1.0, 1.0] {
            pieces.push((
                Pose::from_translation(Vector::new(
                    (inner + outer) / 2.0,
                    y * (half_span - half_t),
                    0.0,
                )),
                SharedShape::cuboid((outer - inner) / 2.0, half_t, half_w),
            ));
        }
    }
    pieces
}

/// A solid as convex pieces in its local frame (one piece for a convex shape), for exact
/// ray casts.
#[derive(Debug, Clone, PartialEq)]
pub struct Geometry {
    /// The pieces, each in the solid's frame.
    pub pieces: Vec<Convex>,
    /// Bounding-sphere radius about the local origin.
    pub radius: f32,
}

impl Geometry {
    /// The pieces of a cuboid, convex-polyhedron or compound collider shape.
    pub fn of(shape: &SharedShape) -> Self {
        let pieces: Vec<Convex> = match shape.as_compound() {
            Some(c) => c
                .shapes()
                .iter()
                .map(|(pose, s)| Convex::of(s).moved(pose))
                .collect(),
            None => vec![Convex::of(shape)],
        };
        let radius = pieces
            .iter()
            .map(|c| c.centre.length() + c.radius)
            .fold(0.0, f32::max);
        Self { pieces, radius }
    }

    /// The ray `o + t·d` (local frame) against the nearest piece it enters, for `t > 1e-4`;
    /// the exit is that piece's.
    pub fn cast(&self, o: Vector, d: Vector) -> Option<RayHit> {
        let mut best: Option<RayHit> = None;
        for piece in &self.pieces {
            if let Some(h) = piece.cast(o, d)
                && best.is_none_or(|b| h.t_in < b.t_in)
            {
                best = Some(h);
            }
        }
        best
    }
}

/// A convex solid as the intersection of half-spaces `n·p ≤ d` in its local frame, for
/// exact ray casts.
#[derive(Debug, Clone, PartialEq)]
pub struct Convex {
    /// `(n, d)` per face, `n` unit and outward.
    pub planes: Vec<(Vector, f32)>,
    /// Centre of the bounding sphere (the middle of the vertices' box).
    pub centre: Vector,
    /// Bounding-sphere radius about `centre`.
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
    /// The planes of a cuboid or convex-polyhedron shape.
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
                centre: Vector::ZERO,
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
        let (lo, hi) = pts.iter().fold(
            (Vector::splat(f32::MAX), Vector::splat(f32::MIN)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let centre = (lo + hi) / 2.0;
        let radius = pts
            .iter()
            .map(|p| (*p - centre).length())
            .fold(0.0, f32::max);
        Self {
            planes,
            centre,
            radius,
        }
    }

    /// The same solid placed by `pose` (planes and sphere in the frame `pose` maps into).
    pub fn moved(self, pose: &Pose) -> Self {
        let planes = self
            .planes
            .into_iter()
            .map(|(n, d)| {
                let n = pose.transform_vector(n);
                (n, d + n.dot(pose.translation))
            })
            .collect();
        Self {
            planes,
            centre: pose.transform_point(self.centre),
            radius: self.radius,
        }
    }

    /// The ray `o + t·d` (local frame) against the solid, for `t > 1e-4`.
    pub fn cast(&self, o: Vector, d: Vector) -> Option<RayHit> {
        // Bounding sphere first: most rays miss most solids.
        let oc = o - self.centre;
        let b = oc.dot(d);
        let c = oc.length_squared() - self.radius * self.radius;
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
