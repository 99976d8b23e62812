//! A procedural physics simulator (rapier3d) for BILA-12K-like placing datasets.
//!
//! - [`bodies`]: which body is which: the instance mask's codes, the damaging contacts.
//! - [`catalog`]: 12 locations, 6 destination kinds, 28 obstacles, 15 targets, materials.
//! - [`geometry`]: the one shape of each object, for physics and picture alike.
//! - [`scene`]: random scenes (obstacles dropped in random orientations, the robot in
//!   front of the destination, the placing point and head camera fixed relative to it,
//!   per-instance looks and lighting).
//! - [`motion`]: the placing motion's phases and how it ended (placed or stalled).
//! - [`physics`]: settling and validity, the force-limited follow-through placing motion,
//!   and the labels from relative contact speeds (DC above `v_dc` = 0.1 m/s; AO, TO, OO, OD).
//! - [`render`]: ray casting to RGB (glass, highlights, supersampled edges) and the depth of
//!   a structured-light sensor.
//! - [`generate`](mod@generate): deterministic, parallel, sharded dataset writing in the native format.
//! - [`grow`](mod@grow): a finished dataset grown in place by training samples after its
//!   test block (its valid and test samples stay where they are).
//! - [`relabel`](mod@relabel): a recorded sample placed again at a grid of hand speeds (which
//!   no pixel shows).
//! - [`ceiling`]: from those, how often the label is fixed by the scene, and the accuracy no
//!   predictor of the picture can beat.

#![warn(missing_docs)]

pub mod bodies;
pub mod catalog;
pub mod ceiling;
pub mod generate;
pub mod geometry;
pub mod grow;
pub mod motion;
pub mod physics;
pub mod relabel;
pub mod render;
pub mod scene;

pub use bodies::{Body, DamagingContact};
pub use ceiling::{AgainstCeiling, LabelCeiling, Share};
pub use generate::{
    MAX_ATTEMPTS, MAX_SAMPLES, SimConfig, SimError, SimProgress, SimSample, Summary, dataset_info,
    generate, make_sample, parse_shard, sample_id, shard_range,
};
pub use grow::grow;
pub use motion::{ArmResult, Phase};
pub use physics::{Invalid, Outcome, PhysicsConfig, simulate};
pub use ponnet_domain::CollisionType;
pub use ponnet_domain::WriteMode;
pub use relabel::{Relabelled, relabel, relabel_into, speed_grid};
pub use render::SensorModel;
pub use scene::Scene;
