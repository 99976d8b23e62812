//! Hostile input at every boundary of the library: each is an error naming the file, line
//! or setting and the rule — never a panic, never a silently wrong number — plus bounded
//! fuzz-style loops over the parsers and decoders (seeded, so every run sees the same
//! cases). docs/reliability.md maps each input class to its test here.

mod common;

use std::path::{Path, PathBuf};

use burn::tensor::Device;
use ponnet::data::{
    CachedDataset, DatasetWriter, DepthEncoding, DepthFrame, FolderLock, Frame, Intrinsics,
    Manifest, RgbFrame, Roi, SampleRecord, Split, SplitMix64, TargetSize, WriteMode, image_size,
    load_depth, load_record_depth, load_rgb, prepare_frame,
};
use ponnet::sim::{SimConfig, generate};
use ponnet::train::{TrainConfig, TrainOptions, open_split, read_checkpoint, train};
use ponnet::{PonNet, Preset};

fn sim_config() -> SimConfig {
    SimConfig {
        width: 96,
        height: 72,
        ..Default::default()
    }
}

/// `n` simulated samples (seed `seed`) into a new folder `dir`.
fn dataset(dir: &Path, n: u64, seed: u64) {
    generate(dir, n, seed, (0, 1), &sim_config(), WriteMode::New, |_| {}).unwrap();
}

fn manifest_lines(root: &Path) -> Vec<String> {
    std::fs::read_to_string(root.join("manifest.jsonl"))
        .unwrap()
        .lines()
        .map(String::from)
        .collect()
}

fn write_lines(root: &Path, lines: &[String]) {
    std::fs::write(root.join("manifest.jsonl"), lines.join("\n") + "\n").unwrap();
}

/// A new folder with `n` simulated samples (seed `seed`) and its manifest lines.
fn fresh_dataset(n: u64, seed: u64) -> (tempfile::TempDir, Vec<String>) {
    let dir = tempfile::tempdir().unwrap();
    dataset(dir.path(), n, seed);
    let lines = manifest_lines(dir.path());
    (dir, lines)
}

fn tree(root: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    ponnet::data::dataset_files(root).unwrap()
}

#[test]
fn out_of_range_record_values_are_errors_naming_the_line_and_the_rule() {
    let (dir, lines) = fresh_dataset(3, 1);
    let root = dir.path();
    let good: serde_json::Value = serde_json::from_str(&lines[1]).unwrap();
    for (field, value, rule) in [
        ("camera_height", serde_json::json!(-1.0), "camera height -1"),
        ("camera_height", serde_json::json!(1e9), "≤ 10"),
        (
            "target",
            serde_json::json!({"w": 0.0, "h": 0.1, "l": 0.1}),
            "target width 0",
        ),
        (
            "intrinsics",
            serde_json::json!({"fx": -5.0, "fy": 500.0, "cx": 1.0, "cy": 1.0}),
            "focal lengths must be finite and positive",
        ),
        ("depth_scale", serde_json::json!(0.0), "depth_scale 0"),
        (
            "rgb",
            serde_json::json!("/etc/passwd"),
            "inside the dataset folder",
        ),
        (
            "depth",
            serde_json::json!("../outside.png"),
            "inside the dataset folder",
        ),
        ("id", serde_json::json!(""), "id \"\""),
        (
            "roi",
            serde_json::json!({"x": 0, "y": 0, "w": 0, "h": 5}),
            "empty",
        ),
    ] {
        let mut bad = good.clone();
        bad[field] = value;
        let mut edited = lines.clone();
        edited[1] = bad.to_string();
        write_lines(root, &edited);
        let m = Manifest::read(root).unwrap();
        assert_eq!(m.records.len(), 2, "{field}");
        let err = m
            .errors
            .first()
            .unwrap_or_else(|| panic!("{field}: accepted"))
            .to_string();
        assert!(
            err.contains("manifest.jsonl:2") && err.contains(rule),
            "{field}: {err}"
        );
    }
    // A negative or fractional ROI does not even parse into pixels.
    let mut bad = good.clone();
    bad["roi"]["x"] = serde_json::json!(-3);
    let mut edited = lines.clone();
    edited[1] = bad.to_string();
    write_lines(root, &edited);
    assert!(
        Manifest::read(root).unwrap().errors[0]
            .to_string()
            .contains("manifest.jsonl:2")
    );
}

