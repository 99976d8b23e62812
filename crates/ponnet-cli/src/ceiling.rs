//! `ponnet ceiling`: a simulated split placed again at a grid of hand speeds, the label's
//! spread over what no pixel shows, and finished ablation rows split by it.

use ponnet_data::{SampleRecord, Split, Splits};
use ponnet_sim::{AgainstCeiling, LabelCeiling};

use crate::args::CeilingArgs;
use crate::error::CliError;

/// Runs the command: checks the `--against` rows first (they read the data's bytes), then
/// places each sample again (resuming `OUT/relabel.jsonl`), writes `OUT/ceiling.{md,json}`
/// and prints the Markdown.
pub fn ceiling(a: &CeilingArgs) -> Result<(), CliError> {
    if !(2..=64).contains(&a.speeds) {
        return Err(CliError::Flag {
            flag: "--speeds",
            value: a.speeds.to_string(),
            rule: "must be within 2..=64",
        });
    }
    if a.samples == Some(0) {
        return Err(CliError::Flag {
            flag: "--samples",
            value: "0".into(),
            rule: "must be at least 1",
        });
    }
    let splits = Splits::open(&a.data, ponnet_train::SPLIT_SEED)?;
    let all = splits.require(a.split, "the ceiling places its samples again")?;
    let n = a.samples.map_or(all.len(), |k| k.min(all.len()));
    if !a.against.is_empty() && (a.split != Split::Test || n != all.len()) {
        return Err(CliError::Flag {
            flag: "--against",
            value: a.against[0].to_string(),
            rule: "a row is scored on the whole test split: leave out --samples and --split",
        });
    }
    let rows: Vec<_> = a
        .against
        .iter()
        .zip(ponnet_train::ablation::per_sample_on(&a.against, &splits)?)
        .map(|(s, (_, accuracy))| (s, accuracy))
        .collect();
    let cfg = a.scene.config();
    cfg.check()?;
    ponnet_fs::create_dir_all(&a.out)?;
    let records: Vec<&SampleRecord> = all[..n].iter().map(|(_, r)| r).collect();
    let grid = ponnet_sim::speed_grid(a.speeds);
    let log = a.out.join("relabel.jsonl");
    let bar = ponnet_train::bar(true, n as u64, "ceiling");
    let samples = crate::with_threads(a.threads, || {
        ponnet_sim::relabel_into(&log, a.seed, &records, &cfg, &grid, |k| bar.inc(k as u64))
    });
    bar.finish_and_clear();
    let samples = samples??;
    let ceiling = LabelCeiling::of(&samples);
    let against: Vec<AgainstCeiling> = rows
        .iter()
        .map(|(s, acc)| AgainstCeiling::of(&s.to_string(), &samples, acc))
        .collect();
    let md = ponnet_sim::ceiling::markdown(&ceiling, &against);
    let json = serde_json::json!({
        "data": a.data,
        "seed": a.seed,
        "split": a.split.to_string(),
        "speeds": grid,
        "ceiling": ceiling,
        "against": against,
    });
    let json = serde_json::to_string_pretty(&json).map_err(CliError::json("ceiling report"))?;
    ponnet_fs::write_bytes_atomic(&a.out.join("ceiling.md"), &md)?;
    ponnet_fs::write_bytes_atomic(&a.out.join("ceiling.json"), json)?;
    print!("{md}");
    eprintln!(
        "wrote {}/ceiling.{{md,json}} and relabel.jsonl",
        a.out.display()
    );
    Ok(())
}
