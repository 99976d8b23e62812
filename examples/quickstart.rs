//! The main job, the README's first command: `cargo run --release --example quickstart`.
//!
//! 1. Simulates a small BILA-12K-like dataset (the embedded default: no download), rendered
//!    at 128×96: the placing area (the ROI) then spans 67–82 pixels, just above the 64×64
//!    the `small` preset consumes (at the benchmark's full 640×480 it spans ~370 pixels, and
//!    the resize to 64×64 threw 97 % of the rendered pixels away).
//! 2. Trains the `small` PonNet preset (64² input) on the CPU.
//! 3. Evaluates the best-validation model on the test split (paper protocol) and the
//!    plane-detection baseline, writes curves, attention overlays and a Markdown report.
//!
//! Every phase reports progress: bars on a terminal, a line every 10 s or 10 % in a log.
//!
//! Environment knobs (a malformed value is an error naming the variable):
//! `PONNET_QUICKSTART_OUT` (default `quickstart-out`), `PONNET_QUICKSTART_SPLIT` (train,
//! valid, test; default [`SPLIT`]), `PONNET_QUICKSTART_EPOCHS` (default [`EPOCHS`]),
//! `PONNET_QUICKSTART_FRAME` (`WIDTHxHEIGHT`, default [`FRAME`]).

use std::path::PathBuf;
use std::str::FromStr;
use std::time::Instant;

use ponnet::Device;
use ponnet::Preset;
use ponnet::data::SplitCounts;
use ponnet::sim::{SimConfig, WriteMode, generate};
use ponnet::train::stats::{RESAMPLES, paired_bootstrap, wilson_interval};
use ponnet::train::{ConsoleProgress, LrSchedule, TrainConfig, TrainOptions, report, train};

/// Train / valid / test samples: 400 test samples give an accuracy interval of about ±4
/// points and a paired comparison with the baseline.
const SPLIT: SplitCounts = SplitCounts {
    train: 1500,
    valid: 400,
    test: 400,
    more_train: 0,
};
/// Epochs over the training split (the best validation epoch came early in longer runs).
const EPOCHS: usize = 2;
/// The learning rate over the run.
const SCHEDULE: LrSchedule = LrSchedule::Constant;
/// Rendered frame size (width, height).
const FRAME: Frame = Frame {
    width: 128,
    height: 96,
};

/// A frame size, `WIDTHxHEIGHT`.
#[derive(Debug, Clone, Copy)]
struct Frame {
    width: u32,
    height: u32,
}

impl FromStr for Frame {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let parse = |v: &str| v.trim().parse::<u32>().ok();
        match s.split_once('x').map(|(w, h)| (parse(w), parse(h))) {
            Some((Some(width), Some(height))) => Ok(Self { width, height }),
            _ => Err(format!("'{s}' is not WIDTHxHEIGHT (e.g. 640x480)")),
        }
    }
}

