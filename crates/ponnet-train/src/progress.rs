//! Progress of a training run, reported through a callback: the library never prints.
//! [`ConsoleProgress`] draws the events as progress bars and epoch lines on stderr (what
//! the CLI and the quickstart use) with [`bar`](crate::bar()), the one progress display of
//! every long command (lines instead of bars in a log).

use ponnet_data::Split;

use crate::bar::{Progress, bar};
use crate::metrics::{EpochRecord, SplitMetrics};

/// What [`train`](crate::train) reports while it runs.
#[derive(Debug, Clone, Copy)]
pub enum TrainEvent<'a> {
    /// Samples of `split` written into its preprocessed cache so far, of `total`.
    Caching {
        /// The split being cached.
        split: Split,
        /// Samples written.
        done: usize,
        /// Samples of the split.
        total: usize,
    },
    /// An optimiser step of `epoch` is done.
    Step {
        /// The epoch (1-based).
        epoch: usize,
        /// The last epoch of the run.
        epochs: usize,
        /// Steps of this epoch done.
        step: usize,
        /// Steps of an epoch.
        steps: usize,
        /// The epoch's training metrics so far.
        train: &'a SplitMetrics,
    },
    /// `epoch` is trained, validated and saved.
    Epoch {
        /// Its record (also in `metrics.jsonl`).
        record: &'a EpochRecord,
        /// Whether its model became `best.safetensors`.
        best: bool,
    },
}

/// The warning for a pass over `split` on which no hidden unit of the head fired, if it is
/// one.
pub fn collapse_warning(pass: &SplitMetrics, split: Split) -> Option<String> {
    pass.head.collapsed().then(|| {
        format!(
            "warning: no hidden unit of the head fired on any of the {} {split} samples: \
             the output is one constant whatever the input, and no gradient reaches the \
             network again (a collapsed run; a learning-rate warm-up, --warmup-steps, avoids it)",
            pass.samples
        )
    })
}

/// Draws [`TrainEvent`]s on stderr: a bar per cache build and per epoch (progress lines
/// when stderr is not a terminal), a line per epoch.
#[derive(Debug, Default)]
pub struct ConsoleProgress {
    current: Option<(String, Progress)>,
}

impl ConsoleProgress {
    /// No bar yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The bar named `name` with `len` steps, started when the name changes.
    fn bar(&mut self, name: String, len: usize) -> &Progress {
        if self.current.as_ref().is_some_and(|(n, _)| *n != name) {
            self.finish();
        }
        let (_, b) = self
            .current
            .get_or_insert_with(|| (name.clone(), bar(true, len as u64, &name)));
        b
    }

    /// Shows one event.
    pub fn show(&mut self, event: &TrainEvent<'_>) {
        match *event {
            TrainEvent::Caching { split, done, total } => {
                let b = self.bar(format!("cache {split}"), total);
                b.set_position(done as u64);
            }
            TrainEvent::Step {
                epoch,
                epochs,
                step,
                steps,
                train,
            } => {
                let b = self.bar(format!("epoch {epoch}/{epochs}"), steps);
                b.set_position(step as u64);
                b.set_message(format!(
                    "loss {:.3} acc {:.3}",
                    train.loss,
                    train.accuracy()
                ));
            }
            TrainEvent::Epoch { record, best } => {
                self.finish();
                eprintln!(
                    "epoch {}: train loss {:.4} acc {:.3} | valid loss {:.4} acc {:.3} | head units live {} | {:.1} s{}",
                    record.epoch,
                    record.train.loss,
                    record.train.accuracy(),
                    record.valid.loss,
                    record.valid.accuracy(),
                    record.valid.head,
                    record.seconds,
                    if best { " (best)" } else { "" }
                );
                if let Some(warning) = collapse_warning(&record.valid, Split::Valid) {
                    eprintln!("{warning}");
                }
            }
        }
    }

    /// Clears a bar left open (a run stopped by `max_steps` or an error).
    pub fn finish(&mut self) {
        if let Some((_, b)) = self.current.take() {
            b.finish_and_clear();
        }
    }
}
