//! Ranking candidate placing areas of a simulated frame: one batched forward that agrees
//! with predicting each candidate alone, lowest risk first, clear errors.

use ponnet::data::{Frame, Manifest, RankError, RecordImages, grid_rois, prepare_frame, rank_rois};
use ponnet::sim::{SimConfig, WriteMode, generate};
use ponnet::{Device, Preset};

#[test]
fn candidates_of_a_simulated_frame_rank_by_their_own_predictions() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = SimConfig {
        width: 96,
        height: 72,
        ..Default::default()
    };
    generate(dir.path(), 2, 5, (0, 1), &cfg, WriteMode::New, |_| {}).unwrap();
    let manifest = Manifest::read_strict(dir.path()).unwrap();
    let r = &manifest.records[0].1;
    let images = RecordImages::load(dir.path(), r).unwrap();
    let (frame, depth) = (images.frame(r), &images.depth);
    let mut rois = vec![r.roi];
    rois.extend(
        grid_rois(96, 72, 32, 16)
            .into_iter()
            .filter(|c| depth.has_depth_in(*c)),
    );
    assert!(rois.len() > 4, "the grid covers the frame: {rois:?}");

    let device = Device::flex();
    let model = Preset::Tiny.config().init(&device).into_inference();
    let ranked = rank_rois(&model, &frame, &rois, &device).unwrap();
    assert_eq!(ranked.len(), rois.len());
    assert!(
        ranked.windows(2).all(|w| w[0].p_dc <= w[1].p_dc),
        "lowest risk first"
    );
    let mut seen: Vec<usize> = ranked.iter().map(|c| c.index).collect();
    seen.sort();
    assert_eq!(
        seen,
        (0..rois.len()).collect::<Vec<_>>(),
        "every candidate once"
    );
    for c in &ranked {
        assert_eq!(c.roi, rois[c.index]);
        let alone = prepare_frame(
            &Frame {
                roi: c.roi,
                ..frame
            },
            model.config().input_size,
        );
        let p: f32 = model
            .predict(alone.unwrap().to_input(&device))
            .p_dc
            .into_scalar();
        assert!((p - c.p_dc).abs() < 1e-5, "batched {} vs alone {p}", c.p_dc);
    }

    assert_eq!(
        rank_rois(&model, &frame, &[], &device).unwrap_err(),
        RankError::NoCandidates
    );
    let outside = ponnet::data::Roi {
        x: 90,
        y: 60,
        w: 20,
        h: 20,
    };
    let err = rank_rois(&model, &frame, &[r.roi, outside], &device).unwrap_err();
    assert!(matches!(err, RankError::Invalid { index: 1, .. }), "{err}");
    assert!(err.to_string().contains("candidate 1"), "{err}");
}

#[test]
fn the_grid_covers_the_frame_in_squares() {
    let g = grid_rois(96, 72, 32, 16);
    assert_eq!(g.len(), 5 * 3);
    assert!(
        g.iter()
            .all(|r| r.x + r.w <= 96 && r.y + r.h <= 72 && r.w == 32 && r.h == 32)
    );
    assert!(grid_rois(96, 72, 100, 16).is_empty());
    assert!(grid_rois(96, 72, 32, 0).is_empty());
}
