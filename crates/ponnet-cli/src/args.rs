//! Each subcommand's arguments as one struct, passed whole to the command that runs it.

use std::path::PathBuf;
use std::str::FromStr;

use ponnet_data::{Intrinsics, Roi, Split, TargetSize};
use ponnet_device::DeviceChoice;
use ponnet_model::Preset;
use ponnet_train::LrSchedule;
use ponnet_train::ablation::AblationScale;

/// `--device`, the same for every command that runs the model.
#[derive(clap::Args, Debug)]
pub struct DeviceArg {
    /// Device: flex (default CPU), ndarray, wgpu (Burn's adapter choice), wgpu:N (adapter N
    /// of `ponnet devices`), wgpu:vulkan|metal|dx12|gl.
    #[arg(long = "device", default_value = "flex")]
    pub choice: DeviceChoice,
}

/// `--warmup-steps` and `--lr-schedule`, the same for `train` and `ablate`.
#[derive(clap::Args, Debug)]
pub struct ScheduleArgs {
    /// Optimiser steps of a linear learning-rate warm-up at the start of each run (0: none,
    /// as in the paper); keeps early Adam steps from switching off the head's ReLU units.
    #[arg(long = "warmup-steps", value_name = "N", default_value_t = 0)]
    pub warmup_steps: usize,
    /// The learning rate after the warm-up: constant (the paper's) or cosine (down to 0 at
    /// the run's last step; --resume then keeps the run's --epochs).
    #[arg(
        long = "lr-schedule",
        value_name = "SCHEDULE",
        default_value = "constant"
    )]
    pub lr_schedule: LrSchedule,
}

/// `--data` and `--checkpoint`: a trained model and the dataset it runs on.
#[derive(clap::Args, Debug)]
pub struct ModelOnData {
    /// Dataset folder.
    #[arg(long)]
    pub data: PathBuf,
    /// A PonNet checkpoint (e.g. RUN/best.safetensors).
    #[arg(long)]
    pub checkpoint: PathBuf,
}

/// `ponnet train`.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Dataset folder.
    #[arg(long)]
    pub data: PathBuf,
    /// Run folder (config, metrics.jsonl, checkpoint.ponnet, best.safetensors, plots, report.md).
    #[arg(long)]
    pub out: PathBuf,
    /// Model preset: ponnet, type1-rgb … type4, ponnet-types, ponnet-privileged, ponnet-att-supervised, small, tiny.
    #[arg(long, default_value = "small")]
    pub preset: Preset,
    /// Epochs (paper: 150).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Batch size (paper: 48).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Input side (overrides the preset's).
    #[arg(long)]
    pub size: Option<usize>,
    /// Learning rate (paper: 5e-4; > 0 and ≤ 1).
    #[arg(long, allow_negative_numbers = true)]
    pub lr: Option<f64>,
    #[command(flatten)]
    pub device: DeviceArg,
    /// Seed of initialisation, data order and augmentation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// torchvision ResNet weights (.pth or .safetensors) for the backbone.
    #[arg(long)]
    pub backbone_weights: Option<PathBuf>,
    /// Continue from OUT/checkpoint.ponnet (same options and dataset).
    #[arg(long, conflicts_with = "force")]
    pub resume: bool,
    /// Start afresh in an OUT that already holds a run (its checkpoint is replaced).
    #[arg(long)]
    pub force: bool,
    /// Random horizontal flips (normals mirrored with them).
    #[arg(long)]
    pub flip: bool,
    /// Train on the first N samples of the train split only (valid and test stay whole).
    #[arg(long, value_name = "N")]
    pub train_samples: Option<usize>,
    #[command(flatten)]
    pub schedule: ScheduleArgs,
}

/// `ponnet evaluate`.
#[derive(clap::Args, Debug)]
pub struct EvaluateArgs {
    #[command(flatten)]
    pub model: ModelOnData,
    /// Split: train, valid, test.
    #[arg(long, default_value = "test")]
    pub split: Split,
    #[command(flatten)]
    pub device: DeviceArg,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write the reliability diagram, ROC and PR curves (PNG) into this folder.
    #[arg(long)]
    pub plots: Option<PathBuf>,
}

