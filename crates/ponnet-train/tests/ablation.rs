//! `ablate` as an experiment: a tiny table (2 rows × 2 trials at 32²) killed part-way,
//! refused without `--resume`, resumed over a torn results line, and equal to the table of
//! an uninterrupted run; a results line of another plan is refused, and the plan key follows
//! the data's bytes, not its files' times.

mod common;

use std::path::Path;

use burn::tensor::Device;
use ponnet_model::Preset;
use ponnet_train::ablation::{Ablation, AblationScale, AblationTable, ablate, log::RESULTS};

use common::simulated_dataset;

/// 72 samples: 60 train, so a trial at batch 16 takes 4 steps per epoch.
fn dataset(dir: &Path) {
    simulated_dataset(dir, 72, 5);
}

fn plan() -> Ablation {
    let rows = vec!["tiny".parse::<Preset>().unwrap(), "ponnet".parse().unwrap()];
    Ablation {
        epochs: Some(2),
        input_size: Some(32),
        ..Ablation::new(rows, 2, AblationScale::Small)
    }
}

fn run(data: &Path, out: &Path, plan: &Ablation) -> Result<(AblationTable, Vec<String>), String> {
    let mut notes = Vec::new();
    let table = ablate(data, out, plan, &Device::flex(), &mut |e| {
        if let ponnet_train::ablation::AblationEvent::Note(n) = e {
            notes.push(n.to_string());
        }
    })
    .map_err(|e| e.to_string())?;
    Ok((table, notes))
}

fn accuracies(t: &AblationTable) -> Vec<(String, Vec<f64>)> {
    t.rows
        .iter()
        .map(|r| (r.row.clone(), r.accuracies.clone()))
        .collect()
}

