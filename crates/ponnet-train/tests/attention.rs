//! `attention_eval` on a tiny simulated set with an untrained tiny model: every DC sample
//! accounted for, curves that meet where deletion and insertion show the same input, the
//! report written and read back, and the errors of data without masks and of a model
//! without attention.

mod common;

use std::path::Path;

use burn::tensor::Device;
use ponnet_data::{Split, Splits};
use ponnet_model::{AttentionKind, InferencePonNet, Modality, Preset};
use ponnet_train::attention::{
    AttentionError, AttentionEvalConfig, AttentionReport, CurveKind, MapName, Order, Phase, Stream,
    attention_eval,
};

fn config() -> AttentionEvalConfig {
    AttentionEvalConfig {
        split: Split::Train,
        curve_samples: 3,
        steps: 4,
        overlays: 2,
        ..Default::default()
    }
}

fn tiny_model(device: &Device) -> InferencePonNet {
    Preset::Tiny.config().init(device).into_inference()
}

fn dc_in_train(data: &Path) -> usize {
    let splits = Splits::open(data, ponnet_train::SPLIT_SEED).unwrap();
    let records = splits.records(Split::Train);
    records.iter().filter(|(_, r)| r.labels.any == 1).count()
}

/// The curve of one stream, order and kind.
fn curve(report: &AttentionReport, key: (Stream, Order, CurveKind)) -> Vec<f64> {
    let c = report
        .curves
        .iter()
        .find(|c| (c.stream, c.order, c.kind) == key);
    c.unwrap().points.iter().map(|p| p.1).collect()
}

#[test]
fn every_dc_sample_is_scored_or_counted_and_the_curves_meet_at_their_ends() {
    let (data, out) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    common::simulated_dataset(data.path(), 48, 21);
    let device = Device::flex();
    let mut seen = (0, 0);
    let report = attention_eval(
        &tiny_model(&device),
        data.path(),
        &config(),
        out.path(),
        &device,
        &mut |phase, n| match phase {
            Phase::Pointing => seen.0 += n,
            Phase::Curves => seen.1 += n,
        },
    )
    .unwrap();
    let dc = dc_in_train(data.path());
    assert_eq!((report.dc_samples, seen.0), (dc, dc));
    assert_eq!(report.scored + report.not_in_view, dc);
    assert!(report.scored >= 3, "{report:?}");
    assert_eq!((report.curve_samples, seen.1), (3, 3));
    let names: Vec<MapName> = report.maps.iter().map(|m| m.map).collect();
    assert_eq!(names, MapName::ALL);
    for m in &report.maps {
        let (lo, hi) = m.pointing_interval;
        assert!(
            0.0 <= lo && lo <= m.pointing && m.pointing <= hi && hi <= 1.0,
            "{m:?}"
        );
        assert!((0.0..=1.0).contains(&m.mass_share), "{m:?}");
    }
    let (ar, ad) = report.alpha.unwrap();
    assert!(
        (ar + ad - 1.0).abs() < 1e-4,
        "fusion weights sum to 1: {ar} {ad}"
    );
    assert_eq!(report.curves.len(), 2 * 3 * 2);
    for stream in Stream::ALL {
        for order in Order::ALL {
            let del = curve(&report, (stream, order, CurveKind::Deletion));
            let ins = curve(&report, (stream, order, CurveKind::Insertion));
            assert_eq!(del.len(), 5);
            assert!(del.iter().chain(&ins).all(|p| (0.0..=1.0).contains(p)));
            // Both show the whole input at one end and the empty input at the other.
            assert!((del[0] - ins[4]).abs() < 1e-5, "{stream:?} {order:?}");
            assert!((del[4] - ins[0]).abs() < 1e-5, "{stream:?} {order:?}");
        }
    }
    // One empty input is the same whatever the order.
    let empty = |order| curve(&report, (Stream::Depth, order, CurveKind::Deletion))[4];
    assert!((empty(Order::Attention) - empty(Order::Random)).abs() < 1e-5);
    assert_eq!(report.area_tests.len(), 2 * 2 * 2);

    let files = report.write(out.path(), "tiny").unwrap();
    assert_eq!(files.len(), 4, "{files:?}");
    let json = std::fs::read_to_string(out.path().join("attention.json")).unwrap();
    let back: AttentionReport = serde_json::from_str(&json).unwrap();
    assert_eq!(
        (back.scored, back.maps.len(), back.curves.len()),
        (report.scored, 4, 12)
    );
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(
        back.maps
            .iter()
            .zip(&report.maps)
            .all(|(a, b)| close(a.pointing, b.pointing))
    );
    let md = std::fs::read_to_string(out.path().join("attention.md")).unwrap();
    assert!(md.contains("| centre prior |") && md.contains("| depth | insertion |"));
    assert_eq!(report.overlays.len(), 2);
    for path in &report.overlays {
        let (w, h) = image::image_dimensions(path).unwrap();
        assert_eq!(w, 2 * h + 4, "two square panels side by side: {path:?}");
    }
}

#[test]
fn data_without_masks_and_a_model_without_attention_are_refused() {
    let (data, out) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    common::simulated_dataset(data.path(), 24, 5);
    let device = Device::flex();
    let mut single = Preset::Tiny.config();
    single.attention = AttentionKind::None;
    single.modality = Modality::Depth;
    let plain = single.init(&device).into_inference();
    let err = attention_eval(
        &plain,
        data.path(),
        &config(),
        out.path(),
        &device,
        &mut |_, _| {},
    );
    assert!(
        matches!(err, Err(AttentionError::NoAttention(AttentionKind::None))),
        "{err:?}"
    );

    // The same set as an older simulator wrote it: no `mask` in the extras.
    let manifest = data.path().join("manifest.jsonl");
    let text = std::fs::read_to_string(&manifest).unwrap();
    let stripped: String = text
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["extras"].as_object_mut().unwrap().remove("mask");
            format!("{v}\n")
        })
        .collect();
    std::fs::write(&manifest, stripped).unwrap();
    let err = attention_eval(
        &tiny_model(&device),
        data.path(),
        &config(),
        out.path(),
        &device,
        &mut |_, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("manifest.jsonl") && err.contains("has no instance mask"),
        "{err}"
    );

    let bad = AttentionEvalConfig {
        steps: 0,
        ..config()
    };
    assert!(matches!(
        bad.check(),
        Err(AttentionError::Flag { flag: "steps", .. })
    ));
}
