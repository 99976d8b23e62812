//! The native dataset format (version 1): a folder with `dataset.json`, `manifest.jsonl`
//! (one sample a line) and the image files the manifest points to. See
//! `docs/dataset-format.md` for the full description.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{DataError, InvalidReason};

/// Format version written into `dataset.json`; readers reject newer versions.
pub const FORMAT_VERSION: u32 = 1;
/// Name of the manifest file in a dataset folder.
pub const MANIFEST: &str = "manifest.jsonl";
/// Name of the dataset description file.
pub const DATASET_JSON: &str = "dataset.json";

/// `dataset.json`: what the folder is.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct DatasetInfo {
    /// Always `"ponnet-dataset"`.
    pub format: String,
    /// [`FORMAT_VERSION`] of the writer.
    pub version: u32,
    /// Free description (generator, seed, …).
    #[serde(default)]
    pub description: String,
}

impl Default for DatasetInfo {
    fn default() -> Self {
        Self {
            format: "ponnet-dataset".into(),
            version: FORMAT_VERSION,
            description: String::new(),
        }
    }
}

/// How the depth file stores distances.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum DepthEncoding {
    /// 16-bit grayscale PNG; metres = value × `depth_scale` (0.001 for millimetres); 0 = no depth.
    Png16,
    /// Raw little-endian float32, row-major, width × height values in metres; 0 = no depth.
    F32,
}

/// Pinhole intrinsics in pixels of the full frame.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x (columns).
    pub fx: f32,
    /// Focal length along y (rows).
    pub fy: f32,
    /// Principal point x.
    pub cx: f32,
    /// Principal point y.
    pub cy: f32,
}

/// A rectangle in pixels: the placing area in the frame.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
pub struct Roi {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width.
    pub w: u32,
    /// Height.
    pub h: u32,
}

/// Target size in metres (from the grasp).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct TargetSize {
    /// Width.
    pub w: f32,
    /// Height.
    pub h: f32,
    /// Length.
    pub l: f32,
}

/// Collision labels: `any` always, the four types where known (1 = that collision happened).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
pub struct Labels {
    /// Any damaging collision (the main label).
    pub any: u8,
    /// Arm–obstacle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ao: Option<u8>,
    /// Target–obstacle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<u8>,
    /// Obstacle–obstacle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub oo: Option<u8>,
    /// Obstacle–destination (or floor).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub od: Option<u8>,
}

impl Labels {
    /// AO, TO, OO, OD when all four are known.
    pub fn types(&self) -> Option<[u8; 4]> {
        Some([self.ao?, self.to?, self.oo?, self.od?])
    }

    /// Checks every label is 0 or 1.
    pub fn check(&self) -> Result<(), InvalidReason> {
        let all = [
            ("any", Some(self.any)),
            ("ao", self.ao),
            ("to", self.to),
            ("oo", self.oo),
            ("od", self.od),
        ];
        for (name, v) in all {
            if let Some(v) = v.filter(|v| *v > 1) {
                return Err(InvalidReason::Label {
                    name: name.into(),
                    value: v.to_string(),
                });
            }
        }
        Ok(())
    }
}

/// Which split a sample belongs to.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training set.
    Train,
    /// Validation set (model selection).
    Valid,
    /// Test set (reported figures).
    Test,
}

impl std::str::FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "train" => Ok(Self::Train),
            "valid" | "val" | "validation" => Ok(Self::Valid),
            "test" => Ok(Self::Test),
            other => Err(format!("unknown split '{other}' (train, valid, test)")),
        }
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Train => "train",
            Self::Valid => "valid",
            Self::Test => "test",
        })
    }
}

/// One line of `manifest.jsonl`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SampleRecord {
    /// Unique id of the sample.
    pub id: String,
    /// RGB image (PNG or JPEG), relative to the dataset folder.
    pub rgb: PathBuf,
    /// Depth file, relative to the dataset folder.
    pub depth: PathBuf,
    /// How `depth` is stored.
    pub depth_encoding: DepthEncoding,
    /// Metres per unit of a `png16` depth (0.001 = millimetres); ignored for `f32`.
    #[serde(default = "default_depth_scale")]
    pub depth_scale: f32,
    /// Camera intrinsics of the full frame.
    pub intrinsics: Intrinsics,
    /// Camera height above the floor, metres.
    pub camera_height: f32,
    /// Target size, metres.
    pub target: TargetSize,
    /// Placing area in the frame.
    pub roi: Roi,
    /// Collision labels.
    pub labels: Labels,
    /// Split, when the dataset fixes it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<Split>,
    /// Anything else (kept, not interpreted).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub extras: BTreeMap<String, serde_json::Value>,
}

