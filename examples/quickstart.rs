//! The main job, the README's first command: `cargo run --release --example quickstart`.
//!
//! 1. Simulates a small BILA-12K-like dataset (the embedded default: no download).
//! 2. Trains the `small` PonNet preset (64² input) on the CPU for a few minutes.
//! 3. Evaluates the best-validation model on the test split (paper protocol) and the
//!    plane-detection baseline, writes curves, attention overlays and a Markdown report.
//!
//! The dataset is split 1,000 / 400 / 400 (train / valid / test): enough test samples for an
//! accuracy interval of about ±4 points and a paired comparison with the baseline.
//!
//! Environment knobs: `PONNET_QUICKSTART_OUT` (default `quickstart-out`),
//! `PONNET_QUICKSTART_SPLIT` (default `1000,400,400`), `PONNET_QUICKSTART_EPOCHS` (default 6).

use std::path::PathBuf;
use std::time::Instant;

use ponnet::Device;
use ponnet::PonNetConfig;
use ponnet::data::SplitCounts;
use ponnet::sim::{SimConfig, WriteMode, generate};
use ponnet::train::stats::{RESAMPLES, paired_bootstrap, wilson_interval};
use ponnet::train::{ConsoleProgress, TrainConfig, TrainOptions, report, train};

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let t0 = Instant::now();
    let out = PathBuf::from(
        std::env::var("PONNET_QUICKSTART_OUT").unwrap_or_else(|_| "quickstart-out".into()),
    );
    let split: SplitCounts = env_or(
        "PONNET_QUICKSTART_SPLIT",
        SplitCounts {
            train: 1000,
            valid: 400,
            test: 400,
        },
    );
    let samples = split.total();
    let epochs: usize = env_or("PONNET_QUICKSTART_EPOCHS", 6);
    let data = out.join("data");
    let run = out.join("run");

    // An interrupted simulation continues where it stopped; a complete one is reused.
    println!(
        "[1/3] simulating {samples} placing scenes at 640x480 (train/valid/test {split}) into {} …",
        data.display()
    );
    let bar = ponnet::train::bar(true, samples, "simulate");
    let summary = generate(
        &data,
        samples,
        2026,
        (0, 1),
        &SimConfig {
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

    println!("[2/3] training the `small` preset (64x64) for {epochs} epochs on Flex …");
    let mut cfg = TrainConfig::short_run(PonNetConfig::preset("small").expect("preset"), epochs);
    cfg.batch_size = 16;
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
    let base = ponnet::baseline::run_baseline(&splits, ponnet::data::Split::Test, |_| {})?;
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
        println!(
            "PonNet − baseline: {:+.1} points (paired bootstrap 95 % CI {:+.1} to {:+.1}, p = {:.4})",
            100.0 * d.difference,
            100.0 * d.ci_low,
            100.0 * d.ci_high,
            d.p_value
        );
    }
    println!("report:      {}", run.join("report.md").display());
    println!("curves:      {}", run.join("plots").display());
    println!("overlays:    {}", run.join("overlays").display());
    println!("checkpoint:  {}", run.join("best.safetensors").display());
    println!("wall time:   {:.1} min", t0.elapsed().as_secs_f64() / 60.0);
    Ok(())
}
