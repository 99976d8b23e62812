//! Burn `Dataset` and `Batcher` over a native dataset folder, and the seeded split.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataset::Dataset;
use burn::tensor::{Device, Int, Tensor, TensorData};
use ponnet_model::{PonNetInput, PonNetTargets};
use rayon::prelude::*;

use crate::decode::{load_depth, load_rgb};
use crate::error::{DataError, InvalidReason};
use crate::format::{Labels, Manifest, SampleRecord, Split};
use crate::preprocess::{Frame, PreparedFrame, frames_to_input, prepare_frame};

/// One preprocessed sample with its labels.
#[derive(Debug, Clone, PartialEq)]
pub struct PonNetSample {
    /// The sample's id.
    pub id: String,
    /// Images and `x_h` before normalisation.
    pub frame: PreparedFrame,
    /// Its labels.
    pub labels: Labels,
}

/// Decodes and preprocesses one manifest record of the dataset at `root`.
pub fn load_record(
    root: &Path,
    record: &SampleRecord,
    size: usize,
) -> Result<PonNetSample, DataError> {
    let rgb_path = root.join(&record.rgb);
    let depth_path = root.join(&record.depth);
    let rgb = load_rgb(&rgb_path)?;
    let depth = load_depth(
        &depth_path,
        record.depth_encoding,
        record.depth_scale,
        (rgb.width, rgb.height),
    )?;
    let frame = Frame {
        rgb: &rgb,
        depth: &depth,
        intrinsics: record.intrinsics,
        roi: record.roi,
        target: record.target,
        camera_height: record.camera_height,
    };
    let prepared = prepare_frame(&frame, size).map_err(|reason| {
        let path = match reason {
            crate::error::InvalidReason::EmptyDepth => depth_path.clone(),
            _ => rgb_path.clone(),
        };
        DataError::Invalid { path, reason }
    })?;
    Ok(PonNetSample {
        id: record.id.clone(),
        frame: prepared,
        labels: record.labels,
    })
}

/// Seed of the split of a manifest without one, used by training, evaluation and the
/// baseline alike (fixed, so trials with different training seeds share one test set).
pub const DEFAULT_SPLIT_SEED: u64 = 0;

/// Splits records: by their `split` field when every record has one, else a seeded shuffle
/// into train / valid / test in the paper's 10,000 : 1,000 : 1,000 proportions. Some
/// records with a `split` and some without is an error naming the first odd one out (it
/// would silently re-split the whole dataset); `manifest` is the file named in it.
pub fn split_records(
    records: &[(usize, SampleRecord)],
    seed: u64,
    manifest: &Path,
) -> Result<BTreeMap<Split, Vec<(usize, SampleRecord)>>, DataError> {
    let mut out: BTreeMap<Split, Vec<(usize, SampleRecord)>> = BTreeMap::new();
    let with_split = records.iter().filter(|(_, r)| r.split.is_some()).count();
    let first_without = records.iter().find(|(_, r)| r.split.is_none());
    if let Some((line, r)) = first_without.filter(|_| with_split > 0) {
        return Err(DataError::Malformed {
            path: manifest.to_path_buf(),
            line: *line,
            message: format!(
                "record '{}' has no split field while {with_split} of {} records have one: give every record a split, or none",
                r.id,
                records.len()
            ),
        });
    }
    if with_split > 0 {
        for rec in records {
            if let Some(split) = rec.1.split {
                out.entry(split).or_default().push(rec.clone());
            }
        }
        return Ok(out);
    }
    let mut order: Vec<usize> = (0..records.len()).collect();
    shuffle(&mut order, seed);
    let n = records.len();
    let n_valid = n / 12;
    let n_test = n / 12;
    let n_train = n - n_valid - n_test;
    for (rank, &i) in order.iter().enumerate() {
        let split = if rank < n_train {
            Split::Train
        } else if rank < n_train + n_valid {
            Split::Valid
        } else {
            Split::Test
        };
        out.entry(split).or_default().push(records[i].clone());
    }
    for v in out.values_mut() {
        v.sort_by_key(|(line, _)| *line);
    }
    Ok(out)
}

