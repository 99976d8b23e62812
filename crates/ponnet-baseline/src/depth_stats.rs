//! Depth statistics of one placing, from the plane segmentation the baseline already makes:
//! the features of the difficulty report's strongest simple rules (a one-feature stump and a
//! small regression, both fit on the training split). A learned model's margin over these,
//! not over the weakest rule, says whether it sees more than a geometer writes down.

use crate::free_area::{Placement, footprint_frame, support_plane};
use crate::planes::Segmentation;
use crate::rules::ABOVE_PLANE;

/// Height above the support plane of a "tall" point, m.
pub const TALL: f32 = 0.03;

/// The free distance when nothing in the frame stands above the support plane, m.
pub const NOTHING_NEAR: f32 = 1.0;

/// Depth statistics of one frame and placing. Without a support plane every distance is 0
/// and every share 1 (the plane rule's convention: no plane, no free area).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthStats {
    /// In the support plane, from the placing point to the nearest point of the whole frame
    /// more than [`ABOVE_PLANE`] above it, m (at most [`NOTHING_NEAR`]).
    pub free_distance_frame: f32,
    /// The same over the ROI only ([`crate::free_distance`]'s rule), m.
    pub free_distance_roi: f32,
    /// Share of the ROI's points more than [`ABOVE_PLANE`] above the support plane.
    pub above_share: f32,
    /// Share of the ROI's points more than [`TALL`] above it.
    pub tall_share: f32,
    /// Highest point of the ROI above the plane, m (0 when none is above).
    pub max_height: f32,
}

impl DepthStats {
    /// The features as a regression's row.
    pub fn row(&self) -> Vec<f32> {
        vec![
            self.free_distance_frame,
            self.free_distance_roi,
            self.above_share,
            self.tall_share,
            self.max_height,
        ]
    }

    /// The statistics of `place` in `seg`.
    pub fn of(seg: &Segmentation, place: &Placement) -> Self {
        let none = Self {
            free_distance_frame: 0.0,
            free_distance_roi: 0.0,
            above_share: 1.0,
            tall_share: 1.0,
            max_height: 0.0,
        };
        let Some(k) = support_plane(seg, place.roi) else {
            return none;
        };
        let plane = &seg.planes[k];
        let Some(frame) = footprint_frame(plane, place) else {
            return none;
        };
        let r = place.roi;
        let in_roi = |u: usize, v: usize| {
            (r.x as usize..(r.x + r.w) as usize).contains(&u)
                && (r.y as usize..(r.y + r.h) as usize).contains(&v)
        };
        let (mut near_frame, mut near_roi, mut far_roi) = (NOTHING_NEAR, f32::MAX, 0f32);
        let (mut roi_points, mut above, mut tall, mut max_height) = (0usize, 0usize, 0usize, 0f32);
        for (i, q) in seg.points.iter().enumerate() {
            let Some(q) = *q else { continue };
            let (u, v) = (i % seg.width, i / seg.width);
            let rel = [0, 1, 2].map(|c| q[c] - frame.p0[c]);
            let a = rel[0] * frame.e1[0] + rel[1] * frame.e1[1] + rel[2] * frame.e1[2];
            let b = rel[0] * frame.e2[0] + rel[1] * frame.e2[1] + rel[2] * frame.e2[2];
            let d = (a * a + b * b).sqrt();
            let height = plane.distance(q);
            if height > ABOVE_PLANE {
                near_frame = near_frame.min(d);
            }
            if in_roi(u, v) {
                roi_points += 1;
                far_roi = far_roi.max(d);
                if height > ABOVE_PLANE {
                    near_roi = near_roi.min(d);
                    above += 1;
                    max_height = max_height.max(height);
                }
                tall += (height > TALL) as usize;
            }
        }
        let share = |k: usize| k as f32 / roi_points.max(1) as f32;
        Self {
            free_distance_frame: near_frame,
            free_distance_roi: if near_roi == f32::MAX {
                far_roi
            } else {
                near_roi
            },
            above_share: share(above),
            tall_share: share(tall),
            max_height,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planes::Plane;
    use ponnet_domain::{Intrinsics, Roi};

    /// A 20×10 frame of a horizontal table 1 m below the camera (y down, looking along z;
    /// the principal point above the frame so that every row sees the table), with a 5 cm
    /// box standing on it at columns `box_cols`.
    fn scene(box_cols: std::ops::Range<usize>) -> (Segmentation, Placement) {
        let (w, h) = (20usize, 10usize);
        let intrinsics = Intrinsics {
            fx: 10.0,
            fy: 10.0,
            cx: 10.0,
            cy: -5.0,
        };
        let points = (0..w * h)
            .map(|i| {
                let (u, v) = ((i % w) as f32, (i / w) as f32);
                // The ray of pixel (u, v) meets the table y = 1 at depth t.
                let t = intrinsics.fy / (v - intrinsics.cy);
                let lift = if box_cols.contains(&(i % w)) {
                    0.05
                } else {
                    0.0
                };
                Some([(u - intrinsics.cx) / intrinsics.fx * t, 1.0 - lift, t])
            })
            .collect();
        let table = Plane {
            normal: [0.0, -1.0, 0.0],
            center: [0.0, 1.0, 1.0],
            mse: 0.0,
            pixels: w * h,
        };
        let labels = vec![0; w * h];
        let seg = Segmentation {
            width: w,
            height: h,
            points,
            planes: vec![table],
            labels,
        };
        let place = Placement {
            roi: Roi {
                x: 0,
                y: 0,
                w: 8,
                h: 10,
            },
            intrinsics,
            footprint: (0.05, 0.05),
        };
        (seg, place)
    }

    #[test]
    fn a_box_outside_the_roi_is_seen_by_the_frame_distance_only() {
        let (seg, place) = scene(9..11);
        let s = DepthStats::of(&seg, &place);
        assert_eq!(s.above_share, 0.0);
        assert_eq!(s.max_height, 0.0);
        assert!(s.free_distance_frame < NOTHING_NEAR, "{s:?}");
        assert!(s.free_distance_roi > 0.0);
    }

    #[test]
    fn a_box_inside_the_roi_counts_in_every_statistic() {
        let (seg, place) = scene(2..4);
        let s = DepthStats::of(&seg, &place);
        assert!((s.above_share - 0.25).abs() < 1e-6, "{s:?}");
        assert!((s.tall_share - 0.25).abs() < 1e-6, "{s:?}");
        assert!((s.max_height - 0.05).abs() < 1e-4, "{s:?}");
        assert!(s.free_distance_frame <= s.free_distance_roi + 1e-6);
    }
}
