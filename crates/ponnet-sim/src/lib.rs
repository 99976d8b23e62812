//! A procedural physics simulator (rapier3d) for BILA-12K-like placing datasets.
//!
//! - [`catalog`]: 12 locations, 6 destination kinds, 28 obstacles, 15 targets.
//! - [`scene`]: random scenes (obstacles dropped on the furniture, a placing point, an
//!   HSR-like head camera that sees the whole placing area).
//! - [`physics`]: settling, the placing motion (stop-on-contact arm) and the collision
//!   labels from contact approach speeds (DC above `v_dc` = 0.1 m/s; AO, TO, OO, OD).
//! - [`render`]: exact ray casting to RGB and z-depth.
//! - [`generate`]: deterministic, parallel, sharded dataset writing in the native format.

pub mod catalog;
pub mod generate;
pub mod physics;
pub mod render;
pub mod scene;

pub use generate::{
    MAX_SAMPLES, SimConfig, SimError, SimSample, Summary, generate, make_sample, parse_shard,
    sample_id, shard_range,
};
pub use physics::{CollisionType, Outcome, PhysicsConfig, simulate};
pub use ponnet_data::WriteMode;
pub use scene::{PlacingMode, Scene};
