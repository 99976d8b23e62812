//! `ponnet`: the command line of the PonNet library.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use ponnet_data::Split;
use ponnet_device::DeviceChoice;
use ponnet_model::Preset;

mod commands;

/// PonNet: predict damaging collisions of robotic placing from RGB-D.
#[derive(Parser, Debug)]
#[command(name = "ponnet", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `--device`, the same for every command that runs the model.
#[derive(clap::Args, Debug)]
struct DeviceArg {
    /// Device: flex (default CPU), ndarray, wgpu (Burn's adapter choice), wgpu:N (adapter N
    /// of `ponnet devices`), wgpu:vulkan|metal|dx12|gl.
    #[arg(long = "device", default_value = "flex")]
    choice: DeviceChoice,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train a model (paper recipe by default) into a run folder.
    Train {
        /// Dataset folder.
        #[arg(long)]
        data: PathBuf,
        /// Run folder (config, metrics.jsonl, checkpoint.ponnet, best.safetensors, plots, report.md).
        #[arg(long)]
        out: PathBuf,
        /// Model preset: ponnet, type1-rgb … type4, ponnet-types, small, tiny.
        #[arg(long, default_value = "small")]
        preset: Preset,
        /// Epochs (paper: 150).
        #[arg(long)]
        epochs: Option<usize>,
        /// Batch size (paper: 48).
        #[arg(long)]
        batch: Option<usize>,
        /// Input side (overrides the preset's).
        #[arg(long)]
        size: Option<usize>,
        /// Learning rate (paper: 5e-4; > 0 and ≤ 1).
        #[arg(long, allow_negative_numbers = true)]
        lr: Option<f64>,
        #[command(flatten)]
        device: DeviceArg,
        /// Seed of initialisation, data order and augmentation.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// torchvision ResNet weights (.pth or .safetensors) for the backbone.
        #[arg(long)]
        backbone_weights: Option<PathBuf>,
        /// Continue from OUT/checkpoint.ponnet (same options and dataset).
        #[arg(long, conflicts_with = "force")]
        resume: bool,
        /// Start afresh in an OUT that already holds a run (its checkpoint is replaced).
        #[arg(long)]
        force: bool,
        /// Random horizontal flips (normals mirrored with them).
        #[arg(long)]
        flip: bool,
    },
    /// Evaluate a checkpoint on a split: accuracy, confusion matrices, per-type accuracy.
    Evaluate {
        /// Dataset folder.
        #[arg(long)]
        data: PathBuf,
        /// A PonNet checkpoint (e.g. RUN/best.safetensors).
        #[arg(long)]
        checkpoint: PathBuf,
        /// Split: train, valid, test.
        #[arg(long, default_value = "test")]
        split: Split,
        #[command(flatten)]
        device: DeviceArg,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Write the reliability diagram, ROC and PR curves (PNG) into this folder.
        #[arg(long)]
        plots: Option<PathBuf>,
    },
    /// Calibrate p(DC) on the validation split (temperature scaling) and choose the decision
    /// threshold there for a maximum false-negative rate; report both splits, write a new
    /// checkpoint (and OUT.calibration/ with reliability, ROC and PR plots of test).
    Calibrate {
        /// Dataset folder.
        #[arg(long)]
        data: PathBuf,
        /// A PonNet checkpoint (e.g. RUN/best.safetensors).
        #[arg(long)]
        checkpoint: PathBuf,
        /// The calibrated checkpoint to write.
        #[arg(long)]
        out: PathBuf,
        /// Largest share of damaging collisions allowed to be missed on valid.
        #[arg(long, default_value_t = 0.02)]
        max_fnr: f64,
        /// Replace OUT if it exists.
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        device: DeviceArg,
    },
    /// Predict p(DC) for one RGB-D frame, with attention overlays.
    Predict {
        /// A PonNet checkpoint.
        #[arg(long)]
        checkpoint: PathBuf,
        /// RGB image (PNG/JPEG).
        #[arg(long)]
        rgb: PathBuf,
        /// Depth: 16-bit PNG in millimetres.
        #[arg(long)]
        depth: PathBuf,
        /// fx,fy,cx,cy in pixels.
        #[arg(long, allow_hyphen_values = true)]
        intrinsics: String,
        /// Placing area x,y,w,h in whole pixels, inside the frame.
        #[arg(long, allow_hyphen_values = true)]
        roi: String,
        /// Target w,h,l in metres (each > 0 and ≤ 10).
        #[arg(long, allow_hyphen_values = true)]
        target: String,
        /// Camera height in metres (> 0 and ≤ 10).
        #[arg(long, allow_negative_numbers = true)]
        camera_height: f32,
        /// Folder for the overlay PNGs.
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        device: DeviceArg,
    },
    /// The paper's plane-detection baseline: tuned on valid, evaluated on a split.
    Baseline {
        /// Dataset folder.
        #[arg(long)]
        data: PathBuf,
        /// Split: valid or test.
        #[arg(long, default_value = "test")]
        split: Split,
        /// Print one JSON object (same shape as `evaluate --json`).
        #[arg(long)]
        json: bool,
        /// Write debug images (planes coloured, footprint drawn) of the first frames here.
        #[arg(long)]
        debug: Option<PathBuf>,
    },
    /// The paper's Table "results": plane baseline, type1–type4 and PonNet, mean ± std over trials.
    Ablate {
        /// Dataset folder.
        #[arg(long)]
        data: PathBuf,
        /// Output folder (one run per row and trial, table.md, table.json).
        #[arg(long)]
        out: PathBuf,
        /// Trials per row (seeds 0..trials).
        #[arg(long, default_value_t = 5)]
        trials: usize,
        /// `small`: 64² input, few epochs, CPU-sized; `paper`: 224², the paper's recipe.
        #[arg(long, default_value = "small")]
        preset_scale: String,
        /// Epochs per run (default: 4 for small, 150 for paper).
        #[arg(long)]
        epochs: Option<usize>,
        /// Rows to run (comma-separated presets); default: every row of the paper's table.
        #[arg(long, value_delimiter = ',')]
        rows: Vec<Preset>,
        #[command(flatten)]
        device: DeviceArg,
    },
    /// Attention overlays for true/false positives/negatives of the test split.
    Visualize {
        /// Dataset folder.
        #[arg(long)]
        data: PathBuf,
        /// A PonNet checkpoint.
        #[arg(long)]
        checkpoint: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Examples per case.
        #[arg(long, default_value_t = 3)]
        per_case: usize,
        #[command(flatten)]
        device: DeviceArg,
    },
    /// List the devices `--device` accepts, with every wgpu adapter (name, API, kind).
    Devices,
    /// Generate a BILA-12K-like dataset with the physics simulator.
    Simulate {
        /// Output dataset folder (created; one that holds a dataset needs --resume or --force).
        #[arg(long)]
        out: PathBuf,
        /// Total samples of the dataset (all shards together).
        #[arg(long, default_value_t = 12_000)]
        samples: u64,
        /// Seed: the same seed gives the same bytes.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Make only part i of n (0-based), e.g. `--shard 0/4`; add later parts to the same
        /// folder with --resume.
        #[arg(long, default_value = "0/1", value_parser = ponnet_sim::parse_shard)]
        shard: (u64, u64),
        /// Frame width.
        #[arg(long, default_value_t = 640)]
        width: u32,
        /// Frame height.
        #[arg(long, default_value_t = 480)]
        height: u32,
        /// Damaging-collision speed threshold, m/s (> 0 and ≤ 10).
        #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
        v_dc: f32,
        /// Write the exact z-depth instead of a structured-light sensor's (noise,
        /// quantisation, holes on glass, shadows and edges).
        #[arg(long)]
        exact_depth: bool,
        /// Continue the dataset in OUT (same options): an interrupted run, or the next
        /// `--shard`; samples already there are skipped, a torn last line is repaired.
        #[arg(long, conflicts_with = "force")]
        resume: bool,
        /// Replace the dataset in OUT.
        #[arg(long)]
        force: bool,
    },
    /// Write a dataset's difficulty report (`DATA/difficulty.json`): label rates, dropped
    /// scenes, the peak-speed histogram and the test accuracy of reference rules.
    Difficulty {
        /// Dataset folder.
        #[arg(long)]
        data: PathBuf,
    },
    /// Decode every sample of a dataset and report the invalid ones (exit 1 if any).
    Validate {
        /// Dataset folder (with dataset.json and manifest.jsonl).
        #[arg(long)]
        data: PathBuf,
        /// Input side the samples are preprocessed to while checking.
        #[arg(long, default_value_t = 64)]
        size: usize,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Validate { data, size, json } => validate(&data, size, json),
        Command::Difficulty { data } => match write_difficulty(&data) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        },
        Command::Train {
            data,
            out,
            preset,
            epochs,
            batch,
            size,
            lr,
            device,
            seed,
            backbone_weights,
            resume,
            force,
            flip,
        } => commands::train(
            &data,
            &out,
            preset,
            epochs,
            batch,
            size,
            lr,
            &device.choice,
            seed,
            backbone_weights,
            resume,
            force,
            flip,
        ),
        Command::Evaluate {
            data,
            checkpoint,
            split,
            device,
            json,
            plots,
        } => commands::evaluate(
            &data,
            &checkpoint,
            split,
            &device.choice,
            json,
            plots.as_deref(),
        ),
        Command::Calibrate {
            data,
            checkpoint,
            out,
            max_fnr,
            force,
            device,
        } => commands::calibrate(&data, &checkpoint, &out, max_fnr, force, &device.choice),
        Command::Predict {
            checkpoint,
            rgb,
            depth,
            intrinsics,
            roi,
            target,
            camera_height,
            out,
            device,
        } => commands::predict(
            &checkpoint,
            &rgb,
            &depth,
            &intrinsics,
            &roi,
            &target,
            camera_height,
            out.as_deref(),
            &device.choice,
        ),
        Command::Ablate {
            data,
            out,
            trials,
            preset_scale,
            epochs,
            rows,
            device,
        } => commands::ablate(
            &data,
            &out,
            trials,
            &preset_scale,
            epochs,
            &rows,
            &device.choice,
        ),
        Command::Baseline {
            data,
            split,
            json,
            debug,
        } => commands::baseline(&data, split, json, debug.as_deref()),
        Command::Visualize {
            data,
            checkpoint,
            out,
            per_case,
            device,
        } => commands::visualize(&data, &checkpoint, &out, per_case, &device.choice),
        Command::Devices => commands::devices(),
        Command::Simulate {
            out,
            samples,
            seed,
            threads,
            shard,
            width,
            height,
            v_dc,
            exact_depth,
            resume,
            force,
        } => simulate(
            &out,
            samples,
            seed,
            threads,
            shard,
            width,
            height,
            v_dc,
            exact_depth,
            match (resume, force) {
                (true, _) => ponnet_sim::WriteMode::Resume,
                (_, true) => ponnet_sim::WriteMode::Overwrite,
                _ => ponnet_sim::WriteMode::New,
            },
        ),
    }
}

