//! The baseline on synthetic organized clouds.

use ponnet_baseline::*;
use ponnet_domain::{Intrinsics, Roi};

const W: usize = 160;
const H: usize = 120;
const K: Intrinsics = Intrinsics {
    fx: 120.0,
    fy: 120.0,
    cx: 80.0,
    cy: 60.0,
};

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A camera pitched 45° down at a horizontal table through (0, 0, 1) (camera coordinates),
/// with extent `half` metres around that point along the table; `extra` adds objects as
/// (plane point, normal, in-plane radius around the point) patches drawn in front.
fn frame(half: f32, extra: &[([f32; 3], [f32; 3], f32)]) -> Vec<f32> {
    frame_with_edge(half, f32::MAX, extra)
}

/// As [`frame`], with the table ending `edge` metres to the right of the placing point.
fn frame_with_edge(half: f32, edge: f32, extra: &[([f32; 3], [f32; 3], f32)]) -> Vec<f32> {
    let th = 45f32.to_radians();
    let n = [0.0, -th.cos(), -th.sin()];
    let p0 = [0.0, 0.0, 1.0];
    let mut depth = vec![0f32; W * H];
    for v in 0..H {
        for u in 0..W {
            let r = [(u as f32 - K.cx) / K.fx, (v as f32 - K.cy) / K.fy, 1.0];
            let mut best = f32::MAX;
            let t = dot(n, p0) / dot(n, r);
            let q = r.map(|c| c * t);
            let d = [q[0] - p0[0], q[1] - p0[1], q[2] - p0[2]];
            if t > 0.0 && d.iter().map(|x| x.abs()).fold(0.0, f32::max) <= half && d[0] <= edge {
                best = t;
            } else if t > 0.0 {
                // the floor, 0.7 m below the table
                let pf = [p0[0] - 0.7 * n[0], p0[1] - 0.7 * n[1], p0[2] - 0.7 * n[2]];
                best = dot(n, pf) / dot(n, r);
            }
            for (pp, nn, rad) in extra {
                let t = dot(*nn, *pp) / dot(*nn, r);
                let q = r.map(|c| c * t);
                let dd = ((q[0] - pp[0]).powi(2) + (q[1] - pp[1]).powi(2) + (q[2] - pp[2]).powi(2))
                    .sqrt();
                if t > 0.0 && dd <= *rad && t < best {
                    best = t;
                }
            }
            depth[v * W + u] = if best < f32::MAX { best } else { 0.0 };
        }
    }
    depth
}

fn params() -> PlaneParams {
    PlaneParams {
        min_support: 187,
        ..PlaneParams::default()
    }
}

const ROI: Roi = Roi {
    x: 50,
    y: 30,
    w: 60,
    h: 60,
};

fn place(footprint: f32) -> Placement {
    Placement {
        roi: ROI,
        intrinsics: K,
        footprint: (footprint, footprint),
    }
}

#[test]
fn a_flat_table_is_one_plane_and_a_footprint_inside_it_is_free() {
    let seg = extract_planes(&frame(2.0, &[]), W, H, K, &params());
    assert_eq!(seg.planes.len(), 1, "{:?}", seg.planes);
    let s = score_footprint(&seg, &place(0.1), 0.0);
    assert_eq!(s.support, Some(0));
    assert!(s.score() < 0.05, "{s:?}");
}

#[test]
fn a_box_inside_the_footprint_is_occupied() {
    let th = 45f32.to_radians();
    let n = [0.0, -th.cos(), -th.sin()];
    // The box top: parallel to the table, 8 cm above it (towards the camera), around the
    // placing point.
    let top = [0.08 * n[0], 0.08 * n[1], 1.0 + 0.08 * n[2]];
    let seg = extract_planes(&frame(2.0, &[(top, n, 0.12)]), W, H, K, &params());
    let s = score_footprint(&seg, &place(0.1), 0.0);
    assert!(s.occupied > 0.3, "{s:?}");
    let rule = FreeAreaRule {
        margin: 0.0,
        threshold: 0.2,
    };
    assert!(rule.decide(&MARGINS.map(|m| score_footprint(&seg, &place(0.1), m).score())));
}

