//! Loss and accuracy curves, ROC / PR curves and reliability diagrams as PNG (drawn
//! directly, with a built-in 3×5 font, so no system font is needed), and attention overlays.

use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};

/// A plot that cannot be written; names the file or folder.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The folder cannot be created.
    #[error(transparent)]
    Folder(#[from] ponnet_fs::FileError),
    /// The image cannot be encoded or written.
    #[error("{}: {source}", path.display())]
    Image {
        /// The file.
        path: PathBuf,
        /// What the encoder said.
        #[source]
        source: image::ImageError,
    },
}

/// Writes `img` to `path` (the format from its extension).
pub fn save_image(img: &RgbImage, path: &Path) -> Result<(), PlotError> {
    img.save(path).map_err(|source| PlotError::Image {
        path: path.to_path_buf(),
        source,
    })
}

/// 3×5 glyphs for tick labels, titles and legends (letters drawn upper case).
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        c if c.is_ascii_lowercase() => glyph(c.to_ascii_uppercase()),
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [3, 4, 4, 4, 3],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 6, 4, 7],
        'F' => [7, 4, 6, 4, 4],
        'G' => [3, 4, 5, 5, 3],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'J' => [1, 1, 1, 5, 2],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'O' => [2, 5, 5, 5, 2],
        'P' => [6, 5, 6, 4, 4],
        'Q' => [2, 5, 5, 6, 3],
        'R' => [6, 5, 6, 5, 5],
        'S' => [3, 4, 2, 1, 6],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        'Z' => [7, 1, 2, 4, 7],
        '(' => [2, 4, 4, 4, 2],
        ')' => [2, 1, 1, 1, 2],
        '=' => [0, 7, 0, 7, 0],
        '/' => [1, 1, 2, 4, 4],
        ':' => [0, 2, 0, 2, 0],
        ';' => [0, 2, 0, 2, 4],
        '%' => [5, 1, 2, 4, 5],
        ',' => [0, 0, 0, 2, 4],
        '+' => [0, 2, 7, 2, 0],
        '²' => [6, 2, 4, 6, 0],
        '×' => [0, 5, 2, 5, 0],
        '<' => [1, 2, 4, 2, 1],
        '>' => [4, 2, 1, 2, 4],
        '\'' => [2, 2, 0, 0, 0],
        _ => [0; 5],
    }
}

fn text(img: &mut RgbImage, x: i64, y: i64, s: &str, color: Rgb<u8>) {
    let scale = 2;
    for (k, c) in s.chars().enumerate() {
        let g = glyph(c);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            put(
                                img,
                                x + (k as i64 * 4 + col) * scale + dx,
                                y + row as i64 * scale + dy,
                                color,
                            );
                        }
                    }
                }
            }
        }
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn line(img: &mut RgbImage, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: Rgb<u8>, width: i64) {
    let n = ((x1 - x0).abs().max((y1 - y0).abs()) as usize).max(1);
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
        for d in -(width / 2)..=(width / 2) {
            put(img, x as i64 + d, y as i64, c);
            put(img, x as i64, y as i64 + d, c);
        }
    }
}

/// Series colours, in order: blue, orange, green, red, purple.
pub const COLORS: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];

pub use ponnet_data::{heat, map_values};

/// An image `[3, S, S]` in [0, 1] as a PNG-ready RGB image, optionally blended 50 % with
/// the heat map of `map` `[S, S]` in [0, 1] (the paper's attention overlays).
pub fn overlay(image: &[f32], map: Option<&[f32]>, size: usize) -> RgbImage {
    RgbImage::from_raw(
        size as u32,
        size as u32,
        ponnet_data::blend_heat(image, map, size),
    )
    .expect("blend_heat returns size × size × 3 bytes")
}

