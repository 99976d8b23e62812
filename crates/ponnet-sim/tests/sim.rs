//! Simulator behaviour: the follow-through motion, the relative-speed label, invalid
//! scenes, the sensor model, determinism, label balance, and the data pipeline reading
//! what it writes.

use ponnet_data::{Split, SplitMix64};
use ponnet_sim::catalog::{DESTINATIONS, LOCATIONS, OBSTACLES, TARGETS};
use ponnet_sim::render::{render, solids};
use ponnet_sim::scene::{CameraSpec, Lighting, ObstaclePlacement, Pattern, Surface, TargetObject};
use ponnet_sim::*;
use rapier3d::prelude::{Pose, Vector};

fn obstacle(name: &str) -> ponnet_sim::catalog::ObjectKind {
    *OBSTACLES.iter().find(|o| o.name == name).unwrap()
}

const TOP: f32 = 0.72; // the table of `hand_made`

/// `name` standing upright at `(x, z)` on the table, just above it.
fn upright(name: &str, x: f32, z: f32) -> ObstaclePlacement {
    let kind = obstacle(name);
    let mid = |(a, b): (f32, f32)| (a + b) / 2.0;
    ObstaclePlacement {
        kind,
        drop: Pose::from_translation(Vector::new(x, TOP + kind.shape.height() / 2.0 + 0.002, z)),
        mass: mid(kind.mass),
        friction: mid(kind.material.friction()),
        restitution: mid(kind.material.restitution()),
        surface: Surface {
            material: kind.material,
            ..Surface::matte([0.8, 0.3, 0.2], Pattern::Plain)
        },
    }
}

/// A table (1.2 × 0.8 m, front edge at z = −0.4) with a cup to place at `place`.
fn hand_made(obstacles: Vec<ObstaclePlacement>, place: (f32, f32), arm_speed: f32) -> Scene {
    Scene {
        location: LOCATIONS[0],
        destination: DESTINATIONS[0],
        obstacles,
        target: TargetObject {
            kind: TARGETS[0],
            mass: 0.2,
            surface: Surface::matte([0.9, 0.9, 0.9], Pattern::Plain),
        },
        place,
        yaw: 0.0,
        arm_speed,
        light: Lighting {
            offset: Vector::new(0.3, 1.5, -0.4),
            intensity: 0.8,
            ambient: 0.25,
            tint: [1.0; 3],
        },
        camera: CameraSpec {
            eye: Vector::new(place.0, 1.25, place.1 - 0.75),
            look_at: Vector::new(place.0, TOP, place.1),
            width: 160,
            height: 120,
            hfov_deg: 58.0,
        },
    }
}

#[test]
fn every_target_is_set_down_on_a_clear_spot_without_a_dc() {
    // Low targets (sponge, soap, snack box) too: the hand stays above the target's bottom,
    // so the target, not the hand, reaches the surface.
    let cfg = PhysicsConfig::default();
    for kind in TARGETS {
        let mut scene = hand_made(vec![], (0.0, 0.1), 0.1);
        scene.target.kind = kind;
        let out = simulate(&scene, &cfg).unwrap();
        assert_eq!(out.result, ArmResult::Placed, "{}", kind.name);
        assert!(!out.any(cfg.v_dc), "{}: peaks {:?}", kind.name, out.peak);
        assert!(!out.swept_hit, "{}", kind.name);
        assert!(
            out.release_height.abs() < 0.005,
            "{} released {} m above the table",
            kind.name,
            out.release_height
        );
    }
}

#[test]
fn an_obstacle_in_the_path_is_pushed_not_stopped_at() {
    let cfg = PhysicsConfig::default();
    let tin = upright("food tin", 0.0, -0.15);
    let out = simulate(&hand_made(vec![tin], (0.0, 0.15), 0.08), &cfg).unwrap();
    assert!(out.swept_hit, "the tin stands in the path");
    assert_eq!(out.result, ArmResult::Placed, "the hand kept to its path");
    assert!(
        out.max_displacement > 0.1,
        "the tin moved only {} m",
        out.max_displacement
    );
    assert!(out.peak(CollisionType::TO) > 0.0 || out.peak(CollisionType::AO) > 0.0);
}

