//! What scenes are made of: 12 locations, 6 destination kinds, 28 obstacle kinds and 15
//! graspable targets (everyday-object proxies with plausible sizes and per-kind ranges of
//! mass, friction and restitution). Colours and textures are drawn per instance
//! ([`crate::scene::Surface`]), so a colour never gives the kind away.

/// Shape of an object, with its size in metres; the local origin is the bounding box's
/// centre (a mug's handle aside: it stays on the axis) and y is up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Box of full extents `(x, y, z)`.
    Box(f32, f32, f32),
    /// Upright cylinder of radius and full height (a prism of
    /// [`crate::geometry::RING_SEGMENTS`] sides, in physics and picture alike).
    Cylinder(f32, f32),
    /// Closed surface of revolution (bottles, vases, tea pots, plates): rings
    /// `(radius, height)` from the bottom up; the physics and the picture use its convex hull.
    Revolved(&'static [(f32, f32)]),
    /// Open-topped surface of revolution (mugs, bowls, cups, glasses): `rings` as for
    /// [`Shape::Revolved`] give the outside, walls and floor are `wall` thick, and with
    /// `handle` a mug handle stands out on +x. Physics and picture use the same convex pieces
    /// (a floor, one per two sides of the wall, three for the handle), so it holds what falls in.
    Vessel {
        /// Outside rings `(radius, height)` from the bottom up.
        rings: &'static [(f32, f32)],
        /// Wall and floor thickness.
        wall: f32,
        /// Whether a handle stands out on +x.
        handle: bool,
    },
}

/// The largest radius of rings `(radius, height)`.
pub fn widest(rings: &[(f32, f32)]) -> f32 {
    rings.iter().map(|r| r.0).fold(0.0, f32::max)
}

/// How far a mug's handle stands out beyond the wall.
pub const HANDLE_REACH: f32 = 0.028;

impl Shape {
    /// Full height.
    pub fn height(&self) -> f32 {
        match *self {
            Shape::Box(_, h, _) => h,
            Shape::Cylinder(_, h) => h,
            Shape::Revolved(rings) | Shape::Vessel { rings, .. } => {
                rings.iter().map(|r| r.1).fold(0.0, f32::max)
            }
        }
    }

    /// Radius of the footprint's bounding circle about the local origin.
    pub fn radius(&self) -> f32 {
        match *self {
            Shape::Box(x, _, z) => 0.5 * (x * x + z * z).sqrt(),
            Shape::Cylinder(r, _) => r,
            Shape::Revolved(rings) => widest(rings),
            Shape::Vessel { rings, handle, .. } => {
                widest(rings) + if handle { HANDLE_REACH } else { 0.0 }
            }
        }
    }

    /// Radius of the bounding sphere about the local origin.
    pub fn bounding_radius(&self) -> f32 {
        let r = self.radius();
        let h = self.height() / 2.0;
        (r * r + h * h).sqrt()
    }

    /// Footprint extents `(x, z)`.
    pub fn footprint(&self) -> (f32, f32) {
        match *self {
            Shape::Box(x, _, z) => (x, z),
            _ => (2.0 * self.radius(), 2.0 * self.radius()),
        }
    }
}

/// How a surface reflects light (and how a structured-light sensor sees it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Material {
    /// Paper, cardboard, wood: diffuse.
    Matte,
    /// Fabric: diffuse, dull.
    Fabric,
    /// Glazed ceramic, lacquer, plastic: diffuse with a highlight.
    Glossy,
    /// Aluminium, steel: a tinted mirror highlight; the depth sensor loses saturated
    /// highlights.
    Metal,
    /// Glass and PET: transparent, tinted; the depth sensor mostly returns holes or the
    /// depth behind it.
    Glass,
}

impl Material {
    /// Friction coefficient range.
    pub fn friction(self) -> (f32, f32) {
        match self {
            Self::Matte => (0.5, 0.8),
            Self::Fabric => (0.7, 1.0),
            Self::Glossy => (0.35, 0.6),
            Self::Metal => (0.3, 0.5),
            Self::Glass => (0.35, 0.55),
        }
    }

    /// Restitution range.
    pub fn restitution(self) -> (f32, f32) {
        match self {
            Self::Matte | Self::Fabric => (0.0, 0.1),
            Self::Glossy => (0.1, 0.3),
            Self::Metal => (0.1, 0.25),
            Self::Glass => (0.15, 0.35),
        }
    }
}

/// The texture families a kind may carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Look {
    /// Plain, or a band label, or dots (bottles, cans, jars, mugs).
    Labelled,
    /// A printed cover: blocks and bars in two colours (boxes, books, magazines).
    Printed,
    /// Wood grain.
    Wooden,
    /// One colour.
    Plain,
}

