//! The training loop: a custom loop rather than burn-train's `Learner`, because resuming
//! must replay the exact data order and restore the optimiser, BatchNorm running statistics
//! and best-model bookkeeping from one atomic file, and because the paper's protocol (test
//! figure at the epoch of best validation accuracy) is a few lines here.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataset::Dataset;
use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device};
use ponnet_data::{
    CachedDataset, DataError, PonNetBatch, PonNetBatcher, PonNetDataset, PonNetSample, Split,
    SplitMix64, Splits, build_cache, prefetch, shuffle,
};
use ponnet_model::PonNet;
use ponnet_resnet::TorchvisionLoad;

use crate::adam::FusedAdam;
use crate::checkpoint::{
    CheckpointFileError, PartialEpoch, TrainState, read_checkpoint, write_checkpoint,
};
use crate::config::{InvalidTrainConfig, TrainConfig};
use crate::evaluate::{accumulate, evaluate};
use crate::metrics::{EpochRecord, SplitMetrics};
use crate::progress::TrainEvent;
use crate::recalibrate::recalibrate_batch_norm;

/// Seed of the train/valid/test split of a manifest without one (see
/// [`ponnet_data::DEFAULT_SPLIT_SEED`]).
pub const SPLIT_SEED: u64 = ponnet_data::DEFAULT_SPLIT_SEED;

/// A training failure; each names the file or the step.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Bad data.
    #[error(transparent)]
    Data(#[from] DataError),
    /// Unreadable checkpoint.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointFileError),
    /// Weights that do not fit.
    #[error(transparent)]
    Weights(#[from] ponnet_resnet::WeightsError),
    /// A model checkpoint (`best.safetensors`) that cannot be loaded.
    #[error(transparent)]
    Model(#[from] ponnet_model::CheckpointError),
    /// A file or folder that cannot be created or written.
    #[error(transparent)]
    File(#[from] ponnet_fs::FileError),
    /// A plot that cannot be written.
    #[error(transparent)]
    Plot(#[from] crate::plots::PlotError),
    /// A setting that breaks its rule.
    #[error(transparent)]
    Config(#[from] InvalidTrainConfig),
    /// The data's train or valid split has no samples.
    #[error("{}: the train and valid splits must not be empty", data.display())]
    EmptySplit {
        /// The dataset folder.
        data: PathBuf,
    },
    /// The run folder holds a run and neither `--resume` nor `--force` was given.
    #[error(
        "{} already holds a run: --resume to continue it, --force to start it afresh, or another --out",
        run.display()
    )]
    RunExists {
        /// The run folder.
        run: PathBuf,
    },
    /// `--resume` on data other than the run's.
    #[error(
        "{}: the run was trained on another dataset (or it changed since, or an older ponnet keyed its data differently); resume it on the same data, or start afresh with --force",
        checkpoint.display()
    )]
    OtherDataset {
        /// The checkpoint.
        checkpoint: PathBuf,
    },
    /// `--resume` with options other than the run's (the epoch count aside).
    #[error(
        "{}: the checkpoint was made with another configuration; resume with the same options",
        checkpoint.display()
    )]
    OtherConfig {
        /// The checkpoint.
        checkpoint: PathBuf,
    },
    /// `--resume` with another epoch count on a cosine schedule, whose rates follow the
    /// run's length.
    #[error(
        "{}: the run was started for {was} epochs on a cosine learning rate, whose every step follows the run's length; resume with --epochs {was}, or start another run for {asked}",
        checkpoint.display()
    )]
    CosineLength {
        /// The checkpoint.
        checkpoint: PathBuf,
        /// The run's epochs.
        was: usize,
        /// The epochs asked for.
        asked: usize,
    },
    /// `lambda_attention` > 0 on a dataset whose train split has a sample without an
    /// instance mask: its maps could not be supervised.
    #[error(
        "{}: sample '{id}' of the train split has no instance mask (extras.mask), and the configuration supervises the attention maps (lambda_attention {lambda}); simulate the dataset with this ponnet (it writes masks), or train with lambda_attention 0",
        data.display()
    )]
    NoMasks {
        /// The dataset folder.
        data: PathBuf,
        /// The first sample without a mask.
        id: String,
        /// The configuration's `lambda_attention`.
        lambda: f64,
    },
    /// The training loss is NaN or infinite.
    #[error("epoch {epoch}: the loss became {value}")]
    Diverged {
        /// The epoch (1-based).
        epoch: usize,
        /// The loss.
        value: f32,
    },
    /// The model's output on a sample is NaN or infinite.
    #[error(
        "sample '{id}': the model output is not finite (p(DC) {p_dc}, batch loss {loss}): the checkpoint or the input is broken"
    )]
    NonFiniteOutput {
        /// The sample.
        id: String,
        /// Its p(DC).
        p_dc: f32,
        /// Its batch's loss.
        loss: f32,
    },
    /// A record (the model, the optimiser, a report) that cannot be converted.
    #[error("cannot convert the {what}: {detail}")]
    Conversion {
        /// What was converted.
        what: &'static str,
        /// What the converter said.
        detail: String,
    },
}

