//! Why an ablation, its results log or a learning curve could not be made; each names the
//! file (and line), the flag or the rule.

use std::path::PathBuf;

use ponnet_data::DataError;

use crate::trainer::TrainError;

/// An ablation's failure.
#[derive(Debug, thiserror::Error)]
pub enum AblationError {
    /// Unreadable data.
    #[error(transparent)]
    Data(#[from] DataError),
    /// A trial's training or evaluation failed.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// `--trials 0`.
    #[error("--trials must be at least 1")]
    NoTrials,
    /// An earlier ablation's results in `--out` without `--resume`.
    #[error(
        "{0} holds the results of an earlier ablation: pass --resume to continue it, or choose another --out"
    )]
    Exists(PathBuf),
    /// A line of `results.jsonl` that breaks a rule.
    #[error("{path}: line {line}: {rule}")]
    Record {
        /// The results file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        rule: String,
    },
    /// A file or folder that cannot be read or written.
    #[error("{path}: {message}")]
    File {
        /// The file or folder.
        path: PathBuf,
        /// The OS's or the writer's message.
        message: String,
    },
    /// A test sample the trial's evaluation did not score.
    #[error("test sample '{0}' was not evaluated")]
    NotEvaluated(String),
    /// Ablations that do not make one learning curve.
    #[error("{dir}: {rule}")]
    Curve {
        /// The ablation folder.
        dir: PathBuf,
        /// What is wrong.
        rule: String,
    },
    /// Two rows that cannot be compared, or a row or trial a log lacks.
    #[error("{log}: {rule}")]
    Compare {
        /// The results file.
        log: PathBuf,
        /// What is wrong.
        rule: String,
    },
    /// No ablation of a curve has a plane baseline and a finished trial.
    #[error("none of the ablations has a plane baseline and a finished trial")]
    EmptyCurve,
    /// None of the rows asked for is on the curve.
    #[error("none of the rows {rows} has a trial in the ablations")]
    NoRowsOnCurve {
        /// The rows asked for, comma-separated.
        rows: String,
    },
}

impl AblationError {
    /// The error of `path` with `message` (an OS or writer error).
    pub fn file(path: impl Into<PathBuf>, message: impl ToString) -> Self {
        Self::File {
            path: path.into(),
            message: message.to_string(),
        }
    }
}

impl From<ponnet_fs::FileError> for AblationError {
    fn from(e: ponnet_fs::FileError) -> Self {
        Self::file(e.path, e.source)
    }
}
