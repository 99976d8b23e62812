//! The data path: normal-image parity with the reference, a dataset round trip (write,
//! read, split, batch, cache), the lab layout, and one test per kind of bad data.

mod common;

use std::path::{Path, PathBuf};

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataset::Dataset;
use burn::tensor::Device;
use common::{Fixture, values};
use ponnet_data::*;

#[test]
fn surface_normals_match_the_reference() {
    let fx = Fixture::open("depth_io.safetensors");
    let (shape, depth) = fx.f32("depth");
    let (_, k) = fx.f32("intrinsics");
    let got = surface_normals(&depth, shape[1], shape[0], k[0], k[1]);
    let (want_shape, want) = fx.f32("normals");
    assert_eq!(want_shape, vec![3, shape[0], shape[1]]);
    let max = got
        .iter()
        .zip(&want)
        .map(|(g, w)| (g - w).abs())
        .fold(0f32, f32::max);
    eprintln!("normals: max |diff| = {max:.3e}");
    assert!(max <= 1e-5, "normals differ by {max}");
}

/// A synthetic frame: a tilted floor plane with a box, and a colour gradient.
fn synthetic_frame(w: u32, h: u32, seed: u32) -> (RgbFrame, DepthFrame) {
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    let mut depth = Vec::with_capacity((w * h) as usize);
    for v in 0..h {
        for u in 0..w {
            rgb.extend([
                (u * 255 / w) as u8,
                (v * 255 / h) as u8,
                ((u + v + seed) % 256) as u8,
            ]);
            let boxed = (w / 3..w / 2).contains(&u) && (h / 3..h / 2).contains(&v);
            depth.push(1.0 + 0.002 * v as f32 - if boxed { 0.1 } else { 0.0 });
        }
    }
    (
        RgbFrame {
            width: w,
            height: h,
            data: rgb,
        },
        DepthFrame {
            width: w,
            height: h,
            data: depth,
        },
    )
}

fn record(i: usize, w: u32, h: u32, encoding: DepthEncoding) -> SampleRecord {
    let ext = match encoding {
        DepthEncoding::Png16 => "png",
        DepthEncoding::F32 => "f32",
    };
    SampleRecord {
        id: format!("s{i:04}"),
        rgb: PathBuf::from(format!("rgb/{i:04}.png")),
        depth: PathBuf::from(format!("depth/{i:04}.{ext}")),
        depth_encoding: encoding,
        depth_scale: 0.001,
        intrinsics: Intrinsics {
            fx: 50.0,
            fy: 50.0,
            cx: w as f32 / 2.0,
            cy: h as f32 / 2.0,
        },
        camera_height: 1.0,
        target: TargetSize {
            w: 0.1,
            h: 0.2,
            l: 0.05,
        },
        roi: Roi {
            x: 4,
            y: 4,
            w: w - 8,
            h: h - 8,
        },
        labels: Labels {
            any: (i % 2) as u8,
            ao: Some(0),
            to: Some((i % 2) as u8),
            oo: Some(0),
            od: Some(0),
        },
        split: None,
        extras: Default::default(),
    }
}

fn write_sample(root: &Path, rec: &SampleRecord, rgb: &RgbFrame, depth: &DepthFrame) {
    std::fs::create_dir_all(root.join("rgb")).unwrap();
    std::fs::create_dir_all(root.join("depth")).unwrap();
    image::RgbImage::from_raw(rgb.width, rgb.height, rgb.data.clone())
        .unwrap()
        .save(root.join(&rec.rgb))
        .unwrap();
    match rec.depth_encoding {
        DepthEncoding::Png16 => {
            decode::save_depth_png16(&root.join(&rec.depth), depth, rec.depth_scale).unwrap()
        }
        DepthEncoding::F32 => std::fs::write(
            root.join(&rec.depth),
            depth
                .data
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect::<Vec<u8>>(),
        )
        .unwrap(),
    }
}

/// Writes `n` valid samples; returns the records.
fn write_dataset(root: &Path, n: usize) -> Vec<SampleRecord> {
    let mut writer = DatasetWriter::create(root, &DatasetInfo::default()).unwrap();
    let mut out = vec![];
    for i in 0..n {
        let enc = if i % 3 == 0 {
            DepthEncoding::F32
        } else {
            DepthEncoding::Png16
        };
        let rec = record(i, 40, 30, enc);
        let (rgb, depth) = synthetic_frame(40, 30, i as u32);
        write_sample(root, &rec, &rgb, &depth);
        writer.push(&rec).unwrap();
        out.push(rec);
    }
    writer.finish().unwrap();
    out
}