/// An object kind: obstacle or target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectKind {
    /// Name.
    pub name: &'static str,
    /// Shape and size.
    pub shape: Shape,
    /// Mass range, kg.
    pub mass: (f32, f32),
    /// Surface material (sets friction and restitution ranges, and how it renders).
    pub material: Material,
    /// Texture family.
    pub look: Look,
}

const fn obj(
    name: &'static str,
    shape: Shape,
    mass: (f32, f32),
    material: Material,
    look: Look,
) -> ObjectKind {
    ObjectKind {
        name,
        shape,
        mass,
        material,
        look,
    }
}

use Look::{Labelled, Plain, Printed, Wooden};
use Material::{Fabric, Glass, Glossy, Matte, Metal};
use Shape::{Box as B, Cylinder as C, Revolved as R};

/// An open vessel of `rings` with walls `wall` thick.
const fn open(rings: &'static [(f32, f32)], wall: f32) -> Shape {
    Shape::Vessel {
        rings,
        wall,
        handle: false,
    }
}

/// A mug: a straight vessel with a handle.
const MUG_SHAPE: Shape = Shape::Vessel {
    rings: MUG,
    wall: 0.006,
    handle: true,
};

const PET_BOTTLE: &[(f32, f32)] = &[
    (0.032, 0.0),
    (0.035, 0.01),
    (0.035, 0.15),
    (0.015, 0.20),
    (0.013, 0.22),
];
const WINE_BOTTLE: &[(f32, f32)] = &[(0.037, 0.0), (0.038, 0.19), (0.016, 0.25), (0.014, 0.30)];
const PAPER_CUP: &[(f32, f32)] = &[(0.028, 0.0), (0.04, 0.09)];
const MUG: &[(f32, f32)] = &[(0.045, 0.0), (0.045, 0.10)];
const TUMBLER: &[(f32, f32)] = &[(0.029, 0.0), (0.036, 0.12)];
const WINE_GLASS: &[(f32, f32)] = &[
    (0.035, 0.0),
    (0.035, 0.008),
    (0.03, 0.11),
    (0.042, 0.15),
    (0.038, 0.19),
];
const TEA_POT: &[(f32, f32)] = &[(0.05, 0.0), (0.075, 0.05), (0.068, 0.11), (0.03, 0.15)];
const VASE: &[(f32, f32)] = &[(0.04, 0.0), (0.06, 0.08), (0.045, 0.2), (0.035, 0.25)];
const BOWL: &[(f32, f32)] = &[(0.04, 0.0), (0.075, 0.045), (0.08, 0.065)];
const PLATE: &[(f32, f32)] = &[(0.07, 0.0), (0.11, 0.018), (0.115, 0.022)];
const KETCHUP: &[(f32, f32)] = &[(0.028, 0.0), (0.032, 0.04), (0.03, 0.15), (0.012, 0.19)];
const APPLE: &[(f32, f32)] = &[
    (0.02, 0.0),
    (0.038, 0.015),
    (0.042, 0.04),
    (0.034, 0.065),
    (0.012, 0.075),
];
const CLOCK: &[(f32, f32)] = &[(0.05, 0.0), (0.06, 0.02), (0.06, 0.06), (0.045, 0.085)];

