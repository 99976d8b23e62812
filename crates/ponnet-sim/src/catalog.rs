//! What scenes are made of: 12 locations, 6 destination kinds, 28 obstacle kinds and 15
//! graspable targets (everyday-object proxies with plausible sizes, masses and colours).

/// Shape of an object, with its size in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Box of full extents `(x, y, z)`; y is up.
    Box(f32, f32, f32),
    /// Upright cylinder of radius and full height (a 16-sided prism in the physics).
    Cylinder(f32, f32),
}

impl Shape {
    /// Full height.
    pub fn height(&self) -> f32 {
        match *self {
            Shape::Box(_, h, _) => h,
            Shape::Cylinder(_, h) => h,
        }
    }

    /// Radius of the footprint's bounding circle.
    pub fn radius(&self) -> f32 {
        match *self {
            Shape::Box(x, _, z) => 0.5 * (x * x + z * z).sqrt(),
            Shape::Cylinder(r, _) => r,
        }
    }

    /// Footprint extents `(x, z)`.
    pub fn footprint(&self) -> (f32, f32) {
        match *self {
            Shape::Box(x, _, z) => (x, z),
            Shape::Cylinder(r, _) => (2.0 * r, 2.0 * r),
        }
    }
}

/// An object kind: obstacle or target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectKind {
    /// Name.
    pub name: &'static str,
    /// Shape and size.
    pub shape: Shape,
    /// Mass, kg.
    pub mass: f32,
    /// Base colour, linear RGB in [0, 1].
    pub color: [f32; 3],
    /// A stripe texture (labels on bottles and cans).
    pub striped: bool,
}

const fn obj(
    name: &'static str,
    shape: Shape,
    mass: f32,
    color: [f32; 3],
    striped: bool,
) -> ObjectKind {
    ObjectKind {
        name,
        shape,
        mass,
        color,
        striped,
    }
}

use Shape::{Box as B, Cylinder as C};

/// The 28 obstacle kinds.
pub const OBSTACLES: [ObjectKind; 28] = [
    obj(
        "plastic bottle",
        C(0.035, 0.22),
        0.35,
        [0.55, 0.75, 0.9],
        true,
    ),
    obj("wine bottle", C(0.038, 0.30), 1.2, [0.1, 0.3, 0.12], true),
    obj("soda can", C(0.033, 0.12), 0.35, [0.85, 0.1, 0.1], true),
    obj("green can", C(0.033, 0.12), 0.35, [0.2, 0.65, 0.25], true),
    obj("white cup", C(0.04, 0.09), 0.25, [0.92, 0.92, 0.9], false),
    obj("mug", C(0.045, 0.10), 0.35, [0.25, 0.35, 0.7], false),
    obj("glass", C(0.035, 0.13), 0.2, [0.75, 0.8, 0.85], false),
    obj(
        "black tea pot",
        C(0.075, 0.15),
        0.9,
        [0.08, 0.08, 0.08],
        false,
    ),
    obj("vase", C(0.05, 0.25), 0.8, [0.7, 0.45, 0.3], true),
    obj("candle", C(0.03, 0.15), 0.15, [0.95, 0.9, 0.75], false),
    obj("spray can", C(0.03, 0.20), 0.4, [0.9, 0.8, 0.1], true),
    obj("jar", C(0.045, 0.14), 0.5, [0.8, 0.6, 0.2], true),
    obj(
        "cereal box",
        B(0.19, 0.28, 0.07),
        0.45,
        [0.95, 0.7, 0.1],
        true,
    ),
    obj(
        "tissue box",
        B(0.24, 0.09, 0.12),
        0.15,
        [0.9, 0.95, 0.98],
        false,
    ),
    obj("book", B(0.16, 0.03, 0.23), 0.5, [0.6, 0.15, 0.2], false),
    obj(
        "standing book",
        B(0.04, 0.24, 0.17),
        0.5,
        [0.2, 0.3, 0.55],
        false,
    ),
    obj(
        "shoe box",
        B(0.30, 0.11, 0.18),
        0.6,
        [0.45, 0.3, 0.2],
        false,
    ),
    obj(
        "remote control",
        B(0.05, 0.025, 0.18),
        0.15,
        [0.15, 0.15, 0.17],
        false,
    ),
    obj(
        "smartphone",
        B(0.075, 0.01, 0.15),
        0.18,
        [0.05, 0.05, 0.06],
        false,
    ),
    obj(
        "milk carton",
        B(0.07, 0.20, 0.07),
        1.0,
        [0.95, 0.95, 0.95],
        true,
    ),
    obj(
        "juice carton",
        B(0.06, 0.16, 0.04),
        0.5,
        [0.95, 0.5, 0.1],
        true,
    ),
    obj(
        "toy block",
        B(0.06, 0.06, 0.06),
        0.1,
        [0.2, 0.7, 0.9],
        false,
    ),
    obj("snack bag", B(0.18, 0.05, 0.25), 0.1, [0.9, 0.3, 0.6], true),
    obj(
        "photo frame",
        B(0.15, 0.20, 0.03),
        0.4,
        [0.55, 0.4, 0.25],
        false,
    ),
    obj("pen stand", C(0.04, 0.11), 0.2, [0.3, 0.3, 0.32], false),
    obj(
        "ketchup bottle",
        C(0.03, 0.19),
        0.45,
        [0.75, 0.05, 0.05],
        true,
    ),
    obj(
        "shampoo bottle",
        B(0.07, 0.21, 0.04),
        0.45,
        [0.4, 0.2, 0.6],
        true,
    ),
    obj(
        "alarm clock",
        B(0.11, 0.12, 0.06),
        0.3,
        [0.85, 0.85, 0.2],
        false,
    ),
];