#[test]
fn dataset_round_trip_split_batch_and_cache() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let written = write_dataset(root, 24);
    let manifest = Manifest::read_strict(root).unwrap();
    assert_eq!(
        manifest
            .records
            .iter()
            .map(|(_, r)| r.clone())
            .collect::<Vec<_>>(),
        written
    );

    let splits = split_records(&manifest.records, 7, &root.join("manifest.jsonl")).unwrap();
    let sizes: Vec<usize> = [Split::Train, Split::Valid, Split::Test]
        .iter()
        .map(|s| splits[s].len())
        .collect();
    assert_eq!(sizes, vec![20, 2, 2], "10:1:1");
    assert_eq!(
        split_records(&manifest.records, 7, &root.join("manifest.jsonl")).unwrap()[&Split::Test],
        splits[&Split::Test],
        "seeded split is deterministic"
    );
    assert_ne!(
        split_records(&manifest.records, 8, &root.join("manifest.jsonl")).unwrap()[&Split::Train],
        splits[&Split::Train]
    );

    let ds = PonNetDataset::open(root, Split::Train, 16, 7).unwrap();
    assert_eq!(ds.len(), 20);
    let samples: Vec<PonNetSample> = ponnet::data::load_samples(&ds, &[0, 1, 2, 3]).unwrap();
    assert_eq!(
        samples[0],
        ds.get(0).unwrap(),
        "parallel and sequential decoding agree"
    );
    let device = Device::flex();
    let batch = PonNetBatcher.batch(samples.clone(), &device);
    assert_eq!(batch.input.x_r.dims(), [4, 3, 16, 16]);
    assert_eq!(batch.input.x_d.dims(), [4, 3, 16, 16]);
    assert_eq!(
        values(batch.input.x_h.clone()),
        [0.1, 0.2, 0.05, 1.0].repeat(4)
    );
    let want_any: Vec<i64> = samples.iter().map(|s| s.labels.any as i64).collect();
    assert_eq!(
        batch
            .targets
            .any
            .clone()
            .into_data()
            .convert::<i64>()
            .try_into_vec::<i64>()
            .unwrap(),
        want_any
    );
    assert_eq!(batch.targets.types.as_ref().unwrap().dims(), [4, 4]);
    // ImageNet normalisation of the RGB channel 0 value of sample 0, pixel 0.
    let r0 = samples[0].frame.rgb[0];
    assert!((values(batch.input.x_r.clone())[0] - (r0 - 0.485) / 0.229).abs() < 1e-6);

    // Cache: same samples within the u8 quantisation step.
    let cache = root.join("train.cache");
    build_cache(&ds, 16, &cache, 5, 7, |_| {}).unwrap();
    let cached = CachedDataset::open(&cache).unwrap();
    assert_eq!(cached.len(), ds.len());
    for i in [0, 7, 19] {
        let (a, b) = (ds.get(i).unwrap(), cached.get(i).unwrap());
        assert_eq!(
            (a.id.clone(), a.labels, a.frame.x_h),
            (b.id.clone(), b.labels, b.frame.x_h)
        );
        for (got, want) in [
            (&b.frame.rgb, &a.frame.rgb),
            (&b.frame.normals, &a.frame.normals),
        ] {
            let max = got
                .iter()
                .zip(want.iter())
                .map(|(g, w)| (g - w).abs())
                .fold(0f32, f32::max);
            assert!(
                max <= 0.5 / 255.0 + 1e-6,
                "cache quantisation error {max} > 0.5/255"
            );
        }
    }
    // A truncated cache is refused.
    let bytes = std::fs::read(&cache).unwrap();
    std::fs::write(&cache, &bytes[..bytes.len() - 10]).unwrap();
    assert!(
        CachedDataset::open(&cache)
            .unwrap_err()
            .to_string()
            .contains("train.cache")
    );
}

#[test]
fn flips_mirror_the_normals_and_live_input_has_model_shapes() {
    let (rgb, depth) = synthetic_frame(40, 30, 0);
    let frame = Frame {
        rgb: &rgb,
        depth: &depth,
        intrinsics: Intrinsics {
            fx: 50.0,
            fy: 50.0,
            cx: 20.0,
            cy: 15.0,
        },
        roi: Roi {
            x: 0,
            y: 0,
            w: 40,
            h: 30,
        },
        target: TargetSize {
            w: 0.1,
            h: 0.1,
            l: 0.1,
        },
        camera_height: 0.9,
    };
    let p = prepare_frame(&frame, 8).unwrap();
    let f = p.flipped();
    assert_eq!(f.flipped(), p, "a double flip is the identity");
    // pixel (row 2, col 1) of the flip is pixel (row 2, col 6) mirrored; x normal negated.
    let (s, i, j) = (8, 2 * 8 + 1, 2 * 8 + 6);
    assert_eq!(f.rgb[i], p.rgb[j]);
    assert!((f.normals[i] - (1.0 - p.normals[j])).abs() < 1e-6);
    assert_eq!(
        f.normals[s * s + i],
        p.normals[s * s + j],
        "y component unchanged"
    );
    let input = live_input(&frame, 32, &Device::flex()).unwrap();
    assert_eq!(input.x_r.dims(), [1, 3, 32, 32]);
    assert_eq!(values(input.x_h), vec![0.1, 0.1, 0.1, 0.9]);
}