impl TrainError {
    /// `what` failed to convert, as `detail` says.
    pub fn conversion(what: &'static str, detail: &dyn std::fmt::Debug) -> Self {
        Self::Conversion {
            what,
            detail: format!("{detail:?}"),
        }
    }
}

/// Files of a run folder.
#[derive(Debug, Clone)]
pub struct RunPaths {
    /// The run folder.
    pub root: PathBuf,
}

impl RunPaths {
    /// `RUN/config.json`.
    pub fn config(&self) -> PathBuf {
        self.root.join("config.json")
    }
    /// `RUN/metrics.jsonl`, one [`EpochRecord`] per line.
    pub fn metrics(&self) -> PathBuf {
        self.root.join("metrics.jsonl")
    }
    /// `RUN/checkpoint.ponnet`, the last epoch (model + optimiser + progress).
    pub fn checkpoint(&self) -> PathBuf {
        self.root.join("checkpoint.ponnet")
    }
    /// `RUN/best.safetensors`, the best-validation model in the reference layout.
    pub fn best(&self) -> PathBuf {
        self.root.join("best.safetensors")
    }
    /// `RUN/cache/`.
    pub fn cache(&self) -> PathBuf {
        self.root.join("cache")
    }
}

/// How often an epoch saves its steps so far by default ([`TrainOptions::checkpoint_every`]).
pub const CHECKPOINT_EVERY: Duration = Duration::from_secs(600);

/// Run-time options that are not part of the configuration.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Continue from `RUN/checkpoint.ponnet` if it exists.
    pub resume: bool,
    /// Stop after this many optimiser steps (simulates a kill: of the unfinished epoch only
    /// what [`checkpoint_every`](Self::checkpoint_every) saved stays).
    pub max_steps: Option<usize>,
    /// Inside an epoch, save the steps so far (model, optimiser, the epoch's metrics) once
    /// this long has passed since the last save, so that a killed run loses at most this
    /// much; `None`: finished epochs only. Default [`CHECKPOINT_EVERY`].
    pub checkpoint_every: Option<Duration>,
    /// A torchvision ResNet checkpoint for the backbone (ImageNet initialisation).
    pub backbone_weights: Option<PathBuf>,
    /// Start afresh in a run folder that already holds a run (without it, that is an error:
    /// a run is never overwritten by accident).
    pub force: bool,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            resume: false,
            max_steps: None,
            checkpoint_every: Some(CHECKPOINT_EVERY),
            backbone_weights: None,
            force: false,
        }
    }
}

/// How a [`train`] call ended.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// The progress at the end.
    pub state: TrainState,
    /// Whether every epoch ran (false after `max_steps`).
    pub finished: bool,
    /// Optimiser steps taken by this call.
    pub steps: usize,
}