#[test]
fn the_label_is_the_relative_contact_speed_against_v_dc() {
    let cfg = PhysicsConfig::default();
    let book = || upright("thick book", 0.0, -0.1);
    let peak = |speed: f32| {
        let out = simulate(&hand_made(vec![book()], (0.0, 0.15), speed), &cfg).unwrap();
        // The impact while extending (lifting afterwards rubs at its own speed).
        let extend = out.phase_peak(Phase::Extend);
        let p = extend[CollisionType::TO.index()].max(extend[CollisionType::AO.index()]);
        eprintln!("arm {speed} m/s: peaks {:?}", out.peak);
        (p, out)
    };
    let (fast, fast_out) = peak(0.14);
    let (slow, slow_out) = peak(0.06);
    // The hand meets the book at about its own speed.
    assert!(
        (0.7 * 0.14..=1.4 * 0.14).contains(&fast),
        "fast impact {fast}"
    );
    assert!(
        (0.5 * 0.06..=1.4 * 0.06).contains(&slow),
        "slow impact {slow}"
    );
    assert!(fast_out.any(cfg.v_dc), "0.14 m/s into a book is damaging");
    assert!(
        !slow_out.any(cfg.v_dc),
        "0.06 m/s is not: {:?}",
        slow_out.peak
    );
    // The threshold decides: the slow push is damaging under a 0.02 m/s rule.
    assert!(slow_out.any(0.02));
}

#[test]
fn a_slow_push_is_damaging_only_where_it_sets_something_off() {
    // The hand meets both obstacles below v_dc: a squat alarm clock slides along, a tall
    // bottle topples. The path meets each, so the label is the physics', not the geometry's.
    let cfg = PhysicsConfig::default();
    let run = |name: &str| {
        let out = simulate(
            &hand_made(vec![upright(name, 0.0, -0.15)], (0.0, 0.15), 0.07),
            &cfg,
        )
        .unwrap();
        eprintln!(
            "{name}: peaks {:?} by phase {:?}, moved {} m",
            out.peak, out.phase_peak, out.max_displacement
        );
        assert!(out.swept_hit, "the {name} stands in the path");
        out
    };
    let clock = run("alarm clock");
    assert!(clock.max_displacement > 0.05, "the clock was pushed along");
    assert!(
        !clock.any(cfg.v_dc),
        "sliding the clock is not damaging: {:?}",
        clock.peak
    );
    let bottle = run("wine bottle");
    assert!(
        bottle.any(cfg.v_dc),
        "the toppled bottle is: {:?}",
        bottle.peak
    );
}

#[test]
fn settled_untouched_obstacles_stay_below_the_threshold() {
    let cfg = PhysicsConfig::default();
    let far = vec![
        upright("mug", -0.45, 0.25),
        upright("cereal box", 0.4, 0.25),
        upright("soda can", 0.45, -0.25),
    ];
    let out = simulate(&hand_made(far, (0.0, 0.0), 0.1), &cfg).unwrap();
    assert!(
        out.settle_residual < 0.03,
        "settling left {} m/s",
        out.settle_residual
    );
    assert!(
        !out.any(cfg.v_dc),
        "untouched obstacles collided: {:?}",
        out.peak
    );
}

