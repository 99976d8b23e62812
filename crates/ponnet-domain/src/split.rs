//! The seeded 10:1:1 split, its generator, and [`Splits`]: a dataset's manifest read once
//! and split, shared by training, evaluation, the baseline and the difficulty report.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::{DataError, InvalidReason};
use crate::format::{MANIFEST, Manifest, SampleRecord, Split};

/// Seed of the split of a manifest without one, used by training, evaluation and the
/// baseline alike (fixed, so trials with different training seeds share one test set).
pub const DEFAULT_SPLIT_SEED: u64 = 0;

/// Splits records: by their `split` field when every record has one, else a seeded shuffle
/// into train / valid / test in the paper's 10,000 : 1,000 : 1,000 proportions. Some
/// records with a `split` and some without is an error naming the first odd one out (it
/// would silently re-split the whole dataset); `manifest` is the file named in it.
pub fn split_records(
    records: &[(usize, SampleRecord)],
    seed: u64,
    manifest: &Path,
) -> Result<BTreeMap<Split, Vec<(usize, SampleRecord)>>, DataError> {
    let mut out: BTreeMap<Split, Vec<(usize, SampleRecord)>> = BTreeMap::new();
    let with_split = records.iter().filter(|(_, r)| r.split.is_some()).count();
    let first_without = records.iter().find(|(_, r)| r.split.is_none());
    if let Some((line, r)) = first_without.filter(|_| with_split > 0) {
        return Err(DataError::Malformed {
            path: manifest.to_path_buf(),
            line: *line,
            message: format!(
                "record '{}' has no split field while {with_split} of {} records have one: give every record a split, or none",
                r.id,
                records.len()
            ),
        });
    }
    if with_split > 0 {
        for rec in records {
            if let Some(split) = rec.1.split {
                out.entry(split).or_default().push(rec.clone());
            }
        }
        return Ok(out);
    }
    let mut order: Vec<usize> = (0..records.len()).collect();
    shuffle(&mut order, seed);
    let n = records.len();
    let n_valid = n / 12;
    let n_test = n / 12;
    let n_train = n - n_valid - n_test;
    for (rank, &i) in order.iter().enumerate() {
        let split = if rank < n_train {
            Split::Train
        } else if rank < n_train + n_valid {
            Split::Valid
        } else {
            Split::Test
        };
        out.entry(split).or_default().push(records[i].clone());
    }
    for v in out.values_mut() {
        v.sort_by_key(|(line, _)| *line);
    }
    Ok(out)
}

/// Fixed split sizes for a generated dataset: sample `i` (its global index) goes to train
/// below `train`, to valid below `train + valid`, to test below `train + valid + test`, and
/// to train again after that (`more_train`, for a dataset grown without moving its valid
/// and test samples); its record carries that split (samples are drawn independently per
/// index, so blocks are as random as a shuffle). `3000,1000,2000` on the command line, or
/// `3000,1000,2000,9000` with training samples after the test block.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitCounts {
    /// Training samples before the valid block.
    pub train: u64,
    /// Validation samples.
    pub valid: u64,
    /// Test samples.
    pub test: u64,
    /// Training samples after the test block (0: none).
    pub more_train: u64,
}

impl SplitCounts {
    /// All samples.
    pub fn total(&self) -> u64 {
        self.train + self.valid + self.test + self.more_train
    }

    /// The split of the sample with global index `index`.
    pub fn split_of(&self, index: u64) -> Split {
        if index < self.train {
            Split::Train
        } else if index < self.train + self.valid {
            Split::Valid
        } else if index < self.train + self.valid + self.test {
            Split::Test
        } else {
            Split::Train
        }
    }

    /// The counts of the first `n` samples under these counts (what a dataset of `n` samples
    /// made with them holds), or `None` when `n` ends before the test block does.
    pub fn first(&self, n: u64) -> Option<Self> {
        let blocks = self.train + self.valid + self.test;
        (blocks..=self.total()).contains(&n).then_some(Self {
            more_train: n - blocks,
            ..*self
        })
    }
}

impl std::str::FromStr for SplitCounts {
    type Err = crate::parse::ParseError;