/// A dataset from the cache when enabled, else decoded from files.
pub enum SplitData {
    /// Decoded on demand.
    Files(PonNetDataset),
    /// Memory-mapped cache.
    Cached(CachedDataset),
}

impl Dataset<PonNetSample, DataError> for SplitData {
    fn get(&self, index: usize) -> Result<PonNetSample, DataError> {
        match self {
            Self::Files(d) => d.get(index),
            Self::Cached(d) => d.get(index),
        }
    }
    fn len(&self) -> usize {
        match self {
            Self::Files(d) => d.len(),
            Self::Cached(d) => d.len(),
        }
    }
}

/// Opens split `split` of `data` at `size`, building (or reusing) the cache under
/// `cache_dir` when given.
pub fn open_split(
    data: &Path,
    split: Split,
    size: usize,
    cache_dir: Option<&Path>,
) -> Result<SplitData, TrainError> {
    let splits = Splits::open(data, SPLIT_SEED)?;
    let cache = match cache_dir {
        Some(dir) => Some((dir, ponnet_data::dataset_fingerprint(&splits)?)),
        None => None,
    };
    open_split_keyed(&splits, split, size, cache, &mut |_| {})
}

/// [`open_split`] with the dataset's fingerprint already known (the trainer computes it
/// once for the cache of both splits and its resume check).
fn open_split_keyed(
    splits: &Splits,
    split: Split,
    size: usize,
    cache: Option<(&Path, u64)>,
    progress: &mut dyn FnMut(&TrainEvent<'_>),
) -> Result<SplitData, TrainError> {
    let files = PonNetDataset::from_split(splits, split, size)?;
    let Some((dir, fingerprint)) = cache else {
        return Ok(SplitData::Files(files));
    };
    ponnet_fs::create_dir_all(dir)?;
    let path = dir.join(format!("{split}-{size}.cache"));
    // Reused only when built from this very dataset (files, labels, preprocessing).
    if let Ok(c) = CachedDataset::open(&path)
        && c.len() == files.len()
        && c.size() == size
        && c.fingerprint() == fingerprint
    {
        return Ok(SplitData::Cached(c));
    }
    let (mut done, total) = (0, files.len());
    build_cache(&files, size, &path, 64, fingerprint, |n| {
        done += n;
        progress(&TrainEvent::Caching { split, done, total });
    })?;
    Ok(SplitData::Cached(CachedDataset::open(&path)?))
}

/// The sample order of epoch `epoch` (1-based): a function of the seed and the epoch only.
pub fn epoch_order(n: usize, seed: u64, epoch: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    shuffle(
        &mut order,
        seed ^ (epoch as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
    );
    order
}

fn flip_coin(seed: u64, epoch: usize, index: usize) -> bool {
    SplitMix64(seed ^ 0xF11F ^ ((epoch as u64) << 32) ^ index as u64).next_u64() & 1 == 1
}

/// Builds the model of `cfg` on `device`: seeded random initialisation, plus the backbone
/// from a torchvision checkpoint when given.
pub fn init_model(
    cfg: &TrainConfig,
    device: &Device,
    backbone: Option<&Path>,
) -> Result<PonNet, TrainError> {
    device.seed(cfg.seed);
    let mut model = cfg.model.init(device);
    if let Some(path) = backbone {
        let how = TorchvisionLoad::backbone().with_conv1_from_rgb();
        model.streams = model
            .streams
            .try_map_backbones(|b| b.load_torchvision(path, &how))?;
    }
    Ok(model)
}

fn record_bytes(model: &PonNet) -> Result<Vec<u8>, TrainError> {
    Ok(model
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| TrainError::conversion("model record", &e))?
        .to_vec())
}

/// Trains on `data` into the run folder `run` (see [`RunPaths`]) on `device` (a CPU or GPU
/// device; autodiff is added here), reporting to `progress` as it goes (see
/// [`ConsoleProgress`](crate::ConsoleProgress) for bars on stderr). Each finished epoch is
/// validated and saved (checkpoint, metrics, best model) before the next begins.
///
/// The device's random number generator is seeded with `cfg.seed` first; it is one per
/// backend and process, so two trainings running at once in one process draw from it in
/// turn and neither reproduces its seed's run.
pub fn train(
    data: &Path,
    run: &Path,
    cfg: &TrainConfig,
    device: &Device,
    opts: &TrainOptions,
    progress: &mut dyn FnMut(&TrainEvent<'_>),
) -> Result<TrainOutcome, TrainError> {
    cfg.check()?;
    // Every step frees and allocates the same buffers: keep them rather than fault them in again.
    ponnet_ops::keep_freed_buffers();
    let paths = RunPaths {
        root: run.to_path_buf(),
    };
    let (_lock, resuming) = claim_run(&paths, opts)?;
    let (train_set, valid_set, fingerprint) = open_training_data(data, &paths, cfg, progress)?;
    let ad = device.clone().autodiff();
    let weights = opts.backbone_weights.as_deref();
    let (mut model, mut optim, mut state) =
        fresh_or_resumed(&paths, cfg, fingerprint, &ad, resuming, weights)?;
    let json = serde_json::to_string_pretty(cfg)
        .map_err(|e| TrainError::conversion("configuration", &e))?;
    ponnet_fs::write_bytes_atomic(&paths.config(), json)?;

    let mut steps = 0usize;
    for epoch in state.epochs_done + 1..=cfg.epochs {
        let start = Instant::now();
        let budget = opts.max_steps.map(|m| m.saturating_sub(steps));
        let resumed = state.partial.take();
        let earlier = resumed.as_ref().map_or(0.0, |p| p.seconds);
        let epoch_run = EpochRun {
            cfg,
            epoch,
            data: &train_set,
            device: &ad,
            max_steps: budget,
            resumed,
            save_every: opts.checkpoint_every,
        };
        let mut save = |model: &PonNet, optim: &ModuleOptimizer, partial: PartialEpoch| {
            let state = TrainState {
                partial: Some(partial),
                ..state.clone()
            };
            persist(&paths, &state, model, optim)
        };
        let (trained, train_m, done) = epoch_run.train(model, &mut optim, &mut save, progress)?;
        steps += done;
        if opts.max_steps.is_some_and(|m| steps >= m) {
            return Ok(TrainOutcome {
                state,
                finished: false,
                steps,
            });
        }
        // BatchNorm statistics of the epoch's final weights, over the epoch's first batches.
        model = recalibrate_batch_norm(
            trained,
            &train_set,
            &epoch_order(train_set.len(), cfg.seed, epoch),
            cfg.batch_size,
            cfg.bn_recalibration_batches,
            device,
        )?;
        let close = EpochClose {
            paths: &paths,
            valid: &valid_set,
            device,
            start,
            earlier,
        };
        close.validate_and_save(&model, &optim, train_m, &mut state, progress)?;
    }
    Ok(TrainOutcome {
        state,
        finished: true,
        steps,
    })
}

/// The train and valid splits of `data` at the model's input size (cached in the run
/// folder when the configuration says so), and the fingerprint of the data they hold.
fn open_training_data(
    data: &Path,
    paths: &RunPaths,
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&TrainEvent<'_>),
) -> Result<(SplitData, SplitData, u64), TrainError> {
    let mut splits = Splits::open(data, SPLIT_SEED)?;
    splits.limit_train(cfg.train_samples)?;
    let lambda = cfg.model.lambda_attention;
    let unmasked = splits
        .records(Split::Train)
        .iter()
        .find(|(_, r)| !ponnet_data::has_mask(r));
    if let (true, Some((_, r))) = (lambda > 0.0, unmasked) {
        let (data, id) = (data.to_path_buf(), r.id.clone());
        return Err(TrainError::NoMasks { data, id, lambda });
    }
    let fingerprint = ponnet_data::dataset_fingerprint(&splits)?;
    let size = cfg.model.input_size;
    let cache = cfg.cache.then(|| paths.cache());
    let keyed = cache.as_deref().map(|dir| (dir, fingerprint));
    let train_set = open_split_keyed(&splits, Split::Train, size, keyed, progress)?;
    let valid_set = open_split_keyed(&splits, Split::Valid, size, keyed, progress)?;
    if train_set.len() == 0 || valid_set.len() == 0 {
        return Err(TrainError::EmptySplit { data: data.into() });
    }
    Ok((train_set, valid_set, fingerprint))
}

/// The end of an epoch: validation, the best model, the checkpoint.
struct EpochClose<'a> {
    paths: &'a RunPaths,
    valid: &'a SplitData,
    /// The inner (non-autodiff) device.
    device: &'a Device,
    /// When this process began the epoch.
    start: Instant,
    /// Seconds an earlier process spent on it (a mid-epoch checkpoint's).
    earlier: f64,
}

impl EpochClose<'_> {
    /// Validates `model` (the inference model: the same outputs, BatchNorm folded), saves
    /// it as the best when it is (unfolded), then the checkpoint; reports the epoch.
    fn validate_and_save(
        &self,
        model: &PonNet,
        optim: &ModuleOptimizer,
        train: SplitMetrics,
        state: &mut TrainState,
        progress: &mut dyn FnMut(&TrainEvent<'_>),
    ) -> Result<(), TrainError> {
        let eval_model = model.valid();
        let folded = eval_model.clone().into_inference();
        let batch = state.config.batch_size;
        let (valid, _) = evaluate(&folded, self.valid, batch, self.device, |_| {})?;
        let epoch = state.epochs_done + 1;
        let record = EpochRecord {
            epoch,
            train,
            valid,
            seconds: self.earlier + self.start.elapsed().as_secs_f64(),
        };
        let best = record.valid.accuracy() > state.best_valid_accuracy;
        if best {
            state.best_valid_accuracy = record.valid.accuracy();
            state.best_epoch = epoch;
            eval_model.save_reference(&self.paths.best())?;
        }
        state.history.push(record);
        state.epochs_done = epoch;
        persist(self.paths, state, model, optim)?;
        if let Some(record) = state.history.last() {
            progress(&TrainEvent::Epoch { record, best });
        }
        Ok(())
    }
}

/// Takes the run folder: its lock, stale temporary files removed, and whether to resume.
/// A checkpoint (a finished epoch, or an epoch's steps so far) is never thrown away
/// without `force`.
fn claim_run(
    paths: &RunPaths,
    opts: &TrainOptions,
) -> Result<(ponnet_data::FolderLock, bool), TrainError> {
    let run = &paths.root;
    ponnet_fs::create_dir_all(run)?;
    let lock = ponnet_data::FolderLock::acquire(run)?;
    // Holding the lock, any temporary file here is what a killed process left.
    ponnet_fs::remove_stale_temps(run);
    ponnet_fs::remove_stale_temps(&paths.cache());
    let resuming = opts.resume && paths.checkpoint().is_file();
    if !resuming && !opts.force && paths.checkpoint().is_file() {
        return Err(TrainError::RunExists { run: run.clone() });
    }
    if !resuming {
        let _ = std::fs::remove_file(paths.checkpoint());
    }
    Ok((lock, resuming))
}

/// The model, optimiser and state to train on: read from the checkpoint in `paths` when
/// `resuming` (its epochs extended to this run's), or new (`backbone_weights`: see
/// [`TrainOptions::backbone_weights`]).
fn fresh_or_resumed(
    paths: &RunPaths,
    cfg: &TrainConfig,
    fingerprint: u64,
    device: &Device,
    resuming: bool,
    backbone_weights: Option<&Path>,
) -> Result<(PonNet, ModuleOptimizer, TrainState), TrainError> {
    let adam = FusedAdam::new(cfg.beta_1, cfg.beta_2);
    if resuming {
        let (model, optim, mut state) = resume(paths, cfg, fingerprint, device, &adam)?;
        state.config.epochs = cfg.epochs; // a resumed run may be extended
        return Ok((model, optim, state));
    }
    let model = init_model(cfg, device, backbone_weights)?;
    let state = TrainState::new(cfg.clone(), fingerprint);
    Ok((model, adam.init(), state))
}

/// The model, optimiser and state of the checkpoint in `paths`, which must have been made
/// with `cfg` (epochs aside) on the dataset of `fingerprint`.
fn resume(
    paths: &RunPaths,
    cfg: &TrainConfig,
    fingerprint: u64,
    ad: &Device,
    adam: &FusedAdam,
) -> Result<(PonNet, ModuleOptimizer, TrainState), TrainError> {
    let checkpoint = paths.checkpoint();
    let (state, model_bytes, optim_bytes) = read_checkpoint(&checkpoint)?;
    let broken = |what: &str, e: String| {
        TrainError::Checkpoint(CheckpointFileError {
            path: checkpoint.clone(),
            message: format!("{what} record: {e}"),
        })
    };
    if state.dataset_fingerprint.is_some_and(|f| f != fingerprint) {
        return Err(TrainError::OtherDataset {
            checkpoint: checkpoint.clone(),
        });
    }
    let same = TrainConfig {
        epochs: cfg.epochs,
        ..state.config.clone()
    }
    .same_as(cfg);
    if !same {
        return Err(TrainError::OtherConfig {
            checkpoint: checkpoint.clone(),
        });
    }
    let was = state.config.epochs;
    if !cfg.lr_schedule.is_constant() && was != cfg.epochs {
        return Err(TrainError::CosineLength {
            checkpoint: checkpoint.clone(),
            was,
            asked: cfg.epochs,
        });
    }
    let fresh = state.config.model.init(ad);
    // A run started by an older ponnet names its tensors by the flat module tree.
    let model_bytes = match crate::legacy::upgrade_record(&model_bytes, &fresh) {
        Ok(upgraded) => upgraded.unwrap_or(model_bytes),
        Err(e) => return Err(broken("model", e.to_string())),
    };
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(model_bytes))
        .map_err(|e| broken("model", format!("{e:?}")))?;
    let model = fresh
        .try_load_record(record)
        .map_err(|e| broken("model", format!("{e:?}")))?;
    let optim = adam
        .init()
        .from_bytes(Bytes::from_bytes_vec(optim_bytes))
        .map_err(|e| broken("optimiser", format!("{e:?}")))?;
    Ok((model, optim, state))
}

