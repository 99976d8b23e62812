//! Attention maps measured against where a damaging collision happens: which cells of the
//! model's `S × S` view of the ROI show a body involved in a damaging contact (from the
//! simulator's instance mask and contacts, docs/dataset-format.md), the pointing game and
//! the share of attention mass on those bodies, and the two priors a map must beat (a
//! centre prior and a uniform map).
//!
//! Involved bodies are the *obstacles* of the sample's damaging contacts: every collision
//! type (AO, TO, OO, OD) has one, and they are what the camera sees before the motion (the
//! target and the arm are not in the frame; the destination under the placing area would
//! make any map near the centre a hit).

use std::path::Path;

use ponnet_domain::{DataError, InvalidReason, Roi, SampleRecord, load_mask};

/// The instance-mask code of obstacle `k` (docs/dataset-format.md: 2 + its index).
pub fn obstacle_code(k: usize) -> Option<u8> {
    u8::try_from(k + 2).ok().filter(|c| *c < 254)
}

/// The mask codes of the obstacles in a sample's `damaging_contacts` extra (a JSON list of
/// contacts, each with two `bodies`), without repeats, in order of first appearance.
pub fn involved_obstacles(contacts: &serde_json::Value) -> Vec<u8> {
    let mut codes = Vec::new();
    let bodies = contacts
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|c| c.get("bodies")?.as_array())
        .flatten();
    for body in bodies {
        let k = body.get("obstacle").and_then(serde_json::Value::as_u64);
        if let Some(code) = k.and_then(|k| obstacle_code(k as usize))
            && !codes.contains(&code)
        {
            codes.push(code);
        }
    }
    codes
}

/// The cells of the model's `S × S` view of a ROI that show an involved body.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InvolvedCells {
    size: usize,
    cells: Vec<bool>,
}

impl InvolvedCells {
    /// From a frame's instance mask (`width × height` codes, row-major): each cell takes
    /// the code at its centre in the ROI (nearest sampling of the crop the model sees
    /// resized), and is involved if the code is one of `codes`.
    pub fn from_mask(
        mask: &[u8],
        (width, height): (u32, u32),
        roi: Roi,
        codes: &[u8],
        size: usize,
    ) -> Result<Self, InvalidReason> {
        if mask.len() != width as usize * height as usize {
            return Err(InvalidReason::Value(format!(
                "mask of {} bytes for a {width}x{height} frame",
                mask.len()
            )));
        }
        roi.check_inside(width, height)?;
        if size == 0 {
            return Err(InvalidReason::Value("map size 0".into()));
        }
        let at = |i: usize, offset: u32, extent: u32| {
            let x = offset as f64 + (i as f64 + 0.5) * extent as f64 / size as f64;
            (x as usize).min((offset + extent - 1) as usize)
        };
        let mut cells = Vec::with_capacity(size * size);
        for row in 0..size {
            let y = at(row, roi.y, roi.h);
            for col in 0..size {
                let x = at(col, roi.x, roi.w);
                cells.push(codes.contains(&mask[y * width as usize + x]));
            }
        }
        Ok(Self { size, cells })
    }

    /// `size × size` cells (row-major, `true` = involved); `None` if the count is not
    /// `size²` or `size` is 0.
    pub fn from_cells(size: usize, cells: Vec<bool>) -> Option<Self> {
        (size > 0 && cells.len() == size * size).then_some(Self { size, cells })
    }

    /// Side `S`.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The cells, row-major (`true` = involved).
    pub fn cells(&self) -> &[bool] {
        &self.cells
    }

    /// The cells of the mirrored view (left–right), as [`crate::PreparedFrame::flipped`]
    /// mirrors the images.
    pub fn flipped(&self) -> Self {
        let mut cells = self.cells.clone();
        for row in cells.chunks_exact_mut(self.size) {
            row.reverse();
        }
        Self {
            size: self.size,
            cells,
        }
    }

    /// Whether any cell shows an involved body (a sample without one cannot be scored).
    pub fn any(&self) -> bool {
        self.cells.contains(&true)
    }

    /// The share of cells that show an involved body.
    pub fn fraction(&self) -> f64 {
        self.cells.iter().filter(|c| **c).count() as f64 / self.cells.len() as f64
    }

    /// Whether an involved cell lies within `tolerance` cells (Chebyshev distance) of
    /// `(row, col)`.
    pub fn near(&self, (row, col): (usize, usize), tolerance: usize) -> bool {
        let span = |c: usize| c.saturating_sub(tolerance)..=(c + tolerance).min(self.size - 1);
        span(row).any(|r| span(col).any(|c| self.cells[r * self.size + c]))
    }
}

