//! The native dataset format (version 1): a folder with `dataset.json`, `manifest.jsonl`
//! (one sample a line) and the image files the manifest points to. See
//! `docs/dataset-format.md` for the full description.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::collision::CollisionType;
use crate::error::{DataError, InvalidReason};

/// Format version written into `dataset.json`; readers reject newer versions.
pub const FORMAT_VERSION: u32 = 1;
/// Name of the manifest file in a dataset folder.
pub const MANIFEST: &str = "manifest.jsonl";
/// Name of the dataset description file.
pub const DATASET_JSON: &str = "dataset.json";
/// The longest manifest line accepted (bytes).
pub const MAX_LINE_BYTES: usize = 64 * 1024;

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

/// The largest target side and camera height accepted (metres): a household scene.
pub const MAX_METRES: f32 = 10.0;

/// Checks a length in metres: finite, > 0 and ≤ [`MAX_METRES`] (`what` names it).
pub fn check_metres(what: &str, value: f32) -> Result<(), InvalidReason> {
    if value.is_finite() && value > 0.0 && value <= MAX_METRES {
        Ok(())
    } else {
        Err(InvalidReason::Value(format!(
            "{what} {value} m must be finite, > 0 and ≤ {MAX_METRES} m"
        )))
    }
}

/// Checks the camera height (metres above the floor).
pub fn check_camera_height(height: f32) -> Result<(), InvalidReason> {
    check_metres("camera height", height)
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

impl Intrinsics {
    /// Checks positive finite focal lengths and a finite principal point.
    pub fn check(&self) -> Result<(), InvalidReason> {
        let k = self;
        if k.fx > 0.0
            && k.fy > 0.0
            && k.fx.is_finite()
            && k.fy.is_finite()
            && k.cx.is_finite()
            && k.cy.is_finite()
        {
            Ok(())
        } else {
            Err(InvalidReason::Value(format!(
                "intrinsics fx {} fy {} cx {} cy {}: focal lengths must be finite and positive, the principal point finite",
                k.fx, k.fy, k.cx, k.cy
            )))
        }
    }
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

impl Roi {
    /// Checks that the ROI is non-empty and inside a `width × height` frame.
    pub fn check_inside(&self, width: u32, height: u32) -> Result<(), InvalidReason> {
        let roi = self;
        let inside = roi.w > 0
            && roi.h > 0
            && roi.x.checked_add(roi.w).is_some_and(|r| r <= width)
            && roi.y.checked_add(roi.h).is_some_and(|b| b <= height);
        if inside {
            Ok(())
        } else {
            Err(InvalidReason::Roi {
                roi: [roi.x, roi.y, roi.w, roi.h],
                width,
                height,
            })
        }
    }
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

impl TargetSize {
    /// Checks the width, height and length (see [`check_metres`]).
    pub fn check(&self) -> Result<(), InvalidReason> {
        check_metres("target width", self.w)?;
        check_metres("target height", self.h)?;
        check_metres("target length", self.l)
    }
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
    /// Labels with all four types known (`types` in [`CollisionType::ALL`] order).
    pub fn with_types(any: u8, types: [u8; 4]) -> Self {
        let [ao, to, oo, od] = types.map(Some);
        Self {
            any,
            ao,
            to,
            oo,
            od,
        }
    }

    /// The label of one collision type, if known.
    pub fn get(&self, t: CollisionType) -> Option<u8> {
        match t {
            CollisionType::AO => self.ao,
            CollisionType::TO => self.to,
            CollisionType::OO => self.oo,
            CollisionType::OD => self.od,
        }
    }

    /// The four type labels in [`CollisionType::ALL`] order, when all four are known.
    pub fn types(&self) -> Option<[u8; 4]> {
        Some([self.ao?, self.to?, self.oo?, self.od?])
    }

    /// Checks every label is 0 or 1.
    pub fn check(&self) -> Result<(), InvalidReason> {
        let types = CollisionType::ALL.map(|t| (t.name().to_ascii_lowercase(), self.get(t)));
        for (name, v) in std::iter::once(("any".to_string(), Some(self.any))).chain(types) {
            if let Some(v) = v.filter(|v| *v > 1) {
                return Err(InvalidReason::Label {
                    name,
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

crate::closed_names!(Split, "split", Train => "train", Valid => "valid" | "val" | "validation", Test => "test");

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

/// The longest sample id accepted (bytes; ids are names, not payloads).
pub const MAX_ID_BYTES: usize = 128;

impl SampleRecord {
    /// Checks what a record says before any file is opened: a non-empty id of at most
    /// [`MAX_ID_BYTES`], file paths that stay inside the dataset folder, finite positive
    /// sizes, camera height, intrinsics and depth scale, a non-empty ROI, labels 0 or 1.
    pub fn check(&self) -> Result<(), InvalidReason> {
        if self.id.is_empty()
            || self.id.len() > MAX_ID_BYTES
            || self.id.chars().any(char::is_control)
        {
            return Err(InvalidReason::Value(format!(
                "id {:?} must be 1..={MAX_ID_BYTES} bytes without control characters",
                self.id
            )));
        }
        check_inside("rgb", &self.rgb)?;
        check_inside("depth", &self.depth)?;
        crate::decode::check_depth_scale(self.depth_scale)?;
        self.intrinsics.check()?;
        check_camera_height(self.camera_height)?;
        self.target.check()?;
        if self.roi.w == 0 || self.roi.h == 0 {
            return Err(InvalidReason::Value(format!(
                "ROI {:?} (x, y, w, h) is empty",
                [self.roi.x, self.roi.y, self.roi.w, self.roi.h]
            )));
        }
        self.labels.check()
    }
}

/// A path in a record must be relative and stay inside the dataset folder.
fn check_inside(field: &str, path: &Path) -> Result<(), InvalidReason> {
    use std::path::Component;
    let inside = !path.as_os_str().is_empty()
        && path
            .components()
            .all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
    if inside {
        Ok(())
    } else {
        Err(InvalidReason::Value(format!(
            "{field} path '{}' must be relative and inside the dataset folder (no '..', no root)",
            path.display()
        )))
    }
}

/// `dataset.json`, checked to be a ponnet dataset of a version this reader knows.
fn read_info(path: &Path) -> Result<DatasetInfo, DataError> {
    let bytes = crate::decode::read_file_bounded(path)?;
    let info: DatasetInfo = serde_json::from_slice(&bytes).map_err(|e| DataError::Malformed {
        path: path.to_path_buf(),
        line: e.line(),
        message: e.to_string(),
    })?;
    if info.format != "ponnet-dataset" || info.version > FORMAT_VERSION {
        return Err(DataError::Malformed {
            path: path.to_path_buf(),
            line: 1,
            message: format!(
                "format '{}' version {} is not a ponnet dataset this reader knows (version ≤ {FORMAT_VERSION})",
                info.format, info.version
            ),
        });
    }
    Ok(info)
}

/// The manifest's lines as they are read: the records, and the errors of the others.
#[derive(Default)]
struct Lines {
    records: Vec<(usize, SampleRecord)>,
    errors: Vec<DataError>,
    first_line_of: std::collections::HashMap<String, usize>,
}

impl Lines {
    /// Adds line `line_no` (`complete`: it ended in a newline) if it is a new record; else
    /// says what is wrong with it (`None` for a blank line or a record).
    fn add(&mut self, line_no: usize, bytes: &[u8], complete: bool) -> Option<String> {
        let Ok(line) = std::str::from_utf8(bytes) else {
            return Some("not UTF-8".into());
        };
        if line.trim().is_empty() {
            return None;
        }
        let parsed = serde_json::from_str::<SampleRecord>(line)
            .map_err(|e| e.to_string())
            .and_then(|r| r.check().map(|()| r).map_err(|e| e.to_string()));
        match parsed {
            Ok(r) => match self.first_line_of.get(&r.id) {
                Some(first) => Some(format!("duplicate id '{}' (first at line {first})", r.id)),
                None => {
                    self.first_line_of.insert(r.id.clone(), line_no);
                    self.records.push((line_no, r));
                    None
                }
            },
            Err(message) if !complete => Some(format!(
                "truncated last line, an interrupted write ({message}); `ponnet simulate --resume` repairs it"
            )),
            Err(message) => Some(message),
        }
    }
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
        let info = read_info(&root.join(DATASET_JSON))?;
        let path = root.join(MANIFEST);
        let mut reader = BufReader::new(crate::decode::open_regular(&path)?);
        let malformed = |line: usize, message: String| DataError::Malformed {
            path: path.clone(),
            line,
            message,
        };
        let mut lines = Lines::default();
        let mut buf = Vec::new();
        let mut line_no = 0;
        loop {
            buf.clear();
            // One line at a time, each bounded: a manifest of one endless line is an error.
            let n = (&mut reader)
                .take(MAX_LINE_BYTES as u64 + 1)
                .read_until(b'\n', &mut buf)
                .map_err(|e| malformed(line_no + 1, e.to_string()))?;
            if n == 0 {
                break;
            }
            line_no += 1;
            let complete = buf.last() == Some(&b'\n');
            if !complete && buf.len() > MAX_LINE_BYTES {
                return Err(malformed(
                    line_no,
                    format!("line longer than {MAX_LINE_BYTES} bytes"),
                ));
            }
            if let Some(message) = lines.add(line_no, &buf, complete) {
                lines.errors.push(malformed(line_no, message));
            }
        }
        Ok(Self {
            root: root.to_path_buf(),
            info,
            records: lines.records,
            errors: lines.errors,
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

/// What [`DatasetWriter::open`] does with a folder that already holds samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriteMode {
    /// Refuse: nothing is overwritten or duplicated by accident.
    New,
    /// Continue the same dataset (same `dataset.json`): a torn last line left by a killed
    /// writer is cut off, and the ids already written are returned so they can be skipped.
    Resume,
    /// Start the manifest afresh (the old samples are forgotten).
    Overwrite,
}

/// Writes a dataset folder: `dataset.json` at creation, one whole manifest line per sample.
/// Holds an advisory lock on the folder (`.lock`) while it lives, so two writers never
/// interleave records.
pub struct DatasetWriter {
    root: PathBuf,
    manifest: std::fs::File,
    _lock: FolderLock,
}

impl DatasetWriter {
    /// Opens the dataset folder `root` for writing in `mode`; returns the writer and the ids
    /// the manifest already has (empty unless [`WriteMode::Resume`]).
    pub fn open(
        root: &Path,
        info: &DatasetInfo,
        mode: WriteMode,
    ) -> Result<(Self, std::collections::HashSet<String>), DataError> {
        let io = |path: &Path, e: std::io::Error| DataError::Missing {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        std::fs::create_dir_all(root).map_err(|e| io(root, e))?;
        let lock = FolderLock::acquire(root)?;
        let manifest_path = root.join(MANIFEST);
        let info_path = root.join(DATASET_JSON);
        let has_samples = std::fs::read(&manifest_path)
            .map(|b| b.iter().any(|c| !c.is_ascii_whitespace()))
            .unwrap_or(false);
        let mut existing = std::collections::HashSet::new();
        match mode {
            WriteMode::New if has_samples => {
                return Err(DataError::Invalid {
                    path: root.to_path_buf(),
                    reason: InvalidReason::Value(
                        "the folder already holds a dataset: resume it (same options), overwrite it, or choose another folder".into(),
                    ),
                });
            }
            WriteMode::Resume if has_samples => {
                let old: DatasetInfo =
                    crate::decode::read_file_bounded(&info_path).and_then(|b| {
                        serde_json::from_slice(&b).map_err(|e| DataError::Malformed {
                            path: info_path.clone(),
                            line: e.line(),
                            message: e.to_string(),
                        })
                    })?;
                if &old != info {
                    return Err(DataError::Invalid {
                        path: info_path,
                        reason: InvalidReason::Value(format!(
                            "made as '{}', this run would make '{}': resume with the same options",
                            old.description, info.description
                        )),
                    });
                }
                repair_torn_tail(&manifest_path)?;
                let manifest = Manifest::read(root)?;
                if let Some(e) = manifest.errors.first() {
                    return Err(e.clone());
                }
                existing = manifest.records.into_iter().map(|(_, r)| r.id).collect();
            }
            WriteMode::Overwrite => {
                let _ = std::fs::remove_file(&manifest_path);
            }
            _ => {}
        }
        if !(mode == WriteMode::Resume && has_samples) {
            write_info(&info_path, info)?;
        }
        let manifest = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&manifest_path)
            .map_err(|e| io(&manifest_path, e))?;
        Ok((
            Self {
                root: root.to_path_buf(),
                manifest,
                _lock: lock,
            },
            existing,
        ))
    }

    /// Rewrites the `dataset.json` of the dataset at `root` from `old` to `new` (atomically,
    /// under the folder's lock), for a dataset grown in place by the writer that made it;
    /// an error naming the file when it holds anything but `old`.
    pub fn replace_info(
        root: &Path,
        old: &DatasetInfo,
        new: &DatasetInfo,
    ) -> Result<(), DataError> {
        let _lock = FolderLock::acquire(root)?;
        let path = root.join(DATASET_JSON);
        let stored = read_info(&path)?;
        if &stored != old {
            return Err(DataError::Invalid {
                path,
                reason: InvalidReason::Value(format!(
                    "made as '{}', not '{}': only the dataset it describes can be grown",
                    stored.description, old.description
                )),
            });
        }
        write_info(&path, new)
    }

    /// Creates the dataset folder `root`, refusing one that already holds samples
    /// ([`WriteMode::New`]).
    pub fn create(root: &Path, info: &DatasetInfo) -> Result<Self, DataError> {
        Self::open(root, info, WriteMode::New).map(|(w, _)| w)
    }

    /// The dataset folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Appends one record as one whole line (one `write` call: a kill leaves either the
    /// line or a torn tail that [`WriteMode::Resume`] cuts off). Its files must already be
    /// written under the folder.
    pub fn push(&mut self, record: &SampleRecord) -> std::io::Result<()> {
        let mut line = serde_json::to_vec(record)?;
        line.push(b'\n');
        self.manifest.write_all(&line)
    }

    /// Flushes the manifest to disk.
    pub fn finish(self) -> std::io::Result<()> {
        self.manifest.sync_all()
    }
}

/// Cuts a manifest back to its last complete line (what a killed writer leaves).
fn repair_torn_tail(path: &Path) -> Result<(), DataError> {
    let io = |e: std::io::Error| DataError::Missing {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    ponnet_fs::cut_torn_tail(path).map_err(io)?;
    Ok(())
}

/// Writes `info` to the `dataset.json` at `path` (pretty JSON and a newline), atomically: a
/// crash leaves the old file or the new one.
fn write_info(path: &Path, info: &DatasetInfo) -> Result<(), DataError> {
    let text = serde_json::to_string_pretty(info).map_err(|e| DataError::Malformed {
        path: path.to_path_buf(),
        line: 0,
        message: e.to_string(),
    })? + "\n";
    ponnet_fs::write_bytes_atomic(path, text).map_err(|e| DataError::Missing {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// An advisory lock on a folder (`FOLDER/.lock`), released when dropped: two processes
/// writing one dataset or run folder get an error instead of interleaved files.
#[derive(Debug)]
pub struct FolderLock {
    _file: std::fs::File,
}

impl FolderLock {
    /// How long [`FolderLock::acquire`] waits for a held lock before it gives up: a lock
    /// just released can stay held for a moment in a child process that was being forked
    /// (it shares the open file until its `exec` closes it).
    pub const PATIENCE: std::time::Duration = std::time::Duration::from_millis(500);

    /// Takes the lock, waiting at most [`FolderLock::PATIENCE`]; an error names the folder
    /// when another process still holds it.
    pub fn acquire(folder: &Path) -> Result<Self, DataError> {
        let path = folder.join(".lock");
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| DataError::Missing {
                path: path.clone(),
                message: e.to_string(),
            })?;
        let start = std::time::Instant::now();
        loop {
            match file.try_lock() {
                Err(std::fs::TryLockError::WouldBlock) if start.elapsed() < Self::PATIENCE => {
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                other => return Self::held_or_error(file, other, folder, path),
            }
        }
    }

    fn held_or_error(
        file: std::fs::File,
        tried: Result<(), std::fs::TryLockError>,
        folder: &Path,
        path: std::path::PathBuf,
    ) -> Result<Self, DataError> {
        match tried {
            Ok(()) => Ok(Self { _file: file }),
            Err(std::fs::TryLockError::WouldBlock) => Err(DataError::Invalid {
                path: folder.to_path_buf(),
                reason: InvalidReason::Value(
                    "in use by another ponnet process (its .lock is held)".into(),
                ),
            }),
            Err(std::fs::TryLockError::Error(e)) => Err(DataError::Missing {
                path,
                message: e.to_string(),
            }),
        }
    }
}
