//! PonNet's data path: from files (or a live robot frame) to batches of model input.
//!
//! - [`format`](mod@format), [`decode`], the split: the Burn-free dataset domain of `ponnet-domain`,
//!   re-exported (records, labels, RGB-D decoding, [`Splits`]).
//! - [`normals`]: depth → surface-normal colour image (docs/model.md "Depth as surface normals").
//! - [`preprocess`]: ROI crop, resize, ImageNet normalisation, `x_h`; [`live_input`] for
//!   robot code.
//! - [`heatmap`]: the attention colour map and overlay blend.
//! - [`rank`]: candidate placing areas of one frame ranked by p(DC) in one forward.
//! - [`pointing`]: attention maps scored against the bodies of the damaging contacts
//!   (pointing game, mass share, centre and uniform priors).
//! - [`dataset`]: Burn `Dataset` / `Batcher` over a split.
//! - [`loader`]: the one parallel, prefetching loader (training, evaluation, caching).
//! - [`cache`]: a memory-mapped preprocessed cache, keyed on [`fingerprint`] of the dataset.
//! - [`lab`]: the authors' lab release layout.
//! - [`validate()`]: the validation pass behind `ponnet validate`.
//!
//! Every failure is a [`DataError`] naming the file (and manifest line) and the problem.

#![warn(missing_docs)]

pub mod cache;
pub mod dataset;
pub mod fingerprint;
pub mod heatmap;
pub mod lab;
pub mod loader;
pub mod normals;
pub mod pointing;
pub mod preprocess;
pub mod rank;
mod validate;

// The Burn-free domain this crate builds on, under the paths the data path has always had.
pub use ponnet_domain::{closed_names, decode, format};

pub use cache::{CachedDataset, build_cache};
pub use dataset::{
    PonNetBatch, PonNetBatcher, PonNetDataset, PonNetSample, RecordImages, load_record,
    load_record_sizes,
};
pub use fingerprint::{dataset_content_fingerprint, dataset_files, dataset_fingerprint};
pub use heatmap::{blend_heat, heat, map_values, unit_byte};
pub use lab::{LabDataset, LabRecord};
pub use loader::{load_samples, prefetch};
pub use normals::surface_normals;
pub use pointing::{InvolvedCells, has_mask};
pub use ponnet_domain::{
    CollisionType, Confusion, DEFAULT_SPLIT_SEED, DataError, DatasetInfo, DatasetWriter,
    DepthEncoding, DepthFrame, FolderLock, InstanceMask, Intrinsics, InvalidReason, Labels,
    Manifest, ParseError, RgbFrame, Roi, SampleRecord, Split, SplitCounts, SplitMix64, Splits,
    TargetSize, WriteMode, image_size, load_depth, load_mask, load_record_depth,
    load_record_images, load_rgb, parse_camera_height, shuffle, split_records,
};
pub use preprocess::{
    Frame, PreparedFrame, frames_to_input, live_input, prepare_frame, prepare_rois,
};
pub use rank::{RankError, RankedRoi, grid_rois, rank_rois};
pub use validate::{InvalidSample, ValidationReport, validate};
