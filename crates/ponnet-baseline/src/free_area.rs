//! The free-area rule: choose the supporting plane under the placing point, lay the target's
//! footprint (plus a margin) on it, and call the placing damaging when too much of the
//! footprint is occupied or falls past the plane's edge.

use ponnet_domain::{Intrinsics, Roi};
use serde::{Deserialize, Serialize};

use crate::planes::{Plane, Segmentation};

/// The decision's inputs beyond the frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// ROI; its centre pixel is the placing point on the surface.
    pub roi: Roi,
    /// Camera intrinsics.
    pub intrinsics: Intrinsics,
    /// Target width and length (metres); the footprint is their bounding square.
    pub footprint: (f32, f32),
}

/// What the rule measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FootprintScore {
    /// Index of the supporting plane, if one was found.
    pub support: Option<usize>,
    /// Fraction of footprint cells covered by something standing on the plane.
    pub occupied: f32,
    /// Fraction of footprint cells past the plane's edge (or unobserved).
    pub overflow: f32,
}

impl FootprintScore {
    /// The rule's score: the larger of the two fractions (1 without a support plane).
    pub fn score(&self) -> f32 {
        if self.support.is_none() {
            1.0
        } else {
            self.occupied.max(self.overflow)
        }
    }
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The supporting plane: among planes with inliers in the ROI whose normal is within 35° of
/// the frame's "up" (the normal of the largest plane facing upward in the image, y < 0),
/// the one with the most inliers inside the ROI. Tilted planes are not chosen.
pub fn support_plane(seg: &Segmentation, roi: Roi) -> Option<usize> {
    let up = seg.planes.iter().find(|p| p.normal[1] < -0.3)?.normal;
    let mut counts = vec![0usize; seg.planes.len()];
    for v in roi.y as usize..(roi.y + roi.h) as usize {
        for u in roi.x as usize..(roi.x + roi.w) as usize {
            let l = seg.labels[v * seg.width + u];
            if l >= 0 {
                counts[l as usize] += 1;
            }
        }
    }
    let cos_max = 35f32.to_radians().cos();
    (0..seg.planes.len())
        .filter(|&k| counts[k] > 0 && dot(seg.planes[k].normal, up) >= cos_max)
        .max_by_key(|&k| counts[k])
}

/// The placing point on a plane and two in-plane axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootprintFrame {
    /// The placing point: the ray through the ROI centre meets the plane.
    pub p0: [f32; 3],
    /// In-plane axis towards image x.
    pub e1: [f32; 3],
    /// `n × e1`.
    pub e2: [f32; 3],
}

/// Where the footprint lies on `plane` (`None` if the ROI centre's ray is parallel to it).
pub fn footprint_frame(plane: &Plane, place: &Placement) -> Option<FootprintFrame> {
    let kk = place.intrinsics;
    let roi = place.roi;
    let (cu, cv) = (
        roi.x as f32 + roi.w as f32 / 2.0,
        roi.y as f32 + roi.h as f32 / 2.0,
    );
    let ray = [(cu - kk.cx) / kk.fx, (cv - kk.cy) / kk.fy, 1.0];
    let denom = dot(plane.normal, ray);
    if denom.abs() < 1e-6 {
        return None;
    }
    let t = dot(plane.normal, plane.center) / denom;
    let p0 = ray.map(|r| r * t);
    let n = plane.normal;
    let d = n[0]; // x · n
    let v = [1.0 - d * n[0], -d * n[1], -d * n[2]];
    let l = dot(v, v).sqrt();
    let e1 = v.map(|c| c / l);
    let e2 = [
        n[1] * e1[2] - n[2] * e1[1],
        n[2] * e1[0] - n[0] * e1[2],
        n[0] * e1[1] - n[1] * e1[0],
    ];
    Some(FootprintFrame { p0, e1, e2 })
}

/// Measures the footprint at the placing point, grown by `margin` metres on each side.
pub fn score_footprint(seg: &Segmentation, place: &Placement, margin: f32) -> FootprintScore {
    let Some(k) = support_plane(seg, place.roi) else {
        return FootprintScore {
            support: None,
            occupied: 0.0,
            overflow: 0.0,
        };
    };
    let plane: &Plane = &seg.planes[k];
    let kk = place.intrinsics;
    let Some(FootprintFrame { p0, e1, e2 }) = footprint_frame(plane, place) else {
        return FootprintScore {
            support: Some(k),
            occupied: 0.0,
            overflow: 1.0,
        };
    };
    let (hx, hy) = (
        place.footprint.0 / 2.0 + margin,
        place.footprint.1 / 2.0 + margin,
    );
    let tol = 0.015 + 0.005 * p0[2];
    let (mut occupied, mut overflow, mut total) = (0usize, 0usize, 0usize);
    let steps = 12;
    for i in 0..=steps {
        for j in 0..=steps {
            let (a, b) = (
                -hx + 2.0 * hx * i as f32 / steps as f32,
                -hy + 2.0 * hy * j as f32 / steps as f32,
            );
            let q = [0, 1, 2].map(|c| p0[c] + a * e1[c] + b * e2[c]);
            total += 1;
            if q[2] <= 0.0 {
                overflow += 1;
                continue;
            }
            let (u, v) = (
                (q[0] / q[2] * kk.fx + kk.cx).floor(),
                (q[1] / q[2] * kk.fy + kk.cy).floor(),
            );
            if u < 0.0 || v < 0.0 || u >= seg.width as f32 || v >= seg.height as f32 {
                overflow += 1;
                continue;
            }
            let idx = v as usize * seg.width + u as usize;
            match seg.points[idx] {
                None => overflow += 1,
                Some(p) => {
                    let dist = plane.distance(p);
                    if seg.labels[idx] == k as i32 || dist.abs() <= tol {
                        // free surface
                    } else if dist > tol {
                        occupied += 1; // something between the camera and the surface
                    } else {
                        overflow += 1; // seen through, past the plane's edge
                    }
                }
            }
        }
    }
    FootprintScore {
        support: Some(k),
        occupied: occupied as f32 / total as f32,
        overflow: overflow as f32 / total as f32,
    }
}

/// The tuned rule: DC when the score (at `margin`) exceeds `threshold`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FreeAreaRule {
    /// Margin around the footprint, metres.
    pub margin: f32,
    /// Score above which the placing is called damaging.
    pub threshold: f32,
}

/// Margins tried when tuning.
pub const MARGINS: [f32; 4] = [0.0, 0.01, 0.02, 0.04];

impl FreeAreaRule {
    /// Picks margin and threshold maximising accuracy on `(scores per margin, truth)` of the
    /// validation split.
    pub fn tune(scores: &[[f32; MARGINS.len()]], truth: &[u8]) -> Self {
        let mut best = (
            f64::MIN,
            FreeAreaRule {
                margin: 0.0,
                threshold: 0.5,
            },
        );
        for (m, margin) in MARGINS.iter().enumerate() {
            for step in 0..=100 {
                let threshold = step as f32 / 100.0;
                let correct = scores
                    .iter()
                    .zip(truth)
                    .filter(|(s, t)| (s[m] > threshold) == (**t == 1))
                    .count();
                let acc = correct as f64 / truth.len().max(1) as f64;
                if acc > best.0 {
                    best = (
                        acc,
                        FreeAreaRule {
                            margin: *margin,
                            threshold,
                        },
                    );
                }
            }
        }
        best.1
    }

    /// The decision for one score vector.
    pub fn decide(&self, scores: &[f32; MARGINS.len()]) -> bool {
        let m = MARGINS.iter().position(|x| *x == self.margin).unwrap_or(0);
        scores[m] > self.threshold
    }
}
