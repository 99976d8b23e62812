//! Making a dataset: one independent world per sample (seeded by the sample index, so the
//! bytes do not depend on threads or shards), written in the native dataset format.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use ponnet_domain::{
    CollisionType, DatasetInfo, DatasetWriter, DepthEncoding, DepthFrame, Intrinsics, Labels, Roi,
    SampleRecord, SplitCounts, SplitMix64, TargetSize, WriteMode,
};
use rayon::prelude::*;
use serde::Serialize;

use crate::physics::{Invalid, Outcome, PhysicsConfig, simulate};
use crate::render::{Rendered, SensorModel, render, solids};
use crate::scene::Scene;

/// Generator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Image width (640 like the paper's frames).
    pub width: u32,
    /// Image height (480).
    pub height: u32,
    /// Physics settings (v_dc, speeds).
    pub physics: PhysicsConfig,
    /// How depth is measured (a structured-light sensor unless exact depth is asked for).
    pub sensor: SensorModel,
    /// Fixed split sizes written into the records (their sum is the dataset's size);
    /// `None` leaves the records without one (the seeded 10:1:1 split applies).
    pub split: Option<SplitCounts>,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            physics: PhysicsConfig::default(),
            sensor: SensorModel::StructuredLight,
            split: None,
        }
    }
}

/// What [`generate`] reports after each sample: the sample, and where its shard stands
/// counting the samples a resumed run found already written.
#[derive(Debug, Clone, Copy)]
pub struct SimProgress<'a> {
    /// The sample just written.
    pub sample: &'a SimSample,
    /// Samples of the shard in the folder now, those found on resuming included.
    pub done: u64,
    /// Samples of the shard in all.
    pub of: u64,
}

/// One generated sample, in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSample {
    /// Global index.
    pub index: u64,
    /// The scene.
    pub scene: Scene,
    /// What happened.
    pub outcome: Outcome,
    /// The frame.
    pub frame: Rendered,
    /// Scenes drawn for this index and dropped, per reason.
    pub rejected: BTreeMap<Invalid, u32>,
    /// The manifest record (paths relative to the dataset folder).
    pub record: SampleRecord,
}

/// Seed of sample `index` of a dataset seeded `seed`.
pub fn sample_seed(seed: u64, index: u64) -> u64 {
    SplitMix64(seed ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03)).next_u64()
}

/// Scenes drawn per sample before the last, obstacle-free try (which is always valid).
pub const MAX_ATTEMPTS: u32 = 40;

/// Simulates and renders sample `index`: scenes are drawn from the sample's seed until one
/// is valid (see [`Invalid`]); the dropped ones are counted in [`SimSample::rejected`].
pub fn make_sample(seed: u64, index: u64, cfg: &SimConfig) -> SimSample {
    let mut rng = SplitMix64(sample_seed(seed, index));
    let (scene, outcome, rejected) = valid_scene(&mut rng, cfg);
    let visible = solids(&scene, &outcome.settled);
    let frame = render(&scene, &visible, &scene.camera, cfg.sensor, &mut rng);
    let record = record_of(index, &scene, &outcome, &rejected, cfg);
    SimSample {
        index,
        scene,
        outcome,
        frame,
        rejected,
        record,
    }
}

/// The first valid scene drawn from `rng` (the obstacle-free last try is always valid), its
/// outcome, and the draws dropped before it, per reason.
pub(crate) fn valid_scene(
    rng: &mut SplitMix64,
    cfg: &SimConfig,
) -> (Scene, Outcome, BTreeMap<Invalid, u32>) {
    let mut rejected = BTreeMap::new();
    let (scene, outcome) = (0..=MAX_ATTEMPTS)
        .find_map(|attempt| {
            let mut scene = Scene::random(rng, cfg.width, cfg.height);
            if attempt == MAX_ATTEMPTS {
                scene.obstacles.clear();
            }
            scene.roi()?;
            match simulate(&scene, &cfg.physics) {
                Ok(outcome) => Some((scene, outcome)),
                Err(why) => {
                    *rejected.entry(why).or_insert(0) += 1;
                    None
                }
            }
        })
        .expect("an obstacle-free scene in view is always valid");
    (scene, outcome, rejected)
}

