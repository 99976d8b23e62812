//! `ponnet`: the command line of the PonNet library.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod args;
mod ceiling;
mod commands;
mod error;

use args::*;
use error::CliError;

/// PonNet: predict damaging collisions of robotic placing from RGB-D.
#[derive(Parser, Debug)]
#[command(name = "ponnet", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train a model (paper recipe by default) into a run folder.
    Train(TrainArgs),
    /// Evaluate a checkpoint on a split: accuracy, confusion matrices, per-type accuracy.
    Evaluate(EvaluateArgs),
    /// Calibrate p(DC) on the validation split (temperature scaling) and choose the decision
    /// threshold there for a maximum false-negative rate; report both splits, write a new
    /// checkpoint (and OUT.calibration/ with reliability, ROC and PR plots of test).
    Calibrate(CalibrateArgs),
    /// Predict p(DC) for one RGB-D frame, with attention overlays.
    Predict(PredictArgs),
    /// Rank candidate placing areas of one frame by p(DC) (one batched forward), lowest
    /// risk first, with a risk heat map over the frame.
    Rank(RankArgs),
    /// The paper's plane-detection baseline: tuned on valid, evaluated on a split.
    Baseline(BaselineArgs),
    /// The paper's Table "results": plane baseline, type1–type4 and PonNet, mean ± std over trials.
    Ablate(AblateArgs),
    /// A learning curve from ablations that differ in --train-samples, a line per row and
    /// recipe: OUT/curve.md, curve.json and curve.png (test accuracy against training
    /// samples, with intervals).
    Curve(CurveArgs),
    /// A row of one ablation against a row of another (another input size, warm-up or
    /// training-set size) on the same test samples: both means, the paired bootstrap
    /// difference a − b with its 95 % interval and p-value.
    Compare(CompareArgs),
    /// Attention overlays for true/false positives/negatives of the test split.
    Visualize(VisualizeArgs),
    /// Attention measured against the simulator's damaging contacts on DC samples: pointing
    /// game and mass on the involved bodies (att_r, att_d, centre prior, uniform map),
    /// deletion / insertion curves, overlays with the involved bodies outlined.
    AttentionEval(AttentionEvalArgs),
    /// List the devices `--device` accepts, with every wgpu adapter (name, API, kind).
    Devices,
    /// Generate a BILA-12K-like dataset with the physics simulator.
    Simulate(SimulateArgs),
    /// The label's spread over what no pixel shows: each sample of a simulated split placed
    /// again at a grid of hand speeds; the share whose label the speed changes, the Bayes
    /// accuracy given the settled scene (a ceiling for any model of the frame), and rows of
    /// finished ablations split by it.
    Ceiling(CeilingArgs),
    /// Write a dataset's difficulty report (`DATA/difficulty.json`): label rates, dropped
    /// scenes, the peak-speed histogram and the test accuracy of reference rules.
    Difficulty(DifficultyArgs),
    /// Decode every sample of a dataset and report the invalid ones (exit 1 if any).
    Validate(ValidateArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    error::exit(match &cli.command {
        Command::Validate(a) => validate(a),
        Command::Difficulty(a) => {
            ponnet_data::Splits::open(&a.data, ponnet_data::DEFAULT_SPLIT_SEED)
                .map_err(CliError::from)
                .and_then(|splits| write_difficulty(&splits))
        }
        Command::Train(a) => commands::train(a),
        Command::Evaluate(a) => commands::evaluate(a),
        Command::Calibrate(a) => commands::calibrate(a),
        Command::Predict(a) => commands::predict(a),
        Command::Rank(a) => commands::rank(a),
        Command::Ablate(a) => commands::ablate(a),
        Command::Baseline(a) => commands::baseline(a),
        Command::Curve(a) => commands::curve(a),
        Command::Compare(a) => commands::compare(a),
        Command::Visualize(a) => commands::visualize(a),
        Command::AttentionEval(a) => commands::attention_eval(a),
        Command::Devices => commands::devices(),
        Command::Simulate(a) => simulate(a),
        Command::Ceiling(a) => ceiling::ceiling(a),
    })
}

