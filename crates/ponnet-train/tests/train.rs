//! Training end to end on a tiny simulated dataset: artefacts, kill-and-resume with the
//! same data order, determinism, and clear checkpoint errors.

mod common;

use burn::data::dataset::Dataset;
use burn::tensor::Device;
use common::{one_training_at_a_time, tiny_dataset};
use ponnet_model::Preset;
use ponnet_train::*;

/// The train and valid metrics of each epoch (what two equivalent runs must share; the
/// wall-clock seconds differ).
fn metrics(history: &[EpochRecord]) -> Vec<(&SplitMetrics, &SplitMetrics)> {
    history.iter().map(|r| (&r.train, &r.valid)).collect()
}

/// [`train`] with the default options and no progress reports.
fn train_quietly(
    data: &std::path::Path,
    run: &std::path::Path,
    cfg: &TrainConfig,
    device: &Device,
) -> Result<TrainOutcome, TrainError> {
    train(
        data,
        run,
        cfg,
        device,
        &TrainOptions::default(),
        &mut |_| {},
    )
}

fn tiny_config() -> TrainConfig {
    TrainConfig {
        model: Preset::Tiny.config(),
        epochs: 2,
        batch_size: 8,
        learning_rate: 1e-3,
        beta_1: 0.9,
        beta_2: 0.999,
        seed: 3,
        flip: true,
        cache: true,
        bn_recalibration_batches: 2,
        train_samples: None,
        // Into the second epoch (5 steps each), then the cosine: the kill-and-resume test
        // below checks that a resumed run continues the schedule where the killed one
        // stopped.
        warmup_steps: 6,
        lr_schedule: LrSchedule::Cosine,
    }
}

#[test]
fn train_samples_cuts_the_train_split_only_and_names_the_flag_when_too_many() {
    let _serial = one_training_at_a_time();
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    let device = Device::flex();
    let cfg = TrainConfig {
        epochs: 1,
        train_samples: Some(12),
        ..tiny_config()
    };
    let run = tempfile::tempdir().unwrap();
    let out = train_quietly(data.path(), run.path(), &cfg, &device).unwrap();
    let epoch = &out.state.history[0];
    assert_eq!(epoch.train.samples, 12);
    let whole = open_split(data.path(), ponnet_data::Split::Valid, 32, None).unwrap();
    assert_eq!(
        epoch.valid.samples,
        whole.len() as u64,
        "valid is never cut"
    );

    let too_many = TrainConfig {
        train_samples: Some(1000),
        ..cfg.clone()
    };
    let other = tempfile::tempdir().unwrap();
    let err = train_quietly(data.path(), other.path(), &too_many, &device)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("--train-samples 1000") && err.contains("manifest.jsonl"),
        "{err}"
    );
    let zero = TrainConfig {
        train_samples: Some(0),
        ..cfg
    };
    assert!(
        zero.check()
            .unwrap_err()
            .to_string()
            .contains("--train-samples")
    );
}

/// Attention supervision (`lambda_attention` > 0): a run trains on the simulator's masks,
/// the run's cache keeps each sample's involved cells as decoding gives them, and a dataset
/// without masks is refused before any training, naming the sample and the setting.
#[test]
fn supervised_attention_trains_on_masks_and_refuses_data_without_them() {
    let _serial = one_training_at_a_time();
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    let device = Device::flex();
    let cfg = TrainConfig {
        model: Preset::Tiny.config().with_lambda_attention(1.0),
        epochs: 1,
        ..tiny_config()
    };
    let run = tempfile::tempdir().unwrap();
    let out = train_quietly(data.path(), run.path(), &cfg, &device);
    let loss = out.unwrap().state.history[0].train.loss;
    assert!(loss.is_finite() && loss > 0.0, "{loss}");
    let paths = RunPaths {
        root: run.path().to_path_buf(),
    };
    let cached = open_split(
        data.path(),
        ponnet_data::Split::Train,
        32,
        Some(&paths.cache()),
    );
    let decoded = open_split(data.path(), ponnet_data::Split::Train, 32, None).unwrap();
    let cached = cached.unwrap();
    let mut supervised = 0;
    for i in 0..decoded.len() {
        let (a, b) = (decoded.get(i).unwrap(), cached.get(i).unwrap());
        assert!(
            a.involved.is_some(),
            "sample {}: the simulator writes masks",
            a.id
        );
        assert_eq!(a.involved, b.involved, "sample {}", a.id);
        supervised += a.supervised_cells().is_some() as usize;
    }
    assert!(supervised > 0, "no DC sample with an involved body in view");

    // The same data with the masks taken out of the manifest.
    let manifest = data.path().join("manifest.jsonl");
    let lines: Vec<String> = std::fs::read_to_string(&manifest)
        .unwrap()
        .lines()
        .map(|line| {
            let mut r: serde_json::Value = serde_json::from_str(line).unwrap();
            r["extras"].as_object_mut().unwrap().remove("mask");
            r.to_string()
        })
        .collect();
    std::fs::write(&manifest, lines.join("\n") + "\n").unwrap();
    let other = tempfile::tempdir().unwrap();
    let err = train_quietly(data.path(), other.path(), &cfg, &device);
    let err = err.unwrap_err().to_string();
    assert!(
        err.contains("no instance mask")
            && err.contains("lambda_attention 1")
            && err.contains("sample '"),
        "{err}"
    );
}