pub(crate) fn record_of(
    index: u64,
    scene: &Scene,
    outcome: &Outcome,
    rejected: &BTreeMap<Invalid, u32>,
    cfg: &SimConfig,
) -> SampleRecord {
    let v = cfg.physics.v_dc;
    let bit = |t| outcome.label(t, v) as u8;
    let (x, y, w, h) = scene.roi().unwrap_or((0, 0, cfg.width, cfg.height));
    let f = scene.camera.focal();
    let (tw, tl) = scene.target.kind.shape.footprint();
    let mut extras = BTreeMap::new();
    extras.insert("location".into(), serde_json::json!(scene.location.name));
    extras.insert(
        "destination".into(),
        serde_json::json!(scene.destination.name),
    );
    extras.insert(
        "target_kind".into(),
        serde_json::json!(scene.target.kind.name),
    );
    extras.insert(
        "obstacles".into(),
        serde_json::json!(
            scene
                .obstacles
                .iter()
                .map(|o| o.kind.name)
                .collect::<Vec<_>>()
        ),
    );
    extras.insert("arm_result".into(), serde_json::json!(outcome.result));
    extras.insert("arm_speed".into(), serde_json::json!(scene.arm_speed));
    let speeds: BTreeMap<String, f32> = CollisionType::ALL
        .iter()
        .map(|t| (t.name().to_string(), outcome.peak(*t)))
        .collect();
    extras.insert("max_speed".into(), serde_json::json!(speeds));
    extras.insert("v_dc".into(), serde_json::json!(v));
    extras.insert(
        "swept_path_hit".into(),
        serde_json::json!(outcome.swept_hit),
    );
    extras.insert("dc_phase".into(), serde_json::json!(outcome.dc_phase(v)));
    extras.insert(
        "max_displacement".into(),
        serde_json::json!(outcome.max_displacement),
    );
    extras.insert(
        "release_height".into(),
        serde_json::json!(outcome.release_height),
    );
    let dropped: BTreeMap<&str, u32> = rejected.iter().map(|(k, n)| (k.name(), *n)).collect();
    extras.insert("rejected".into(), serde_json::json!(dropped));
    let id = sample_id(index);
    extras.insert("mask".into(), serde_json::json!(mask_path(&id)));
    extras.insert(
        "damaging_contacts".into(),
        damaging_contacts(scene, outcome),
    );
    SampleRecord {
        rgb: PathBuf::from(format!("rgb/{id}.png")),
        depth: PathBuf::from(format!("depth/{id}.png")),
        id,
        depth_encoding: DepthEncoding::Png16,
        depth_scale: 0.001,
        intrinsics: Intrinsics {
            fx: f,
            fy: f,
            cx: cfg.width as f32 / 2.0,
            cy: cfg.height as f32 / 2.0,
        },
        camera_height: scene.camera.eye.y,
        target: TargetSize {
            w: tw,
            h: scene.target.kind.shape.height(),
            l: tl,
        },
        roi: Roi { x, y, w, h },
        labels: Labels::with_types(outcome.any(v) as u8, CollisionType::ALL.map(bit)),
        split: cfg.split.map(|c| c.split_of(index)),
        extras,
    }
}

/// The instance mask of sample `id`, relative to the dataset folder: an 8-bit PNG of
/// [`Body::mask_code`](crate::Body::mask_code) per pixel.
pub fn mask_path(id: &str) -> PathBuf {
    PathBuf::from(format!("mask/{id}.png"))
}

/// The damaging contacts of `outcome` as the record's extras: type, bodies, world point
/// (m), relative speed (m/s) and where the point projects in the frame (pixel column, row;
/// it may lie outside the frame or behind an occluder).
fn damaging_contacts(scene: &Scene, outcome: &Outcome) -> serde_json::Value {
    let contacts: Vec<serde_json::Value> = outcome
        .contacts
        .iter()
        .map(|c| {
            let [x, y, z] = c.point;
            let (u, v, _) = scene
                .camera
                .project(rapier3d::prelude::Vector::new(x, y, z));
            serde_json::json!({
                "type": c.kind,
                "bodies": c.bodies,
                "point": c.point,
                "speed": c.speed,
                "pixel": [u, v],
            })
        })
        .collect();
    serde_json::json!(contacts)
}