#[test]
fn duplicate_ids_mixed_splits_and_empty_splits_are_errors() {
    let (dir, lines) = fresh_dataset(12, 2);
    let root = dir.path();

    let mut dup = lines.clone();
    dup.push(lines[0].clone());
    write_lines(root, &dup);
    let err = Manifest::read_strict(root).unwrap_err().to_string();
    assert!(
        err.contains("manifest.jsonl:13")
            && err.contains("duplicate id '000000' (first at line 1)"),
        "{err}"
    );
    let report = ponnet::data::validate(root, 16).unwrap();
    assert_eq!(report.counts.get("malformed record"), Some(&1));

    // One record with a split, the others without: not a silent re-split.
    let mut mixed = lines.clone();
    let mut first: serde_json::Value = serde_json::from_str(&mixed[0]).unwrap();
    first["split"] = serde_json::json!("test");
    mixed[0] = first.to_string();
    write_lines(root, &mixed);
    let err = ponnet::data::PonNetDataset::open(root, Split::Train, 16, 0)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("manifest.jsonl:2") && err.contains("give every record a split, or none"),
        "{err}"
    );

    // Every record in train: the test split is empty, and that is an error.
    let all_train: Vec<String> = lines
        .iter()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["split"] = serde_json::json!("train");
            v.to_string()
        })
        .collect();
    write_lines(root, &all_train);
    let err = ponnet::data::PonNetDataset::open(root, Split::Test, 16, 0)
        .unwrap_err()
        .to_string();
    assert!(err.contains("the test split has no samples"), "{err}");
    let splits = ponnet::data::Splits::open(root, 0).unwrap();
    let err = ponnet::baseline::run_baseline(&splits, Split::Test, |_| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("split has no samples"), "{err}");
}

#[test]
fn a_torn_last_line_is_named_and_resume_completes_the_same_bytes() {
    let (reference, torn) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    dataset(reference.path(), 8, 3);
    // What a kill leaves: the first 5 records, half of the 6th (its files were written).
    dataset(torn.path(), 8, 3);
    let text = std::fs::read_to_string(torn.path().join("manifest.jsonl")).unwrap();
    let cut: usize = text.lines().take(5).map(|l| l.len() + 1).sum::<usize>() + 40;
    std::fs::write(torn.path().join("manifest.jsonl"), &text[..cut]).unwrap();
    let m = Manifest::read(torn.path()).unwrap();
    assert_eq!(m.records.len(), 5);
    let err = m.errors[0].to_string();
    assert!(
        err.contains("manifest.jsonl:6") && err.contains("truncated last line"),
        "{err}"
    );

    // A plain rerun refuses; --resume repairs the tail and writes only what is missing.
    let err = generate(
        torn.path(),
        8,
        3,
        (0, 1),
        &sim_config(),
        WriteMode::New,
        |_| {},
    )
    .unwrap_err();
    assert!(err.to_string().contains("already holds a dataset"), "{err}");
    let mut written = 0;
    generate(
        torn.path(),
        8,
        3,
        (0, 1),
        &sim_config(),
        WriteMode::Resume,
        |_| written += 1,
    )
    .unwrap();
    assert_eq!(written, 3);
    assert_eq!(
        tree(torn.path()),
        tree(reference.path()),
        "resumed dataset differs"
    );
    // Resuming a complete dataset writes nothing; resuming with other options is refused.
    generate(
        torn.path(),
        8,
        3,
        (0, 1),
        &sim_config(),
        WriteMode::Resume,
        |_| panic!("rewrote a sample"),
    )
    .unwrap();
    let err = generate(
        torn.path(),
        8,
        4,
        (0, 1),
        &sim_config(),
        WriteMode::Resume,
        |_| {},
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("resume with the same options"),
        "{err}"
    );
    assert_eq!(manifest_lines(torn.path()).len(), 8);
}

