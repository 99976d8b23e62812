//! PonNet's data path: from files (or a live robot frame) to batches of model input.
//!
//! - [`format`]: the native dataset format (`dataset.json` + `manifest.jsonl`), its reader
//!   and writer; documented in `docs/dataset-format.md`.
//! - [`decode`]: RGB (PNG/JPEG) and depth (16-bit PNG or raw f32) decoding.
//! - [`normals`]: depth → surface-normal colour image (docs/model.md "Depth as surface normals").
//! - [`preprocess`]: ROI crop, resize, ImageNet normalisation, `x_h`; [`live_input`] for
//!   robot code.
//! - [`dataset`]: Burn `Dataset` / `Batcher`, the seeded 10:1:1 split, augmentation.
//! - [`cache`]: a memory-mapped preprocessed cache, keyed on [`fingerprint`] of the dataset.
//! - [`lab`]: the authors' lab release layout.
//! - [`validate()`]: the validation pass behind `ponnet validate`.
//!
//! Every failure is a [`DataError`] naming the file (and manifest line) and the problem.

pub mod cache;
pub mod dataset;
pub mod decode;
mod error;
pub mod fingerprint;
pub mod format;
pub mod lab;
pub mod normals;
pub mod preprocess;
mod validate;

pub use cache::{CachedDataset, build_cache};
pub use dataset::{
    DEFAULT_SPLIT_SEED, PonNetBatch, PonNetBatcher, PonNetDataset, PonNetSample, SplitMix64,
    load_record, shuffle, split_records,
};
pub use decode::{DepthFrame, RgbFrame, load_depth, load_rgb};
pub use error::{DataError, InvalidReason};
pub use fingerprint::{dataset_files, dataset_fingerprint};
pub use format::{
    DatasetInfo, DatasetWriter, DepthEncoding, FolderLock, Intrinsics, Labels, Manifest, Roi,
    SampleRecord, Split, TargetSize, WriteMode,
};
pub use lab::{LabDataset, LabRecord};
pub use normals::surface_normals;
pub use preprocess::{Frame, PreparedFrame, frames_to_input, live_input, prepare_frame};
pub use validate::{InvalidSample, ValidationReport, validate};
