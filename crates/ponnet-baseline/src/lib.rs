//! The paper's baseline: RGB-D plane detection for free-area placing (Wang & Guo 2018's
//! tool, running PEAC). Planes are extracted from the organized point cloud ([`planes`]),
//! the supporting plane under the placing point is found and the target's footprint laid on
//! it ([`free_area`]); the threshold and margin are tuned on the validation split and frozen
//! for the test split ([`run`]). [`rules`] and [`difficulty`](mod@difficulty) are the reference rules and
//! the difficulty report of a benchmark.

#![warn(missing_docs)]

pub mod depth_stats;
pub mod difficulty;
pub mod free_area;
pub mod planes;
pub mod rules;
pub mod run;

pub use depth_stats::DepthStats;
pub use difficulty::{DifficultyReport, RuleResult, difficulty, frames_read};
pub use free_area::{
    FootprintFrame, FootprintScore, FreeAreaRule, MARGINS, Placement, footprint_frame,
    score_footprint, support_plane,
};
pub use planes::{Plane, PlaneParams, Segmentation, extract_planes, organized_cloud};
pub use rules::{Logistic, Threshold, free_distance};
pub use run::{BaselineReport, debug_image, frame_scores, run_baseline};