/// Computes the difficulty report of `data`, writes `data/difficulty.json` atomically and
/// prints its summary.
fn write_difficulty(data: &std::path::Path) -> Result<(), String> {
    let total = ponnet_data::Manifest::read_strict(data)
        .map_err(|e| e.to_string())?
        .records
        .len() as u64;
    let bar = ponnet_train::bar(true, 2 * (total / 12), "difficulty");
    let report = ponnet_baseline::difficulty(data, || bar.inc(1)).map_err(|e| e.to_string());
    bar.finish_and_clear();
    let report = report?;
    let path = data.join("difficulty.json");
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    ponnet_resnet::torch_io::write_atomic(&path, |tmp| {
        std::fs::write(tmp, &json).map_err(|e| format!("cannot write {}: {e}", tmp.display()))
    })
    .map_err(|e| format!("{}: {e}", path.display()))?;
    println!("{}", report.report());
    println!("difficulty report: {}", path.display());
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn simulate(
    out: &std::path::Path,
    samples: u64,
    seed: u64,
    threads: Option<usize>,
    shard: (u64, u64),
    width: u32,
    height: u32,
    v_dc: f32,
    exact_depth: bool,
    mode: ponnet_sim::WriteMode,
) -> ExitCode {
    let mut cfg = ponnet_sim::SimConfig {
        width,
        height,
        sensor: if exact_depth {
            ponnet_sim::SensorModel::Exact
        } else {
            ponnet_sim::SensorModel::StructuredLight
        },
        ..Default::default()
    };
    cfg.physics.v_dc = v_dc;
    if threads.is_some_and(|t| !(1..=1024).contains(&t)) {
        eprintln!("error: --threads must be within 1..=1024");
        return ExitCode::from(2);
    }
    let range = ponnet_sim::shard_range(samples, shard);
    let bar = ponnet_train::bar(true, range.end - range.start, "simulate");
    let run = || {
        let mut dc = 0u64;
        ponnet_sim::generate(out, samples, seed, shard, &cfg, mode, |s| {
            dc += s.record.labels.any as u64;
            bar.inc(1);
            bar.set_message(format!(
                "DC {:.0} %",
                100.0 * dc as f64 / bar.position().max(1) as f64
            ));
        })
    };
    let result = match threads {
        Some(t) => match rayon::ThreadPoolBuilder::new().num_threads(t).build() {
            Ok(pool) => pool.install(run),
            Err(e) => {
                eprintln!("error: cannot start {t} threads: {e}");
                return ExitCode::from(2);
            }
        },
        None => run(),
    };
    bar.finish_and_clear();
    match result {
        Ok(summary) => {
            println!("{}", summary.report());
            let have = ponnet_data::Manifest::read_strict(out).map(|m| m.records.len() as u64);
            match have {
                Ok(n) if n == samples => {
                    if let Err(e) = write_difficulty(out) {
                        eprintln!("error: {e}");
                        return ExitCode::FAILURE;
                    }
                }
                Ok(n) => println!(
                    "difficulty report: written when all {samples} samples are in (now {n}; add the other shards with --resume)"
                ),
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::FAILURE;
                }
            }
            println!("dataset: {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            // generate checks the settings first: a bad flag is a usage error.
            match e {
                ponnet_sim::SimError::Config(_) | ponnet_sim::SimError::Shard(_) => {
                    ExitCode::from(2)
                }
                _ => ExitCode::FAILURE,
            }
        }
    }
}

fn validate(data: &std::path::Path, size: usize, json: bool) -> ExitCode {
    if let Err(e) = ponnet_data::preprocess::check_input_size(size) {
        eprintln!("error: --size: {e}");
        return ExitCode::from(2);
    }
    let report = match ponnet_data::validate(data, size) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("report serialises")
        );
    } else {
        for s in &report.invalid {
            println!("invalid: {}", s.message);
        }
        println!(
            "{} samples: {} valid, {} invalid",
            report.total,
            report.valid,
            report.invalid.len()
        );
        for (kind, n) in &report.counts {
            println!("  {kind}: {n}");
        }
    }
    if report.invalid.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
