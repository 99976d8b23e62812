//! An attention overlay a person can judge at a glance: the map's heat over the input,
//! the outline of the bodies involved in the damaging contact and the placing point.

use image::{Rgb, RgbImage};
use ponnet_data::pointing::InvolvedCells;

use crate::plots::overlay;

/// White: the involved bodies' outline and the placing point's cross.
const MARK: Rgb<u8> = Rgb([255, 255, 255]);

/// `image` `[3, S, S]` blended with `map` `[S, S]`, the boundary of `involved` (cells of the
/// same `S`) drawn in white, and a white cross at the centre (the ROI is centred on the
/// placing point).
pub fn marked_overlay(image: &[f32], map: Option<&[f32]>, involved: &InvolvedCells) -> RgbImage {
    let s = involved.size();
    let mut img = overlay(image, map, s);
    let inside = |r: i64, c: i64| {
        (0..s as i64).contains(&r)
            && (0..s as i64).contains(&c)
            && involved.near((r as usize, c as usize), 0)
    };
    for r in 0..s as i64 {
        for c in 0..s as i64 {
            let edge = [(-1, 0), (1, 0), (0, -1), (0, 1)]
                .iter()
                .any(|(dr, dc)| !inside(r + dr, c + dc));
            if inside(r, c) && edge {
                img.put_pixel(c as u32, r as u32, MARK);
            }
        }
    }
    let (centre, arm) = (s / 2, (s / 16).max(2));
    for d in 0..=2 * arm {
        let v = (centre + d).saturating_sub(arm).min(s - 1) as u32;
        img.put_pixel(v, centre as u32, MARK);
        img.put_pixel(centre as u32, v, MARK);
    }
    img
}

/// Panels side by side with a 4-pixel white gap.
pub fn side_by_side(panels: &[RgbImage]) -> RgbImage {
    let gap = 4;
    let h = panels.iter().map(RgbImage::height).max().unwrap_or(1);
    let w = panels
        .iter()
        .map(|p| p.width() + gap)
        .sum::<u32>()
        .saturating_sub(gap);
    let mut out = RgbImage::from_pixel(w.max(1), h, Rgb([255, 255, 255]));
    let mut x0 = 0;
    for p in panels {
        image::imageops::replace(&mut out, p, x0 as i64, 0);
        x0 += p.width() + gap;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ponnet_data::Roi;

    #[test]
    fn the_outline_and_the_cross_are_white_and_the_rest_is_the_blend() {
        // A 16×16 mask whose rows and columns 2..6 are obstacle 0 (code 2).
        let mask: Vec<u8> = (0..256)
            .map(|i| {
                if (2..6).contains(&(i / 16)) && (2..6).contains(&(i % 16)) {
                    2
                } else {
                    1
                }
            })
            .collect();
        let roi = Roi {
            x: 0,
            y: 0,
            w: 16,
            h: 16,
        };
        let cells = InvolvedCells::from_mask(&mask, (16, 16), roi, &[2], 16).unwrap();
        let black = vec![0.0f32; 3 * 256];
        let img = marked_overlay(&black, None, &cells);
        assert_eq!(*img.get_pixel(2, 2), MARK, "a corner of the body");
        assert_eq!(*img.get_pixel(5, 3), MARK, "its right edge");
        assert_eq!(*img.get_pixel(3, 3), Rgb([0, 0, 0]), "inside the body");
        assert_eq!(*img.get_pixel(8, 8), MARK, "the placing point");
        assert_eq!(*img.get_pixel(12, 12), Rgb([0, 0, 0]), "elsewhere");
        let both = side_by_side(&[img.clone(), img]);
        assert_eq!(both.dimensions(), (36, 16));
        assert_eq!(*both.get_pixel(17, 0), Rgb([255, 255, 255]), "the gap");
    }
}
