//! The command line's errors and their exit codes, in one place: 2 for a usage error (a
//! flag's value that breaks its rule), 1 for every other failure.

use std::path::PathBuf;
use std::process::ExitCode;

use ponnet_train::TrainError;
use ponnet_train::ablation::AblationError;
use ponnet_train::attention::AttentionError;

/// Why a command failed; each names the file, the flag or the record, and the rule.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// `--device` names no device here.
    #[error(transparent)]
    Device(#[from] ponnet_device::DeviceError),
    /// A dataset, a frame or a record that cannot be read.
    #[error(transparent)]
    Data(#[from] ponnet_data::DataError),
    /// A model checkpoint that cannot be loaded.
    #[error(transparent)]
    Checkpoint(#[from] ponnet_model::CheckpointError),
    /// Weights that cannot be written.
    #[error(transparent)]
    Weights(#[from] ponnet_resnet::WeightsError),
    /// Training, evaluation or a run's report.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// An ablation or a learning curve.
    #[error(transparent)]
    Ablation(#[from] AblationError),
    /// The attention evaluation.
    #[error(transparent)]
    Attention(#[from] AttentionError),
    /// The simulator.
    #[error(transparent)]
    Sim(#[from] ponnet_sim::SimError),
    /// A plot or an image that cannot be written.
    #[error(transparent)]
    Plot(#[from] ponnet_train::plots::PlotError),
    /// A file or folder that cannot be written.
    #[error(transparent)]
    File(#[from] ponnet_fs::FileError),
    /// A flag's value that breaks its rule.
    #[error("{flag} {value}: {rule}")]
    Flag {
        /// The flag.
        flag: &'static str,
        /// Its value, as given.
        value: String,
        /// The rule it breaks.
        rule: &'static str,
    },
    /// A flag's value that a library check refuses.
    #[error("{flag}: {source}")]
    FlagValue {
        /// The flag.
        flag: &'static str,
        /// What the check said.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// `rank` without a candidate.
    #[error("give candidates with --roi x,y,w,h (repeatable) or --grid SIDE")]
    NoCandidates,
    /// An output that exists, without `--force`.
    #[error("{} exists: --force to replace it, or another --out", .0.display())]
    Exists(PathBuf),
    /// A frame the model cannot take (named by its RGB file).
    #[error("{}: {source}", path.display())]
    Frame {
        /// The frame's RGB image.
        path: PathBuf,
        /// Why (a rule of the frame, or of a candidate placing area).
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A probability outside [0, 1] (a broken checkpoint or input).
    #[error(
        "the model gave p(DC) = {0} for this frame: no decision from a broken checkpoint or input"
    )]
    NoDecision(f32),
    /// Calibration needs damaging collisions in the validation split.
    #[error("the valid split has no damaging collision to set a false-negative rate on")]
    NoPositives,
    /// `validate` found invalid samples (listed above the error).
    #[error("{invalid} of {total} samples are invalid")]
    InvalidSamples {
        /// Invalid samples.
        invalid: usize,
        /// All samples.
        total: usize,
    },
    /// A dataset whose manifest lists no sample is valid for nothing.
    #[error("{}: the manifest lists no samples", .0.display())]
    EmptyManifest(PathBuf),
    /// A JSON report that does not serialise.
    #[error("cannot serialise the {what}: {source}")]
    Json {
        /// The report.
        what: &'static str,
        /// What serde said.
        #[source]
        source: serde_json::Error,
    },
}

impl CliError {
    /// A JSON serialisation failure of `what`.
    pub fn json(what: &'static str) -> impl FnOnce(serde_json::Error) -> Self {
        move |source| Self::Json { what, source }
    }

    /// The value of `flag` refused by a check (a usage error).
    pub fn flag<E: Into<Box<dyn std::error::Error + Send + Sync>>>(
        flag: &'static str,
    ) -> impl FnOnce(E) -> Self {
        move |e| Self::FlagValue {
            flag,
            source: e.into(),
        }
    }

    /// 2 for a usage error (a flag's value breaks its rule), 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        use ponnet_sim::SimError;
        match self {
            Self::Flag { .. } | Self::FlagValue { .. } | Self::NoCandidates => 2,
            Self::Sim(SimError::Config(_) | SimError::Shard(_)) => 2,
            Self::Train(TrainError::Config(_)) => 2,
            Self::Attention(AttentionError::Flag { .. }) => 2,
            _ => 1,
        }
    }
}

/// The exit of a command: 0, or the error on stderr and its [`CliError::exit_code`].
pub fn exit(result: Result<(), CliError>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