/// Whether a manifest record names an instance mask (its `mask` extra).
pub fn has_mask(record: &SampleRecord) -> bool {
    record.extras.contains_key("mask")
}

/// The error of a record of the dataset at `root` without an instance mask, naming it and
/// what to do.
pub fn missing_mask(root: &Path, record: &SampleRecord) -> DataError {
    DataError::Invalid {
        path: root.join("manifest.jsonl"),
        reason: InvalidReason::Value(format!(
            "sample {} has no instance mask (extras.mask): simulate its shard again with this ponnet into a new folder",
            record.id
        )),
    }
}

/// The involved cells of a manifest record at each side of `sizes` (its `mask` and
/// `damaging_contacts` extras, docs/dataset-format.md; the mask decoded once). A record
/// without a mask is an error naming it: datasets made before masks existed have to be
/// simulated again (same seed and shard: the scenes are the same).
pub fn record_involved_cells(
    root: &Path,
    record: &SampleRecord,
    sizes: &[usize],
) -> Result<Vec<InvolvedCells>, DataError> {
    let Some(mask) = record
        .extras
        .get("mask")
        .and_then(serde_json::Value::as_str)
    else {
        return Err(missing_mask(root, record));
    };
    let path = root.join(mask);
    let mask = load_mask(&path)?;
    let codes = involved_obstacles(
        record
            .extras
            .get("damaging_contacts")
            .unwrap_or(&serde_json::Value::Null),
    );
    let cells = |size| {
        let frame = (mask.width, mask.height);
        InvolvedCells::from_mask(&mask.codes, frame, record.roi, &codes, size)
    };
    sizes
        .iter()
        .map(|&size| {
            cells(size).map_err(|reason| DataError::Invalid {
                path: path.clone(),
                reason,
            })
        })
        .collect()
}

/// How well one map points at the involved bodies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointingScore {
    /// Pointing game: 1 if the map's peak is within the tolerance of an involved cell, else
    /// 0; a map with several equal peaks scores the share of them that are (a peak drawn
    /// at random among them), so the uniform map scores the chance that a random cell is.
    pub hit: f64,
    /// The share of the map's mass on involved cells.
    pub mass_share: f64,
}

/// Scores an `S × S` map (row-major, non-negative).
pub fn score(
    map: &[f32],
    involved: &InvolvedCells,
    tolerance: usize,
) -> Result<PointingScore, InvalidReason> {
    let s = involved.size;
    if map.len() != s * s {
        return Err(InvalidReason::Value(format!(
            "map of {} values for {s}x{s} cells",
            map.len()
        )));
    }
    if map.iter().any(|v| !v.is_finite() || *v < 0.0) {
        return Err(InvalidReason::Value(
            "the map has a negative or non-finite value".into(),
        ));
    }
    let top = map.iter().copied().fold(0.0f32, f32::max);
    let peaks: Vec<usize> = (0..map.len()).filter(|&i| map[i] == top).collect();
    let near = peaks
        .iter()
        .filter(|&&i| involved.near((i / s, i % s), tolerance))
        .count();
    let total: f64 = map.iter().map(|v| *v as f64).sum();
    let on: f64 = map
        .iter()
        .zip(&involved.cells)
        .filter(|(_, c)| **c)
        .map(|(v, _)| *v as f64)
        .sum();
    Ok(PointingScore {
        hit: near as f64 / peaks.len() as f64,
        mass_share: if total > 0.0 { on / total } else { 0.0 },
    })
}

/// The centre prior: a map peaked at the ROI's centre (the placing point), falling off as
/// a Gaussian of σ = S/4 cells.
pub fn centre_prior(size: usize) -> Vec<f32> {
    let c = (size as f32 - 1.0) / 2.0;
    let sigma2 = (size as f32 / 4.0).powi(2);
    (0..size * size)
        .map(|i| {
            let (r, col) = ((i / size) as f32 - c, (i % size) as f32 - c);
            (-(r * r + col * col) / (2.0 * sigma2)).exp()
        })
        .collect()
}