fn expect_invalid(err: DataError, kind: &str, file: &str) {
    assert_eq!(err.kind(), kind, "{err}");
    assert!(err.to_string().contains(file), "'{err}' should name {file}");
}

#[test]
fn each_kind_of_bad_data_is_a_named_error() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let recs = write_dataset(root, 3);
    let load = |r: &SampleRecord| load_record(root, r, 16).unwrap_err();
    let png = recs[1].clone();
    let raw = recs[0].clone();

    // missing file
    let mut r = png.clone();
    r.rgb = "rgb/absent.png".into();
    expect_invalid(load(&r), "missing file", "absent.png");
    // corrupt and truncated PNG, corrupt JPEG
    std::fs::write(root.join("rgb/corrupt.png"), b"\x89PNG\r\n\x1a\nnonsense").unwrap();
    r.rgb = "rgb/corrupt.png".into();
    expect_invalid(load(&r), "corrupt image", "corrupt.png");
    let good = std::fs::read(root.join(&png.rgb)).unwrap();
    std::fs::write(root.join("rgb/truncated.png"), &good[..good.len() / 2]).unwrap();
    r.rgb = "rgb/truncated.png".into();
    expect_invalid(load(&r), "corrupt image", "truncated.png");
    std::fs::write(root.join("rgb/bad.jpg"), b"\xff\xd8\xff\xe0garbage").unwrap();
    r.rgb = "rgb/bad.jpg".into();
    expect_invalid(load(&r), "corrupt image", "bad.jpg");
    // depth size differs from RGB
    let (small_rgb, _) = synthetic_frame(20, 30, 0);
    image::RgbImage::from_raw(20, 30, small_rgb.data)
        .unwrap()
        .save(root.join("rgb/small.png"))
        .unwrap();
    let mut r = png.clone();
    r.rgb = "rgb/small.png".into();
    r.roi = Roi {
        x: 0,
        y: 0,
        w: 10,
        h: 10,
    };
    expect_invalid(load(&r), "depth/RGB size mismatch", "small.png");
    // ROI outside the frame, empty ROI
    let mut r = png.clone();
    r.roi = Roi {
        x: 30,
        y: 0,
        w: 20,
        h: 10,
    };
    expect_invalid(load(&r), "ROI outside frame or empty", "0001.png");
    r.roi = Roi {
        x: 0,
        y: 0,
        w: 0,
        h: 10,
    };
    expect_invalid(load(&r), "ROI outside frame or empty", "0001.png");
    // NaN, negative, all-zero depth
    let write_raw = |name: &str, vals: Vec<f32>| {
        std::fs::write(
            root.join("depth").join(name),
            vals.iter()
                .flat_map(|v| v.to_le_bytes())
                .collect::<Vec<u8>>(),
        )
        .unwrap();
        let mut r = raw.clone();
        r.depth = PathBuf::from("depth").join(name);
        r
    };
    let mut d = vec![1.0f32; 40 * 30];
    d[5] = f32::NAN;
    expect_invalid(
        load(&write_raw("nan.f32", d.clone())),
        "non-finite depth",
        "nan.f32",
    );
    d[5] = -0.5;
    expect_invalid(load(&write_raw("neg.f32", d)), "negative depth", "neg.f32");
    expect_invalid(
        load(&write_raw("zero.f32", vec![0.0; 40 * 30])),
        "all-zero depth",
        "zero.f32",
    );
    expect_invalid(
        load(&write_raw("short.f32", vec![1.0; 100])),
        "invalid value",
        "short.f32",
    );

    // malformed JSON line and unknown label value, via the manifest and the validation pass
    let mut manifest = std::fs::read_to_string(root.join("manifest.jsonl")).unwrap();
    manifest.push_str("{\"id\": \"broken\", \n");
    let mut bad_label = serde_json::to_value(&recs[2]).unwrap();
    bad_label["labels"]["any"] = serde_json::json!(2);
    manifest.push_str(&(bad_label.to_string() + "\n"));
    let mut missing = recs[2].clone();
    missing.id = "missing-file".into(); // its own id: a repeated one is its own error
    missing.rgb = "rgb/absent.png".into();
    manifest.push_str(&(serde_json::to_string(&missing).unwrap() + "\n"));
    std::fs::write(root.join("manifest.jsonl"), manifest).unwrap();
    let err = Manifest::read_strict(root).unwrap_err();
    assert_eq!(err.kind(), "malformed record");
    assert!(err.to_string().contains("manifest.jsonl:4"), "{err}");
    let report = validate(root, 16).unwrap();
    assert_eq!((report.total, report.valid), (6, 3));
    assert_eq!(report.counts.get("malformed record"), Some(&2));
    assert_eq!(report.counts.get("missing file"), Some(&1));
    assert!(
        report
            .invalid
            .iter()
            .any(|s| s.line == 5 && s.message.contains("label 'any' = 2")),
        "{:?}",
        report.invalid
    );
    assert!(
        report
            .invalid
            .iter()
            .any(|s| s.line == 6 && s.message.contains("absent.png")),
        "{:?}",
        report.invalid
    );
}