#[test]
fn a_locked_folder_refuses_a_second_writer() {
    let dir = tempfile::tempdir().unwrap();
    let _held = FolderLock::acquire(dir.path()).unwrap();
    let err = DatasetWriter::create(dir.path(), &Default::default())
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("in use by another ponnet process"), "{err}");
}

/// A PNG whose header claims `width × height`, with empty data (the decoder must stop at the header).
fn png_header(width: u32, height: u32) -> Vec<u8> {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut crc = !0u32;
        for b in bytes {
            crc ^= *b as u32;
            for _ in 0..8 {
                crc = if crc & 1 == 1 {
                    (crc >> 1) ^ 0xEDB8_8320
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(width.to_be_bytes());
    ihdr.extend(height.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]); // 8-bit RGB
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(13u32.to_be_bytes());
    png.extend(&ihdr);
    png.extend(crc32(&ihdr).to_be_bytes());
    for chunk in [&b"IDAT"[..], b"IEND"] {
        png.extend(0u32.to_be_bytes());
        png.extend(chunk);
        png.extend(crc32(chunk).to_be_bytes());
    }
    png
}

#[test]
fn fifos_devices_and_huge_frames_are_refused_without_hanging_or_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("frame.png");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    if made.is_ok_and(|s| s.success()) {
        let err = load_rgb(&fifo).unwrap_err().to_string();
        assert!(err.contains("not a regular file"), "{err}");
        // A manifest that is a FIFO: an error at once, not a read that waits forever.
        let data = dir.path().join("data");
        dataset(&data, 2, 1);
        std::fs::remove_file(data.join("manifest.jsonl")).unwrap();
        std::process::Command::new("mkfifo")
            .arg(data.join("manifest.jsonl"))
            .status()
            .unwrap();
        let err = Manifest::read(&data).unwrap_err().to_string();
        assert!(
            err.contains("manifest.jsonl") && err.contains("not a regular file"),
            "{err}"
        );
    } else {
        common::notice("mkfifo unavailable: the FIFO cases were not run");
    }
    let zero = dir.path().join("zero.png");
    std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
    let err = load_rgb(&zero).unwrap_err().to_string();
    assert!(err.contains("not a regular file"), "{err}");
    let huge = dir.path().join("huge.png");
    std::fs::write(&huge, png_header(100_000, 100_000)).unwrap();
    let err = load_rgb(&huge).unwrap_err().to_string();
    assert!(
        err.contains("huge.png") && err.contains("frame size 100000x100000"),
        "{err}"
    );
    let err = load_depth(&huge, DepthEncoding::F32, 0.001, (200_000, 200_000))
        .unwrap_err()
        .to_string();
    assert!(err.contains("frame size"), "{err}");
    assert!(
        image_size(&huge)
            .unwrap_err()
            .to_string()
            .contains("frame size")
    );
    // A raw f32 depth takes its size from the RGB header alone: this RGB file has a header
    // and no pixels, so it could not be decoded.
    let header_only = dir.path().join("rgb.png");
    std::fs::write(&header_only, png_header(12, 10)).unwrap();
    assert!(load_rgb(&header_only).is_err());
    assert_eq!(image_size(&header_only).unwrap(), (12, 10));
    let data = dir.path().join("f32");
    dataset(&data, 1, 3);
    let mut record = Manifest::read(&data).unwrap().records.remove(0).1;
    record.rgb = header_only.clone();
    record.depth = dir.path().join("depth.f32");
    record.depth_encoding = DepthEncoding::F32;
    let metres: Vec<u8> = (0..120)
        .flat_map(|i| (1.0 + i as f32 / 100.0).to_le_bytes())
        .collect();
    std::fs::write(&record.depth, &metres[..]).unwrap();
    let depth = load_record_depth(&data, &record).unwrap();
    assert_eq!((depth.width, depth.height), (12, 10));
    assert_eq!(depth.data[119], 1.0 + 119.0 / 100.0);
    std::fs::write(&record.depth, &metres[..40]).unwrap();
    let err = load_record_depth(&data, &record).unwrap_err().to_string();
    assert!(err.contains("expected 480 for 12x10"), "{err}");
}

#[test]
fn robot_frames_are_checked_before_use() {
    let (w, h) = (8u32, 6u32);
    assert!(
        RgbFrame::new(w, h, vec![0; 10])
            .unwrap_err()
            .to_string()
            .contains("expected 144")
    );
    let rgb_data: Vec<u8> = (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect();
    let rgb = RgbFrame::new(w, h, rgb_data.clone()).unwrap();
    // A driver's row padding (stride 32 bytes for 24 bytes of pixels) is accepted and removed.
    let padded: Vec<u8> = rgb_data
        .chunks(24)
        .flat_map(|row| row.iter().copied().chain([9; 8]))
        .collect();
    assert_eq!(RgbFrame::from_strided(w, h, 32, &padded).unwrap(), rgb);
    assert!(RgbFrame::from_strided(w, h, 32, &padded[..100]).is_err());
    let depth_data: Vec<f32> = (0..w * h).map(|i| 1.0 + i as f32 * 0.01).collect();
    let mut nan = depth_data.clone();
    nan[3] = f32::NAN;
    assert!(
        DepthFrame::new(w, h, nan)
            .unwrap_err()
            .to_string()
            .contains("NaN")
    );
    let depth = DepthFrame::new(w, h, depth_data).unwrap();
    let frame = |depth: &DepthFrame, camera_height: f32, target_w: f32| {
        prepare_frame(
            &Frame {
                rgb: &rgb,
                depth,
                intrinsics: Intrinsics {
                    fx: 10.0,
                    fy: 10.0,
                    cx: 4.0,
                    cy: 3.0,
                },
                roi: Roi {
                    x: 1,
                    y: 1,
                    w: 4,
                    h: 4,
                },
                target: TargetSize {
                    w: target_w,
                    h: 0.1,
                    l: 0.1,
                },
                camera_height,
            },
            16,
        )
        .map(|_| ())
        .map_err(|e| e.to_string())
    };
    assert_eq!(frame(&depth, 1.0, 0.1), Ok(()));
    assert!(
        frame(&depth, f32::NAN, 0.1)
            .unwrap_err()
            .contains("camera height NaN")
    );
    assert!(
        frame(&depth, -1.0, 0.1)
            .unwrap_err()
            .contains("camera height -1")
    );
    assert!(
        frame(&depth, 1.0, f32::INFINITY)
            .unwrap_err()
            .contains("target width inf")
    );
    // Public fields set by hand to an impossible frame: an error, not an index panic.
    let short = DepthFrame {
        width: w,
        height: h,
        data: vec![1.0; 5],
    };
    assert!(
        frame(&short, 1.0, 0.1)
            .unwrap_err()
            .contains("depth buffer has 5 values")
    );
}

/// A freshly initialised `tiny` model saved as a reference checkpoint at `path`.
fn save_tiny(path: &Path) {
    let model = Preset::Tiny.config().init(&Device::flex());
    model.save_reference(path).unwrap();
}

/// Rewrites a safetensors file with `edit` applied to its metadata and first float tensor.
fn edit_checkpoint(
    src: &Path,
    dst: &Path,
    edit_meta: impl Fn(&mut serde_json::Value),
    poison: Option<&str>,
) {
    let bytes = std::fs::read(src).unwrap();
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut metadata = meta.metadata().clone().unwrap_or_default();
    let mut cfg: serde_json::Value = serde_json::from_str(&metadata["ponnet_config"]).unwrap();
    edit_meta(&mut cfg);
    metadata.insert("ponnet_config".into(), cfg.to_string());
    let data: Vec<(String, Vec<usize>, Vec<u8>, safetensors::Dtype)> = st
        .tensors()
        .into_iter()
        .map(|(k, v)| {
            let mut d = v.data().to_vec();
            if poison == Some(k.as_str()) {
                d[..4].copy_from_slice(&f32::NAN.to_le_bytes());
            }
            (k, v.shape().to_vec(), d, v.dtype())
        })
        .collect();
    let views: Vec<_> = data
        .iter()
        .map(|(k, s, d, t)| {
            (
                k.clone(),
                safetensors::tensor::TensorView::new(*t, s.clone(), d).unwrap(),
            )
        })
        .collect();
    safetensors::serialize_to_file(views, Some(metadata), dst).unwrap();
}

#[test]
fn checkpoints_with_bad_metadata_or_non_finite_weights_are_refused() {
    let device = Device::flex();
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("tiny.safetensors");
    save_tiny(&good);
    let bad = dir.path().join("bad.safetensors");
    for (key, value, rule) in [
        (
            "threshold",
            serde_json::json!(2.0),
            "threshold 2 must be within [0, 1]",
        ),
        (
            "input_size",
            serde_json::json!(0),
            "input_size 0 is outside 16..=1024",
        ),
        (
            "input_size",
            serde_json::json!(1_000_000),
            "input_size 1000000",
        ),
        ("heuristic_dim", serde_json::json!(7), "heuristic_dim 7"),
        (
            "temperature",
            serde_json::json!(0.0),
            "temperature 0 must be finite, > 0",
        ),
        (
            "temperature",
            serde_json::json!(1e9),
            "temperature 1000000000",
        ),
    ] {
        edit_checkpoint(&good, &bad, |c| c[key] = value.clone(), None);
        let err = PonNet::from_checkpoint(&bad, None, &device)
            .err()
            .unwrap()
            .to_string();
        assert!(
            err.contains("bad.safetensors") && err.contains(rule),
            "{key}: {err}"
        );
    }
    edit_checkpoint(&good, &bad, |_| {}, Some("head.2.weight"));
    let err = PonNet::from_checkpoint(&bad, None, &device)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("tensor 'head.2.weight' has 1 NaN or infinite values"),
        "{err}"
    );
    assert!(PonNet::from_checkpoint(&good, None, &device).is_ok());
}

#[test]
fn the_cache_follows_the_data_and_refuses_out_of_range_reads() {
    let dir = tempfile::tempdir().unwrap();
    let (data, cache) = (dir.path().join("data"), dir.path().join("cache"));
    dataset(&data, 12, 5);
    let labels = |split: &ponnet::train::SplitData| -> Vec<u8> {
        use burn::data::dataset::Dataset;
        (0..split.len())
            .map(|i| split.get(i).unwrap().labels.any)
            .collect()
    };
    let before = labels(&open_split(&data, Split::Train, 16, Some(&cache)).unwrap());
    // Flip every label: the cached split must follow, not serve the old ones.
    let flipped: Vec<String> = manifest_lines(&data)
        .iter()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            let any = v["labels"]["any"].as_u64().unwrap();
            v["labels"] = serde_json::json!({"any": 1 - any});
            v.to_string()
        })
        .collect();
    write_lines(&data, &flipped);
    let after = labels(&open_split(&data, Split::Train, 16, Some(&cache)).unwrap());
    assert_eq!(after, before.iter().map(|l| 1 - l).collect::<Vec<_>>());
    let c = CachedDataset::open(&cache.join("train-16.cache")).unwrap();
    use burn::data::dataset::Dataset;
    let err = c.get(c.len()).unwrap_err().to_string();
    assert!(
        err.contains(&format!(
            "sample {} asked of a cache of {}",
            c.len(),
            c.len()
        )),
        "{err}"
    );
}