/// The uniform map's expected score: a random peak, mass spread evenly.
pub fn uniform(involved: &InvolvedCells, tolerance: usize) -> PointingScore {
    let s = involved.size;
    let near = (0..s * s)
        .filter(|i| involved.near((i / s, i % s), tolerance))
        .count();
    PointingScore {
        hit: near as f64 / (s * s) as f64,
        mass_share: involved.fraction(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20×10 frame: obstacle 0 (code 2) in columns 10..14 of rows 2..6, the destination
    /// (code 1) elsewhere.
    fn mask() -> Vec<u8> {
        (0..200)
            .map(|i| {
                let (y, x) = (i / 20, i % 20);
                if (2..6).contains(&y) && (10..14).contains(&x) {
                    2
                } else {
                    1
                }
            })
            .collect()
    }

    /// The ROI columns 8..16, rows 0..8 of [`mask`], as 4×4 cells; obstacle 0 involved.
    fn obstacle_view() -> (Roi, InvolvedCells) {
        let roi = Roi {
            x: 8,
            y: 0,
            w: 8,
            h: 8,
        };
        let cells = InvolvedCells::from_mask(&mask(), (20, 10), roi, &[2], 4).unwrap();
        (roi, cells)
    }

    #[test]
    fn contacts_name_their_obstacles_once() {
        let contacts = serde_json::json!([
            {"type": "TO", "bodies": ["target", {"obstacle": 3}]},
            {"type": "OD", "bodies": [{"obstacle": 3}, "destination"]},
            {"type": "OO", "bodies": [{"obstacle": 0}, {"obstacle": 3}]},
        ]);
        assert_eq!(involved_obstacles(&contacts), vec![5, 2]);
        assert!(involved_obstacles(&serde_json::json!(null)).is_empty());
        assert_eq!(obstacle_code(252), None, "254 is the target's code");
    }

    #[test]
    fn cells_sample_the_roi_as_the_model_sees_it() {
        // ROI columns 8..16, rows 0..8, as 4×4 cells of 2×2 pixels: centres at x 9, 11, 13,
        // 15 and y 1, 3, 5, 7; the obstacle covers x 10..14 and y 2..6.
        let (roi, cells) = obstacle_view();
        let grid: Vec<bool> = (0..16).map(|i| cells.near((i / 4, i % 4), 0)).collect();
        let want = [
            false, false, false, false, //
            false, true, true, false, //
            false, true, true, false, //
            false, false, false, false,
        ];
        assert_eq!(grid, want);
        assert_eq!(cells.fraction(), 0.25);
        assert!(cells.near((0, 0), 1) && !cells.near((3, 3), 0));
        let outside = Roi {
            x: 16,
            y: 0,
            w: 8,
            h: 8,
        };
        assert!(InvolvedCells::from_mask(&mask(), (20, 10), outside, &[2], 4).is_err());
        assert!(InvolvedCells::from_mask(&mask()[1..], (20, 10), roi, &[2], 4).is_err());
    }

    #[test]
    fn flipped_cells_mirror_the_view_and_cells_round_trip() {
        let (_, cells) = obstacle_view();
        let mut mirrored = InvolvedCells::from_cells(4, cells.cells().to_vec()).unwrap();
        assert_eq!(mirrored, cells);
        mirrored.cells[4] = true; // row 1, column 0
        let f = mirrored.flipped();
        assert!(
            f.near((1, 3), 0) && !f.near((1, 0), 0),
            "column 0 becomes column 3"
        );
        assert_eq!(f.flipped(), mirrored);
        assert_eq!(InvolvedCells::from_cells(4, vec![false; 15]), None);
        assert_eq!(InvolvedCells::from_cells(0, vec![]), None);
    }

    #[test]
    fn a_map_on_the_obstacle_beats_both_priors() {
        let (_, cells) = obstacle_view();
        let mut map = vec![0.1f32; 16];
        map[5] = 1.0; // row 1, column 1: on the obstacle
        let s = score(&map, &cells, 0).unwrap();
        assert_eq!(s.hit, 1.0);
        assert!((s.mass_share - (1.0 + 0.3) / 2.5).abs() < 1e-6, "{s:?}");
        map[5] = 0.0;
        map[0] = 1.0; // the corner: a miss unless the tolerance reaches the obstacle
        assert_eq!(score(&map, &cells, 0).unwrap().hit, 0.0);
        assert_eq!(score(&map, &cells, 1).unwrap().hit, 1.0);
        let u = uniform(&cells, 0);
        assert_eq!((u.hit, u.mass_share), (0.25, 0.25));
        assert_eq!(
            score(&[0.5; 16], &cells, 0).unwrap(),
            u,
            "all cells tie: a random peak"
        );
        let mut two = vec![0.0f32; 16];
        (two[5], two[0]) = (1.0, 1.0); // one peak on the obstacle, one off it
        assert_eq!(score(&two, &cells, 0).unwrap().hit, 0.5);
        let centre = score(&centre_prior(4), &cells, 0).unwrap();
        assert_eq!(
            centre.hit, 1.0,
            "the obstacle sits at the ROI's centre here"
        );
        assert!(centre.mass_share > u.mass_share);
        assert!(score(&[f32::NAN; 16], &cells, 0).is_err());
        assert!(score(&[0.0; 15], &cells, 0).is_err());
    }
}
