//! Training checkpoints: model + optimiser state + progress (epoch, best, history) +
//! configuration in one file, written atomically (temporary file + rename).
//!
//! Layout: `PONNETCK` magic, then three length-prefixed (u64 LE) blocks: the JSON
//! [`TrainState`], the model's Burn record, the optimiser's Burn record.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::TrainConfig;
use crate::metrics::{EpochRecord, SplitMetrics};

const MAGIC: &[u8; 8] = b"PONNETCK";

/// Progress saved with a checkpoint. The data order of epoch `e` is a function of the seed
/// and `e` only, so resuming after `epochs_done` replays exactly the same order.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainState {
    /// Checkpoint format version.
    pub version: u32,
    /// Completed epochs.
    pub epochs_done: usize,
    /// Best validation accuracy so far.
    pub best_valid_accuracy: f64,
    /// Epoch (1-based) of that accuracy.
    pub best_epoch: usize,
    /// Metrics of every completed epoch.
    pub history: Vec<EpochRecord>,
    /// The configuration of the run.
    pub config: TrainConfig,
    /// [`ponnet_data::dataset_fingerprint`] of the data it trains on: `--resume` on
    /// another dataset is an error (absent in checkpoints of older versions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset_fingerprint: Option<u64>,
    /// The unfinished epoch's steps, when the checkpoint was saved inside an epoch
    /// ([`TrainOptions::checkpoint_every`](crate::TrainOptions::checkpoint_every)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partial: Option<PartialEpoch>,
}

/// The steps of an unfinished epoch that a checkpoint holds: a resumed run continues the
/// epoch's (seeded) order from the next step, so it ends where an uninterrupted one would.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartialEpoch {
    /// The epoch (1-based): the one after `epochs_done`.
    pub epoch: usize,
    /// Optimiser steps done in it.
    pub steps: usize,
    /// Its training metrics so far.
    pub train: SplitMetrics,
    /// Seconds spent on it so far.
    pub seconds: f64,
}

impl TrainState {
    /// The state of a run of `config` on the dataset of `fingerprint` before its first epoch.
    pub fn new(config: TrainConfig, fingerprint: u64) -> Self {
        Self {
            version: 1,
            epochs_done: 0,
            best_valid_accuracy: -1.0,
            best_epoch: 0,
            history: vec![],
            config,
            dataset_fingerprint: Some(fingerprint),
            partial: None,
        }
    }
}

/// A checkpoint that cannot be read: the message says which file and what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("checkpoint {path}: {message}")]
pub struct CheckpointFileError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub message: String,
}

/// Writes a checkpoint atomically.
pub fn write_checkpoint(
    path: &Path,
    state: &TrainState,
    model: &[u8],
    optim: &[u8],
) -> Result<(), CheckpointFileError> {
    let json = serde_json::to_vec(state).expect("state serialises");
    let mut bytes = Vec::with_capacity(8 + 24 + json.len() + model.len() + optim.len());
    bytes.extend_from_slice(MAGIC);
    for block in [&json[..], model, optim] {
        bytes.extend_from_slice(&(block.len() as u64).to_le_bytes());
        bytes.extend_from_slice(block);
    }
    ponnet_fs::write_bytes_atomic(path, &bytes).map_err(|e| CheckpointFileError {
        path: e.path,
        message: e.source.to_string(),
    })
}

/// Reads a checkpoint: state, model record bytes, optimiser record bytes.
pub fn read_checkpoint(path: &Path) -> Result<(TrainState, Vec<u8>, Vec<u8>), CheckpointFileError> {
    let err = |message: String| CheckpointFileError {
        path: path.into(),
        message,
    };
    let meta = std::fs::metadata(path).map_err(|e| err(e.to_string()))?;
    if !meta.is_file() {
        return Err(err("not a regular file".into()));
    }
    let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
    if bytes.len() < 8 || &bytes[..8] != MAGIC {
        return Err(err("not a ponnet training checkpoint (bad magic)".into()));
    }
    let mut at = 8;
    let mut blocks = Vec::new();
    for name in ["state", "model", "optimiser"] {
        let len = bytes
            .get(at..at + 8)
            .ok_or_else(|| err(format!("truncated before the {name} block")))?;
        let len = u64::from_le_bytes(len.try_into().expect("8 bytes")) as usize;
        at += 8;
        let block = bytes
            .get(at..at.saturating_add(len))
            .ok_or_else(|| err(format!("truncated {name} block ({len} bytes announced)")))?;
        blocks.push(block.to_vec());
        at = at.saturating_add(len);
    }
    if at != bytes.len() {
        return Err(err(format!("{} trailing bytes", bytes.len() - at)));
    }
    let optim = blocks.pop().expect("3 blocks");
    let model = blocks.pop().expect("3 blocks");
    let state = parse_state(&blocks[0]).map_err(|e| err(format!("bad state JSON: {e}")))?;
    state.check(path)?;
    Ok((state, model, optim))
}