fn default_depth_scale() -> f32 {
    0.001
}

/// A parsed dataset folder: its info and every manifest line that parsed.
#[derive(Debug, Clone)]
pub struct Manifest {
    /// The dataset folder.
    pub root: PathBuf,
    /// `dataset.json`.
    pub info: DatasetInfo,
    /// Records in manifest order, with their 1-based line numbers.
    pub records: Vec<(usize, SampleRecord)>,
    /// Lines that did not parse.
    pub errors: Vec<DataError>,
}

impl Manifest {
    /// Reads `root/dataset.json` and `root/manifest.jsonl`. Unparseable lines are kept in
    /// [`Manifest::errors`] (use [`Manifest::read_strict`] to fail on the first one).
    pub fn read(root: &Path) -> Result<Self, DataError> {
        let info_path = root.join(DATASET_JSON);
        let info_text = std::fs::read_to_string(&info_path).map_err(|e| DataError::Missing {
            path: info_path.clone(),
            message: e.to_string(),
        })?;
        let info: DatasetInfo =
            serde_json::from_str(&info_text).map_err(|e| DataError::Malformed {
                path: info_path.clone(),
                line: e.line(),
                message: e.to_string(),
            })?;
        if info.format != "ponnet-dataset" || info.version > FORMAT_VERSION {
            return Err(DataError::Malformed {
                path: info_path,
                line: 1,
                message: format!(
                    "format '{}' version {} is not a ponnet dataset this reader knows (version ≤ {FORMAT_VERSION})",
                    info.format, info.version
                ),
            });
        }
        let path = root.join(MANIFEST);
        let file = std::fs::File::open(&path).map_err(|e| DataError::Missing {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let mut records = Vec::new();
        let mut errors = Vec::new();
        for (i, line) in BufReader::new(file).lines().enumerate() {
            let line_no = i + 1;
            let line = line.map_err(|e| DataError::Malformed {
                path: path.clone(),
                line: line_no,
                message: e.to_string(),
            })?;
            if line.trim().is_empty() {
                continue;
            }
            match serde_json::from_str::<SampleRecord>(&line) {
                Ok(r) => match r.labels.check() {
                    Ok(()) => records.push((line_no, r)),
                    Err(reason) => errors.push(DataError::Malformed {
                        path: path.clone(),
                        line: line_no,
                        message: reason.to_string(),
                    }),
                },
                Err(e) => errors.push(DataError::Malformed {
                    path: path.clone(),
                    line: line_no,
                    message: e.to_string(),
                }),
            }
        }
        Ok(Self {
            root: root.to_path_buf(),
            info,
            records,
            errors,
        })
    }

    /// Like [`Manifest::read`], but the first malformed line is an error.
    pub fn read_strict(root: &Path) -> Result<Self, DataError> {
        let m = Self::read(root)?;
        match m.errors.first() {
            Some(e) => Err(e.clone()),
            None => Ok(m),
        }
    }
}

/// Writes a dataset folder: `dataset.json` at creation, one manifest line per sample.
pub struct DatasetWriter {
    root: PathBuf,
    manifest: std::io::BufWriter<std::fs::File>,
}

impl DatasetWriter {
    /// Creates (or appends to) the dataset folder `root`.
    pub fn create(root: &Path, info: &DatasetInfo) -> std::io::Result<Self> {
        std::fs::create_dir_all(root)?;
        std::fs::write(
            root.join(DATASET_JSON),
            serde_json::to_string_pretty(info)? + "\n",
        )?;
        let manifest = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(root.join(MANIFEST))?;
        Ok(Self {
            root: root.to_path_buf(),
            manifest: std::io::BufWriter::new(manifest),
        })
    }

    /// The dataset folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Appends one record (its files must already be written under the folder).
    pub fn push(&mut self, record: &SampleRecord) -> std::io::Result<()> {
        serde_json::to_writer(&mut self.manifest, record)?;
        self.manifest.write_all(b"\n")
    }

    /// Flushes the manifest.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.manifest.flush()
    }
}