/// The risk heat map of ranked candidates over the frame: each pixel blended 50 % with the
/// heat colour of the mean p(DC) of the candidates covering it (uncovered pixels dimmed),
/// the lowest-risk candidate outlined in white.
pub fn risk_map(rgb: &ponnet_data::RgbFrame, ranked: &[ponnet_data::RankedRoi]) -> RgbImage {
    let (w, h) = (rgb.width as usize, rgb.height as usize);
    let mut sum = vec![0f32; w * h];
    let mut count = vec![0u32; w * h];
    for r in ranked {
        for v in r.roi.y as usize..(r.roi.y + r.roi.h) as usize {
            for u in r.roi.x as usize..(r.roi.x + r.roi.w) as usize {
                sum[v * w + u] += r.p_dc;
                count[v * w + u] += 1;
            }
        }
    }
    let mut img = RgbImage::from_fn(rgb.width, rgb.height, |x, y| {
        let i = y as usize * w + x as usize;
        let px = &rgb.data[3 * i..3 * i + 3];
        let c = [0, 1, 2].map(|k| px[k] as f32 / 255.0);
        let c = if count[i] == 0 {
            c.map(|v| 0.5 * v)
        } else {
            let hot = heat(sum[i] / count[i] as f32);
            [0, 1, 2].map(|k| 0.5 * c[k] + 0.5 * hot[k])
        };
        Rgb(c.map(ponnet_data::unit_byte))
    });
    if let Some(best) = ranked.first() {
        let r = best.roi;
        let white = Rgb([255, 255, 255]);
        let (x0, y0, x1, y1) = (r.x, r.y, r.x + r.w - 1, r.y + r.h - 1);
        for u in x0..=x1 {
            img.put_pixel(u, y0, white);
            img.put_pixel(u, y1, white);
        }
        for v in y0..=y1 {
            img.put_pixel(x0, v, white);
            img.put_pixel(x1, v, white);
        }
    }
    img
}

/// One named series of an [`xy_plot`].
pub struct Series<'a> {
    /// Legend entry.
    pub name: &'a str,
    /// Points in drawing order.
    pub points: &'a [(f64, f64)],
    /// Draw the points as dots instead of a line.
    pub dots: bool,
    /// A vertical interval `(low, high)` per point (error bars), when given.
    pub intervals: Option<&'a [(f64, f64)]>,
}