/// `name`'s value parsed, `default` when it is unset; an error naming it when malformed.
fn env_or<T>(name: &str, default: T) -> Result<T, String>
where
    T: FromStr,
    T::Err: std::fmt::Display,
{
    match std::env::var(name) {
        Err(std::env::VarError::NotPresent) => Ok(default),
        Err(e) => Err(format!("{name}: {e}")),
        Ok(v) => v.parse().map_err(|e| format!("{name}={v}: {e}")),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let t0 = Instant::now();
    let out = PathBuf::from(
        std::env::var("PONNET_QUICKSTART_OUT").unwrap_or_else(|_| "quickstart-out".into()),
    );
    let split: SplitCounts = env_or("PONNET_QUICKSTART_SPLIT", SPLIT)?;
    let epochs: usize = env_or("PONNET_QUICKSTART_EPOCHS", EPOCHS)?;
    let frame: Frame = env_or("PONNET_QUICKSTART_FRAME", FRAME)?;
    let schedule: LrSchedule = env_or("PONNET_QUICKSTART_LR_SCHEDULE", SCHEDULE)?;
    let samples = split.total();
    let data = out.join("data");
    let run = out.join("run");
    println!(
        "quickstart: {samples} simulated scenes at {}x{} (train/valid/test {split}), PonNet `small` \
         (64x64) for {epochs} epochs on the CPU; by default about 4.5 min on 2 cores (README, \
         \"Two commands\", has each phase's time)",
        frame.width, frame.height
    );

    // An interrupted simulation continues where it stopped; a complete one is reused.
    println!("[1/3] simulating into {} …", data.display());
    let bar = ponnet::train::bar(true, samples, "simulate");
    let summary = generate(
        &data,
        samples,
        2026,
        (0, 1),
        &SimConfig {
            width: frame.width,
            height: frame.height,
            split: Some(split),
            ..SimConfig::default()
        },
        WriteMode::Resume,
        |_| bar.inc(1),
    )?;
    bar.finish_and_clear();
    if summary.samples == 0 {
        println!("      reusing the complete dataset");
    } else {
        println!("{}", summary.report());
    }

    println!(
        "[2/3] training the `small` preset (64x64) for {epochs} epochs on Flex ({schedule} learning rate) …"
    );
    let mut cfg = TrainConfig::short_run(Preset::Small.config(), epochs);
    cfg.batch_size = 16;
    cfg.lr_schedule = schedule;
    let device = Device::flex();
    let mut console = ConsoleProgress::new();
    let outcome = train(
        &data,
        &run,
        &cfg,
        &device,
        &TrainOptions {
            resume: true,
            ..Default::default()
        },
        &mut |e| console.show(e),
    );
    console.finish();
    let outcome = outcome?;

    println!(
        "[3/3] evaluating the best-validation model and the plane-detection baseline on the test split …"
    );
    let rep = report::finish(&data, &run, &outcome.state, &device)?;
    let splits = ponnet::data::Splits::open(&data, ponnet::data::DEFAULT_SPLIT_SEED)?;
    // The rule is tuned on valid, then scored on test: progress counts both.
    let scored = splits.records(ponnet::data::Split::Valid).len()
        + splits.records(ponnet::data::Split::Test).len();
    let bar = ponnet::train::bar(true, scored as u64, "baseline");
    let base =
        ponnet::baseline::run_baseline(&splits, ponnet::data::Split::Test, |n| bar.inc(n as u64))?;
    bar.finish_and_clear();
    let mut md = std::fs::read_to_string(run.join("report.md"))?;
    md += &format!(
        "\n## Plane-detection baseline (test)\n\naccuracy {:.3} on {} samples (rule tuned on valid: {:?}; {:.1} ms per frame)\n",
        base.accuracy, base.samples, base.rule, base.ms_per_frame
    );
    std::fs::write(run.join("report.md"), md)?;
    // Paired: the same test samples, PonNet's correctness minus the baseline's.
    let ponnet_right: std::collections::HashMap<&str, bool> = rep
        .predictions
        .iter()
        .map(|p| (p.id.as_str(), p.is_correct()))
        .collect();
    let (a, b): (Vec<f64>, Vec<f64>) = base
        .correct
        .iter()
        .filter_map(|(id, right)| {
            ponnet_right
                .get(id.as_str())
                .map(|p| (*p as u8 as f64, *right as u8 as f64))
        })
        .unzip();
    let paired = paired_bootstrap(&a, &b, RESAMPLES, 0);
    let t = &rep.test;
    let (lo, hi) = wilson_interval(t.perception.m[0][0] + t.perception.m[1][1], t.samples);
    let (blo, bhi) = wilson_interval(
        base.confusion[0][0] + base.confusion[1][1],
        base.samples as u64,
    );
    println!();
    println!(
        "test accuracy {:.3} (95 % CI {lo:.3}–{hi:.3}) on {} samples (majority class {:.3}); best epoch {} (valid {:.3})",
        t.accuracy(),
        t.samples,
        rep.majority_rate,
        rep.best_epoch,
        rep.best_valid_accuracy
    );
    for (name, branch) in [("RGB", &t.rgb), ("depth", &t.depth)] {
        if let Some(c) = branch {
            println!(
                "  {name} branch: test accuracy {:.3} (majority class {:.3})",
                c.accuracy(),
                rep.majority_rate
            );
        }
    }
    println!(
        "plane-detection baseline: test accuracy {:.3} (95 % CI {blo:.3}–{bhi:.3})",
        base.accuracy
    );
    if let Some(d) = paired {
        let verdict = match (d.ci_low > 0.0, d.ci_high < 0.0) {
            (true, _) => "PonNet ahead: the interval excludes 0",
            (_, true) => "PonNet behind: the interval excludes 0",
            _ => "not resolved at this size: the interval includes 0",
        };
        println!(
            "PonNet − baseline: {:+.1} points (paired bootstrap 95 % CI {:+.1} to {:+.1}, p = {:.4}): {verdict}",
            100.0 * d.difference,
            100.0 * d.ci_low,
            100.0 * d.ci_high,
            d.p_value
        );
    }
    print_learning_curve(split.train);
    println!("report:      {}", run.join("report.md").display());
    println!("curves:      {}", run.join("plots").display());
    println!("overlays:    {}", run.join("overlays").display());
    println!("checkpoint:  {}", run.join("best.safetensors").display());
    println!("wall time:   {:.1} min", t0.elapsed().as_secs_f64() / 60.0);
    Ok(())
}

/// The benchmark's learning curve, committed with the results it was measured from.
const CURVE: &str = include_str!("../docs/results/v5-34k/curve.json");

/// Where PonNet passes the plane rule on the benchmark v5 learning curve (docs/results.md),
/// against this run's training-set size: the quickstart's budget is below it.
fn print_learning_curve(train: u64) {
    match serde_json::from_str::<ponnet::train::ablation::LearningCurve>(CURVE) {
        Ok(curve) => {
            println!(
                "learning curve (benchmark v5, {} test samples, docs/results.md); this run trained on {train}:",
                curve.test_samples
            );
            let ponnet = Preset::PonNet.name();
            for (row, recipe) in curve.lines().into_iter().filter(|l| l.0 == ponnet) {
                println!(
                    "  PonNet ({recipe}): {}",
                    curve.crossing(row, recipe).describe()
                );
            }
        }
        Err(e) => println!("learning curve: docs/results/v5-34k/curve.json does not parse ({e})"),
    }
}