/// The story of a learning curve on a dataset still being simulated: a run cut to its first
/// training samples resumes after the simulator appended more records to the manifest (its
/// data, and so its fingerprint, did not change), and the whole train split's does change.
#[test]
fn a_cut_run_resumes_while_the_simulator_appends_records() {
    let _serial = one_training_at_a_time();
    let data = tempfile::tempdir().unwrap();
    let sim = ponnet_sim::SimConfig {
        width: 96,
        height: 72,
        split: Some("40,4,4".parse().unwrap()),
        ..Default::default()
    };
    let shard = |part, mode| {
        ponnet_sim::generate(data.path(), 48, 21, (part, 2), &sim, mode, |_| {}).unwrap();
    };
    shard(1, ponnet_sim::WriteMode::New); // train samples 24..40, valid and test
    let cut = |splits: &mut ponnet_data::Splits| splits.limit_train(Some(12)).unwrap();
    let open = || ponnet_data::Splits::open(data.path(), 0).unwrap();
    let (mut before, whole_before) = (open(), open());
    cut(&mut before);
    // An ablation's results are keyed on the same data: its plan key holds too.
    let plan = |train_samples| ablation::Ablation {
        train_samples,
        ..ablation::Ablation::new(vec![], 1, ablation::AblationScale::Small)
    };
    let keys = |splits: &ponnet_data::Splits| {
        [Some(12), None].map(|n| ablation::plan_key(splits, &plan(n)).unwrap())
    };
    let keys_before = keys(&whole_before);
    let cfg = TrainConfig {
        epochs: 2,
        train_samples: Some(12),
        ..tiny_config()
    };
    let run = tempfile::tempdir().unwrap();
    let killed = TrainOptions {
        max_steps: Some(2),
        ..Default::default()
    };
    let device = Device::flex();
    let first = train(data.path(), run.path(), &cfg, &device, &killed, &mut |_| {}).unwrap();
    assert!(!first.finished);

    shard(0, ponnet_sim::WriteMode::Resume); // train samples 0..24, after them in the manifest
    let (mut after, whole_after) = (open(), open());
    cut(&mut after);
    let fingerprint = |s: &ponnet_data::Splits| ponnet_data::dataset_fingerprint(s).unwrap();
    assert_eq!(fingerprint(&before), fingerprint(&after));
    assert_ne!(fingerprint(&whole_before), fingerprint(&whole_after));
    let keys_after = keys(&whole_after);
    assert_eq!(keys_before[0], keys_after[0], "the cut plan's key");
    assert_ne!(keys_before[1], keys_after[1], "the whole split's key");
    let resume = TrainOptions {
        resume: true,
        ..Default::default()
    };
    let done = train(data.path(), run.path(), &cfg, &device, &resume, &mut |_| {}).unwrap();
    assert!(done.finished);
    assert!(done.state.history.iter().all(|e| e.train.samples == 12));
}

