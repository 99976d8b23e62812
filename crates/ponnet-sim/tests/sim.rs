//! Simulator behaviour: determinism, physically sensible labels, label balance, and the
//! data pipeline reading what it writes.

use ponnet_data::{Split, SplitMix64};
use ponnet_sim::catalog::{DESTINATIONS, LOCATIONS, OBSTACLES, TARGETS};
use ponnet_sim::scene::{CameraSpec, ObstaclePlacement};
use ponnet_sim::*;
use rapier3d::prelude::Vector;

fn obstacle(name: &str) -> ponnet_sim::catalog::ObjectKind {
    *OBSTACLES.iter().find(|o| o.name == name).unwrap()
}

fn hand_made(obstacles: Vec<ObstaclePlacement>, place: (f32, f32)) -> Scene {
    Scene {
        location: LOCATIONS[0],
        destination: DESTINATIONS[0], // table, 1.2 x 0.8 at 0.72 m
        obstacles,
        target: TARGETS[0], // cup
        place,
        mode: PlacingMode::Uniform,
        camera: CameraSpec {
            eye: Vector::new(0.0, 1.2, -0.6),
            look_at: Vector::new(0.0, 0.72, 0.0),
            width: 64,
            height: 48,
            hfov_deg: 58.0,
        },
    }
}

#[test]
fn a_clear_spot_without_obstacles_is_ndc() {
    let cfg = PhysicsConfig::default();
    let out = simulate(&hand_made(vec![], (0.0, 0.1)), &cfg);
    assert_eq!(out.result, "placed");
    assert!(!out.any(cfg.v_dc), "{:?}", out.max_speed);
}

#[test]
fn driving_the_target_into_an_upright_bottle_is_dc_with_to() {
    let cfg = PhysicsConfig::default();
    let bottle = ObstaclePlacement {
        kind: obstacle("wine bottle"),
        x: 0.0,
        z: 0.0,
        yaw: 0.0,
    };
    let out = simulate(&hand_made(vec![bottle], (0.0, 0.15)), &cfg);
    assert_eq!(out.result, "blocked");
    assert!(
        out.label(CollisionType::TO, cfg.v_dc),
        "{:?}",
        out.max_speed
    );
    assert!(out.any(cfg.v_dc));
}

#[test]
fn settled_untouched_obstacles_stay_below_the_threshold() {
    let cfg = PhysicsConfig::default();
    let far = vec![
        ObstaclePlacement {
            kind: obstacle("mug"),
            x: -0.45,
            z: 0.25,
            yaw: 0.3,
        },
        ObstaclePlacement {
            kind: obstacle("cereal box"),
            x: 0.4,
            z: 0.25,
            yaw: 1.0,
        },
        ObstaclePlacement {
            kind: obstacle("soda can"),
            x: 0.45,
            z: -0.25,
            yaw: 0.0,
        },
    ];
    let out = simulate(&hand_made(far, (0.0, 0.0)), &cfg);
    assert!(
        out.settle_residual < 0.01,
        "settling left {} m/s",
        out.settle_residual
    );
    assert!(
        !out.any(cfg.v_dc),
        "untouched obstacles collided: {:?}",
        out.max_speed
    );
}

#[test]
fn two_hundred_random_scenes_are_roughly_balanced() {
    let cfg = PhysicsConfig::default();
    let dc = (0..200u64)
        .filter(|&i| {
            let mut rng = SplitMix64(ponnet_sim::generate::sample_seed(11, i));
            let scene = Scene::random(&mut rng, 64, 48);
            simulate(&scene, &cfg).any(cfg.v_dc)
        })
        .count();
    eprintln!("DC rate over 200 scenes: {:.1} %", dc as f64 / 2.0);
    assert!(
        (70..=130).contains(&dc),
        "DC {dc} of 200 is outside 35–65 %"
    );
}

fn generate_in_pool(threads: usize, dir: &std::path::Path, cfg: &SimConfig) -> Summary {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| generate(dir, 6, 5, (0, 1), cfg, WriteMode::New, |_| {}).unwrap())
}

#[test]
fn same_seed_gives_the_same_bytes_across_thread_counts_and_shards() {
    let cfg = SimConfig {
        width: 96,
        height: 72,
        ..SimConfig::default()
    };
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    let sa = generate_in_pool(1, a.path(), &cfg);
    generate_in_pool(2, b.path(), &cfg);
    // Two shards into one folder concatenate to the same dataset.
    generate(c.path(), 6, 5, (0, 2), &cfg, WriteMode::New, |_| {}).unwrap();
    generate(c.path(), 6, 5, (1, 2), &cfg, WriteMode::Resume, |_| {}).unwrap();
    assert_eq!(sa.samples, 6);
    for rel in [
        "manifest.jsonl",
        "rgb/000000.png",
        "depth/000003.png",
        "rgb/000005.png",
    ] {
        let x = std::fs::read(a.path().join(rel)).unwrap();
        assert_eq!(
            x,
            std::fs::read(b.path().join(rel)).unwrap(),
            "{rel} differs across thread counts"
        );
        assert_eq!(
            x,
            std::fs::read(c.path().join(rel)).unwrap(),
            "{rel} differs across shards"
        );
    }
    assert!(parse_shard("2/2").is_err() && parse_shard("x").is_err());
}

#[test]
fn the_data_pipeline_reads_and_batches_a_generated_set() {
    use burn::data::dataloader::batcher::Batcher;
    use burn::data::dataset::Dataset;
    let dir = tempfile::tempdir().unwrap();
    let cfg = SimConfig {
        width: 128,
        height: 96,
        ..SimConfig::default()
    };
    generate(dir.path(), 12, 3, (0, 1), &cfg, WriteMode::New, |_| {}).unwrap();
    let report = ponnet_data::validate(dir.path(), 32).unwrap();
    assert_eq!(
        (report.total, report.valid),
        (12, 12),
        "{:?}",
        report.invalid
    );
    let ds = ponnet_data::PonNetDataset::open(dir.path(), Split::Train, 32, 0).unwrap();
    assert_eq!(ds.len(), 10);
    let items: Vec<_> = (0..4).map(|i| ds.get(i).unwrap()).collect();
    let batch = ponnet_data::PonNetBatcher.batch(items, &burn::tensor::Device::flex());
    assert_eq!(batch.input.x_r.dims(), [4, 3, 32, 32]);
    assert_eq!(batch.targets.types.unwrap().dims(), [4, 4]);
}
