//! Reader for the authors' lab release layout (docs/dataset-format.md, "The authors' lab
//! release layout"):
//! per split, four line-aligned lists (RGB, pre-colourised depth, meta CSV, label CSV)
//! pointing into `03preprocessed/`.

use std::path::{Path, PathBuf};

use burn::data::dataset::Dataset;

use crate::dataset::PonNetSample;
use crate::decode::load_rgb;
use crate::format::{Labels, Roi, Split};
use crate::preprocess::{PreparedFrame, crop_resize, rgb_chw};
use ponnet_domain::{DataError, InvalidReason};

/// One sample of the lab layout, resolved to files and values.
#[derive(Debug, Clone, PartialEq)]
pub struct LabRecord {
    /// RGB image of the placing area.
    pub rgb: PathBuf,
    /// Colourised depth image (3-channel) of the same area.
    pub depth: PathBuf,
    /// `x_h` from the meta CSV.
    pub x_h: [f32; 4],
    /// Labels; CSV columns 0–3 taken as AO, TO, OO, OD (the paper's order; an inference),
    /// column 4 as Any (a fact of the lab's loader).
    pub labels: Labels,
}

/// One split of a lab-layout tree.
#[derive(Debug, Clone)]
pub struct LabDataset {
    records: Vec<LabRecord>,
    size: usize,
}

fn read_list(path: &Path) -> Result<Vec<String>, DataError> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::Missing {
        path: path.into(),
        message: e.to_string(),
    })?;
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(String::from)
        .collect())
}

/// The single `*.txt` list in `dir` (e.g. `train/RGB/N10k_train.txt`).
fn find_list(dir: &Path) -> Result<PathBuf, DataError> {
    let entries = std::fs::read_dir(dir).map_err(|e| DataError::Missing {
        path: dir.into(),
        message: e.to_string(),
    })?;
    let mut lists: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "txt"))
        .collect();
    lists.sort();
    match lists.len() {
        1 => Ok(lists.remove(0)),
        n => Err(DataError::Malformed {
            path: dir.into(),
            line: 0,
            message: format!("expected one .txt list, found {n}"),
        }),
    }
}

fn parse_csv(path: &Path, sep: &str, expected: usize) -> Result<Vec<f32>, DataError> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::Missing {
        path: path.into(),
        message: e.to_string(),
    })?;
    let line = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    let fields: Vec<&str> = line.split(sep).map(str::trim).collect();
    if fields.len() != expected {
        return Err(DataError::Malformed {
            path: path.into(),
            line: 1,
            message: format!("{} fields, expected {expected}", fields.len()),
        });
    }
    fields
        .iter()
        .map(|f| {
            f.parse::<f32>().map_err(|_| DataError::Malformed {
                path: path.into(),
                line: 1,
                message: format!("'{f}' is not a number"),
            })
        })
        .collect()
}

fn label(path: &Path, name: &str, v: f32) -> Result<u8, DataError> {
    match v {
        0.0 => Ok(0),
        1.0 => Ok(1),
        _ => Err(DataError::Invalid {
            path: path.into(),
            reason: InvalidReason::Label {
                name: name.into(),
                value: v.to_string(),
            },
        }),
    }
}

impl LabDataset {
    /// Reads split `split` of the tree at `root`, preparing images at `size`.
    pub fn open(root: &Path, split: Split, size: usize) -> Result<Self, DataError> {
        let dir = root.join(split.to_string());
        let rgb_list = find_list(&dir.join("RGB"))?;
        let depth_list = find_list(&dir.join("depth"))?;
        let meta_list = dir.join(format!("meta_{split}.txt"));
        let y_list = dir.join(format!("y_{split}.txt"));
        let lists = [&rgb_list, &depth_list, &meta_list, &y_list].map(|p| read_list(p));
        let [rgb, depth, meta, y] = lists;
        let (rgb, depth, meta, y) = (rgb?, depth?, meta?, y?);
        if [depth.len(), meta.len(), y.len()]
            .iter()
            .any(|n| *n != rgb.len())
        {
            return Err(DataError::Malformed {
                path: dir,
                line: 0,
                message: format!(
                    "lists differ in length: RGB {}, depth {}, meta {}, y {}",
                    rgb.len(),
                    depth.len(),
                    meta.len(),
                    y.len()
                ),
            });
        }
        let data = root.join("03preprocessed");
        let mut records = Vec::with_capacity(rgb.len());
        for i in 0..rgb.len() {
            let meta_path = data.join(&meta[i]);
            let y_path = data.join(&y[i]);
            let m = parse_csv(&meta_path, ",", 4)?;
            let l = parse_csv(&y_path, ",", 5)?;
            records.push(LabRecord {
                rgb: data.join(&rgb[i]),
                depth: data.join(&depth[i]),
                x_h: [m[0], m[1], m[2], m[3]],
                labels: Labels {
                    ao: Some(label(&y_path, "AO", l[0])?),
                    to: Some(label(&y_path, "TO", l[1])?),
                    oo: Some(label(&y_path, "OO", l[2])?),
                    od: Some(label(&y_path, "OD", l[3])?),
                    any: label(&y_path, "Any", l[4])?,
                },
            });
        }
        Ok(Self { records, size })
    }

    /// The resolved records.
    pub fn records(&self) -> &[LabRecord] {
        &self.records
    }
}

fn image_chw(path: &Path, size: usize) -> Result<Vec<f32>, DataError> {
    let img = load_rgb(path)?;
    let (w, h) = (img.width as usize, img.height as usize);
    let chw = rgb_chw(&img);
    Ok(crop_resize(
        &chw,
        w,
        h,
        Roi {
            x: 0,
            y: 0,
            w: img.width,
            h: img.height,
        },
        size,
    ))
}

impl Dataset<PonNetSample, DataError> for LabDataset {
    fn get(&self, index: usize) -> Result<PonNetSample, DataError> {
        let r = &self.records[index];
        Ok(PonNetSample {
            id: r
                .rgb
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            frame: PreparedFrame {
                size: self.size,
                rgb: image_chw(&r.rgb, self.size)?,
                normals: image_chw(&r.depth, self.size)?,
                x_h: r.x_h,
            },
            labels: r.labels,
            privileged: None,
            involved: None,
        })
    }

    fn len(&self) -> usize {
        self.records.len()
    }
}