/// Computes the difficulty report of `data`, writes `data/difficulty.json` atomically and
/// prints its summary.
fn write_difficulty(splits: &ponnet_data::Splits) -> Result<(), CliError> {
    let data = splits.root();
    let frames = ponnet_baseline::frames_read(splits);
    let bar = ponnet_train::bar(true, frames as u64, "difficulty");
    let report = ponnet_baseline::difficulty(splits, || bar.inc(1));
    bar.finish_and_clear();
    let report = report?;
    let path = data.join("difficulty.json");
    let json =
        serde_json::to_string_pretty(&report).map_err(CliError::json("difficulty report"))?;
    ponnet_fs::write_bytes_atomic(&path, &json)?;
    println!("{}", report.report());
    println!("difficulty report: {}", path.display());
    Ok(())
}

fn simulate(a: &SimulateArgs) -> Result<(), CliError> {
    let mode = match (a.resume, a.force) {
        (true, _) => ponnet_sim::WriteMode::Resume,
        (_, true) => ponnet_sim::WriteMode::Overwrite,
        _ => ponnet_sim::WriteMode::New,
    };
    let cfg = sim_config(a);
    let range = ponnet_sim::shard_range(a.samples, a.shard);
    let bar = ponnet_train::bar(true, range.end - range.start, "simulate");
    let run = || {
        // The DC share of the samples made by this run; the bar counts the resumed ones too.
        let (mut made, mut dc) = (0u64, 0u64);
        let progress = |p: ponnet_sim::SimProgress| {
            made += 1;
            dc += p.sample.record.labels.any as u64;
            bar.set_message(format!("DC {:.0} %", 100.0 * dc as f64 / made as f64));
            bar.set_position(p.done);
        };
        if a.grow {
            ponnet_sim::grow(&a.out, a.samples, a.seed, a.shard, &cfg, progress)
        } else {
            ponnet_sim::generate(&a.out, a.samples, a.seed, a.shard, &cfg, mode, progress)
        }
    };
    let result = with_threads(a.threads, run);
    bar.finish_and_clear();
    let result = result?;
    // generate checks the settings first: a bad flag is a usage error (CliError::exit_code).
    println!("{}", result?.report());
    finish_dataset(&a.out, a.samples)
}

/// Runs `run` on `threads` worker threads (`--threads`, 1..=1024), or rayon's default pool.
fn with_threads<T: Send>(
    threads: Option<usize>,
    run: impl FnOnce() -> T + Send,
) -> Result<T, CliError> {
    match threads {
        Some(t) if !(1..=1024).contains(&t) => Err(CliError::Flag {
            flag: "--threads",
            value: t.to_string(),
            rule: "must be within 1..=1024",
        }),
        Some(t) => match rayon::ThreadPoolBuilder::new().num_threads(t).build() {
            Ok(pool) => Ok(pool.install(run)),
            Err(e) => Err(CliError::flag("--threads")(e)),
        },
        None => Ok(run()),
    }
}

/// The simulator's settings from the flags.
fn sim_config(a: &SimulateArgs) -> ponnet_sim::SimConfig {
    ponnet_sim::SimConfig {
        sensor: if a.exact_depth {
            ponnet_sim::SensorModel::Exact
        } else {
            ponnet_sim::SensorModel::StructuredLight
        },
        split: a.split,
        ..a.scene.config()
    }
}

/// After a shard: the difficulty report once all `samples` are in, else how many are.
fn finish_dataset(out: &std::path::Path, samples: u64) -> Result<(), CliError> {
    let splits = ponnet_data::Splits::open(out, ponnet_data::DEFAULT_SPLIT_SEED)?;
    let n = splits.manifest().records.len() as u64;
    if n == samples {
        write_difficulty(&splits)?;
    } else {
        println!(
            "difficulty report: written when all {samples} samples are in (now {n}; add the other shards with --resume)"
        );
    }
    println!("dataset: {}", out.display());
    Ok(())
}

fn validate(a: &ValidateArgs) -> Result<(), CliError> {
    let &ValidateArgs {
        ref data,
        size,
        json,
    } = a;
    ponnet_data::preprocess::check_input_size(size).map_err(CliError::flag("--size"))?;
    // A folder that holds no dataset is a wrong --data: a usage error.
    let report = ponnet_data::validate(data, size).map_err(CliError::flag("--data"))?;
    if json {
        let text =
            serde_json::to_string_pretty(&report).map_err(CliError::json("validation report"))?;
        println!("{text}");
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
    if report.total == 0 {
        // A dataset without samples is valid for nothing: no split can train or score.
        let manifest = data.join(ponnet_data::format::MANIFEST);
        return Err(CliError::EmptyManifest(manifest));
    }
    if !report.invalid.is_empty() {
        return Err(CliError::InvalidSamples {
            invalid: report.invalid.len(),
            total: report.total,
        });
    }
    Ok(())
}
