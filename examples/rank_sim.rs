//! Choosing where to place, measured on the simulator: for each simulated scene the robot
//! could place at its own placing point or slide along the furniture's edge by up to
//! ±0.2 m; the trained model ranks those candidate placing areas of the one frame it sees,
//! and every candidate's placement is then simulated to say whether it would have caused
//! a damaging collision. Prints how often the top-ranked candidate is collision-free
//! against a random choice, the scene's own placing point and the best possible choice.
//!
//! `cargo run --release --example rank_sim -- CHECKPOINT [SCENES] [SEED] [WIDTHxHEIGHT]`
//! (defaults: 100 scenes, seed 7, 640×480 frames; render at the size the model's training
//! set was simulated at, e.g. 256x192 for benchmark v5); CHECKPOINT is a `best.safetensors` of `ponnet train`
//! (its folder's config.json is read), e.g. the quickstart's.

use std::path::PathBuf;

use ponnet::data::{RecordImages, rank_rois};
use ponnet::domain::Roi;
use ponnet::sim::generate::write_sample_files;
use ponnet::sim::{Scene, SimConfig, make_sample, simulate};
use ponnet::train::stats::wilson_interval;
use ponnet::{Device, PonNet};

/// Lateral offsets of the candidate placing points along the robot's right, metres.
const OFFSETS: [f32; 5] = [-0.2, -0.1, 0.0, 0.1, 0.2];
/// Clearance kept between a candidate's placing area and the top's border, metres.
const BORDER: f32 = 0.02;

/// The scene with its placing point moved `offset` along the robot's right, if the area
/// stays on the top and in the frame.
fn shifted(scene: &Scene, offset: f32) -> Option<(Scene, Roi)> {
    let right = scene.right();
    let mut s = scene.clone();
    s.place = (
        scene.place.0 + offset * right.x,
        scene.place.1 + offset * right.z,
    );
    let half = scene.target.kind.shape.radius() + BORDER;
    let (sx, sz) = scene.destination.size;
    if s.place.0.abs() > sx / 2.0 - half || s.place.1.abs() > sz / 2.0 - half {
        return None;
    }
    let (x, y, w, h) = s.roi()?;
    Some((s, Roi { x, y, w, h }))
}

fn main() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let checkpoint = PathBuf::from(
        args.next()
            .ok_or("usage: rank_sim CHECKPOINT [SCENES] [SEED] [WIDTHxHEIGHT]")?,
    );
    let scenes: u64 = match args.next() {
        Some(a) => a
            .parse()
            .map_err(|_| format!("SCENES '{a}' is not a count"))?,
        None => 100,
    };
    let seed: u64 = match args.next() {
        Some(a) => a
            .parse()
            .map_err(|_| format!("SEED '{a}' is not an integer"))?,
        None => 7,
    };
    let device = Device::flex();
    let model = PonNet::from_checkpoint(&checkpoint, None, &device)
        .map_err(|e| e.to_string())?
        .into_inference();
    let mut cfg = SimConfig::default();
    if let Some(a) = args.next() {
        let parse = |v: &str| v.trim().parse::<u32>().ok();
        match a.split_once('x').map(|(w, h)| (parse(w), parse(h))) {
            Some((Some(w), Some(h))) => (cfg.width, cfg.height) = (w, h),
            _ => return Err(format!("WIDTHxHEIGHT '{a}' is not e.g. 256x192")),
        }
    }
    let v_dc = cfg.physics.v_dc;
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;

    // Collision-free counts: top-ranked, expected under a random pick, own point, best.
    let (mut top, mut random, mut own, mut best) = (0u64, 0f64, 0u64, 0u64);
    let (mut used, mut candidates, mut invalid, mut moved) = (0u64, 0u64, 0u64, 0u64);
    let bar = ponnet::train::bar(true, scenes, "scenes");
    for index in 0..scenes {
        bar.inc(1);
        let s = make_sample(seed, index, &cfg);
        // Each candidate's outcome, from its own simulated placement.
        let mut rois = Vec::new();
        let mut free = Vec::new();
        let mut own_index = None;
        for offset in OFFSETS {
            let Some((scene, roi)) = shifted(&s.scene, offset) else {
                continue;
            };
            match simulate(&scene, &cfg.physics) {
                Ok(outcome) => {
                    // The robot enters after the obstacles settle: the frame shows them.
                    moved += (outcome.settled != s.outcome.settled) as u64;
                    if offset == 0.0 {
                        own_index = Some(rois.len());
                    }
                    rois.push(roi);
                    free.push(!outcome.any(v_dc));
                }
                Err(_) => invalid += 1,
            }
        }
        let Some(own_index) = own_index.filter(|_| rois.len() >= 2) else {
            continue;
        };
        write_sample_files(dir.path(), &s, &cfg).map_err(|e| e.to_string())?;
        let r = &s.record;
        let images = RecordImages::load(dir.path(), r).map_err(|e| e.to_string())?;
        let ranked =
            rank_rois(&model, &images.frame(r), &rois, &device).map_err(|e| e.to_string())?;
        used += 1;
        candidates += rois.len() as u64;
        top += free[ranked[0].index] as u64;
        random += free.iter().filter(|f| **f).count() as f64 / free.len() as f64;
        own += free[own_index] as u64;
        best += free.iter().any(|f| *f) as u64;
    }
    bar.finish_and_clear();
    if used == 0 {
        return Err("no scene had two valid candidate placing areas".into());
    }
    let rate = |k: u64| {
        let (lo, hi) = wilson_interval(k, used);
        format!("{:.3} (95 % CI {lo:.3}–{hi:.3})", k as f64 / used as f64)
    };
    println!(
        "{used} of {scenes} scenes ranked at {}x{} ({:.1} candidates each, offsets {OFFSETS:?} m; {invalid} invalid candidate placements skipped)",
        cfg.width,
        cfg.height,
        candidates as f64 / used as f64
    );
    println!("candidate simulations whose settled obstacles differ from the frame's: {moved}");
    println!("collision-free placement, share of scenes:");
    println!("  top-ranked by the model   {}", rate(top));
    println!(
        "  random candidate          {:.3} (expected)",
        random / used as f64
    );
    println!("  the scene's own point     {}", rate(own));
    println!("  best possible (any free)  {}", rate(best));
    Ok(())
}
