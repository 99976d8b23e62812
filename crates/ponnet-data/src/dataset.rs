//! Burn `Dataset` and `Batcher` over one split of a native dataset folder.

use std::path::{Path, PathBuf};

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataset::Dataset;
use burn::tensor::{Device, Int, Tensor, TensorData};
use ponnet_model::{InvolvedTargets, PonNetInput, PonNetTargets, PrivilegedTargets};

use crate::decode::load_record_images;
use crate::pointing::{InvolvedCells, has_mask, record_involved_cells};
use crate::preprocess::{Frame, PreparedFrame, frames_to_input, prepare_frame};
use ponnet_domain::{DataError, DepthFrame, InvalidReason, RgbFrame};
use ponnet_domain::{Labels, Privileged, SampleRecord, Split, Splits};

/// One preprocessed sample with its labels.
#[derive(Debug, Clone, PartialEq)]
pub struct PonNetSample {
    /// The sample's id.
    pub id: String,
    /// Images and `x_h` before normalisation.
    pub frame: PreparedFrame,
    /// Its labels.
    pub labels: Labels,
    /// The simulator's privileged labels, when the record has them.
    pub privileged: Option<Privileged>,
    /// The cells of the `S × S` input that show an obstacle of a damaging contact (none on
    /// a sample without one), when the dataset has instance masks.
    pub involved: Option<InvolvedCells>,
}

impl PonNetSample {
    /// The mirrored sample (left–right): images, normals and involved cells.
    pub fn flipped(self) -> Self {
        Self {
            frame: self.frame.flipped(),
            involved: self.involved.as_ref().map(InvolvedCells::flipped),
            ..self
        }
    }

    /// The involved cells when the sample's attention maps are supervised: a damaging
    /// collision with an involved obstacle in view.
    pub fn supervised_cells(&self) -> Option<&[bool]> {
        let involved = self.involved.as_ref().filter(|c| c.any())?;
        (self.labels.any == 1).then(|| involved.cells())
    }
}

/// A manifest record's decoded images.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordImages {
    /// The RGB image.
    pub rgb: RgbFrame,
    /// Depth in metres, same size.
    pub depth: DepthFrame,
}

impl RecordImages {
    /// Decodes `record`'s RGB and depth files under `root`.
    pub fn load(root: &Path, record: &SampleRecord) -> Result<Self, DataError> {
        let (rgb, depth) = load_record_images(root, record)?;
        Ok(Self { rgb, depth })
    }

    /// The frame these images make with `record`'s intrinsics, ROI, target and camera height.
    pub fn frame<'a>(&'a self, record: &SampleRecord) -> Frame<'a> {
        Frame {
            rgb: &self.rgb,
            depth: &self.depth,
            intrinsics: record.intrinsics,
            roi: record.roi,
            target: record.target,
            camera_height: record.camera_height,
        }
    }
}

/// Decodes and preprocesses one manifest record of the dataset at `root`.
pub fn load_record(
    root: &Path,
    record: &SampleRecord,
    size: usize,
) -> Result<PonNetSample, DataError> {
    let mut samples = load_record_sizes(root, record, &[size])?;
    Ok(samples.remove(0))
}

/// [`load_record`] at each of `sizes`, the files decoded once (e.g. the model input and a
/// larger picture of the same placing area).
pub fn load_record_sizes(
    root: &Path,
    record: &SampleRecord,
    sizes: &[usize],
) -> Result<Vec<PonNetSample>, DataError> {
    let (rgb_path, depth_path) = (root.join(&record.rgb), root.join(&record.depth));
    let images = RecordImages::load(root, record)?;
    let frame = images.frame(record);
    let involved: Vec<Option<InvolvedCells>> = match has_mask(record) {
        true => record_involved_cells(root, record, sizes)?
            .into_iter()
            .map(Some)
            .collect(),
        false => vec![None; sizes.len()],
    };
    let prepare = |size, involved| {
        let prepared = prepare_frame(&frame, size).map_err(|reason| {
            let path = match reason {
                ponnet_domain::InvalidReason::EmptyDepth => depth_path.clone(),
                _ => rgb_path.clone(),
            };
            DataError::Invalid { path, reason }
        })?;
        Ok(PonNetSample {
            id: record.id.clone(),
            frame: prepared,
            labels: record.labels,
            privileged: record.privileged(),
            involved,
        })
    };
    sizes
        .iter()
        .zip(involved)
        .map(|(&size, involved)| prepare(size, involved))
        .collect()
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
    /// find the former. To open several splits, read the manifest once with
    /// [`Splits::open`] and use [`PonNetDataset::from_split`].
    pub fn open(root: &Path, split: Split, size: usize, seed: u64) -> Result<Self, DataError> {
        Self::from_split(&Splits::open(root, seed)?, split, size)
    }

    /// The records of `split` of an already read and split manifest, at input `size`.
    pub fn from_split(splits: &Splits, split: Split, size: usize) -> Result<Self, DataError> {
        crate::preprocess::check_input_size(size).map_err(|reason| DataError::Invalid {
            path: splits.root().to_path_buf(),
            reason,
        })?;
        let records = splits.require(split, "")?.to_vec();
        Ok(Self::from_records(splits.root(), records, size))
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
    /// Labels (types, privileged labels and involved cells only when every sample has
    /// them).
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
        let privileged: Option<Vec<Privileged>> = items.iter().map(|s| s.privileged).collect();
        let involved = items.iter().all(|s| s.involved.is_some()).then(|| {
            items
                .iter()
                .map(PonNetSample::supervised_cells)
                .collect::<Vec<_>>()
        });
        let size = frames.first().map_or(0, |f| f.size);
        PonNetBatch {
            input,
            targets: PonNetTargets {
                any: Tensor::<1, Int>::from_data(TensorData::new(any, [b]), device),
                types: types
                    .map(|t| Tensor::<2, Int>::from_data(TensorData::new(t, [b, 4]), device)),
                privileged: privileged.map(|p| PrivilegedTargets::of(&p, device)),
                involved: involved.map(|m| InvolvedTargets::of(&m, size, device)),
            },
            ids: items.into_iter().map(|s| s.id).collect(),
        }
    }
}