/// The state of a checkpoint written by this ponnet or an older one: model settings added
/// since take their defaults ([`ponnet_model::PonNetConfig::fill_defaults`]).
fn parse_state(json: &[u8]) -> Result<TrainState, serde_json::Error> {
    let mut value: serde_json::Value = serde_json::from_slice(json)?;
    if let Some(model) = value.pointer_mut("/config/model") {
        ponnet_model::PonNetConfig::fill_defaults(model);
    }
    serde_json::from_value(value)
}

impl TrainState {
    /// The state agrees with itself: no more epochs done than its configuration runs, one
    /// history record per epoch done, the best epoch among them, an unfinished epoch's
    /// steps (if any) of the next epoch.
    fn check(&self, path: &Path) -> Result<(), CheckpointFileError> {
        let (done, planned) = (self.epochs_done, self.config.epochs);
        let inconsistent = |message: String| {
            Err(CheckpointFileError {
                path: path.into(),
                message: format!("inconsistent state: {message}"),
            })
        };
        if done > planned {
            return inconsistent(format!(
                "{done} epochs done of a run configured for {planned}"
            ));
        }
        if self.history.len() != done {
            return inconsistent(format!(
                "{done} epochs done but {} epoch records",
                self.history.len()
            ));
        }
        if self.best_epoch > done {
            return inconsistent(format!(
                "best epoch {} after the {done} epochs done",
                self.best_epoch
            ));
        }
        if let Some(p) = self
            .partial
            .as_ref()
            .filter(|p| p.epoch != done + 1 || p.steps == 0)
        {
            return inconsistent(format!(
                "{} steps of epoch {} saved after the {done} epochs done",
                p.steps, p.epoch
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_that_contradicts_itself_is_refused_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.ponnet");
        let config = TrainConfig::short_run(ponnet_model::Preset::Tiny.config(), 2);
        let fresh = TrainState::new(config, 7);
        write_checkpoint(&path, &fresh, b"model", b"optim").unwrap();
        let (back, model, _) = read_checkpoint(&path).unwrap();
        assert_eq!((back.epochs_done, model.as_slice()), (0, &b"model"[..]));
        let cases = [
            TrainState {
                epochs_done: 1_000_000,
                ..fresh.clone()
            },
            TrainState {
                epochs_done: 1,
                ..fresh.clone()
            },
            TrainState {
                best_epoch: 1,
                ..fresh.clone()
            },
            TrainState {
                partial: Some(PartialEpoch {
                    epoch: 2,
                    steps: 3,
                    train: SplitMetrics::default(),
                    seconds: 1.0,
                }),
                ..fresh
            },
        ];
        for state in cases {
            write_checkpoint(&path, &state, b"model", b"optim").unwrap();
            let e = read_checkpoint(&path).unwrap_err().to_string();
            assert!(
                e.contains("c.ponnet") && e.contains("inconsistent state"),
                "{e}"
            );
        }
    }
    #[test]
    fn a_checkpoint_of_an_older_ponnet_reads_with_the_new_settings_defaulted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("old.ponnet");
        let config = TrainConfig::short_run(ponnet_model::Preset::Tiny.config(), 2);
        let mut json = serde_json::to_value(TrainState::new(config.clone(), 7)).unwrap();
        // What a ponnet from before the auxiliary heads wrote.
        let model = json.pointer_mut("/config/model").unwrap();
        model.as_object_mut().unwrap().remove("lambda_privileged");
        let json = serde_json::to_vec(&json).unwrap();
        let mut bytes = MAGIC.to_vec();
        for block in [&json[..], b"model", b"optim"] {
            bytes.extend((block.len() as u64).to_le_bytes());
            bytes.extend(block);
        }
        std::fs::write(&path, bytes).unwrap();
        let (state, _, _) = read_checkpoint(&path).unwrap();
        assert!(state.config.same_as(&config), "the same run, resumable");
    }
}
