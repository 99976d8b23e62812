//! A preprocessed cache: one contiguous, memory-mapped file per split, so later epochs do
//! not decode PNGs again.
//!
//! Layout: a 64-byte header (`PONNETC3`, size, count, record bytes, the dataset's
//! [`fingerprint`](crate::fingerprint)) then fixed-size records: RGB `[3, S, S]` u8, normals
//! `[3, S, S]` u8 (both = round(255·value), error ≤ 0.5/255), `x_h` 4 × f32, labels 5 × u8
//! (any, AO, TO, OO, OD; 255 = unknown), the privileged labels (4 peak speeds and the
//! travel as f32, swept-path hit and phase as u8; hit 255 = none recorded), the involved
//! cells (a flag byte, 1 = the sample has them, then `S × S` bytes of 0 or 1), id
//! [`MAX_ID_BYTES`] bytes (UTF-8, zero-padded). A cache of another version is rebuilt.

use std::io::Write;
use std::path::{Path, PathBuf};

use burn::data::dataset::Dataset;
use memmap2::Mmap;

use crate::dataset::PonNetSample;
use crate::format::{Labels, MAX_ID_BYTES};
use crate::pointing::InvolvedCells;
use crate::preprocess::PreparedFrame;
use ponnet_domain::{DataError, DcPhase, InvalidReason, Privileged};

const MAGIC: &[u8; 8] = b"PONNETC4";
const HEADER: usize = 64;
const ID_BYTES: usize = MAX_ID_BYTES;

/// The privileged labels' bytes: 5 f32, 2 u8.
const PRIVILEGED_BYTES: usize = 5 * 4 + 2;

fn record_bytes(size: usize) -> usize {
    2 * 3 * size * size + 16 + 5 + PRIVILEGED_BYTES + involved_bytes(size) + ID_BYTES
}

/// The involved cells' bytes at side `size`: a flag and one byte a cell.
fn involved_bytes(size: usize) -> usize {
    1 + size * size
}

/// The involved cells as cache bytes (absent: a flag of 0 and zeros).
fn involved_to_bytes(cells: Option<&InvolvedCells>, size: usize) -> Vec<u8> {
    let mut b = vec![0u8; involved_bytes(size)];
    if let Some(c) = cells {
        b[0] = 1;
        for (dst, cell) in b[1..].iter_mut().zip(c.cells()) {
            *dst = *cell as u8;
        }
    }
    b
}

/// The involved cells of cache bytes.
fn involved_of(b: &[u8], size: usize) -> Option<InvolvedCells> {
    let cells = b[1..].iter().map(|v| *v == 1).collect();
    (b[0] == 1).then(|| InvolvedCells::from_cells(size, cells))?
}