#[test]
fn a_footprint_beyond_the_table_edge_overflows() {
    // The table ends 5 cm to the right of the placing point; the floor is 0.7 m below.
    let seg = extract_planes(&frame_with_edge(2.0, 0.05, &[]), W, H, K, &params());
    let inside = score_footprint(&seg, &place(0.06), 0.0);
    assert!(
        inside.score() < 0.1,
        "a footprint clear of the edge: {inside:?}"
    );
    let s = score_footprint(&seg, &place(0.2), 0.0);
    let table = seg.planes[s.support.expect("support found")].center;
    assert!(
        (table[2] - 1.0).abs() < 0.3,
        "the table is the support, not the floor: {table:?}"
    );
    // 3 of the 13 footprint columns lie past the edge.
    assert!(s.overflow > 0.2 && s.occupied < 0.05, "{s:?}");
}

#[test]
fn a_tilted_plane_is_not_chosen_as_support() {
    // A ramp tilted 40° from the table covers the ROI; the table is visible around it.
    let th = 45f32.to_radians();
    let tilt = (45f32 + 40.0).to_radians();
    let ramp_n = [0.0, -tilt.cos(), -tilt.sin()];
    let n = [0.0, -th.cos(), -th.sin()];
    let p = [0.05 * n[0], 0.05 * n[1], 1.0 + 0.05 * n[2]];
    let seg = extract_planes(&frame(2.0, &[(p, ramp_n, 0.35)]), W, H, K, &params());
    assert!(seg.planes.len() >= 2, "{:?}", seg.planes);
    let support = support_plane(&seg, ROI);
    if let Some(k) = support {
        let c = dot(seg.planes[k].normal, n);
        assert!(
            c > 0.95,
            "chose a plane at {:.0}° from the table",
            c.acos().to_degrees()
        );
    }
}

#[test]
fn holes_do_not_crash_and_give_a_decision() {
    let mut depth = frame(2.0, &[]);
    for (i, d) in depth.iter_mut().enumerate() {
        if i % 7 == 0 || (i / W > 50 && i / W < 58) {
            *d = 0.0;
        }
    }
    depth[5] = f32::NAN;
    let seg = extract_planes(&depth, W, H, K, &params());
    let s = score_footprint(&seg, &place(0.1), 0.02);
    assert!(s.score().is_finite());
    let img = debug_image(&seg, &place(0.1), 0.02);
    assert_eq!((img.width(), img.height()), (W as u32, H as u32));
}

#[test]
fn tuning_finds_the_separating_threshold() {
    let scores: Vec<[f32; 4]> = (0..20).map(|i| [i as f32 / 20.0; 4]).collect();
    let truth: Vec<u8> = (0..20).map(|i| (i >= 12) as u8).collect();
    let rule = FreeAreaRule::tune(&scores, &truth);
    let acc = scores
        .iter()
        .zip(&truth)
        .filter(|(s, t)| rule.decide(s) == (**t == 1))
        .count();
    assert_eq!(acc, 20, "{rule:?}");
}

#[test]
fn free_distance_is_the_gap_to_the_nearest_object_above_the_support() {
    let th = 45f32.to_radians();
    let n = [0.0, -th.cos(), -th.sin()];
    let clear = extract_planes(&frame(2.0, &[]), W, H, K, &params());
    let open = free_distance(&clear, &place(0.1));
    // A 6 cm-high patch 10 cm to the right of the placing point.
    let at = [0.10 + 0.06 * n[0], 0.06 * n[1], 1.0 + 0.06 * n[2]];
    let seg = extract_planes(&frame(2.0, &[(at, n, 0.03)]), W, H, K, &params());
    let near = free_distance(&seg, &place(0.1));
    assert!(
        (0.05..=0.09).contains(&near),
        "gap {near} m to a patch 7–10 cm away"
    );
    assert!(open > near + 0.05, "clear table {open} m vs {near} m");
}

#[test]
fn threshold_and_logistic_rules_learn_a_separable_feature() {
    let values: Vec<f32> = (0..40).map(|i| i as f32 / 40.0).collect();
    let truth: Vec<u8> = values.iter().map(|&v| (v < 0.3) as u8).collect();
    let cut = Threshold::tune(&values, &truth);
    assert!(cut.below && (0.28..=0.31).contains(&cut.value), "{cut:?}");
    let rows: Vec<Vec<f32>> = values.iter().map(|&v| vec![v, 1.0]).collect();
    let fit = Logistic::fit(&rows, &truth);
    let ok = rows
        .iter()
        .zip(&truth)
        .filter(|(r, y)| fit.decide(r) == (**y == 1))
        .count();
    assert!(ok >= 37, "logistic regression: {ok}/40 right");
    // A constant column (zero variance) is ignored, not a division by zero.
    assert!(fit.probability(&[0.0, 1.0]).is_finite());
}