#[test]
fn training_resume_and_determinism() {
    let _serial = one_training_at_a_time();
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    let device = Device::flex();
    let cfg = tiny_config();
    let opts = TrainOptions::default();

    // An uninterrupted run: every artefact, loss going down.
    let a = tempfile::tempdir().unwrap();
    let full = train(data.path(), a.path(), &cfg, &device, &opts, &mut |_| {}).unwrap();
    assert!(full.finished);
    let h = &full.state.history;
    assert_eq!(h.len(), 2);
    assert_eq!(h[0].train.samples, 40);
    for e in h {
        let (train, valid) = (&e.train.head, &e.valid.head);
        assert_eq!(
            (train.width(), valid.width()),
            (16, 16),
            "head units recorded"
        );
        assert!(
            valid.live() > 0,
            "a learning run keeps live head units: {valid}"
        );
    }
    assert!(
        h[1].train.loss < h[0].train.loss,
        "train loss {} → {}",
        h[0].train.loss,
        h[1].train.loss
    );
    let paths = RunPaths {
        root: a.path().to_path_buf(),
    };
    for f in [
        paths.config(),
        paths.metrics(),
        paths.checkpoint(),
        paths.best(),
    ] {
        assert!(f.is_file(), "{} missing", f.display());
    }
    let lines = std::fs::read_to_string(paths.metrics()).unwrap();
    assert_eq!(lines.lines().count(), 2);
    let curves = report::write_curves(a.path(), &full.state).unwrap();
    assert!(curves.iter().all(|p| p.is_file()));

    // The history of a fresh run of `cfg` into a folder of its own.
    let fresh = |cfg: &TrainConfig| {
        let dir = tempfile::tempdir().unwrap();
        let run = train(data.path(), dir.path(), cfg, &device, &opts, &mut |_| {}).unwrap();
        run.state.history
    };
    // Same seed, second run: identical metrics.
    assert_eq!(
        metrics(&fresh(&cfg)),
        metrics(h),
        "same seed, different metrics"
    );

    // Without the warm-up, or with the rate held after it, the same seed trains otherwise.
    let no_warmup = TrainConfig {
        warmup_steps: 0,
        ..cfg.clone()
    };
    let held = TrainConfig {
        lr_schedule: LrSchedule::Constant,
        ..cfg.clone()
    };
    for (other, what) in [(no_warmup, "the warm-up"), (held, "the cosine")] {
        assert_ne!(
            metrics(&fresh(&other)),
            metrics(h),
            "{what} changed nothing"
        );
    }

    // Killed in epoch 2 (after 5 + 2 steps, past the warm-up, on the cosine), then
    // resumed: the same history.
    let c = tempfile::tempdir().unwrap();
    let killed = train(
        data.path(),
        c.path(),
        &cfg,
        &device,
        &TrainOptions {
            max_steps: Some(7),
            ..Default::default()
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(!killed.finished);
    assert_eq!(
        read_checkpoint(
            &RunPaths {
                root: c.path().to_path_buf()
            }
            .checkpoint()
        )
        .unwrap()
        .0
        .epochs_done,
        1
    );
    let resumed = train(
        data.path(),
        c.path(),
        &cfg,
        &device,
        &TrainOptions {
            resume: true,
            ..Default::default()
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(resumed.finished);
    assert_eq!(
        metrics(&resumed.state.history),
        metrics(h),
        "resume changed the run"
    );

    // Killed at the same step, saving inside epochs (after every step here): the checkpoint
    // holds epoch 2's first two steps, and the resumed run goes on from the third to the
    // uninterrupted run's history.
    let d = tempfile::tempdir().unwrap();
    let every_step = TrainOptions {
        max_steps: Some(7),
        checkpoint_every: Some(std::time::Duration::ZERO),
        ..Default::default()
    };
    train(
        data.path(),
        d.path(),
        &cfg,
        &device,
        &every_step,
        &mut |_| {},
    )
    .unwrap();
    let saved = RunPaths {
        root: d.path().to_path_buf(),
    };
    let state = read_checkpoint(&saved.checkpoint()).unwrap().0;
    let partial = state.partial.expect("a checkpoint inside epoch 2");
    assert_eq!((state.epochs_done, partial.epoch, partial.steps), (1, 2, 2));
    assert_eq!(partial.train.samples, 16);
    let mut first_step = None;
    let resumed = train(
        data.path(),
        d.path(),
        &cfg,
        &device,
        &TrainOptions {
            resume: true,
            ..Default::default()
        },
        &mut |e| {
            if let TrainEvent::Step { step, .. } = e {
                first_step.get_or_insert(*step);
            }
        },
    )
    .unwrap();
    assert_eq!(
        first_step,
        Some(3),
        "the resumed run did not start at step 3"
    );
    assert_eq!(
        metrics(&resumed.state.history),
        metrics(h),
        "a mid-epoch resume changed the run"
    );
    assert!(resumed.state.partial.is_none());

    // Test evaluation at the best epoch; the confusion matrix counts every test sample.
    let test = open_split(data.path(), ponnet_data::Split::Test, 32, None).unwrap();
    let (rep, _) = report::test_best(a.path(), &full.state, &test, &device).unwrap();
    assert_eq!(rep.test.perception.total(), 4);
    assert_eq!(rep.predictions.len(), 4);
    assert!(report::markdown(&full.state, &rep, "").contains("Confusion matrices"));

    // More epochs on a cosine run would change the rate of every later step: refused.
    let resume = TrainOptions {
        resume: true,
        ..Default::default()
    };
    let longer = TrainConfig {
        epochs: 3,
        ..cfg.clone()
    };
    let err = train(
        data.path(),
        a.path(),
        &longer,
        &device,
        &resume,
        &mut |_| {},
    )
    .unwrap_err();
    let err = err.to_string();
    assert!(
        err.contains("checkpoint.ponnet") && err.contains("cosine") && err.contains("--epochs 2"),
        "{err}"
    );

    // A corrupt checkpoint is a clear error naming the file.
    let ck = paths.checkpoint();
    let bytes = std::fs::read(&ck).unwrap();
    std::fs::write(&ck, &bytes[..bytes.len() / 2]).unwrap();
    let err = train(
        data.path(),
        a.path(),
        &TrainConfig {
            epochs: 3,
            ..cfg.clone()
        },
        &device,
        &TrainOptions {
            resume: true,
            ..Default::default()
        },
        &mut |_| {},
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("checkpoint.ponnet") && err.to_string().contains("truncated"),
        "{err}"
    );
}

#[test]
fn the_epoch_order_depends_only_on_seed_and_epoch() {
    assert_eq!(epoch_order(50, 1, 3), epoch_order(50, 1, 3));
    assert_ne!(epoch_order(50, 1, 3), epoch_order(50, 1, 4));
    let mut o = epoch_order(50, 1, 3);
    o.sort();
    assert_eq!(o, (0..50).collect::<Vec<_>>());
}