/// The 15 graspable targets.
pub const TARGETS: [ObjectKind; 15] = [
    obj("cup", C(0.04, 0.09), 0.2, [0.9, 0.9, 0.88], false),
    obj("can", C(0.033, 0.12), 0.35, [0.1, 0.4, 0.8], true),
    obj("bottle", C(0.035, 0.22), 0.5, [0.6, 0.8, 0.95], true),
    obj("mug", C(0.045, 0.10), 0.35, [0.8, 0.3, 0.2], false),
    obj(
        "small box",
        B(0.08, 0.08, 0.08),
        0.2,
        [0.6, 0.5, 0.3],
        false,
    ),
    obj("tea box", B(0.12, 0.07, 0.07), 0.15, [0.2, 0.5, 0.3], true),
    obj(
        "cracker box",
        B(0.16, 0.21, 0.06),
        0.4,
        [0.9, 0.2, 0.15],
        true,
    ),
    obj("soap", B(0.09, 0.035, 0.06), 0.12, [0.9, 0.85, 0.95], false),
    obj("apple", C(0.04, 0.075), 0.2, [0.8, 0.1, 0.1], false),
    obj(
        "banana box",
        B(0.18, 0.04, 0.05),
        0.15,
        [0.95, 0.85, 0.2],
        false,
    ),
    obj("glue stick", C(0.015, 0.10), 0.05, [0.9, 0.9, 0.3], true),
    obj("tape roll", C(0.05, 0.05), 0.15, [0.8, 0.8, 0.75], false),
    obj("sponge", B(0.10, 0.03, 0.07), 0.03, [0.95, 0.8, 0.2], false),
    obj("bowl", C(0.07, 0.06), 0.3, [0.95, 0.95, 0.95], false),
    obj("yogurt", C(0.035, 0.08), 0.15, [0.95, 0.95, 0.85], true),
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

/// The 6 destination kinds.
pub const DESTINATIONS: [DestinationKind; 6] = [
    DestinationKind {
        name: "table",
        height: 0.72,
        size: (1.2, 0.8),
        color: [0.55, 0.36, 0.2],
        reflectance: 0.9,
        upper: None,
        grain: true,
    },
    DestinationKind {
        name: "low table",
        height: 0.40,
        size: (1.0, 0.6),
        color: [0.3, 0.2, 0.12],
        reflectance: 0.85,
        upper: None,
        grain: true,
    },
    DestinationKind {
        name: "desk",
        height: 0.75,
        size: (1.4, 0.7),
        color: [0.85, 0.85, 0.82],
        reflectance: 1.0,
        upper: None,
        grain: false,
    },
    DestinationKind {
        name: "counter",
        height: 0.90,
        size: (1.8, 0.6),
        color: [0.4, 0.42, 0.45],
        reflectance: 0.95,
        upper: None,
        grain: false,
    },
    DestinationKind {
        name: "shelf",
        height: 0.80,
        size: (1.0, 0.4),
        color: [0.7, 0.55, 0.35],
        reflectance: 0.9,
        upper: Some(0.38),
        grain: true,
    },
    DestinationKind {
        name: "sofa",
        height: 0.45,
        size: (1.6, 0.6),
        color: [0.35, 0.4, 0.6],
        reflectance: 0.6,
        upper: Some(0.40),
        grain: false,
    },
];

/// A room: floor, walls and lighting.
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