/// One epoch of training.
struct EpochRun<'a> {
    cfg: &'a TrainConfig,
    /// 1-based.
    epoch: usize,
    data: &'a SplitData,
    /// The autodiff device.
    device: &'a Device,
    /// Steps left before the run stops (simulated kill), if limited.
    max_steps: Option<usize>,
    /// The epoch's steps a mid-epoch checkpoint holds: training continues after them.
    resumed: Option<PartialEpoch>,
    /// How often to save the steps so far ([`TrainOptions::checkpoint_every`]).
    save_every: Option<Duration>,
}

/// Saves a mid-epoch checkpoint of the model, the optimiser and the epoch's steps.
type SavePartial<'a> =
    dyn FnMut(&PonNet, &ModuleOptimizer, PartialEpoch) -> Result<(), TrainError> + 'a;

impl EpochRun<'_> {
    /// Trains `model` over the epoch's seeded order (flips seeded by epoch and sample) from
    /// the step after the resumed ones, saving the steps so far through `save` every
    /// `save_every`; the loader decodes the next batches while this thread trains. Returns
    /// the model, the epoch's metrics and the steps this call took (fewer than the epoch's
    /// when `max_steps` ran out).
    fn train(
        &self,
        mut model: PonNet,
        optim: &mut ModuleOptimizer,
        save: &mut SavePartial<'_>,
        progress: &mut dyn FnMut(&TrainEvent<'_>),
    ) -> Result<(PonNet, SplitMetrics, usize), TrainError> {
        let &Self {
            cfg,
            epoch,
            data,
            device,
            max_steps,
            save_every,
            ..
        } = self;
        let order = epoch_order(data.len(), cfg.seed, epoch);
        let steps = order.len().div_ceil(cfg.batch_size);
        let (skip, mut train_m, earlier) = match &self.resumed {
            Some(p) => (p.steps, p.train.clone(), p.seconds),
            None => (0, SplitMetrics::default(), 0.0),
        };
        let rest = &order[(skip * cfg.batch_size).min(order.len())..];
        let make = |chunk: &[usize], samples: Vec<PonNetSample>| {
            let samples = samples
                .into_iter()
                .zip(chunk)
                .map(|(s, &i)| match cfg.flip && flip_coin(cfg.seed, epoch, i) {
                    true => s.flipped(),
                    false => s,
                })
                .collect();
            PonNetBatcher.batch(samples, device)
        };
        let (began, mut saved) = (Instant::now(), Instant::now());
        let run = move |batches: &mut dyn Iterator<Item = Result<PonNetBatch, DataError>>| {
            let mut done = 0usize;
            for batch in batches {
                if max_steps.is_some_and(|m| done >= m) {
                    break;
                }
                let global = (epoch - 1) * steps + skip + done;
                model = self.step(model, optim, &batch?, &mut train_m, global)?;
                done += 1;
                let step = skip + done;
                if step < steps && save_every.is_some_and(|every| saved.elapsed() >= every) {
                    let partial = PartialEpoch {
                        epoch,
                        steps: step,
                        train: train_m.clone(),
                        seconds: earlier + began.elapsed().as_secs_f64(),
                    };
                    save(&model, optim, partial)?;
                    saved = Instant::now();
                }
                progress(&TrainEvent::Step {
                    epoch,
                    epochs: cfg.epochs,
                    step,
                    steps,
                    train: &train_m,
                });
            }
            Ok((model, train_m, done))
        };
        prefetch(data, rest, cfg.batch_size, make, run)
    }

    /// Optimiser step `global` (0-based over the run) on `batch`: forward, loss (a
    /// non-finite one stops the run), metrics, backward, update.
    fn step(
        &self,
        model: PonNet,
        optim: &mut ModuleOptimizer,
        batch: &PonNetBatch,
        train_m: &mut SplitMetrics,
        global: usize,
    ) -> Result<PonNet, TrainError> {
        let out = model.forward(batch.input.clone());
        let loss = model.loss(&out, &batch.targets);
        let value: f32 = loss.total.clone().into_scalar();
        if !value.is_finite() {
            return Err(TrainError::Diverged {
                epoch: self.epoch,
                value,
            });
        }
        accumulate(train_m, &out, batch, value)?;
        let grads = GradientsParams::from_grads(loss.total.backward(), &model);
        let total = self.cfg.epochs * self.data.len().div_ceil(self.cfg.batch_size);
        Ok(optim.step(self.cfg.learning_rate_at(global, total), model, grads))
    }
}

/// Saves the end of an epoch: the checkpoint (model, optimiser, state) and `metrics.jsonl`,
/// each atomically.
fn persist(
    paths: &RunPaths,
    state: &TrainState,
    model: &PonNet,
    optim: &ModuleOptimizer,
) -> Result<(), TrainError> {
    let optim_bytes = optim
        .into_bytes()
        .map_err(|e| TrainError::conversion("optimiser record", &e))?
        .to_vec();
    write_checkpoint(
        &paths.checkpoint(),
        state,
        &record_bytes(model)?,
        &optim_bytes,
    )?;
    let mut lines = String::new();
    for r in &state.history {
        lines += &serde_json::to_string(r).map_err(|e| TrainError::conversion("metrics", &e))?;
        lines.push('\n');
    }
    Ok(ponnet_fs::write_bytes_atomic(&paths.metrics(), &lines)?)
}
