//! Growing a finished dataset in place: more training samples after its test block, so a
//! learning curve can go on without moving the valid and test samples its results were
//! measured on. Samples depend only on the seed and their index, so a grown dataset is, byte
//! for byte, the one a single run of the larger size makes.

use std::path::Path;

use ponnet_domain::{DatasetInfo, DatasetWriter, Manifest, Split, WriteMode};

use crate::generate::{
    SimConfig, SimError, SimProgress, Summary, dataset_info, generate, sample_id,
};

/// Grows the dataset in `out` to `total` samples and writes shard `shard` of them (the
/// samples it already has are skipped): the dataset must be finished (samples `0..n`, every
/// one in) and made with the same seed and settings under a split that `cfg.split` extends,
/// i.e. puts every sample it has in the split it has (the same first three counts, more
/// training samples after the test block). Its `dataset.json` then names the new size; an
/// interrupted growth continues with `grow` again or [`WriteMode::Resume`].
pub fn grow(
    out: &Path,
    total: u64,
    seed: u64,
    shard: (u64, u64),
    cfg: &SimConfig,
    progress: impl FnMut(SimProgress<'_>),
) -> Result<Summary, SimError> {
    cfg.check()?;
    let new = dataset_info(total, seed, cfg);
    // Not strict: a growth killed mid-line leaves a torn last line, which the resume repairs.
    let manifest = Manifest::read(out)?;
    if manifest.info != new {
        if let Some(e) = manifest.errors.first() {
            return Err(e.clone().into());
        }
        let old = grown_from(&manifest, total, seed, cfg)?;
        DatasetWriter::replace_info(out, &old, &new)?;
    }
    generate(out, total, seed, shard, cfg, WriteMode::Resume, progress)
}

/// The `dataset.json` the dataset of `manifest` must have for `cfg` to grow it to `total`
/// samples: that of its own size and split, with the same seed and settings.
fn grown_from(
    manifest: &Manifest,
    total: u64,
    seed: u64,
    cfg: &SimConfig,
) -> Result<DatasetInfo, SimError> {
    let counts = cfg.split.ok_or_else(|| {
        SimError::Config(
            "growing a dataset needs --split (with training samples after the test block, e.g. 3000,1000,2000,9000): the seeded split at read time would move its valid and test samples".into(),
        )
    })?;
    let n = manifest.records.len() as u64;
    if n >= total {
        return Err(SimError::Config(format!(
            "the dataset has {n} samples already: growing it needs more (--samples {total})"
        )));
    }
    let splits = splits_by_index(manifest)?;
    for (index, split) in splits.iter().enumerate() {
        let wanted = counts.split_of(index as u64);
        if *split != Some(wanted) {
            let had = split.map_or("no split".to_string(), |s| format!("split {s}"));
            return Err(SimError::Mismatch {
                id: sample_id(index as u64),
                rule: format!(
                    "it has {had}, --split {counts} puts it in {wanted}: growing keeps every sample's split (the same first three counts, more training samples after the test block)"
                ),
            });
        }
    }
    // Every sample has the split `counts` gives it: it was made under their first n.
    let own = counts.first(n);
    Ok(dataset_info(n, seed, &SimConfig { split: own, ..*cfg }))
}

/// Each record's split by its sample index, for a dataset holding exactly samples `0..n`
/// (a record of another index says the dataset is unfinished or not the simulator's).
fn splits_by_index(manifest: &Manifest) -> Result<Vec<Option<Split>>, SimError> {
    let n = manifest.records.len();
    let mut splits = vec![None; n];
    for (_, record) in &manifest.records {
        let index = record
            .id
            .parse::<usize>()
            .ok()
            .filter(|&i| i < n && sample_id(i as u64) == record.id)
            .ok_or_else(|| SimError::Mismatch {
                id: record.id.clone(),
                rule: format!(
                    "not one of samples 0..{n}: only a finished dataset can be grown (finish it with --resume first)"
                ),
            })?;
        splits[index] = record.split;
    }
    Ok(splits)
}
