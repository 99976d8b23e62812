//! The validation pass: decode every sample, report and count the invalid ones (the paper
//! removed invalid samples, 12,000 → 11,807).

use std::collections::BTreeMap;
use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use crate::dataset::load_record;
use crate::format::{Manifest, SampleRecord};
use ponnet_domain::DataError;

/// One invalid sample.
#[derive(Debug, Clone, Serialize)]
pub struct InvalidSample {
    /// Manifest line (1-based).
    pub line: usize,
    /// Sample id, when the line parsed.
    pub id: Option<String>,
    /// Problem category (see [`DataError::kind`]).
    pub kind: String,
    /// The full message, naming the file.
    pub message: String,
}

/// Outcome of [`validate`].
#[derive(Debug, Clone, Serialize)]
pub struct ValidationReport {
    /// Lines with a record (valid or not).
    pub total: usize,
    /// Samples that decode and preprocess.
    pub valid: usize,
    /// Every invalid sample.
    pub invalid: Vec<InvalidSample>,
    /// Invalid samples per category.
    pub counts: BTreeMap<String, usize>,
    /// The valid records, for building a clean dataset.
    #[serde(skip)]
    pub valid_records: Vec<(usize, SampleRecord)>,
}

/// Decodes every sample of the dataset at `root` (in parallel) at input `size`.
pub fn validate(root: &Path, size: usize) -> Result<ValidationReport, DataError> {
    let manifest = Manifest::read(root)?;
    let mut invalid: Vec<InvalidSample> = manifest
        .errors
        .iter()
        .map(|e| InvalidSample {
            line: match e {
                DataError::Malformed { line, .. } => *line,
                _ => 0,
            },
            id: None,
            kind: e.kind().into(),
            message: e.to_string(),
        })
        .collect();
    let results: Vec<Result<(), DataError>> = manifest
        .records
        .par_iter()
        .map(|(_, r)| load_record(root, r, size).map(|_| ()))
        .collect();
    let mut valid_records = Vec::new();
    for ((line, record), result) in manifest.records.iter().zip(results) {
        match result {
            Ok(()) => valid_records.push((*line, record.clone())),
            Err(e) => invalid.push(InvalidSample {
                line: *line,
                id: Some(record.id.clone()),
                kind: e.kind().into(),
                message: format!("line {line}: {e}"),
            }),
        }
    }
    invalid.sort_by_key(|s| s.line);
    let mut counts = BTreeMap::new();
    for s in &invalid {
        *counts.entry(s.kind.clone()).or_insert(0) += 1;
    }
    Ok(ValidationReport {
        total: manifest.records.len() + manifest.errors.len(),
        valid: valid_records.len(),
        invalid,
        counts,
        valid_records,
    })
}
