//! Errors of the data path: each names the file (and manifest line) and the problem.

use std::path::PathBuf;

/// Why a sample or a dataset could not be read. Never a panic, never a silent default.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum DataError {
    /// A file the dataset refers to does not exist or cannot be opened.
    #[error("{path}: cannot open ({message})")]
    Missing {
        /// The file.
        path: PathBuf,
        /// The OS error.
        message: String,
    },
    /// An image file is corrupt, truncated or of an unsupported kind.
    #[error("{path}: cannot decode image ({message})")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The decoder's error.
        message: String,
    },
    /// A line of the manifest (or a CSV row) is malformed.
    #[error("{path}:{line}: {message}")]
    Malformed {
        /// The manifest or list file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The sample's content is invalid (sizes, ROI, depth values, labels).
    #[error("{path}: {reason}")]
    Invalid {
        /// The file whose content is invalid.
        path: PathBuf,
        /// Category of the problem.
        reason: InvalidReason,
    },
}

/// Categories of invalid content, counted by the validation pass.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidReason {
    /// Depth and RGB frames differ in size.
    #[error("depth is {depth:?} but RGB is {rgb:?} (width, height)")]
    SizeMismatch {
        /// Depth (width, height).
        depth: (u32, u32),
        /// RGB (width, height).
        rgb: (u32, u32),
    },
    /// The ROI is empty or reaches outside the frame.
    #[error("ROI {roi:?} (x, y, w, h) is empty or outside the {width}x{height} frame")]
    Roi {
        /// x, y, w, h.
        roi: [u32; 4],
        /// Frame width.
        width: u32,
        /// Frame height.
        height: u32,
    },
    /// Depth has non-finite values.
    #[error("depth has {count} NaN or infinite values")]
    NonFiniteDepth {
        /// Number of such pixels.
        count: usize,
    },
    /// Depth has negative values.
    #[error("depth has {count} negative values")]
    NegativeDepth {
        /// Number of such pixels.
        count: usize,
    },
    /// Depth has no valid pixel inside the ROI (or at all).
    #[error("depth is zero everywhere in the ROI")]
    EmptyDepth,
    /// A label is not 0 or 1.
    #[error("label '{name}' = {value} (expected 0 or 1)")]
    Label {
        /// Which label.
        name: String,
        /// Its value as written.
        value: String,
    },
    /// Some other value is out of its range (intrinsics, sizes, file length).
    #[error("{0}")]
    Value(String),
}

impl DataError {
    /// A short key for counting problems by kind in the validation report.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Missing { .. } => "missing file",
            Self::Decode { .. } => "corrupt image",
            Self::Malformed { .. } => "malformed record",
            Self::Invalid { reason, .. } => match reason {
                InvalidReason::SizeMismatch { .. } => "depth/RGB size mismatch",
                InvalidReason::Roi { .. } => "ROI outside frame or empty",
                InvalidReason::NonFiniteDepth { .. } => "non-finite depth",
                InvalidReason::NegativeDepth { .. } => "negative depth",
                InvalidReason::EmptyDepth => "all-zero depth",
                InvalidReason::Label { .. } => "unknown label value",
                InvalidReason::Value(_) => "invalid value",
            },
        }
    }
}
