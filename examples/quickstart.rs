//! The main job, the README's first command: `cargo run --release --example quickstart`.
//!
//! 1. Simulates a small BILA-12K-like dataset (the embedded default: no download).
//! 2. Trains the `small` PonNet preset (64² input) on the CPU for a few minutes.
//! 3. Evaluates the best-validation model on the test split (paper protocol) and the
//!    plane-detection baseline, writes curves, attention overlays and a Markdown report.
//!
//! Environment knobs: `PONNET_QUICKSTART_OUT` (default `quickstart-out`),
//! `PONNET_QUICKSTART_SAMPLES` (default 960), `PONNET_QUICKSTART_EPOCHS` (default 6).

use std::path::PathBuf;
use std::time::Instant;

use ponnet::Device;
use ponnet::PonNetConfig;
use ponnet::sim::{SimConfig, WriteMode, generate};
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
    let samples: u64 = env_or("PONNET_QUICKSTART_SAMPLES", 960);
    let epochs: usize = env_or("PONNET_QUICKSTART_EPOCHS", 6);
    let data = out.join("data");
    let run = out.join("run");

    // An interrupted simulation continues where it stopped; a complete one is reused.
    println!(
        "[1/3] simulating {samples} placing scenes at 640x480 into {} …",
        data.display()
    );
    let bar = ponnet::train::bar(true, samples, "simulate");
    let summary = generate(
        &data,
        samples,
        2026,
        (0, 1),
        &SimConfig::default(),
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
    println!();
    println!(
        "test accuracy {:.3} on {} samples (majority class {:.3}); best epoch {} (valid {:.3})",
        rep.test.accuracy(),
        rep.test.samples,
        rep.majority_rate,
        rep.best_epoch,
        rep.best_valid_accuracy
    );
    println!(
        "plane-detection baseline: test accuracy {:.3}",
        base.accuracy
    );
    println!("report:      {}", run.join("report.md").display());
    println!("curves:      {}", run.join("plots").display());
    println!("overlays:    {}", run.join("overlays").display());
    println!("checkpoint:  {}", run.join("best.safetensors").display());
    println!("wall time:   {:.1} min", t0.elapsed().as_secs_f64() / 60.0);
    Ok(())
}