/// `ponnet calibrate`.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    #[command(flatten)]
    pub model: ModelOnData,
    /// The calibrated checkpoint to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Largest share of damaging collisions allowed to be missed on valid.
    #[arg(long, default_value_t = 0.02)]
    pub max_fnr: f64,
    /// Replace OUT if it exists.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub device: DeviceArg,
}

/// `ponnet predict`.
#[derive(clap::Args, Debug)]
pub struct PredictArgs {
    #[command(flatten)]
    pub frame: LiveFrame,
    /// Placing area x,y,w,h in whole pixels, inside the frame.
    #[arg(long, allow_hyphen_values = true, value_parser = Roi::from_str)]
    pub roi: Roi,
    /// Folder for the overlay PNGs.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// A checkpoint and one RGB-D frame with what the model needs beside it: what `predict`
/// and `rank` read.
#[derive(clap::Args, Debug)]
pub struct LiveFrame {
    /// A PonNet checkpoint.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// RGB image (PNG/JPEG).
    #[arg(long)]
    pub rgb: PathBuf,
    /// Depth: 16-bit PNG in millimetres.
    #[arg(long)]
    pub depth: PathBuf,
    /// fx,fy,cx,cy in pixels.
    #[arg(long, allow_hyphen_values = true, value_parser = Intrinsics::from_str)]
    pub intrinsics: Intrinsics,
    /// Target w,h,l in metres (each > 0 and ≤ 10).
    #[arg(long, allow_hyphen_values = true, value_parser = TargetSize::from_str)]
    pub target: TargetSize,
    /// Camera height in metres (> 0 and ≤ 10).
    #[arg(long, allow_negative_numbers = true, value_parser = ponnet_data::parse_camera_height)]
    pub camera_height: f32,
    #[command(flatten)]
    pub device: DeviceArg,
}

/// `ponnet rank`.
#[derive(clap::Args, Debug)]
pub struct RankArgs {
    #[command(flatten)]
    pub frame: LiveFrame,
    /// A candidate placing area x,y,w,h (repeat for more).
    #[arg(long, allow_hyphen_values = true, value_parser = Roi::from_str)]
    pub roi: Vec<Roi>,
    /// Candidates on a grid: squares of this side (pixels) every half side over the frame.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub grid: Option<u32>,
    /// Write the risk heat map over the frame (PNG) here.
    #[arg(long)]
    pub heatmap: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `ponnet baseline`.
#[derive(clap::Args, Debug)]
pub struct BaselineArgs {
    /// Dataset folder.
    #[arg(long)]
    pub data: PathBuf,
    /// Split: valid or test.
    #[arg(long, default_value = "test")]
    pub split: Split,
    /// Print one JSON object (same shape as `evaluate --json`).
    #[arg(long)]
    pub json: bool,
    /// Write debug images (planes coloured, footprint drawn) of the first frames here.
    #[arg(long)]
    pub debug: Option<PathBuf>,
}

/// `ponnet ablate`.
#[derive(clap::Args, Debug)]
pub struct AblateArgs {
    /// Dataset folder.
    #[arg(long)]
    pub data: PathBuf,
    /// Output folder (results.jsonl, one run per row and trial, table.md, table.json).
    #[arg(long)]
    pub out: PathBuf,
    /// Trials per row (seeds 0..trials).
    #[arg(long, default_value_t = 5)]
    pub trials: usize,
    /// `small`: 64² input, few epochs, CPU-sized; `paper`: 224², the paper's recipe.
    #[arg(long, default_value = "small")]
    pub preset_scale: AblationScale,
    /// Epochs per run (default: 4 for small, 150 for paper).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Input size (default: 64 for small, 224 for paper).
    #[arg(long)]
    pub size: Option<usize>,
    /// Rows to run (comma-separated presets); default: every row of the paper's table.
    #[arg(long, value_delimiter = ',')]
    pub rows: Vec<Preset>,
    /// Train every row on the first N samples of the train split only (a learning curve's
    /// point; valid and test stay whole).
    #[arg(long, value_name = "N")]
    pub train_samples: Option<usize>,
    #[command(flatten)]
    pub schedule: ScheduleArgs,
    /// Random horizontal flips in every trial's training (normals mirrored with them; off
    /// in the paper's recipe; part of the results' plan).
    #[arg(long)]
    pub flip: bool,
    /// Continue the ablation in --out: finished trials are kept, an interrupted one resumes
    /// from its last save (each finished epoch, and inside an epoch every 10 minutes).
    /// Results files of other machines (other --rows, same plan) can be appended to
    /// OUT/results.jsonl first.
    #[arg(long)]
    pub resume: bool,
    /// Start no new trial after this many minutes (the running one finishes); --resume
    /// continues.
    #[arg(long)]
    pub time_limit_min: Option<f64>,
    #[command(flatten)]
    pub device: DeviceArg,
}

/// `ponnet curve`.
#[derive(clap::Args, Debug)]
pub struct CurveArgs {
    /// Ablation folders (comma-separated) of one dataset, one per --train-samples and recipe
    /// (input size, epochs, warm-up, flips, learning-rate schedule); each recipe is a line.
    #[arg(long, value_delimiter = ',', required = true)]
    pub ablations: Vec<PathBuf>,
    /// Output folder (curve.md, curve.json, curve.png; created).
    #[arg(long)]
    pub out: PathBuf,
    /// Rows to draw (comma-separated presets); default: every row the ablations hold.
    #[arg(long, value_delimiter = ',')]
    pub rows: Vec<Preset>,
    /// Title of the plot (say which data and which machine).
    #[arg(long, default_value = "learning curve")]
    pub title: String,
}

/// `ponnet compare`.
#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    /// The first row: `LOG:ROW` or `LOG:ROW:TRIALS` (an ablation folder or its
    /// results.jsonl, a row name, trial indices such as 0,1; every trial by default).
    pub a: ponnet_train::ablation::RowSelection,
    /// The second row, the same way; the difference is a − b.
    pub b: ponnet_train::ablation::RowSelection,
    /// Print the comparison as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `ponnet attention-eval`.
#[derive(clap::Args, Debug)]
pub struct AttentionEvalArgs {
    #[command(flatten)]
    pub model: ModelOnData,
    /// Output folder (attention.md, attention.json, curves-*.png, overlays/; created).
    #[arg(long)]
    pub out: PathBuf,
    /// Split whose damaging-collision samples are scored.
    #[arg(long, default_value = "test")]
    pub split: Split,
    /// Pointing-game tolerance in input pixels (default: 15 px at 224², scaled to the input).
    #[arg(long)]
    pub tolerance: Option<usize>,
    /// Samples (the first scored ones) with deletion and insertion curves.
    #[arg(long, default_value_t = 200)]
    pub curve_samples: usize,
    /// Steps of each curve (1..=64).
    #[arg(long, default_value_t = 8)]
    pub steps: usize,
    /// Overlays written (the first scored samples).
    #[arg(long, default_value_t = 8)]
    pub overlays: usize,
    /// Seed of the random pixel order and the bootstrap.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Title of the plots (say which data and model).
    #[arg(long, default_value = "deletion and insertion")]
    pub title: String,
    #[command(flatten)]
    pub device: DeviceArg,
}

/// `ponnet visualize`.
#[derive(clap::Args, Debug)]
pub struct VisualizeArgs {
    #[command(flatten)]
    pub model: ModelOnData,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Examples per case.
    #[arg(long, default_value_t = 3)]
    pub per_case: usize,
    #[command(flatten)]
    pub device: DeviceArg,
}

/// The simulator's flags that decide a scene and its label (`simulate` and `ceiling`).
#[derive(clap::Args, Debug)]
pub struct SceneArgs {
    /// Frame width.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Frame height.
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Damaging-collision speed threshold, m/s (> 0 and ≤ 10).
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub v_dc: f32,
}

impl SceneArgs {
    /// The simulator's settings for these flags (the sensor and the split at their defaults).
    pub fn config(&self) -> ponnet_sim::SimConfig {
        let mut cfg = ponnet_sim::SimConfig {
            width: self.width,
            height: self.height,
            ..Default::default()
        };
        cfg.physics.v_dc = self.v_dc;
        cfg
    }
}

/// `ponnet ceiling`.
#[derive(clap::Args, Debug)]
pub struct CeilingArgs {
    /// A dataset made by `ponnet simulate`.
    #[arg(long)]
    pub data: PathBuf,
    /// The seed it was made with (`simulate --seed`).
    #[arg(long)]
    pub seed: u64,
    /// The flags it was made with.
    #[command(flatten)]
    pub scene: SceneArgs,
    /// The split whose samples are placed again.
    #[arg(long, default_value = "test")]
    pub split: Split,
    /// Hand speeds per sample (midpoints of equal strata of 0.05–0.10 m/s; 2..=64).
    #[arg(long, default_value_t = 8)]
    pub speeds: usize,
    /// Only the split's first N samples (default: all).
    #[arg(long)]
    pub samples: Option<usize>,
    /// Output folder: relabel.jsonl (one line per sample, kept as it goes: a stopped run
    /// continues), ceiling.md, ceiling.json.
    #[arg(long)]
    pub out: PathBuf,
    /// A row of a finished ablation on this dataset (`LOG:ROW[:TRIALS]`, repeatable), split by
    /// whether the speed can change the label; needs the whole test split.
    #[arg(long)]
    pub against: Vec<ponnet_train::ablation::RowSelection>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// `ponnet simulate`.
#[derive(clap::Args, Debug)]
pub struct SimulateArgs {
    /// Output dataset folder (created; one that holds a dataset needs --resume or --force).
    #[arg(long)]
    pub out: PathBuf,
    /// Total samples of the dataset (all shards together).
    #[arg(long, default_value_t = 12_000)]
    pub samples: u64,
    /// Seed: the same seed gives the same bytes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Make only part i of n (0-based), e.g. `--shard 0/4`; add later parts to the same
    /// folder with --resume.
    #[arg(long, default_value = "0/1", value_parser = ponnet_sim::parse_shard)]
    pub shard: (u64, u64),
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Write the exact z-depth instead of a structured-light sensor's (noise,
    /// quantisation, holes on glass, shadows and edges).
    #[arg(long)]
    pub exact_depth: bool,
    /// Fixed split sizes TRAIN,VALID,TEST written into the records (adding up to
    /// --samples), e.g. 3000,1000,2000, or TRAIN,VALID,TEST,MORE_TRAIN with training samples
    /// after the test block (see --grow); default: the seeded 10:1:1 split at read time.
    #[arg(long)]
    pub split: Option<ponnet_data::SplitCounts>,
    /// Continue the dataset in OUT (same options): an interrupted run, or the next
    /// `--shard`; samples already there are skipped, a torn last line is repaired.
    #[arg(long, conflicts_with = "force")]
    pub resume: bool,
    /// Grow the finished dataset in OUT to --samples, keeping every sample and its split:
    /// same seed and options, and a --split with the same first three counts and the new
    /// training samples after the test block (e.g. 30000,2000,2000 grown by
    /// 30000,2000,2000,100000); an interrupted growth continues with --grow or --resume.
    #[arg(long, conflicts_with_all = ["force", "resume"])]
    pub grow: bool,
    /// Replace the dataset in OUT.
    #[arg(long)]
    pub force: bool,
}

/// `ponnet difficulty`.
#[derive(clap::Args, Debug)]
pub struct DifficultyArgs {
    /// Dataset folder.
    #[arg(long)]
    pub data: PathBuf,
}

/// `ponnet validate`.
#[derive(clap::Args, Debug)]
pub struct ValidateArgs {
    /// Dataset folder (with dataset.json and manifest.jsonl).
    #[arg(long)]
    pub data: PathBuf,
    /// Input side the samples are preprocessed to while checking.
    #[arg(long, default_value_t = 64)]
    pub size: usize,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}