/// Draws `series` over `x_range × y_range` into a PNG with a title, axis labels, a grid,
/// numeric ticks and a legend.
pub fn xy_plot(
    path: &Path,
    title: &str,
    (x_label, y_label): (&str, &str),
    series: &[Series<'_>],
    (x_range, y_range): ((f64, f64), (f64, f64)),
) -> Result<(), PlotError> {
    // The legend gets a row each below the axes, so it never hides a curve; a title wider
    // than the image a row each above them.
    let legend = 16 * series.len() as u32;
    let title = wrap_words(title, TEXT_COLUMNS);
    let title_rows = 12 * (title.len().max(1) as u32 - 1);
    let (w, h) = (640u32, 480u32 + legend + title_rows);
    let (l, r, t, b) = (64.0, 20.0, 40.0 + title_rows as f64, 56.0 + legend as f64);
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let axis_bottom = h as i64 - b as i64;
    let (grey, black) = (Rgb([220, 220, 220]), Rgb([0, 0, 0]));
    let px = |x: f64| l + (w as f64 - l - r) * (x - x_range.0) / (x_range.1 - x_range.0);
    let py = |y: f64| t + (h as f64 - t - b) * (1.0 - (y - y_range.0) / (y_range.1 - y_range.0));
    for k in 0..=5 {
        let (x, y) = (
            x_range.0 + (x_range.1 - x_range.0) * k as f64 / 5.0,
            y_range.0 + (y_range.1 - y_range.0) * k as f64 / 5.0,
        );
        line(&mut img, (l, py(y)), (w as f64 - r, py(y)), grey, 1);
        line(&mut img, (px(x), t), (px(x), h as f64 - b), grey, 1);
        text(&mut img, 4, py(y) as i64 - 5, &format!("{y:.2}"), black);
        let x_text = if x_range.1 - x_range.0 >= 5.0 {
            format!("{x:.1}")
        } else {
            format!("{x:.2}")
        };
        text(
            &mut img,
            px(x) as i64 - 12,
            h as i64 - b as i64 + 8,
            &x_text,
            black,
        );
    }
    line(&mut img, (l, t), (l, h as f64 - b), black, 1);
    line(
        &mut img,
        (l, h as f64 - b),
        (w as f64 - r, h as f64 - b),
        black,
        1,
    );
    for (k, row) in title.iter().enumerate() {
        text(&mut img, 4, 4 + 12 * k as i64, row, black);
    }
    text(
        &mut img,
        (w as i64 - 8 * x_label.len() as i64) / 2,
        axis_bottom + 28,
        x_label,
        black,
    );
    text(&mut img, 4, t as i64 - 16, y_label, black);
    for (k, (s, c)) in series.iter().zip(COLORS.iter().cycle()).enumerate() {
        let c = Rgb(*c);
        if s.dots {
            for &(x, y) in s.points {
                line(&mut img, (px(x) - 3.0, py(y)), (px(x) + 3.0, py(y)), c, 6);
            }
        } else {
            for pair in s.points.windows(2) {
                line(
                    &mut img,
                    (px(pair[0].0), py(pair[0].1)),
                    (px(pair[1].0), py(pair[1].1)),
                    c,
                    3,
                );
            }
        }
        for (&(x, _), &(low, high)) in s.points.iter().zip(s.intervals.unwrap_or_default()) {
            line(&mut img, (px(x), py(low)), (px(x), py(high)), c, 1);
            for y in [low, high] {
                line(&mut img, (px(x) - 4.0, py(y)), (px(x) + 4.0, py(y)), c, 1);
            }
        }
        let (lx, ly) = (l, (axis_bottom + 52) as f64 + 16.0 * k as f64);
        line(&mut img, (lx, ly), (lx + 18.0, ly), c, 4);
        text(&mut img, lx as i64 + 24, ly as i64 - 5, s.name, black);
    }
    save_image(&img, path)
}

/// Characters of 3×5 text (8 pixels each at scale 2) that fit across a 640-pixel plot.
const TEXT_COLUMNS: usize = 78;

/// `text` in rows of at most `columns` characters, broken at spaces (a longer word is a row
/// of its own, cut at the image's edge).
fn wrap_words(text: &str, columns: usize) -> Vec<String> {
    let mut rows: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        match rows.last_mut() {
            Some(row) if row.chars().count() + 1 + word.chars().count() <= columns => {
                row.push(' ');
                row.push_str(word);
            }
            _ => rows.push(word.to_string()),
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_title_wider_than_the_plot_wraps_at_spaces_and_the_plot_grows_by_its_rows() {
        let rows = wrap_words("aa bb cc  dd", 5);
        assert_eq!(rows, ["aa bb", "cc dd"]);
        assert_eq!(wrap_words("", 5), Vec::<String>::new());
        let dir = tempfile::tempdir().unwrap();
        let points = [(0.0, 0.0), (1.0, 1.0)];
        let series = [Series {
            name: "line",
            points: &points,
            dots: false,
            intervals: None,
        }];
        let height = |title: &str| {
            let path = dir.path().join("p.png");
            xy_plot(&path, title, ("x", "y"), &series, ((0.0, 1.0), (0.0, 1.0))).unwrap();
            image::open(&path).unwrap().height()
        };
        let long = "word ".repeat(30);
        assert_eq!(height(&long), height("short") + 12, "two title rows");
    }

    #[test]
    fn every_character_of_the_labels_the_project_writes_has_a_glyph() {
        let labels = [
            "ponnet (small, 64², 3 epochs, warm-up 625 steps, flips, cosine learning rate)",
            "log10 training samples",
            "test accuracy: +2.50 % (p < 0.01), 8×8 maps, type2-depth's",
            "0123456789 ABCDEFGHIJKLMNOPQRSTUVWXYZ = / : ; > ",
        ];
        for label in labels {
            for c in label.chars().filter(|c| *c != ' ') {
                assert_ne!(glyph(c), [0; 5], "{c:?} of {label:?} draws nothing");
            }
        }
        assert_eq!(glyph(' '), [0; 5]);
    }
}