fn tiny_train_config() -> TrainConfig {
    let mut cfg = TrainConfig::paper(Preset::Tiny.config());
    cfg.epochs = 1;
    cfg.batch_size = 8;
    cfg.learning_rate = 1e-3;
    cfg
}

#[test]
fn a_run_is_never_overwritten_and_resume_checks_the_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let (data, other, run) = (
        dir.path().join("data"),
        dir.path().join("other"),
        dir.path().join("run"),
    );
    dataset(&data, 24, 6);
    dataset(&other, 24, 7);
    let device = Device::flex();
    let cfg = tiny_train_config();
    let opts = TrainOptions::default();
    train(&data, &run, &cfg, &device, &opts, &mut |_| {}).unwrap();
    let err = train(&data, &run, &cfg, &device, &opts, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("already holds a run") && err.contains("--resume"),
        "{err}"
    );
    // A temporary file a killed checkpoint write left behind is removed by the next run.
    let stale = run.join(".checkpoint.ponnet.tmp-4194304");
    std::fs::write(&stale, vec![0u8; 1024]).unwrap();
    train(
        &data,
        &run,
        &cfg,
        &device,
        &TrainOptions {
            force: true,
            ..Default::default()
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(!stale.exists(), "stale temporary file kept");
    let resume = TrainOptions {
        resume: true,
        ..Default::default()
    };
    let err = train(&other, &run, &cfg, &device, &resume, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("trained on another dataset"), "{err}");
    let (state, _, _) = read_checkpoint(&run.join("checkpoint.ponnet")).unwrap();
    assert!(state.dataset_fingerprint.is_some());
    // Out-of-range settings are refused before anything is written.
    for (edit, flag) in [
        (
            &(|c: &mut TrainConfig| c.learning_rate = -1.0) as &dyn Fn(&mut TrainConfig),
            "--lr",
        ),
        (&|c: &mut TrainConfig| c.learning_rate = f64::NAN, "--lr"),
        (&|c: &mut TrainConfig| c.batch_size = 0, "--batch"),
        (&|c: &mut TrainConfig| c.epochs = 0, "--epochs"),
        (&|c: &mut TrainConfig| c.model.input_size = 0, "--size"),
    ] {
        let mut bad = tiny_train_config();
        edit(&mut bad);
        let fresh = dir.path().join("never");
        let err = train(&data, &fresh, &bad, &device, &opts, &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(err.contains(flag), "{flag}: {err}");
        assert!(!fresh.exists(), "{flag}: a run folder was created");
    }
}

/// Seeded mutations of `seed`: byte flips, truncations, insertions, junk tokens.
fn mutations(seed: &[u8], cases: usize, rng_seed: u64) -> impl Iterator<Item = Vec<u8>> + '_ {
    let mut rng = SplitMix64(rng_seed);
    const TOKENS: [&[u8]; 8] = [
        b"NaN", b"-1e999", b"1e40", b"-0", b"null", b"\"", b"{", b"\n",
    ];
    (0..cases).map(move |_| {
        let mut b = seed.to_vec();
        for _ in 0..1 + rng.next_u64() % 4 {
            let at = (rng.next_u64() as usize) % b.len().max(1);
            let last = b.len() - 1;
            match rng.next_u64() % 5 {
                0 => b[at.min(last)] ^= 1 << (rng.next_u64() % 8),
                1 => b.truncate(at),
                2 => {
                    let t = TOKENS[(rng.next_u64() % 8) as usize];
                    b.splice(at..at, t.iter().copied());
                }
                3 => b[at.min(last)] = rng.next_u64() as u8,
                _ => {
                    let end = (at + 1 + (rng.next_u64() as usize) % 16).min(b.len());
                    b.drain(at..end);
                }
            }
            if b.is_empty() {
                b.push(b'{');
            }
        }
        b
    })
}

#[test]
fn fuzzed_manifests_images_and_checkpoints_give_errors_or_valid_results() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    dataset(&data, 4, 8);
    let manifest = std::fs::read(data.join("manifest.jsonl")).unwrap();
    let first: SampleRecord = serde_json::from_str(&manifest_lines(&data)[0]).unwrap();
    let (rgb_png, depth_png) = (
        std::fs::read(data.join(&first.rgb)).unwrap(),
        std::fs::read(data.join(&first.depth)).unwrap(),
    );
    let mut cases = 0;

    // Manifest: every record that parses passes its own checks; nothing panics.
    for bytes in mutations(&manifest, 400, 1) {
        std::fs::write(data.join("manifest.jsonl"), &bytes).unwrap();
        if let Ok(m) = Manifest::read(&data) {
            assert!(m.records.iter().all(|(_, r)| r.check().is_ok()));
            assert!(
                m.errors
                    .iter()
                    .all(|e| e.to_string().contains("manifest.jsonl"))
            );
        }
        cases += 1;
    }
    // dataset.json.
    let info = std::fs::read(data.join("dataset.json")).unwrap();
    for bytes in mutations(&info, 100, 2) {
        std::fs::write(data.join("dataset.json"), &bytes).unwrap();
        let _ = Manifest::read(&data);
        cases += 1;
    }
    // Images and depth: decoded frames are consistent and finite.
    let img = dir.path().join("x.png");
    for (seed, bytes_of) in [(3, &rgb_png), (4, &depth_png)] {
        for bytes in mutations(bytes_of, 200, seed) {
            std::fs::write(&img, &bytes).unwrap();
            if let Ok(f) = load_rgb(&img) {
                assert!(f.check().is_ok());
            }
            if let Ok(d) = load_depth(&img, DepthEncoding::Png16, 0.001, (96, 72)) {
                assert!(d.check().is_ok());
            }
            if let Ok(d) = load_depth(&img, DepthEncoding::F32, 0.001, (8, 8)) {
                assert!(d.check().is_ok());
            }
            cases += 1;
        }
    }
    // Reference checkpoints (safetensors): a load either fails or gives a strict model.
    let device = Device::flex();
    let good = dir.path().join("tiny.safetensors");
    save_tiny(&good);
    let good_bytes = std::fs::read(&good).unwrap();
    let header = (u64::from_le_bytes(good_bytes[..8].try_into().unwrap()) + 8) as usize;
    let bad = dir.path().join("bad.safetensors");
    for bytes in mutations(&good_bytes[..header + 64], 150, 5) {
        let mut file = bytes;
        if file.len() > header {
            file.extend_from_slice(&good_bytes[(header + 64).min(good_bytes.len())..]);
        }
        std::fs::write(&bad, &file).unwrap();
        let _ = PonNet::from_checkpoint(&bad, None, &device);
        cases += 1;
    }
    // Training checkpoints.
    let ck_dir = dir.path().join("ck");
    std::fs::create_dir(&ck_dir).unwrap();
    let state_json = br#"{"version":1,"epochs_done":1,"best_valid_accuracy":0.5,"best_epoch":1,"history":[],"config":{}}"#;
    let mut ck = b"PONNETCK".to_vec();
    for block in [&state_json[..], b"model", b"optim"] {
        ck.extend((block.len() as u64).to_le_bytes());
        ck.extend_from_slice(block);
    }
    for bytes in mutations(&ck, 300, 6) {
        std::fs::write(ck_dir.join("c.ponnet"), &bytes).unwrap();
        let _ = read_checkpoint(&ck_dir.join("c.ponnet"));
        cases += 1;
    }
    // Command-line values.
    let mut rng = SplitMix64(7);
    let alphabet = b"0123456789/:.,-+eEnaNifwgpux ";
    for _ in 0..400 {
        let s: String = (0..rng.next_u64() % 12)
            .map(|_| alphabet[(rng.next_u64() % alphabet.len() as u64) as usize] as char)
            .collect();
        if let Ok(d) = s.parse::<ponnet::device::DeviceChoice>() {
            assert_eq!(
                d.to_string()
                    .parse::<ponnet::device::DeviceChoice>()
                    .unwrap(),
                d
            );
        }
        if let Ok((i, n)) = ponnet::sim::parse_shard(&s) {
            assert!(i < n);
            let r = ponnet::sim::shard_range(ponnet::sim::MAX_SAMPLES, (i, n));
            assert!(r.start <= r.end && r.end <= ponnet::sim::MAX_SAMPLES);
        }
        let _ = s.parse::<Split>();
        cases += 1;
    }
    common::notice(&format!("reliability: {cases} fuzz cases, no panic"));
    assert_eq!(cases, 400 + 100 + 400 + 150 + 300 + 400);
}
