//! The dataset format, its decoding and its split, exercised through the crate's own writer
//! and readers on small generated folders (no other crate, no shared fixture).

use std::collections::HashSet;
use std::path::Path;

use ponnet_domain::decode::save_depth_png16;
use ponnet_domain::format::MANIFEST;
use ponnet_domain::{
    DataError, DatasetInfo, DatasetWriter, DepthEncoding, DepthFrame, Intrinsics, InvalidReason,
    Labels, Manifest, RgbFrame, Roi, SampleRecord, Split, Splits, TargetSize, WriteMode,
    load_record_depth, load_record_images,
};

const W: u32 = 8;
const H: u32 = 6;

/// A record of sample `i` whose files are `i.png` and `i_d.png` (or `i_d.f32`).
fn record(i: usize, encoding: DepthEncoding) -> SampleRecord {
    let depth = match encoding {
        DepthEncoding::Png16 => format!("{i}_d.png"),
        DepthEncoding::F32 => format!("{i}_d.f32"),
    };
    SampleRecord {
        id: format!("s{i}"),
        rgb: format!("{i}.png").into(),
        depth: depth.into(),
        depth_encoding: encoding,
        depth_scale: 0.001,
        intrinsics: Intrinsics {
            fx: 10.0,
            fy: 10.0,
            cx: 4.0,
            cy: 3.0,
        },
        camera_height: 1.2,
        target: TargetSize {
            w: 0.07,
            h: 0.12,
            l: 0.07,
        },
        roi: Roi {
            x: 1,
            y: 1,
            w: 4,
            h: 4,
        },
        labels: Labels::with_types((i % 2) as u8, [(i % 2) as u8, 0, 0, 0]),
        split: None,
        extras: Default::default(),
    }
}

/// The frames of sample `i`: a pattern that differs per sample, depth 0.5 m and up.
fn frames(i: usize) -> (RgbFrame, DepthFrame) {
    let n = (W * H) as usize;
    let rgb = (0..n * 3).map(|k| ((k * 7 + i * 13) % 256) as u8).collect();
    let depth = (0..n).map(|k| 0.5 + 0.001 * (k + i) as f32).collect();
    (
        RgbFrame::new(W, H, rgb).unwrap(),
        DepthFrame::new(W, H, depth).unwrap(),
    )
}

/// Writes sample `i`'s files under `root`.
fn write_files(root: &Path, rec: &SampleRecord, i: usize) {
    let (rgb, depth) = frames(i);
    image::RgbImage::from_raw(W, H, rgb.data.clone())
        .unwrap()
        .save(root.join(&rec.rgb))
        .unwrap();
    match rec.depth_encoding {
        DepthEncoding::Png16 => save_depth_png16(&root.join(&rec.depth), &depth, 0.001).unwrap(),
        DepthEncoding::F32 => {
            let bytes: Vec<u8> = depth.data.iter().flat_map(|v| v.to_le_bytes()).collect();
            std::fs::write(root.join(&rec.depth), bytes).unwrap();
        }
    }
}

/// A dataset of `n` samples (every third one with raw f32 depth); returns the records.
fn write_dataset(root: &Path, n: usize) -> Vec<SampleRecord> {
    let mut writer = DatasetWriter::create(root, &DatasetInfo::default()).unwrap();
    let records: Vec<SampleRecord> = (0..n)
        .map(|i| {
            let encoding = if i % 3 == 0 {
                DepthEncoding::F32
            } else {
                DepthEncoding::Png16
            };
            let rec = record(i, encoding);
            write_files(root, &rec, i);
            writer.push(&rec).unwrap();
            rec
        })
        .collect();
    writer.finish().unwrap();
    records
}