/// The 28 obstacle kinds.
pub const OBSTACLES: [ObjectKind; 28] = [
    obj(
        "plastic bottle",
        R(PET_BOTTLE),
        (0.25, 0.55),
        Glass,
        Labelled,
    ),
    obj("wine bottle", R(WINE_BOTTLE), (0.9, 1.4), Glass, Labelled),
    obj("soda can", C(0.033, 0.12), (0.3, 0.38), Metal, Labelled),
    obj("food tin", C(0.04, 0.11), (0.35, 0.5), Metal, Labelled),
    obj(
        "paper cup",
        open(PAPER_CUP, 0.006),
        (0.01, 0.2),
        Matte,
        Labelled,
    ),
    obj("mug", MUG_SHAPE, (0.3, 0.45), Glossy, Labelled),
    obj("glass", open(TUMBLER, 0.004), (0.15, 0.3), Glass, Plain),
    obj("wine glass", R(WINE_GLASS), (0.12, 0.2), Glass, Plain),
    obj("tea pot", R(TEA_POT), (0.6, 1.1), Glossy, Plain),
    obj("vase", R(VASE), (0.5, 1.0), Glossy, Labelled),
    obj("candle", C(0.03, 0.15), (0.1, 0.2), Matte, Plain),
    obj("spray can", C(0.03, 0.20), (0.25, 0.45), Metal, Labelled),
    obj("jar", C(0.045, 0.14), (0.3, 0.6), Glass, Labelled),
    obj(
        "cereal box",
        B(0.19, 0.28, 0.07),
        (0.3, 0.6),
        Matte,
        Printed,
    ),
    obj(
        "tissue box",
        B(0.24, 0.09, 0.12),
        (0.1, 0.2),
        Matte,
        Printed,
    ),
    obj("book", B(0.16, 0.03, 0.23), (0.3, 0.7), Matte, Printed),
    obj(
        "thick book",
        B(0.17, 0.05, 0.24),
        (0.6, 1.0),
        Matte,
        Printed,
    ),
    obj(
        "magazine",
        B(0.21, 0.006, 0.28),
        (0.15, 0.3),
        Glossy,
        Printed,
    ),
    obj("plate", R(PLATE), (0.3, 0.5), Glossy, Plain),
    obj("bowl", open(BOWL, 0.006), (0.2, 0.4), Glossy, Labelled),
    obj(
        "remote control",
        B(0.05, 0.02, 0.18),
        (0.1, 0.18),
        Glossy,
        Printed,
    ),
    obj(
        "smartphone",
        B(0.07, 0.008, 0.15),
        (0.14, 0.2),
        Glossy,
        Printed,
    ),
    obj(
        "milk carton",
        B(0.07, 0.2, 0.07),
        (0.4, 1.0),
        Matte,
        Printed,
    ),
    obj("toy block", B(0.05, 0.05, 0.05), (0.03, 0.08), Matte, Plain),
    obj(
        "snack bag",
        B(0.18, 0.05, 0.25),
        (0.05, 0.15),
        Fabric,
        Printed,
    ),
    obj("photo frame", B(0.15, 0.2, 0.02), (0.2, 0.4), Matte, Wooden),
    obj("ketchup bottle", R(KETCHUP), (0.3, 0.5), Glossy, Labelled),
    obj("alarm clock", R(CLOCK), (0.2, 0.4), Glossy, Printed),
];

/// The 15 targets the robot places (held upright from the side).
pub const TARGETS: [ObjectKind; 15] = [
    obj("cup", R(PAPER_CUP), (0.1, 0.25), Matte, Labelled),
    obj("can", C(0.033, 0.12), (0.3, 0.38), Metal, Labelled),
    obj("bottle", R(PET_BOTTLE), (0.3, 0.55), Glass, Labelled),
    obj("mug", MUG_SHAPE, (0.3, 0.45), Glossy, Labelled),
    obj("snack box", B(0.10, 0.14, 0.04), (0.1, 0.2), Matte, Printed),
    obj("tea box", B(0.12, 0.07, 0.07), (0.1, 0.2), Matte, Printed),
    obj(
        "toothpaste",
        B(0.04, 0.04, 0.18),
        (0.1, 0.17),
        Glossy,
        Printed,
    ),
    obj("soap", B(0.09, 0.035, 0.06), (0.08, 0.15), Matte, Plain),
    obj("apple", R(APPLE), (0.15, 0.25), Glossy, Plain),
    obj("ketchup", R(KETCHUP), (0.3, 0.5), Glossy, Labelled),
    obj("glue stick", C(0.015, 0.10), (0.03, 0.06), Glossy, Labelled),
    obj("tape roll", C(0.05, 0.05), (0.1, 0.2), Matte, Plain),
    obj("sponge", B(0.10, 0.03, 0.07), (0.01, 0.04), Fabric, Plain),
    obj("bowl", open(BOWL, 0.006), (0.2, 0.4), Glossy, Plain),
    obj("yogurt", R(PAPER_CUP), (0.1, 0.18), Matte, Labelled),
];

/// The furniture the target is placed on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DestinationKind {
    /// Name.
    pub name: &'static str,
    /// Height of the top surface, m.
    pub height: f32,
    /// Top extents `(x, z)`, m.
    pub size: (f32, f32),
    /// Surface colour.
    pub color: [f32; 3],
    /// Diffuse reflectance factor (fabric is dull, lacquer bright).
    pub reflectance: f32,
    /// Height of a board above the surface (shelf level) or of a backrest (sofa), if any.
    pub upper: Option<f32>,
    /// Wood-grain stripes on the top.
    pub grain: bool,
}

const fn dest(
    name: &'static str,
    height: f32,
    size: (f32, f32),
    color: [f32; 3],
    reflectance: f32,
    upper: Option<f32>,
    grain: bool,
) -> DestinationKind {
    DestinationKind {
        name,
        height,
        size,
        color,
        reflectance,
        upper,
        grain,
    }
}

