//! Deletion and insertion curves: one stream's input pixels removed (or revealed) in the
//! order of a map, and p(DC) watched at each step. A map that points at what the model
//! uses makes p(DC) fall fast on deletion and rise fast on insertion.
//!
//! A removed pixel takes the ImageNet mean colour, which is 0 after normalisation: the
//! "no information" input of a network trained on normalised images.

use ponnet_data::PreparedFrame;
use ponnet_data::preprocess::IMAGENET_MEAN;
use serde::{Deserialize, Serialize};

/// Which input stream a curve edits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stream {
    /// The RGB image (its map is `att_r`).
    Rgb,
    /// The surface-normal image of the depth (its map is `att_d`).
    Depth,
}

impl Stream {
    /// Both streams.
    pub const ALL: [Stream; 2] = [Stream::Rgb, Stream::Depth];

    /// `RGB` or `depth`.
    pub fn label(self) -> &'static str {
        match self {
            Stream::Rgb => "RGB",
            Stream::Depth => "depth",
        }
    }
}

/// The order pixels are taken in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Order {
    /// The stream's attention map, highest first.
    Attention,
    /// The centre prior, nearest the placing point first.
    Centre,
    /// A seeded random order (a different one per sample).
    Random,
}

impl Order {
    /// Every order, the model's first.
    pub const ALL: [Order; 3] = [Order::Attention, Order::Centre, Order::Random];

    /// `attention`, `centre prior` or `random`.
    pub fn label(self) -> &'static str {
        match self {
            Order::Attention => "attention",
            Order::Centre => "centre prior",
            Order::Random => "random",
        }
    }
}

/// Deletion (pixels removed from the input) or insertion (revealed on an empty input).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CurveKind {
    /// Lower area is better.
    Deletion,
    /// Higher area is better.
    Insertion,
}

impl CurveKind {
    /// Both kinds.
    pub const ALL: [CurveKind; 2] = [CurveKind::Deletion, CurveKind::Insertion];

    /// `deletion` or `insertion`.
    pub fn label(self) -> &'static str {
        match self {
            CurveKind::Deletion => "deletion",
            CurveKind::Insertion => "insertion",
        }
    }
}

/// Pixel indices of an `S × S` map from its highest value down; equal values are taken in
/// the order of `tie` (a permutation), so flat regions do not favour the top-left corner.
pub fn pixel_order(map: &[f32], tie: &[usize]) -> Vec<usize> {
    let mut rank = vec![0; tie.len()];
    for (r, &i) in tie.iter().enumerate() {
        rank[i] = r;
    }
    let mut order: Vec<usize> = (0..map.len()).collect();
    order.sort_by(|&a, &b| map[b].total_cmp(&map[a]).then(rank[a].cmp(&rank[b])));
    order
}

/// The frames of one curve: step `k` of `steps` has the first `round(k/steps · S²)` pixels
/// of `order` removed (deletion) or alone revealed (insertion) in `stream`; the other
/// stream and `x_h` stay as they are. `steps + 1` frames, from step 0.
pub fn curve_frames(
    frame: &PreparedFrame,
    stream: Stream,
    order: &[usize],
    kind: CurveKind,
    steps: usize,
) -> Vec<PreparedFrame> {
    let plane = frame.size * frame.size;
    let image = match stream {
        Stream::Rgb => &frame.rgb,
        Stream::Depth => &frame.normals,
    };
    let empty: Vec<f32> = (0..3 * plane).map(|i| IMAGENET_MEAN[i / plane]).collect();
    (0..=steps)
        .map(|k| {
            let n = (k * plane + steps / 2) / steps;
            let (mut edited, from) = match kind {
                CurveKind::Deletion => (image.clone(), &empty),
                CurveKind::Insertion => (empty.clone(), image),
            };
            for &p in &order[..n] {
                for c in 0..3 {
                    edited[c * plane + p] = from[c * plane + p];
                }
            }
            let mut f = frame.clone();
            match stream {
                Stream::Rgb => f.rgb = edited,
                Stream::Depth => f.normals = edited,
            }
            f
        })
        .collect()
}

/// The area under p(DC) over the removed (or revealed) fraction 0..1, by trapezoids over
/// equal steps.
pub fn area(p: &[f64]) -> f64 {
    if p.len() < 2 {
        return p.first().copied().unwrap_or(0.0);
    }
    let steps = (p.len() - 1) as f64;
    p.windows(2).map(|w| (w[0] + w[1]) / 2.0).sum::<f64>() / steps
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether every pixel of a `[3, 2, 2]` image is the ImageNet mean (removed).
    fn all_removed(image: &[f32]) -> bool {
        image
            .iter()
            .enumerate()
            .all(|(i, v)| *v == IMAGENET_MEAN[i / 4])
    }

    fn frame() -> PreparedFrame {
        PreparedFrame {
            size: 2,
            rgb: vec![1.0; 12],
            normals: vec![0.25; 12],
            x_h: [0.1, 0.2, 0.3, 1.2],
        }
    }

    #[test]
    fn the_order_follows_the_map_and_ties_follow_the_permutation() {
        let map = [0.5, 0.9, 0.5, 0.1];
        assert_eq!(pixel_order(&map, &[0, 1, 2, 3]), vec![1, 0, 2, 3]);
        assert_eq!(pixel_order(&map, &[3, 2, 1, 0]), vec![1, 2, 0, 3]);
    }

    #[test]
    fn deletion_removes_and_insertion_reveals_in_order() {
        let f = frame();
        let order = [3, 0, 1, 2];
        let del = curve_frames(&f, Stream::Rgb, &order, CurveKind::Deletion, 2);
        assert_eq!(del.len(), 3);
        assert_eq!(del[0], f, "step 0 is the input");
        // Step 1: pixels 3 and 0 take the mean colour in every channel.
        for (c, mean) in IMAGENET_MEAN.iter().enumerate() {
            let ch = &del[1].rgb[4 * c..4 * c + 4];
            assert_eq!(ch, [*mean, 1.0, 1.0, *mean]);
        }
        assert!(all_removed(&del[2].rgb));
        assert!(del.iter().all(|d| d.normals == f.normals && d.x_h == f.x_h));
        let ins = curve_frames(&f, Stream::Depth, &order, CurveKind::Insertion, 2);
        assert!(all_removed(&ins[0].normals));
        assert_eq!(ins[1].normals[3], 0.25);
        assert_eq!(ins[1].normals[1], IMAGENET_MEAN[0]);
        assert_eq!(ins[2], f, "the last step is the input");
        assert!(ins.iter().all(|d| d.rgb == f.rgb));
    }

    #[test]
    fn the_area_is_the_trapezoid_mean() {
        assert_eq!(area(&[1.0, 0.0]), 0.5);
        assert!((area(&[1.0, 0.5, 0.5]) - 0.625).abs() < 1e-12);
        assert_eq!(area(&[0.3]), 0.3);
    }
}
