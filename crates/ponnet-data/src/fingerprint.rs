//! A dataset's fingerprint: what the training cache and `--resume` are keyed on, so that
//! changed images, labels or preprocessing are never mistaken for the old ones.

use std::path::Path;

use ponnet_domain::format::MANIFEST;
use ponnet_domain::{DataError, Split, Splits};

/// Bumped whenever preprocessing changes what a sample turns into.
pub const PREPROCESS_VERSION: u64 = 1;

/// FNV-1a (64 bit): small, and the same on every platform and Rust version.
#[derive(Debug, Clone, Copy)]
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= *b as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
}

/// The fingerprint of what `splits` holds: the format and version of `dataset.json`, then
/// per split (train, valid, test) each record and the length and modification time of its
/// files, with [`PREPROCESS_VERSION`]. Only the records in the splits count: a train split
/// cut to its first N (`--train-samples`) keeps its fingerprint while records are appended
/// to the manifest, or the dataset is grown (which rewrites `dataset.json`'s description).
/// Cheap (no image is read): what the training cache is keyed on.
pub fn dataset_fingerprint(splits: &Splits) -> Result<u64, DataError> {
    fingerprint(splits, |h, _path, meta| {
        let mtime = meta
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_nanos() as u64);
        h.u64(mtime);
        Ok(())
    })
}

/// [`dataset_fingerprint`] with each file's bytes in place of its modification time: the
/// same for the same data made again or on another machine (the simulator's samples depend
/// only on seed and index), different for any changed byte. Reads every image of the
/// splits (seconds for 34,000 samples at 256×192): what ablation results are keyed on, so
/// that results of several runs or machines on the same data can be merged.
pub fn dataset_content_fingerprint(splits: &Splits) -> Result<u64, DataError> {
    fingerprint(splits, |h, path, _meta| {
        h.bytes(&crate::decode::read_file_bounded(path)?);
        Ok(())
    })
}

/// The walk of both fingerprints: the dataset's format and version, each split's records
/// and, per file of a record, its name, length and what `file` adds (given the path and its
/// metadata). The free description of `dataset.json` is left out: the records and files are
/// the data, and growing a dataset rewrites the description.
fn fingerprint(
    splits: &Splits,
    mut file: impl FnMut(&mut Fnv, &Path, &std::fs::Metadata) -> Result<(), DataError>,
) -> Result<u64, DataError> {
    let root = splits.root();
    let mut h = Fnv::new();
    h.u64(PREPROCESS_VERSION);
    let info = &splits.manifest().info;
    h.bytes(info.format.as_bytes());
    h.u64(info.version.into());
    for (tag, split) in [Split::Train, Split::Valid, Split::Test]
        .into_iter()
        .enumerate()
    {
        h.u64(tag as u64);
        for (line, r) in splits.records(split) {
            let bytes = serde_json::to_vec(r).map_err(|e| DataError::Malformed {
                path: root.join(MANIFEST),
                line: *line,
                message: format!("record '{}' does not serialise: {e}", r.id),
            })?;
            h.bytes(&bytes);
            for name in [&r.rgb, &r.depth] {
                let path = root.join(name);
                let meta = std::fs::metadata(&path).map_err(|e| DataError::Missing {
                    path: path.clone(),
                    message: e.to_string(),
                })?;
                h.bytes(name.as_os_str().as_encoded_bytes());
                h.u64(meta.len());
                file(&mut h, &path, &meta)?;
            }
        }
    }
    Ok(h.0)
}

/// Every file under the dataset folder `root` (its lock file aside) with its bytes, sorted
/// by path: for checking that two datasets are the same byte for byte (determinism, resume).
pub fn dataset_files(root: &Path) -> Result<Vec<(std::path::PathBuf, Vec<u8>)>, DataError> {
    let io = |path: &Path, e: std::io::Error| DataError::Missing {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut files = Vec::new();
    let mut folders = vec![root.to_path_buf()];
    while let Some(folder) = folders.pop() {
        for entry in std::fs::read_dir(&folder).map_err(|e| io(&folder, e))? {
            let path = entry.map_err(|e| io(&folder, e))?.path();
            if path.is_dir() {
                folders.push(path);
            } else if path.file_name().is_some_and(|n| n != ".lock") {
                let bytes = crate::decode::read_file_bounded(&path)?;
                let relative = path.strip_prefix(root).unwrap_or(&path).to_path_buf();
                files.push((relative, bytes));
            }
        }
    }
    files.sort();
    Ok(files)
}
