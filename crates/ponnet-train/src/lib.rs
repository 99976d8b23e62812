//! Training and evaluation of PonNet.
//!
//! - [`TrainConfig`]: the paper's recipe by default; [`LrSchedule`]: the rate held or
//!   brought down along a cosine.
//! - [`train`]: the training loop with atomic checkpoints, `--resume` and the best-validation
//!   model, reporting [`TrainEvent`]s to a callback ([`ConsoleProgress`] draws them);
//!   [`bar()`]: the one progress display (a bar on a terminal, ETA lines in a log);
//!   [`evaluate()`]: metrics and confusion matrices.
//! - [`report`]: curves, overlays, the test figure at the best epoch, a Markdown report.
//! - [`recalibrate`]: the end-of-epoch re-estimation of BatchNorm running statistics.
//! - [`ablation`]: the paper's Table "results" as a resumable experiment (baseline, rows ×
//!   trials, `results.jsonl`, paired tests), learning curves and rows compared across
//!   logs; [`stats`]: Wilson intervals, paired bootstrap.
//! - [`attention`]: attention maps measured against the simulator's damaging contacts
//!   (pointing game, mass share, deletion / insertion curves, marked overlays);
//!   [`machine`]: the CPU a figure came from.
//! - [`calibration`]: temperature scaling, ECE, ROC / PR curves, the operating point at a
//!   maximum false-negative rate.

#![warn(missing_docs)]

pub mod ablation;
mod adam;
pub mod attention;
mod bar;
pub mod calibration;
pub mod checkpoint;
mod config;
pub mod evaluate;
mod legacy;
pub mod machine;
pub mod metrics;
pub mod plots;
mod progress;
pub mod recalibrate;
pub mod report;
mod schedule;
pub mod stats;
mod trainer;

pub use adam::FusedAdam;
pub use bar::{LINE_INTERVAL, LINE_PERCENT_STEP, LineSink, Progress, bar};
pub use checkpoint::{CheckpointFileError, PartialEpoch, TrainState, read_checkpoint};
pub use config::{BN_RECALIBRATION_BATCHES, InvalidTrainConfig, TrainConfig};
pub use evaluate::{SamplePrediction, evaluate};
pub use metrics::{Confusion, EpochRecord, HeadUnits, SplitMetrics};
pub use progress::{ConsoleProgress, TrainEvent, collapse_warning};
pub use schedule::LrSchedule;
pub use trainer::{
    CHECKPOINT_EVERY, RunPaths, SPLIT_SEED, SplitData, TrainError, TrainOptions, TrainOutcome,
    epoch_order, init_model, open_split, train,
};
