//! Growing a finished dataset in place: the grown dataset is the one a single run of the
//! larger size makes, its first training samples, valid and test stay as they were, and
//! every dataset it cannot grow without moving a sample is refused with the rule.

use std::path::Path;

use ponnet_domain::{Split, SplitCounts, Splits};
use ponnet_sim::{SimConfig, SimError, WriteMode, generate, grow};

const SEED: u64 = 9;

fn cfg(split: &str) -> SimConfig {
    SimConfig {
        width: 48,
        height: 36,
        split: Some(split.parse().unwrap()),
        ..SimConfig::default()
    }
}

fn made(dir: &Path, total: u64, split: &str) {
    generate(
        dir,
        total,
        SEED,
        (0, 1),
        &cfg(split),
        WriteMode::New,
        |_| {},
    )
    .unwrap();
}

fn ids(dir: &Path, split: Split) -> Vec<String> {
    let splits = Splits::open(dir, 0).unwrap();
    splits
        .records(split)
        .iter()
        .map(|(_, r)| r.id.clone())
        .collect()
}

/// The cheap and the content fingerprint of the dataset cut to its first 4 training samples.
fn cut_keys(dir: &Path) -> (u64, u64) {
    let mut splits = Splits::open(dir, 0).unwrap();
    splits.limit_train(Some(4)).unwrap();
    (
        ponnet_data::dataset_fingerprint(&splits).unwrap(),
        ponnet_data::dataset_content_fingerprint(&splits).unwrap(),
    )
}

fn read(dir: &Path, rel: &str) -> Vec<u8> {
    std::fs::read(dir.join(rel)).unwrap()
}

#[test]
fn a_grown_dataset_is_the_larger_one_made_at_once() {
    let (grown, whole) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    made(grown.path(), 8, "4,2,2");
    let (valid, test) = (
        ids(grown.path(), Split::Valid),
        ids(grown.path(), Split::Test),
    );
    let keys_before = cut_keys(grown.path());
    // In two parts, the first of which only rewrites dataset.json (its samples are all in),
    // each killed while writing a line: an interrupted growth goes on with the same command.
    for part in [(0, 2), (1, 2)] {
        grow(grown.path(), 12, SEED, part, &cfg("4,2,2,4"), |_| {}).unwrap();
        // A kill in the middle of a manifest line: the next growth repairs it.
        let mut manifest = std::fs::OpenOptions::new()
            .append(true)
            .open(grown.path().join("manifest.jsonl"))
            .unwrap();
        std::io::Write::write_all(&mut manifest, b"{\"id\":\"0000").unwrap();
    }
    grow(grown.path(), 12, SEED, (1, 2), &cfg("4,2,2,4"), |_| {}).unwrap();
    made(whole.path(), 12, "4,2,2,4");
    for rel in [
        "dataset.json",
        "manifest.jsonl",
        "rgb/000010.png",
        "depth/000011.png",
    ] {
        assert_eq!(read(grown.path(), rel), read(whole.path(), rel), "{rel}");
    }
    assert_eq!(ids(grown.path(), Split::Valid), valid);
    assert_eq!(ids(grown.path(), Split::Test), test);
    let train = ids(grown.path(), Split::Train);
    let expected: Vec<String> = [0, 1, 2, 3, 8, 9, 10, 11]
        .map(ponnet_sim::sample_id)
        .to_vec();
    assert_eq!(
        train, expected,
        "the new training samples come after the first ones"
    );
    assert_eq!(
        cut_keys(grown.path()),
        keys_before,
        "the first four training samples' fingerprints (what runs and ablation logs are keyed on)"
    );
    // Growing what is already that size is a resume that writes nothing.
    let again = grow(grown.path(), 12, SEED, (0, 1), &cfg("4,2,2,4"), |_| {}).unwrap();
    assert_eq!(again.samples, 0);
}

#[test]
fn only_a_finished_dataset_of_the_same_settings_and_splits_grows() {
    let dir = tempfile::tempdir().unwrap();
    made(dir.path(), 8, "4,2,2");
    let refused = |total, split: Option<&str>, seed| {
        let cfg = SimConfig {
            split: split.map(|s| s.parse::<SplitCounts>().unwrap()),
            ..cfg("4,2,2")
        };
        grow(dir.path(), total, seed, (0, 1), &cfg, |_| {}).unwrap_err()
    };
    let moved = refused(12, Some("5,1,2,4"), SEED);
    assert!(
        matches!(&moved, SimError::Mismatch { id, rule } if id == "000004" && rule.contains("valid") && rule.contains("train")),
        "{moved}"
    );
    let seeded = refused(12, None, SEED).to_string();
    assert!(seeded.contains("--split"), "{seeded}");
    let smaller = refused(6, Some("4,1,1"), SEED).to_string();
    assert!(smaller.contains("8 samples already"), "{smaller}");
    let other_seed = refused(12, Some("4,2,2,4"), SEED + 1).to_string();
    assert!(
        other_seed.contains("seed 9") && other_seed.contains("seed 10"),
        "{other_seed}"
    );
    // Nothing was changed by the refusals.
    let info = read(dir.path(), "dataset.json");
    assert!(String::from_utf8(info).unwrap().contains("8 samples"));

    let unfinished = tempfile::tempdir().unwrap();
    let c = cfg("4,2,2");
    generate(
        unfinished.path(),
        8,
        SEED,
        (1, 2),
        &c,
        WriteMode::New,
        |_| {},
    )
    .unwrap();
    let e = grow(unfinished.path(), 12, SEED, (0, 1), &cfg("4,2,2,4"), |_| {}).unwrap_err();
    assert!(
        matches!(&e, SimError::Mismatch { rule, .. } if rule.contains("finished")),
        "{e}"
    );
}

#[test]
fn split_counts_read_a_training_block_after_the_test_block() {
    let c: SplitCounts = "3,1,2,4".parse().unwrap();
    assert_eq!((c.total(), c.to_string()), (10, "3,1,2,4".to_string()));
    let seq: Vec<Split> = (0..10).map(|i| c.split_of(i)).collect();
    use Split::{Test, Train, Valid};
    assert_eq!(
        seq,
        [
            Train, Train, Train, Valid, Test, Test, Train, Train, Train, Train
        ]
    );
    let three: SplitCounts = "3,1,2".parse().unwrap();
    assert_eq!(
        (three.more_train, three.to_string()),
        (0, "3,1,2".to_string())
    );
    // The counts of a dataset's first samples: what a smaller dataset made with them holds.
    assert_eq!(c.first(10), Some(c));
    assert_eq!(c.first(8).map(|f| f.to_string()), Some("3,1,2,2".into()));
    assert_eq!(c.first(6), Some(three));
    assert_eq!((c.first(5), c.first(11)), (None, None));
    for bad in ["3,1,2,0", "3,1,2,4,5", "3,1"] {
        let e = bad.parse::<SplitCounts>().unwrap_err().to_string();
        assert!(e.contains("MORE_TRAIN"), "{bad}: {e}");
    }
}