/// The privileged labels as cache bytes (absent: zeros and a hit of 255).
fn privileged_bytes(p: Option<Privileged>) -> [u8; PRIVILEGED_BYTES] {
    let mut out = [0u8; PRIVILEGED_BYTES];
    let Some(p) = p else {
        out[20] = 255;
        return out;
    };
    for (k, v) in p
        .peak_speeds
        .into_iter()
        .chain([p.max_displacement])
        .enumerate()
    {
        out[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
    }
    out[20] = p.swept_path_hit as u8;
    out[21] = p.dc_phase.index() as u8;
    out
}

/// The privileged labels of cache bytes.
fn privileged_of(b: &[u8]) -> Option<Privileged> {
    let f = |k: usize| f32::from_le_bytes([b[4 * k], b[4 * k + 1], b[4 * k + 2], b[4 * k + 3]]);
    let swept_path_hit = match b[20] {
        0 => false,
        1 => true,
        _ => return None,
    };
    Some(Privileged {
        peak_speeds: [f(0), f(1), f(2), f(3)],
        swept_path_hit,
        max_displacement: f(4),
        dc_phase: *DcPhase::ALL.get(b[21] as usize)?,
    })
}

fn quantize(v: f32) -> u8 {
    (v * 255.0).round().clamp(0.0, 255.0) as u8
}

/// Writes the cache of `dataset` to `path` (atomically, through a temporary file of this
/// process), decoding in parallel chunks of `chunk` samples so memory stays bounded, with
/// `fingerprint` (see [`crate::dataset_fingerprint`]) in its header. Stops at the first
/// invalid sample.
pub fn build_cache<D: Dataset<PonNetSample, DataError>>(
    dataset: &D,
    size: usize,
    path: &Path,
    chunk: usize,
    fingerprint: u64,
    mut progress: impl FnMut(usize),
) -> Result<(), DataError> {
    ponnet_fs::write_atomic(
        path,
        |tmp| write_cache(dataset, size, tmp, chunk, fingerprint, &mut progress),
        |p, e| DataError::Missing {
            path: p.to_path_buf(),
            message: e.to_string(),
        },
    )
}

fn write_cache<D: Dataset<PonNetSample, DataError>>(
    dataset: &D,
    size: usize,
    tmp: &Path,
    chunk: usize,
    fingerprint: u64,
    progress: &mut impl FnMut(usize),
) -> Result<(), DataError> {
    let io = |e: std::io::Error| DataError::Missing {
        path: tmp.to_path_buf(),
        message: e.to_string(),
    };
    let mut out = std::io::BufWriter::new(std::fs::File::create(tmp).map_err(io)?);
    let mut header = [0u8; HEADER];
    header[..8].copy_from_slice(MAGIC);
    header[8..16].copy_from_slice(&(size as u64).to_le_bytes());
    header[16..24].copy_from_slice(&(dataset.len() as u64).to_le_bytes());
    header[24..32].copy_from_slice(&(record_bytes(size) as u64).to_le_bytes());
    header[32..40].copy_from_slice(&fingerprint.to_le_bytes());
    out.write_all(&header).map_err(io)?;
    let indices: Vec<usize> = (0..dataset.len()).collect();
    let write_all = |blocks: &mut dyn Iterator<Item = Result<Vec<PonNetSample>, DataError>>| {
        for samples in blocks {
            let samples = samples?;
            let n = samples.len();
            write_block(&mut out, samples, size, tmp)?;
            progress(n);
        }
        Ok(())
    };
    crate::loader::prefetch(dataset, &indices, chunk, |_, s| s, write_all)?;
    out.into_inner()
        .map_err(|e| io(e.into_error()))?
        .sync_all()
        .map_err(io)
}

/// Appends one block of samples to the cache being written at `tmp`.
fn write_block(
    out: &mut impl Write,
    samples: Vec<PonNetSample>,
    size: usize,
    tmp: &Path,
) -> Result<(), DataError> {
    let io = |e: std::io::Error| DataError::Missing {
        path: tmp.to_path_buf(),
        message: e.to_string(),
    };
    for s in samples {
        let involved_size = s.involved.as_ref().map_or(size, InvolvedCells::size);
        if s.frame.size != size || involved_size != size {
            return Err(DataError::Invalid {
                path: tmp.to_path_buf(),
                reason: InvalidReason::Value(format!(
                    "sample of size {} (involved cells {involved_size}) in a cache of size {size}",
                    s.frame.size
                )),
            });
        }
        let mut rec = Vec::with_capacity(record_bytes(size));
        rec.extend(s.frame.rgb.iter().map(|v| quantize(*v)));
        rec.extend(s.frame.normals.iter().map(|v| quantize(*v)));
        rec.extend(s.frame.x_h.iter().flat_map(|v| v.to_le_bytes()));
        let l = s.labels;
        rec.push(l.any);
        rec.extend([l.ao, l.to, l.oo, l.od].map(|v| v.unwrap_or(255)));
        rec.extend(privileged_bytes(s.privileged));
        rec.extend(involved_to_bytes(s.involved.as_ref(), size));
        let mut id = [0u8; ID_BYTES];
        let bytes = s.id.as_bytes();
        let n = bytes.len();
        if n > ID_BYTES {
            return Err(DataError::Invalid {
                path: tmp.to_path_buf(),
                reason: InvalidReason::Value(format!(
                    "sample id '{}' is {n} bytes, more than the cache's {ID_BYTES}",
                    s.id
                )),
            });
        }
        id[..n].copy_from_slice(&bytes[..n]);
        rec.extend(id);
        out.write_all(&rec).map_err(io)?;
    }
    Ok(())
}

/// A memory-mapped cache written by [`build_cache`].
#[derive(Debug)]
pub struct CachedDataset {
    path: PathBuf,
    map: Mmap,
    size: usize,
    len: usize,
    fingerprint: u64,
}

impl CachedDataset {
    /// Opens and checks a cache file.
    pub fn open(path: &Path) -> Result<Self, DataError> {
        let bad = |m: String| DataError::Invalid {
            path: path.to_path_buf(),
            reason: InvalidReason::Value(m),
        };
        let file = std::fs::File::open(path).map_err(|e| DataError::Missing {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        // SAFETY: the cache is written once (atomically) and only read afterwards.
        let map = unsafe { Mmap::map(&file) }.map_err(|e| bad(format!("cannot map: {e}")))?;
        if map.len() < HEADER || &map[..8] != MAGIC {
            return Err(bad("not a ponnet cache file".into()));
        }
        let word = |i: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&map[i..i + 8]);
            u64::from_le_bytes(b)
        };
        let (size, len, rec) = (word(8) as usize, word(16) as usize, word(24) as usize);
        let fingerprint = word(32);
        let expected = crate::preprocess::check_input_size(size)
            .ok()
            .and_then(|()| len.checked_mul(rec)?.checked_add(HEADER));
        if rec != record_bytes(size) || expected != Some(map.len()) {
            return Err(bad(format!(
                "truncated or inconsistent cache ({} bytes for {len} records of {rec})",
                map.len()
            )));
        }
        Ok(Self {
            path: path.to_path_buf(),
            map,
            size,
            len,
            fingerprint,
        })
    }

    /// The dataset fingerprint the cache was built from.
    pub fn fingerprint(&self) -> u64 {
        self.fingerprint
    }

    /// Input side of the cached images.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The cache file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Dataset<PonNetSample, DataError> for CachedDataset {
    fn get(&self, index: usize) -> Result<PonNetSample, DataError> {
        if index >= self.len {
            return Err(DataError::Invalid {
                path: self.path.clone(),
                reason: InvalidReason::Value(format!(
                    "sample {index} asked of a cache of {}",
                    self.len
                )),
            });
        }
        let s = self.size;
        let n = 3 * s * s;
        let rec = record_bytes(s);
        let r = &self.map[HEADER + index * rec..HEADER + (index + 1) * rec];
        let unq = |b: &[u8]| b.iter().map(|v| *v as f32 / 255.0).collect::<Vec<f32>>();
        let f = |i: usize| {
            let mut b = [0u8; 4];
            b.copy_from_slice(&r[2 * n + 4 * i..2 * n + 4 * i + 4]);
            f32::from_le_bytes(b)
        };
        let lab = &r[2 * n + 16..2 * n + 21];
        let opt = |v: u8| (v != 255).then_some(v);
        let privileged = privileged_of(&r[2 * n + 21..2 * n + 21 + PRIVILEGED_BYTES]);
        let at = 2 * n + 21 + PRIVILEGED_BYTES;
        let involved = involved_of(&r[at..at + involved_bytes(s)], s);
        let id_bytes = &r[at + involved_bytes(s)..];
        let id_len = id_bytes.iter().position(|b| *b == 0).unwrap_or(ID_BYTES);
        Ok(PonNetSample {
            id: String::from_utf8_lossy(&id_bytes[..id_len]).into_owned(),
            frame: PreparedFrame {
                size: s,
                rgb: unq(&r[..n]),
                normals: unq(&r[n..2 * n]),
                x_h: [f(0), f(1), f(2), f(3)],
            },
            labels: Labels {
                any: lab[0],
                ao: opt(lab[1]),
                to: opt(lab[2]),
                oo: opt(lab[3]),
                od: opt(lab[4]),
            },
            privileged,
            involved,
        })
    }

    fn len(&self) -> usize {
        self.len
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn privileged_labels_round_trip_through_the_record_bytes() {
        let p = Privileged {
            peak_speeds: [0.25, 0.0, 1.5, 0.125],
            swept_path_hit: true,
            max_displacement: 0.0375,
            dc_phase: DcPhase::Retract,
        };
        assert_eq!(privileged_of(&privileged_bytes(Some(p))), Some(p));
        let none = Privileged {
            swept_path_hit: false,
            dc_phase: DcPhase::None,
            ..p
        };
        assert_eq!(privileged_of(&privileged_bytes(Some(none))), Some(none));
        assert_eq!(privileged_of(&privileged_bytes(None)), None);
        // A phase byte past the classes is no label, not a wrong one.
        let mut bad = privileged_bytes(Some(p));
        bad[21] = DcPhase::ALL.len() as u8;
        assert_eq!(privileged_of(&bad), None);
    }

    #[test]
    fn involved_cells_round_trip_through_the_record_bytes() {
        let cells: Vec<bool> = (0..9).map(|i| i % 4 == 1).collect();
        let c = InvolvedCells::from_cells(3, cells).unwrap();
        let bytes = involved_to_bytes(Some(&c), 3);
        assert_eq!(bytes.len(), involved_bytes(3));
        assert_eq!(involved_of(&bytes, 3), Some(c));
        assert_eq!(involved_of(&involved_to_bytes(None, 3), 3), None);
    }
}