#[test]
fn an_invalid_scene_is_an_error_and_is_dropped_from_the_dataset() {
    let cfg = PhysicsConfig::default();
    // Dropped beyond the table's edge: it ends on the floor before the motion.
    let off = upright("soda can", 0.75, 0.0);
    assert_eq!(
        simulate(&hand_made(vec![off], (0.0, 0.1), 0.1), &cfg),
        Err(Invalid::ObstacleFell)
    );
    // Generated samples are the valid draws; the dropped ones are counted.
    let small = SimConfig {
        width: 32,
        height: 24,
        ..SimConfig::default()
    };
    let samples: Vec<SimSample> = (0..24).map(|i| make_sample(3, i, &small)).collect();
    let dropped: u32 = samples.iter().flat_map(|s| s.rejected.values()).sum();
    assert!(dropped > 0, "no invalid draw among 24 samples");
    for s in &samples {
        let top = s.scene.destination.height;
        assert!(
            s.outcome
                .settled
                .iter()
                .all(|b| b.pose.translation.y > top - 0.01)
        );
        let counted: u64 = s.record.extras["rejected"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_u64().unwrap())
            .sum();
        assert_eq!(counted, s.rejected.values().map(|&n| n as u64).sum::<u64>());
    }
}

/// Pixels covered by the obstacles of `scene`, and the sensor's depth there.
#[test]
fn a_vessel_is_hollow_in_the_picture_and_holds_what_falls_into_it() {
    use ponnet_sim::geometry::{Geometry, collider_shape};
    let bowl = obstacle("bowl");
    let (h, r) = (bowl.shape.height(), bowl.shape.radius());
    let ponnet_sim::catalog::Shape::Vessel { wall, .. } = bowl.shape else {
        panic!("the bowl is a vessel");
    };
    let g = Geometry::of(&collider_shape(bowl.shape));
    // Straight down the axis: the inner floor, not the rim's plane.
    let down = g.cast(Vector::new(0.0, 1.0, 0.0), -Vector::Y).unwrap();
    let floor = 1.0 - down.t_in;
    assert!(
        (floor - (-h / 2.0 + wall)).abs() < 1e-4,
        "the axis ray meets y = {floor}, the floor's top is {}",
        -h / 2.0 + wall
    );
    // Sideways at the rim's height: the ray leaves the first wall piece within a few wall
    // thicknesses and goes on through the empty inside to the far wall.
    let y = h / 2.0 - 0.005;
    let side = g.cast(Vector::new(0.0, y, -1.0), Vector::Z).unwrap();
    assert!(side.t_out - side.t_in < 3.0 * wall, "wall {side:?}");
    let far = g
        .cast(Vector::new(0.0, y, -1.0 + side.t_out + 1e-3), Vector::Z)
        .unwrap();
    assert!(
        far.t_in > 1.5 * (r - wall) - 0.01,
        "the far wall is only {} m on",
        far.t_in
    );
    // A toy block dropped over an upright bowl settles inside it, below the rim.
    let mut block = upright("toy block", 0.0, 0.0);
    block.drop.translation.y = TOP + h + 0.08;
    let scene = hand_made(vec![upright("bowl", 0.0, 0.0), block], (0.3, 0.1), 0.08);
    let out = simulate(&scene, &PhysicsConfig::default()).unwrap();
    let rest = out.settled[1].pose.translation.y - TOP;
    let half = obstacle("toy block").shape.height() / 2.0;
    assert!(
        rest < h - half + 0.005 && rest > wall + half - 0.005,
        "the block's centre rests {rest} m above the table (bowl {h} m high)"
    );
}

fn depth_over_obstacle(name: &str) -> (usize, usize, f64) {
    let scene = hand_made(vec![upright(name, 0.0, 0.0)], (0.0, 0.0), 0.1);
    let empty = hand_made(vec![], (0.0, 0.0), 0.1);
    let out = simulate(&scene, &PhysicsConfig::default()).unwrap();
    let cam = scene.camera;
    let mut rng = SplitMix64(1);
    let exact = |s: &Scene, o: &[ponnet_sim::physics::BodyPose]| {
        render(
            s,
            &solids(s, o),
            &cam,
            SensorModel::Exact,
            &mut SplitMix64(0),
        )
    };
    let with = exact(&scene, &out.settled);
    let without = exact(&empty, &[]);
    let sensed = render(
        &scene,
        &solids(&scene, &out.settled),
        &cam,
        SensorModel::StructuredLight,
        &mut rng,
    );
    let covered: Vec<usize> = (0..with.depth.len())
        .filter(|&i| with.depth[i] + 0.01 < without.depth[i])
        .collect();
    // Sensor sees a hole, or the surface behind the object.
    let missed = covered
        .iter()
        .filter(|&&i| sensed.depth[i] == 0.0 || sensed.depth[i] > with.depth[i] + 0.01)
        .count();
    let rgb_changed = covered
        .iter()
        .filter(|&&i| (0..3).any(|c| with.rgb[i * 3 + c].abs_diff(without.rgb[i * 3 + c]) > 6))
        .count();
    (
        covered.len(),
        missed,
        rgb_changed as f64 / covered.len().max(1) as f64,
    )
}