/// Writes a lab-layout tree with `n` samples in `split`.
fn write_lab_tree(root: &Path, split: &str, n: usize, label_fields: &str) {
    let pre = root.join("03preprocessed");
    for sub in ["rgb", "depth", "meta", "y"] {
        std::fs::create_dir_all(pre.join(sub)).unwrap();
    }
    std::fs::create_dir_all(root.join(split).join("RGB")).unwrap();
    std::fs::create_dir_all(root.join(split).join("depth")).unwrap();
    let (mut rgb_l, mut dep_l, mut meta_l, mut y_l) =
        (String::new(), String::new(), String::new(), String::new());
    for i in 0..n {
        let (rgb, _) = synthetic_frame(24, 24, i as u32);
        image::RgbImage::from_raw(24, 24, rgb.data.clone())
            .unwrap()
            .save(pre.join(format!("rgb/{i}.png")))
            .unwrap();
        image::RgbImage::from_raw(24, 24, rgb.data)
            .unwrap()
            .save(pre.join(format!("depth/{i}.png")))
            .unwrap();
        std::fs::write(pre.join(format!("meta/{i}.csv")), "0.1, 0.2, 0.3, 1.1\n").unwrap();
        std::fs::write(pre.join(format!("y/{i}.csv")), label_fields).unwrap();
        rgb_l += &format!("rgb/{i}.png\n");
        dep_l += &format!("depth/{i}.png\n");
        meta_l += &format!("meta/{i}.csv\n");
        y_l += &format!("y/{i}.csv\n");
    }
    std::fs::write(
        root.join(split).join(format!("RGB/N10k_{split}.txt")),
        rgb_l,
    )
    .unwrap();
    std::fs::write(
        root.join(split).join(format!("depth/N10k_{split}.txt")),
        dep_l,
    )
    .unwrap();
    std::fs::write(root.join(split).join(format!("meta_{split}.txt")), meta_l).unwrap();
    std::fs::write(root.join(split).join(format!("y_{split}.txt")), y_l).unwrap();
}

#[test]
fn lab_release_layout_is_read_and_bad_csv_is_named() {
    let dir = tempfile::tempdir().unwrap();
    write_lab_tree(dir.path(), "valid", 3, "0,1,0,0,1\n");
    let ds = LabDataset::open(dir.path(), Split::Valid, 16).unwrap();
    assert_eq!(ds.len(), 3);
    let s = ds.get(2).unwrap();
    assert_eq!(s.frame.x_h, [0.1, 0.2, 0.3, 1.1]);
    assert_eq!(
        s.labels,
        Labels {
            any: 1,
            ao: Some(0),
            to: Some(1),
            oo: Some(0),
            od: Some(0)
        }
    );
    assert_eq!(s.frame.rgb.len(), 3 * 16 * 16);
    let batch = PonNetBatcher.batch(vec![s], &Device::flex());
    assert_eq!(batch.input.x_d.dims(), [1, 3, 16, 16]);

    let dir = tempfile::tempdir().unwrap();
    write_lab_tree(dir.path(), "test", 1, "0,1,0,1\n");
    let err = LabDataset::open(dir.path(), Split::Test, 16).unwrap_err();
    assert_eq!(err.kind(), "malformed record");
    assert!(
        err.to_string().contains("0.csv") && err.to_string().contains("4 fields, expected 5"),
        "{err}"
    );
    let dir = tempfile::tempdir().unwrap();
    write_lab_tree(dir.path(), "test", 1, "0,1,0,0,3\n");
    let err = LabDataset::open(dir.path(), Split::Test, 16).unwrap_err();
    assert_eq!(err.kind(), "unknown label value", "{err}");
}