/// Writes a sample's PNGs under `root`.
pub fn write_sample_files(root: &Path, s: &SimSample, cfg: &SimConfig) -> Result<(), SimError> {
    let err = |p: &Path, e: String| SimError::Io {
        path: p.to_path_buf(),
        message: e,
    };
    let rgb_path = root.join(&s.record.rgb);
    let depth_path = root.join(&s.record.depth);
    let mask_path = root.join(mask_path(&s.record.id));
    for p in [&rgb_path, &depth_path, &mask_path] {
        if let Some(dir) = p.parent() {
            std::fs::create_dir_all(dir).map_err(|e| err(dir, e.to_string()))?;
        }
    }
    image::RgbImage::from_raw(cfg.width, cfg.height, s.frame.rgb.clone())
        .expect("frame size")
        .save(&rgb_path)
        .map_err(|e| err(&rgb_path, e.to_string()))?;
    image::GrayImage::from_raw(cfg.width, cfg.height, s.frame.mask.clone())
        .expect("frame size")
        .save(&mask_path)
        .map_err(|e| err(&mask_path, e.to_string()))?;
    let depth = DepthFrame {
        width: cfg.width,
        height: cfg.height,
        data: s.frame.depth.clone(),
    };
    ponnet_domain::decode::save_depth_png16(&depth_path, &depth, 0.001)
        .map_err(|e| err(&depth_path, e.to_string()))
}

/// A generator failure (always an I/O problem naming the file).
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// Writing failed.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// Bad shard specification.
    #[error("shard {0}: expected i/n with 0 ≤ i < n")]
    Shard(String),
    /// A setting out of its range (the message names it).
    #[error("{0}")]
    Config(String),
    /// The output folder: already a dataset, another writer, an unreadable manifest.
    #[error(transparent)]
    Data(#[from] ponnet_domain::DataError),
    /// A recorded sample the simulator does not make again (see [`crate::relabel()`]).
    #[error("sample {id}: {rule}")]
    Mismatch {
        /// The record's id.
        id: String,
        /// What differs, and what to do.
        rule: String,
    },
}

/// The most samples one dataset may have.
pub const MAX_SAMPLES: u64 = 10_000_000;

/// The id (and file stem) of sample `index`.
pub fn sample_id(index: u64) -> String {
    format!("{index:06}")
}

impl SimConfig {
    /// Checks the frame size (16..=4096 per side) and the damaging-collision speed.
    pub fn check(&self) -> Result<(), SimError> {
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if !(16..=4096).contains(&v) {
                return Err(SimError::Config(format!(
                    "frame {name} {v} is outside 16..=4096 (--{name})"
                )));
            }
        }
        let v = self.physics.v_dc;
        if !(v.is_finite() && v > 0.0 && v <= 10.0) {
            return Err(SimError::Config(format!(
                "v_dc {v} m/s must be finite, > 0 and ≤ 10 (--v-dc)"
            )));
        }
        Ok(())
    }
}

/// The index range `[i·N/n, (i+1)·N/n)` of shard `(i, n)` of `total` samples, without
/// overflow for any `total` and `n`.
pub fn shard_range(total: u64, (i, n): (u64, u64)) -> std::ops::Range<u64> {
    let at = |k: u64| (k as u128 * total as u128 / n.max(1) as u128) as u64;
    at(i)..at(i + 1)
}

/// Counts and rates of a generated set.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    /// Samples written.
    pub samples: usize,
    /// DC samples.
    pub dc: usize,
    /// DC count per collision type.
    pub per_type: BTreeMap<String, usize>,
    /// (samples, DC) per destination kind.
    pub per_destination: BTreeMap<String, (usize, usize)>,
    /// Scenes drawn and dropped as invalid, per reason.
    pub rejected: BTreeMap<String, usize>,
    /// Wall time, s.
    pub seconds: f64,
}

impl Summary {
    /// Adds one sample.
    pub fn add(&mut self, s: &SimSample) {
        self.samples += 1;
        let l = s.record.labels;
        self.dc += l.any as usize;
        for t in CollisionType::ALL {
            *self.per_type.entry(t.name().into()).or_insert(0) += l.get(t).unwrap_or(0) as usize;
        }
        let e = self
            .per_destination
            .entry(s.scene.destination.name.into())
            .or_insert((0, 0));
        e.0 += 1;
        e.1 += l.any as usize;
        for (why, n) in &s.rejected {
            *self.rejected.entry(why.name().into()).or_insert(0) += *n as usize;
        }
    }

