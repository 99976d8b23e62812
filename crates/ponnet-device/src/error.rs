//! Why a device could not be chosen or opened.

/// A device that could not be parsed, found or started.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DeviceError {
    /// A `--device` value that names no device.
    #[error(
        "unknown device '{input}': expected flex, ndarray, wgpu, wgpu:N (an index of `ponnet devices`) or wgpu:vulkan|metal|dx12|gl"
    )]
    Parse {
        /// The value as given.
        input: String,
    },
    /// `wgpu:N` with no adapter N on this machine.
    #[error("wgpu adapter {index} does not exist: {found} (see `ponnet devices`)")]
    NoSuchAdapter {
        /// The index asked for.
        index: usize,
        /// What the machine has, in words.
        found: String,
    },
    /// An adapter that Burn 0.22 cannot select by index (its kind has no selector).
    #[error("wgpu adapter {index} ({name}) cannot be selected by index: {why}")]
    NotSelectable {
        /// The index asked for.
        index: usize,
        /// The adapter's name.
        name: String,
        /// The reason and what to do instead.
        why: String,
    },
    /// The wgpu runtime refused: no adapter on the API, no device, a bad setting.
    #[error("cannot start wgpu device '{choice}': {message}")]
    Wgpu {
        /// The device value that was asked for.
        choice: String,
        /// The runtime's own message.
        message: String,
    },
}