/// SplitMix64: a small, portable, seeded generator, so splits and data order are the same
/// on every platform and version.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// Fisher–Yates shuffle with [`SplitMix64`].
pub fn shuffle<T>(items: &mut [T], seed: u64) {
    let mut rng = SplitMix64(seed);
    for i in (1..items.len()).rev() {
        items.swap(i, rng.below(i + 1));
    }
}

/// The samples of one split of a native dataset, decoded on demand.
#[derive(Debug)]
pub struct PonNetDataset {
    root: PathBuf,
    records: Vec<(usize, SampleRecord)>,
    size: usize,
}

impl PonNetDataset {
    /// The records of `split` (seeded split when the manifest has none) at input `size`.
    /// Malformed manifest lines and an empty split are errors: run [`crate::validate`] to
    /// find the former.
    pub fn open(root: &Path, split: Split, size: usize, seed: u64) -> Result<Self, DataError> {
        crate::preprocess::check_input_size(size).map_err(|reason| DataError::Invalid {
            path: root.to_path_buf(),
            reason,
        })?;
        let manifest = Manifest::read_strict(root)?;
        let manifest_path = root.join(crate::format::MANIFEST);
        let records = split_records(&manifest.records, seed, &manifest_path)?
            .remove(&split)
            .unwrap_or_default();
        if records.is_empty() {
            return Err(DataError::Invalid {
                path: manifest_path,
                reason: InvalidReason::Value(format!(
                    "the {split} split has no samples ({} records in the dataset)",
                    manifest.records.len()
                )),
            });
        }
        Ok(Self::from_records(root, records, size))
    }

    /// A dataset over the given records.
    pub fn from_records(root: &Path, records: Vec<(usize, SampleRecord)>, size: usize) -> Self {
        Self {
            root: root.to_path_buf(),
            records,
            size,
        }
    }

    /// The manifest records of this dataset with their line numbers.
    pub fn records(&self) -> &[(usize, SampleRecord)] {
        &self.records
    }

    /// The dataset folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Input side of the prepared images.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Decodes the samples at `indices` in parallel (rayon), in order.
    pub fn get_parallel(&self, indices: &[usize]) -> Vec<Result<PonNetSample, DataError>> {
        indices.par_iter().map(|&i| self.get(i)).collect()
    }
}

impl Dataset<PonNetSample, DataError> for PonNetDataset {
    fn get(&self, index: usize) -> Result<PonNetSample, DataError> {
        let (_, record) = self.records.get(index).ok_or_else(|| DataError::Invalid {
            path: self.root.clone(),
            reason: InvalidReason::Value(format!(
                "sample {index} asked of a split of {}",
                self.records.len()
            )),
        })?;
        let sample = load_record(&self.root, record, self.size)?;
        Ok(sample)
    }

    fn len(&self) -> usize {
        self.records.len()
    }
}

/// A training / evaluation batch.
#[derive(Debug, Clone)]
pub struct PonNetBatch {
    /// Model input.
    pub input: PonNetInput,
    /// Labels (types only when every sample has all four).
    pub targets: PonNetTargets,
    /// Sample ids, in batch order.
    pub ids: Vec<String>,
}

/// Stacks samples into a [`PonNetBatch`] on any device.
#[derive(Debug, Clone, Copy, Default)]
pub struct PonNetBatcher;

impl Batcher<PonNetSample, PonNetBatch> for PonNetBatcher {
    fn batch(&self, items: Vec<PonNetSample>, device: &Device) -> PonNetBatch {
        let frames: Vec<PreparedFrame> = items.iter().map(|s| s.frame.clone()).collect();
        let input = frames_to_input(&frames, device);
        let b = items.len();
        let any: Vec<i64> = items.iter().map(|s| s.labels.any as i64).collect();
        let types: Option<Vec<i64>> = items
            .iter()
            .map(|s| s.labels.types())
            .collect::<Option<Vec<[u8; 4]>>>()
            .map(|t| t.into_iter().flatten().map(i64::from).collect());
        PonNetBatch {
            input,
            targets: PonNetTargets {
                any: Tensor::<1, Int>::from_data(TensorData::new(any, [b]), device),
                types: types
                    .map(|t| Tensor::<2, Int>::from_data(TensorData::new(t, [b, 4]), device)),
            },
            ids: items.into_iter().map(|s| s.id).collect(),
        }
    }
}