    /// A few human-readable lines.
    pub fn report(&self) -> String {
        let pct = |a: usize, b: usize| {
            if b == 0 {
                0.0
            } else {
                100.0 * a as f64 / b as f64
            }
        };
        let mut s = format!(
            "{} samples in {:.1} s ({:.1} samples/s); DC {} ({:.1} %)\n",
            self.samples,
            self.seconds,
            self.samples as f64 / self.seconds.max(1e-9),
            self.dc,
            pct(self.dc, self.samples)
        );
        s += "per type:";
        for (t, n) in &self.per_type {
            s += &format!(" {t} {:.1} %", pct(*n, self.samples));
        }
        s += "\nper destination:";
        for (d, (n, dc)) in &self.per_destination {
            s += &format!(" {d} {:.0} % of {n};", pct(*dc, *n));
        }
        let dropped: usize = self.rejected.values().sum();
        s += &format!("\ninvalid scenes dropped: {dropped}");
        for (why, n) in &self.rejected {
            s += &format!(" ({why} {n})");
        }
        s
    }
}

/// Parses `i/n`.
pub fn parse_shard(s: &str) -> Result<(u64, u64), SimError> {
    let (i, n) = s.split_once('/').ok_or_else(|| SimError::Shard(s.into()))?;
    let (i, n): (u64, u64) = (
        i.trim().parse().map_err(|_| SimError::Shard(s.into()))?,
        n.trim().parse().map_err(|_| SimError::Shard(s.into()))?,
    );
    if n == 0 || i >= n {
        return Err(SimError::Shard(s.into()));
    }
    Ok((i, n))
}

/// The `dataset.json` of a `total`-sample dataset seeded `seed` made with `cfg`: resuming
/// compares it, so it names every setting that changes the bytes.
pub fn dataset_info(total: u64, seed: u64, cfg: &SimConfig) -> DatasetInfo {
    let split = cfg.split.map_or(String::new(), |c| format!(", split {c}"));
    DatasetInfo {
        description: format!(
            "ponnet-sim v5 (slow follow-through placing, hollow vessels): {total} samples, seed {seed}, {}x{}, v_dc {} m/s, depth {:?}{split}",
            cfg.width, cfg.height, cfg.physics.v_dc, cfg.sensor
        ),
        ..DatasetInfo::default()
    }
}

/// Generates samples `[i·N/n, (i+1)·N/n)` of an `N`-sample dataset into `out`, in
/// parallel chunks; `progress` is called after each sample written. `mode` says what to do with a
/// folder that already holds samples: [`WriteMode::New`] refuses, [`WriteMode::Resume`]
/// continues the same dataset (same seed and options: an interrupted run, or the next
/// shard), skipping the samples it already has, [`WriteMode::Overwrite`] starts afresh.
/// Each sample's files are written before its manifest line, one whole line at a time.
pub fn generate(
    out: &Path,
    total: u64,
    seed: u64,
    shard: (u64, u64),
    cfg: &SimConfig,
    mode: WriteMode,
    mut progress: impl FnMut(SimProgress<'_>),
) -> Result<Summary, SimError> {
    let start = Instant::now();
    cfg.check()?;
    if !(1..=MAX_SAMPLES).contains(&total) {
        return Err(SimError::Config(format!(
            "{total} samples is outside 1..={MAX_SAMPLES} (--samples)"
        )));
    }
    if shard.1 == 0 || shard.0 >= shard.1 {
        return Err(SimError::Shard(format!("{}/{}", shard.0, shard.1)));
    }
    if let Some(c) = cfg.split.filter(|c| c.total() != total) {
        return Err(SimError::Config(format!(
            "split {c} adds up to {} samples, not {total} (--split, --samples)",
            c.total()
        )));
    }
    let info = dataset_info(total, seed, cfg);
    let (mut writer, existing) = DatasetWriter::open(out, &info, mode)?;
    let range = shard_range(total, shard);
    let of = range.end - range.start;
    let indices: Vec<u64> = range
        .filter(|&i| !existing.contains(&sample_id(i)))
        .collect();
    let mut done = of - indices.len() as u64;
    let mut summary = Summary::default();
    let chunk = (rayon::current_num_threads() * 4).max(4);
    for block in indices.chunks(chunk) {
        let samples: Vec<SimSample> = block
            .par_iter()
            .map(|&idx| {
                let s = make_sample(seed, idx, cfg);
                write_sample_files(out, &s, cfg).map(|()| s)
            })
            .collect::<Result<_, _>>()?;
        for s in &samples {
            writer.push(&s.record).map_err(|e| SimError::Io {
                path: out.join("manifest.jsonl"),
                message: e.to_string(),
            })?;
            summary.add(s);
            done += 1;
            progress(SimProgress {
                sample: s,
                done,
                of,
            });
        }
    }
    writer.finish().map_err(|e| SimError::Io {
        path: out.join("manifest.jsonl"),
        message: e.to_string(),
    })?;
    summary.seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}