/// The 6 destination kinds.
pub const DESTINATIONS: [DestinationKind; 6] = [
    dest(
        "table",
        0.72,
        (1.2, 0.8),
        [0.55, 0.36, 0.2],
        0.9,
        None,
        true,
    ),
    dest(
        "low table",
        0.40,
        (1.0, 0.6),
        [0.3, 0.2, 0.12],
        0.85,
        None,
        true,
    ),
    dest(
        "desk",
        0.75,
        (1.4, 0.7),
        [0.85, 0.85, 0.82],
        1.0,
        None,
        false,
    ),
    dest(
        "counter",
        0.90,
        (1.8, 0.6),
        [0.4, 0.42, 0.45],
        0.95,
        None,
        false,
    ),
    dest(
        "shelf",
        0.80,
        (1.0, 0.4),
        [0.7, 0.55, 0.35],
        0.9,
        Some(0.38),
        true,
    ),
    dest(
        "sofa",
        0.45,
        (1.6, 0.6),
        [0.35, 0.4, 0.6],
        0.6,
        Some(0.40),
        false,
    ),
];

/// A room: floor, walls and the usual light (each scene jitters the light).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Location {
    /// Name.
    pub name: &'static str,
    /// Floor colour.
    pub floor: [f32; 3],
    /// Wall colour.
    pub wall: [f32; 3],
    /// Light position relative to the destination centre, m.
    pub light: [f32; 3],
    /// Light intensity.
    pub intensity: f32,
    /// Ambient light.
    pub ambient: f32,
    /// Checker tiles on the floor.
    pub tiles: bool,
}

const fn loc(
    name: &'static str,
    floor: [f32; 3],
    wall: [f32; 3],
    light: [f32; 3],
    intensity: f32,
    ambient: f32,
    tiles: bool,
) -> Location {
    Location {
        name,
        floor,
        wall,
        light,
        intensity,
        ambient,
        tiles,
    }
}

/// The 12 locations.
pub const LOCATIONS: [Location; 12] = [
    loc(
        "living room",
        [0.5, 0.35, 0.22],
        [0.9, 0.88, 0.8],
        [0.5, 2.2, -0.5],
        0.85,
        0.25,
        false,
    ),
    loc(
        "kitchen",
        [0.8, 0.8, 0.78],
        [0.95, 0.95, 0.92],
        [0.0, 2.3, 0.0],
        0.9,
        0.3,
        true,
    ),
    loc(
        "dining room",
        [0.45, 0.3, 0.2],
        [0.85, 0.75, 0.6],
        [-0.6, 2.0, 0.2],
        0.8,
        0.2,
        false,
    ),
    loc(
        "bedroom",
        [0.6, 0.5, 0.45],
        [0.75, 0.8, 0.9],
        [1.0, 2.0, -1.0],
        0.7,
        0.2,
        false,
    ),
    loc(
        "study",
        [0.35, 0.25, 0.18],
        [0.7, 0.75, 0.7],
        [-1.0, 2.2, -0.5],
        0.75,
        0.25,
        false,
    ),
    loc(
        "kids room",
        [0.7, 0.6, 0.4],
        [0.95, 0.85, 0.5],
        [0.3, 2.1, 0.8],
        0.9,
        0.3,
        true,
    ),
    loc(
        "hallway",
        [0.3, 0.3, 0.32],
        [0.8, 0.8, 0.8],
        [0.0, 2.4, 1.0],
        0.6,
        0.2,
        true,
    ),
    loc(
        "bathroom",
        [0.9, 0.9, 0.95],
        [0.7, 0.85, 0.9],
        [0.2, 2.2, 0.0],
        1.0,
        0.35,
        true,
    ),
    loc(
        "office",
        [0.4, 0.42, 0.5],
        [0.9, 0.9, 0.9],
        [-0.4, 2.6, -0.8],
        0.95,
        0.3,
        true,
    ),
    loc(
        "attic",
        [0.55, 0.45, 0.3],
        [0.6, 0.5, 0.4],
        [1.2, 1.8, 0.5],
        0.55,
        0.15,
        false,
    ),
    loc(
        "sunroom",
        [0.75, 0.7, 0.6],
        [0.98, 0.97, 0.9],
        [-1.5, 2.5, -1.5],
        1.1,
        0.4,
        false,
    ),
    loc(
        "garage",
        [0.5, 0.5, 0.5],
        [0.55, 0.55, 0.58],
        [0.0, 2.0, -1.2],
        0.65,
        0.2,
        true,
    ),
];