#[test]
fn a_killed_ablation_resumes_to_the_table_of_an_uninterrupted_one() {
    let data = tempfile::tempdir().unwrap();
    dataset(data.path());
    let out = tempfile::tempdir().unwrap();

    // Killed after 5 training steps (a trial has 4 per epoch).
    let killed = Ablation {
        max_steps: Some(5),
        ..plan()
    };
    let (partial, _) = run(data.path(), out.path(), &killed).unwrap();
    assert_eq!(
        partial.rows.len(),
        1,
        "only the baseline finished: {partial:?}"
    );
    assert_eq!(partial.pending.len(), 4);
    assert!(
        std::fs::read_to_string(out.path().join("table.md"))
            .unwrap()
            .contains("--resume")
    );

    // Rerun without --resume: refused, nothing overwritten.
    let results = out.path().join(RESULTS);
    let before = std::fs::read(&results).unwrap();
    let err = run(data.path(), out.path(), &plan()).unwrap_err();
    assert!(err.contains("--resume") && err.contains(RESULTS), "{err}");
    assert_eq!(std::fs::read(&results).unwrap(), before);

    // A kill while a line was being written leaves a torn tail: cut off, with a note.
    let mut torn = before.clone();
    torn.extend_from_slice(br#"{"plan":{"dataset":"#);
    std::fs::write(&results, torn).unwrap();
    let resume = Ablation {
        resume: true,
        ..plan()
    };
    let (table, notes) = run(data.path(), out.path(), &resume).unwrap();
    assert!(
        notes.iter().any(|n| n.contains("incomplete last line")),
        "{notes:?}"
    );
    assert!(table.pending.is_empty());
    let names: Vec<&str> = table.rows.iter().map(|r| r.row.as_str()).collect();
    assert_eq!(names, ["plane", "tiny", "ponnet"]);
    for r in &table.rows[1..] {
        assert_eq!(r.accuracies.len(), 2, "{}", r.row);
        assert!(r.std.is_some());
    }
    assert!(table.test_samples > 0);
    assert!((0.5..=1.0).contains(&table.majority_rate));
    for r in &table.rows {
        match r.row.as_str() {
            "ponnet" => assert!(r.vs_ponnet.is_none()),
            _ => {
                let t = r.vs_ponnet.expect("compared with PonNet");
                assert!(
                    (0.0..=1.0).contains(&t.p_value) && t.ci_low <= t.ci_high,
                    "{t:?}"
                );
                let ponnet = table.rows.last().unwrap().mean;
                assert!((t.difference - (r.mean - ponnet)).abs() < 1e-9, "{t:?}");
            }
        }
        let total: u64 = r.perception.m.iter().flatten().sum();
        assert_eq!(total as usize, table.test_samples * r.accuracies.len());
    }
    assert!(table.rows[2].rgb.is_some() && table.rows[2].depth.is_some());
    let md = std::fs::read_to_string(out.path().join("table.md")).unwrap();
    assert!(
        md.contains("| tiny |")
            && md.contains("Plane detect.")
            && md.contains("Per collision type")
    );
    let lines = std::fs::read_to_string(&results).unwrap();
    assert_eq!(lines.lines().count(), 5, "baseline + 4 trials, each once");
    // A trial's time counts every epoch of its run, those of the killed process too.
    for line in lines.lines() {
        let r: serde_json::Value = serde_json::from_str(line).unwrap();
        let (row, trial) = (r["row"].as_str().unwrap(), r["trial"].as_u64().unwrap());
        if row == "plane" {
            continue;
        }
        let metrics = out.path().join(format!("{row}-trial{trial}/metrics.jsonl"));
        let epochs: f64 = std::fs::read_to_string(metrics)
            .unwrap()
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["seconds"]
                    .as_f64()
                    .unwrap()
            })
            .sum();
        let seconds = r["seconds"].as_f64().unwrap();
        assert!(
            seconds >= epochs,
            "{row} {trial}: {seconds} s < its epochs' {epochs} s"
        );
    }

    // The same plan without interruption gives the same accuracies.
    let straight = tempfile::tempdir().unwrap();
    let (clean, _) = run(data.path(), straight.path(), &plan()).unwrap();
    assert_eq!(accuracies(&clean), accuracies(&table));

    // A results line of another plan (other epochs) is refused, naming the line.
    let other = lines.replacen("\"epochs\":2", "\"epochs\":3", 1);
    std::fs::write(&results, other).unwrap();
    let err = run(data.path(), out.path(), &resume).unwrap_err();
    assert!(
        err.contains("line 1") && err.contains("another plan"),
        "{err}"
    );
}

#[test]
fn the_plan_key_follows_the_data_s_bytes_not_its_files_times() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    simulated_dataset(a.path(), 12, 9);
    simulated_dataset(b.path(), 12, 9);
    let key = |dir: &Path| {
        let splits = ponnet_data::Splits::open(dir, ponnet_train::SPLIT_SEED).unwrap();
        ponnet_train::ablation::plan_key(&splits, &plan()).unwrap()
    };
    let fast = |dir: &Path| {
        let splits = ponnet_data::Splits::open(dir, ponnet_train::SPLIT_SEED).unwrap();
        ponnet_data::dataset_fingerprint(&splits).unwrap()
    };
    // Another modification time on one image of the second copy (set, so that the two
    // copies' times differ on any file system's resolution).
    let splits = ponnet_data::Splits::open(b.path(), ponnet_train::SPLIT_SEED).unwrap();
    let (_, record) = &splits.records(ponnet_data::Split::Test)[0];
    let then = std::time::UNIX_EPOCH + std::time::Duration::from_secs(1_000_000);
    let file = std::fs::File::options()
        .write(true)
        .open(b.path().join(&record.rgb));
    file.unwrap().set_modified(then).unwrap();
    assert_ne!(
        fast(a.path()),
        fast(b.path()),
        "the cache's key reads the times"
    );
    assert_eq!(key(a.path()), key(b.path()), "the same data made again");
    // One byte of one depth image changed, its length and every record kept.
    let path = b.path().join(&record.depth);
    let mut bytes = std::fs::read(&path).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&path, bytes).unwrap();
    assert_ne!(key(a.path()), key(b.path()), "a changed byte");
}