#[test]
fn a_transparent_object_leaves_depth_holes_but_shows_in_rgb() {
    let (n, missed, rgb) = depth_over_obstacle("glass");
    assert!(n > 50, "the glass covers {n} pixels");
    // Near its base the surface behind the glass is within 1 cm of it: most, not all.
    assert!(
        missed as f64 > 0.8 * n as f64,
        "depth saw {} of {n} glass pixels",
        n - missed
    );
    assert!(
        rgb > 0.5,
        "the glass changes only {:.0} % of its pixels in RGB",
        rgb * 100.0
    );
    let (n, missed, _) = depth_over_obstacle("mug");
    assert!(
        (missed as f64) < 0.3 * n as f64,
        "an opaque mug lost {missed} of {n} pixels"
    );
}

#[test]
fn two_hundred_random_samples_are_roughly_balanced() {
    let cfg = SimConfig {
        width: 32,
        height: 24,
        ..SimConfig::default()
    };
    let dc = (0..200u64)
        .filter(|&i| make_sample(11, i, &cfg).record.labels.any == 1)
        .count();
    eprintln!("DC rate over 200 samples: {:.1} %", dc as f64 / 2.0);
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
fn progress_counts_the_samples_a_resumed_run_finds() {
    let cfg = SimConfig {
        width: 48,
        height: 36,
        ..SimConfig::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let mut first = Vec::new();
    generate(dir.path(), 6, 5, (0, 2), &cfg, WriteMode::New, |p| {
        first.push((p.sample.index, p.done, p.of))
    })
    .unwrap();
    assert_eq!(first, [(0, 1, 3), (1, 2, 3), (2, 3, 3)]);
    // A run killed after two manifest lines: its resume counts from them, over the shard only.
    let manifest = dir.path().join("manifest.jsonl");
    let text = std::fs::read_to_string(&manifest).unwrap();
    let kept: String = text.lines().take(2).map(|l| format!("{l}\n")).collect();
    std::fs::write(&manifest, kept).unwrap();
    let mut resumed = Vec::new();
    generate(dir.path(), 6, 5, (0, 1), &cfg, WriteMode::Resume, |p| {
        resumed.push((p.sample.index, p.done, p.of))
    })
    .unwrap();
    assert_eq!(resumed, [(2, 3, 6), (3, 4, 6), (4, 5, 6), (5, 6, 6)]);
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

#[test]
fn fixed_split_sizes_are_written_into_the_records_and_must_add_up() {
    let dir = tempfile::tempdir().unwrap();
    let split: ponnet_data::SplitCounts = "6,3,3".parse().unwrap();
    let cfg = SimConfig {
        width: 64,
        height: 48,
        split: Some(split),
        ..Default::default()
    };
    let err = generate(dir.path(), 13, 1, (0, 1), &cfg, WriteMode::New, |_| {}).unwrap_err();
    assert!(
        err.to_string().contains("--split") && err.to_string().contains("13"),
        "{err}"
    );
    generate(dir.path(), 12, 1, (0, 1), &cfg, WriteMode::New, |_| {}).unwrap();
    let splits = ponnet_data::Splits::open(dir.path(), 0).unwrap();
    let n = |s| splits.records(s).len();
    assert_eq!(
        (n(Split::Train), n(Split::Valid), n(Split::Test)),
        (6, 3, 3)
    );
    for bad in ["6,3", "0,3,3", "a,b,c", "1,2,3,4,5"] {
        let e = bad.parse::<ponnet_data::SplitCounts>().unwrap_err();
        assert!(e.to_string().contains("TRAIN,VALID,TEST"), "{bad}: {e}");
    }
}

#[test]
fn vessels_dropped_in_any_orientation_come_to_rest() {
    // A rolling or sliding vessel must not catch on the cuts between its wall pieces (which
    // once left most of them rocking after 4 s, so their scenes were dropped as unsettled).
    use rapier3d::glamx::EulerRot;
    use rapier3d::prelude::Rotation;
    let cfg = PhysicsConfig::default();
    for name in ["mug", "bowl", "glass"] {
        let unsettled = (0..12)
            .filter(|&k| {
                let mut o = upright(name, 0.0, 0.0);
                let a = k as f32 * 0.55;
                o.drop = Pose::from_parts(
                    Vector::new(0.0, TOP + 0.2, 0.0),
                    Rotation::from_euler(EulerRot::XYZ, a, 0.3 * a, 1.7 * a),
                );
                simulate(&hand_made(vec![o], (0.3, 0.1), 0.08), &cfg).is_err()
            })
            .count();
        assert!(
            unsettled <= 1,
            "{unsettled} of 12 dropped {name}s were invalid"
        );
    }
}

#[test]
fn the_mask_names_the_obstacle_where_it_stands_and_the_table_around_it() {
    // Two obstacles on the table: the pixel where each one's centre projects shows it, a
    // pixel of bare table beside them shows the destination.
    let obstacles = vec![upright("food tin", -0.15, 0.0), upright("book", 0.15, 0.05)];
    let scene = hand_made(obstacles, (0.0, 0.0), 0.1);
    let out = simulate(&scene, &PhysicsConfig::default()).unwrap();
    let cam = scene.camera;
    let frame = render(
        &scene,
        &solids(&scene, &out.settled),
        &cam,
        SensorModel::Exact,
        &mut SplitMix64(0),
    );
    let at = |p: Vector| {
        let (u, v, _) = cam.project(p);
        frame.mask[v as usize * cam.width as usize + u as usize]
    };
    for b in &out.settled {
        let code = Body::Obstacle(b.index).mask_code();
        assert_eq!(at(b.pose.translation), code, "obstacle {}", b.index);
    }
    assert_eq!(
        at(Vector::new(0.0, TOP, -0.2)),
        Body::Destination.mask_code()
    );
    let codes: std::collections::BTreeSet<u8> = frame.mask.iter().copied().collect();
    assert!(codes.is_superset(&[1, 2, 3].into()), "{codes:?}");
}

#[test]
fn a_damaging_push_is_recorded_between_the_right_bodies_where_they_met() {
    // A thick book in the path met at 0.14 m/s (the label test's damaging case): a TO or AO
    // contact with obstacle 0, near the book, at the type's peak speed; every kept contact
    // is above v_dc.
    let cfg = PhysicsConfig::default();
    let book = upright("thick book", 0.0, -0.1);
    let out = simulate(&hand_made(vec![book], (0.0, 0.15), 0.14), &cfg).unwrap();
    assert!(out.any(cfg.v_dc));
    assert!(!out.contacts.is_empty());
    assert!(out.contacts.iter().all(|c| c.speed > cfg.v_dc));
    let first = out
        .contacts
        .iter()
        .find(|c| matches!(c.kind, CollisionType::TO | CollisionType::AO))
        .expect("the hand or the target met the book");
    assert!(first.bodies.contains(&Body::Obstacle(0)), "{first:?}");
    let peak = out.peak(first.kind);
    assert!(
        out.contacts
            .iter()
            .any(|c| c.kind == first.kind && c.speed == peak)
    );
    let settled = out.settled[0].pose.translation;
    let [x, y, z] = first.point;
    let reach = (Vector::new(x, y, z) - settled).length();
    assert!(
        reach < 0.25,
        "contact {reach} m from the book's settled centre"
    );
}