#[test]
fn written_samples_read_back_with_their_frames() {
    let dir = tempfile::tempdir().unwrap();
    let written = write_dataset(dir.path(), 6);
    let manifest = Manifest::read_strict(dir.path()).unwrap();
    let read: Vec<SampleRecord> = manifest.records.iter().map(|(_, r)| r.clone()).collect();
    assert_eq!(read, written);
    assert_eq!(manifest.records[2].0, 3, "1-based line numbers");
    for (i, rec) in written.iter().enumerate() {
        let (rgb, depth) = load_record_images(dir.path(), rec).unwrap();
        let (want_rgb, want_depth) = frames(i);
        assert_eq!(rgb, want_rgb, "{}", rec.id);
        // A 16-bit PNG holds whole millimetres; raw f32 is exact.
        let tolerance = match rec.depth_encoding {
            DepthEncoding::Png16 => 0.5e-3 + 1e-6,
            DepthEncoding::F32 => 0.0,
        };
        for (got, want) in depth.data.iter().zip(&want_depth.data) {
            assert!(
                (got - want).abs() <= tolerance,
                "{}: {got} vs {want}",
                rec.id
            );
        }
        // The depth alone (a raw file takes its size from the RGB header) is the same.
        assert_eq!(load_record_depth(dir.path(), rec).unwrap(), depth);
    }
}

#[test]
fn the_split_is_seeded_disjoint_complete_and_honours_fixed_splits() {
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path(), 36);
    let ids = |s: &Splits, split| -> Vec<String> {
        s.records(split).iter().map(|(_, r)| r.id.clone()).collect()
    };
    let a = Splits::open(dir.path(), 7).unwrap();
    let b = Splits::open(dir.path(), 7).unwrap();
    let c = Splits::open(dir.path(), 8).unwrap();
    let all: Vec<Vec<String>> = [Split::Train, Split::Valid, Split::Test]
        .map(|s| ids(&a, s))
        .into();
    // 10:1:1 of 36.
    assert_eq!(all.iter().map(Vec::len).collect::<Vec<_>>(), [30, 3, 3]);
    let union: HashSet<&String> = all.iter().flatten().collect();
    assert_eq!(union.len(), 36, "disjoint and complete");
    assert_eq!(ids(&b, Split::Test), all[2], "same seed, same split");
    assert_ne!(ids(&c, Split::Test), all[2], "another seed, another split");

    // A dataset that fixes its split is read as written, whatever the seed.
    let fixed = tempfile::tempdir().unwrap();
    let mut writer = DatasetWriter::create(fixed.path(), &DatasetInfo::default()).unwrap();
    for i in 0..6 {
        let rec = SampleRecord {
            split: Some([Split::Train, Split::Valid, Split::Test][i % 3]),
            ..record(i, DepthEncoding::Png16)
        };
        write_files(fixed.path(), &rec, i);
        writer.push(&rec).unwrap();
    }
    writer.finish().unwrap();
    let s = Splits::open(fixed.path(), 99).unwrap();
    assert_eq!(ids(&s, Split::Valid), ["s1", "s4"]);
    assert_eq!(ids(&s, Split::Test), ["s2", "s5"]);
}

#[test]
fn bad_lines_are_named_by_line_and_rule_and_the_others_still_read() {
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path(), 2);
    let path = dir.path().join(MANIFEST);
    let good = std::fs::read_to_string(&path).unwrap();
    let mut label_two = serde_json::to_value(record(5, DepthEncoding::Png16)).unwrap();
    label_two["labels"]["any"] = 2.into();
    let escaping = SampleRecord {
        rgb: "../outside.png".into(),
        ..record(6, DepthEncoding::Png16)
    };
    let duplicate = serde_json::to_string(&record(0, DepthEncoding::Png16)).unwrap();
    let lines = [
        "not json".to_string(),
        label_two.to_string(),
        serde_json::to_string(&escaping).unwrap(),
        duplicate,
    ];
    std::fs::write(&path, format!("{good}{}\n", lines.join("\n"))).unwrap();
    let m = Manifest::read(dir.path()).unwrap();
    assert_eq!(m.records.len(), 2, "the good lines");
    let errors: Vec<(usize, String)> = m
        .errors
        .iter()
        .map(|e| match e {
            DataError::Malformed { line, message, .. } => (*line, message.clone()),
            other => panic!("not a line error: {other}"),
        })
        .collect();
    assert_eq!(errors.iter().map(|e| e.0).collect::<Vec<_>>(), [3, 4, 5, 6]);
    assert!(errors[1].1.contains("any"), "{}", errors[1].1);
    assert!(
        errors[2].1.contains("inside the dataset folder"),
        "{}",
        errors[2].1
    );
    assert!(
        errors[3].1.contains("duplicate id 's0' (first at line 1)"),
        "{}",
        errors[3].1
    );
    let strict = Manifest::read_strict(dir.path()).unwrap_err();
    assert!(strict.to_string().contains("manifest.jsonl:3"), "{strict}");
}

