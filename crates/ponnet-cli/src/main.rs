//! `ponnet`: the command line of the PonNet library.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use ponnet_data::Split;

mod args;
mod commands;

use args::*;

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
    /// A learning curve from ablations that differ in --train-samples: OUT/curve.md,
    /// curve.json and curve.png (test accuracy against training samples, with intervals).
    Curve(CurveArgs),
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
    /// Write a dataset's difficulty report (`DATA/difficulty.json`): label rates, dropped
    /// scenes, the peak-speed histogram and the test accuracy of reference rules.
    Difficulty(DifficultyArgs),
    /// Decode every sample of a dataset and report the invalid ones (exit 1 if any).
    Validate(ValidateArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match &cli.command {
        Command::Validate(a) => validate(a),
        Command::Difficulty(a) => {
            match ponnet_data::Splits::open(&a.data, ponnet_data::DEFAULT_SPLIT_SEED)
                .map_err(|e| e.to_string())
                .and_then(|splits| write_difficulty(&splits))
            {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Train(a) => commands::train(a),
        Command::Evaluate(a) => commands::evaluate(a),
        Command::Calibrate(a) => commands::calibrate(a),
        Command::Predict(a) => commands::predict(a),
        Command::Rank(a) => commands::rank(a),
        Command::Ablate(a) => commands::ablate(a),
        Command::Baseline(a) => commands::baseline(a),
        Command::Curve(a) => commands::curve(a),
        Command::Visualize(a) => commands::visualize(a),
        Command::AttentionEval(a) => commands::attention_eval(a),
        Command::Devices => commands::devices(),
        Command::Simulate(a) => simulate(a),
    }
}

/// Computes the difficulty report of `data`, writes `data/difficulty.json` atomically and
/// prints its summary.
fn write_difficulty(splits: &ponnet_data::Splits) -> Result<(), String> {
    let data = splits.root();
    let scored = splits.records(Split::Valid).len() + splits.records(Split::Test).len();
    let bar = ponnet_train::bar(true, scored as u64, "difficulty");
    let report = ponnet_baseline::difficulty(splits, || bar.inc(1)).map_err(|e| e.to_string());
    bar.finish_and_clear();
    let report = report?;
    let path = data.join("difficulty.json");
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    ponnet_fs::write_bytes_atomic(&path, &json)?;
    println!("{}", report.report());
    println!("difficulty report: {}", path.display());
    Ok(())
}

fn simulate(a: &SimulateArgs) -> ExitCode {
    let mode = match (a.resume, a.force) {
        (true, _) => ponnet_sim::WriteMode::Resume,
        (_, true) => ponnet_sim::WriteMode::Overwrite,
        _ => ponnet_sim::WriteMode::New,
    };
    if a.threads.is_some_and(|t| !(1..=1024).contains(&t)) {
        eprintln!("error: --threads must be within 1..=1024");
        return ExitCode::from(2);
    }
    let cfg = sim_config(a);
    let range = ponnet_sim::shard_range(a.samples, a.shard);
    let bar = ponnet_train::bar(true, range.end - range.start, "simulate");
    let run = || {
        let mut dc = 0u64;
        ponnet_sim::generate(&a.out, a.samples, a.seed, a.shard, &cfg, mode, |s| {
            dc += s.record.labels.any as u64;
            bar.inc(1);
            bar.set_message(format!(
                "DC {:.0} %",
                100.0 * dc as f64 / bar.position().max(1) as f64
            ));
        })
    };
    let result = match a.threads {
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
            finish_dataset(&a.out, a.samples)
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

/// The simulator's settings from the flags.
fn sim_config(a: &SimulateArgs) -> ponnet_sim::SimConfig {
    let mut cfg = ponnet_sim::SimConfig {
        width: a.width,
        height: a.height,
        sensor: if a.exact_depth {
            ponnet_sim::SensorModel::Exact
        } else {
            ponnet_sim::SensorModel::StructuredLight
        },
        split: a.split,
        ..Default::default()
    };
    cfg.physics.v_dc = a.v_dc;
    cfg
}

/// After a shard: the difficulty report once all `samples` are in, else how many are.
fn finish_dataset(out: &std::path::Path, samples: u64) -> ExitCode {
    let splits = ponnet_data::Splits::open(out, ponnet_data::DEFAULT_SPLIT_SEED);
    match splits.map(|s| (s.manifest().records.len() as u64, s)) {
        Ok((n, splits)) if n == samples => {
            if let Err(e) = write_difficulty(&splits) {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
        }
        Ok((n, _)) => println!(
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

fn validate(a: &ValidateArgs) -> ExitCode {
    let &ValidateArgs {
        ref data,
        size,
        json,
    } = a;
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
    if report.total == 0 {
        // A dataset without samples is valid for nothing: no split can train or score.
        eprintln!(
            "error: {}: the manifest lists no samples",
            data.join(ponnet_data::format::MANIFEST).display()
        );
        return ExitCode::FAILURE;
    }
    if report.invalid.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