    /// `TRAIN,VALID,TEST[,MORE_TRAIN]`, each at least 1.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let bad = || {
            crate::parse::ParseError::layout(
                s,
                "TRAIN,VALID,TEST[,MORE_TRAIN] (three or four counts ≥ 1 whose sum fits, e.g. 3000,1000,2000)",
            )
        };
        let n = |v: &str| v.parse::<u64>().ok().filter(|n| *n >= 1).ok_or_else(bad);
        let (train, valid, test, more_train) = match parts.as_slice() {
            [a, b, c] => (n(a)?, n(b)?, n(c)?, 0),
            [a, b, c, d] => (n(a)?, n(b)?, n(c)?, n(d)?),
            _ => return Err(bad()),
        };
        [valid, test, more_train]
            .into_iter()
            .try_fold(train, u64::checked_add)
            .ok_or_else(bad)?;
        Ok(Self {
            train,
            valid,
            test,
            more_train,
        })
    }
}

impl std::fmt::Display for SplitCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{},{},{}", self.train, self.valid, self.test)?;
        if self.more_train > 0 {
            write!(f, ",{}", self.more_train)?;
        }
        Ok(())
    }
}

/// SplitMix64: a small, portable, seeded generator, so splits and data order are the same
/// on every platform and version.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// Fisher–Yates shuffle with [`SplitMix64`].
pub fn shuffle<T>(items: &mut [T], seed: u64) {
    let mut rng = SplitMix64(seed);
    for i in (1..items.len()).rev() {
        items.swap(i, rng.below(i + 1));
    }
}

/// A dataset's manifest, read (strictly) once, and its records by split.
#[derive(Debug, Clone)]
pub struct Splits {
    root: PathBuf,
    manifest: Manifest,
    by_split: BTreeMap<Split, Vec<(usize, SampleRecord)>>,
}

impl Splits {
    /// Reads the manifest of the dataset at `root` (malformed lines are errors) and splits
    /// it with [`split_records`].
    pub fn open(root: &Path, seed: u64) -> Result<Self, DataError> {
        let manifest = Manifest::read_strict(root)?;
        let by_split = split_records(&manifest.records, seed, &root.join(MANIFEST))?;
        Ok(Self {
            root: root.to_path_buf(),
            manifest,
            by_split,
        })
    }

    /// The dataset folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The manifest file.
    pub fn manifest_path(&self) -> PathBuf {
        self.root.join(MANIFEST)
    }

    /// The whole manifest (every split).
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The records of `split` with their manifest line numbers (empty when it has none).
    pub fn records(&self, split: Split) -> &[(usize, SampleRecord)] {
        self.by_split
            .get(&split)
            .map(Vec::as_slice)
            .unwrap_or_default()
    }

    /// Keeps only the first `n` training records (in manifest order), for learning curves on
    /// one dataset (`--train-samples`; `None` keeps them all): valid and test stay whole. An
    /// error naming the manifest when the train split has fewer than `n`.
    pub fn limit_train(&mut self, n: Option<usize>) -> Result<(), DataError> {
        let Some(n) = n else { return Ok(()) };
        let train = self.by_split.entry(Split::Train).or_default();
        if train.len() < n {
            return Err(DataError::Invalid {
                path: self.root.join(MANIFEST),
                reason: InvalidReason::Value(format!(
                    "--train-samples {n}: the train split has only {} samples",
                    train.len()
                )),
            });
        }
        train.truncate(n);
        Ok(())
    }

    /// The records of `split`, or an error naming the manifest when the split is empty;
    /// `why` says what needs it (e.g. "the baseline is tuned on valid").
    pub fn require(&self, split: Split, why: &str) -> Result<&[(usize, SampleRecord)], DataError> {
        let records = self.records(split);
        if records.is_empty() {
            let why = if why.is_empty() {
                String::new()
            } else {
                format!(": {why}")
            };
            return Err(DataError::Invalid {
                path: self.manifest_path(),
                reason: InvalidReason::Value(format!(
                    "the {split} split has no samples ({} records in the dataset){why}",
                    self.manifest.records.len()
                )),
            });
        }
        Ok(records)
    }
}