#[test]
fn resume_cuts_a_torn_tail_and_a_second_writer_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path(), 3);
    let info = DatasetInfo::default();
    // What a writer killed mid-line leaves: half a record, no newline.
    let path = dir.path().join(MANIFEST);
    let whole = std::fs::read(&path).unwrap();
    let half = serde_json::to_vec(&record(3, DepthEncoding::Png16)).unwrap();
    std::fs::write(&path, [&whole[..], &half[..half.len() / 2]].concat()).unwrap();
    let torn = Manifest::read(dir.path()).unwrap();
    assert!(
        torn.errors[0].to_string().contains("truncated last line"),
        "{}",
        torn.errors[0]
    );
    assert!(
        DatasetWriter::create(dir.path(), &info).is_err(),
        "New never appends"
    );
    let (writer, existing) = DatasetWriter::open(dir.path(), &info, WriteMode::Resume).unwrap();
    assert_eq!(
        existing,
        HashSet::from(["s0", "s1", "s2"].map(String::from))
    );
    assert_eq!(std::fs::read(&path).unwrap(), whole, "the torn tail is cut");
    // While the writer holds the folder, another one is refused.
    let second = DatasetWriter::open(dir.path(), &info, WriteMode::Resume);
    assert!(second.is_err());
    drop(writer);
    // Resuming with other settings would mix two datasets.
    let other = DatasetInfo {
        description: "another generator".into(),
        ..info
    };
    let refused = DatasetWriter::open(dir.path(), &other, WriteMode::Resume).err();
    assert!(
        matches!(refused, Some(DataError::Invalid { .. })),
        "{refused:?}"
    );
}

#[test]
fn depth_files_of_the_wrong_size_or_with_bad_values_are_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let records = write_dataset(dir.path(), 1);
    let rec = &records[0];
    assert_eq!(rec.depth_encoding, DepthEncoding::F32);
    let depth = dir.path().join(&rec.depth);
    let values = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
    let n = (W * H) as usize;
    let cases: [(Vec<u8>, &str); 4] = [
        (values(&vec![1.0; n - 1]), "expected"),
        (values(&[vec![1.0; n - 1], vec![f32::NAN]].concat()), ""),
        (values(&[vec![1.0; n - 1], vec![-1.0]].concat()), ""),
        (values(&vec![0.0; n]), ""),
    ];
    for (bytes, words) in cases {
        std::fs::write(&depth, bytes).unwrap();
        match load_record_depth(dir.path(), rec) {
            Err(DataError::Invalid { path, reason }) => {
                assert_eq!(path, depth);
                assert!(reason.to_string().contains(words), "{reason}");
                if words.is_empty() {
                    assert!(
                        !matches!(reason, InvalidReason::Value(_)),
                        "a value rule, not a size: {reason}"
                    );
                }
            }
            other => panic!("accepted or another error: {other:?}"),
        }
    }
}

#[test]
fn a_folder_lock_released_within_its_patience_is_taken_and_one_held_longer_is_refused() {
    use ponnet_domain::FolderLock;
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    // Released a moment after the second writer asks (as a forking child's copy would be).
    let held = FolderLock::acquire(dir.path()).unwrap();
    let release = std::thread::spawn(move || {
        std::thread::sleep(FolderLock::PATIENCE / 10);
        drop(held);
    });
    let taken = FolderLock::acquire(dir.path());
    release.join().unwrap();
    assert!(taken.is_ok(), "{:?}", taken.err());
    // Held throughout: refused after the patience, with the folder and the rule in the error.
    let start = Instant::now();
    let err = FolderLock::acquire(dir.path()).unwrap_err();
    assert!(start.elapsed() >= FolderLock::PATIENCE);
    assert!(start.elapsed() < FolderLock::PATIENCE + Duration::from_secs(5));
    let text = err.to_string();
    assert!(
        text.contains("in use by another ponnet process")
            && text.contains(&dir.path().display().to_string()),
        "{text}"
    );
    drop(taken);
}
