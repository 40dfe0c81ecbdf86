//! Errors of configs, checkpoints, devices and inference: each names the file, key or device it
//! is about.

use std::path::PathBuf;

use crate::config::ConfigError;

/// Why a config, a checkpoint, a device or an inference step failed.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// The experiment config is bad.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Reading the dataset or a cache failed.
    #[error(transparent)]
    Data(#[from] egopat3d_data::DataError),
    /// The model rejected a config or an input.
    #[error(transparent)]
    Model(#[from] egopat3d_model::error::ModelError),
    /// A file could not be read or written.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A checkpoint is missing, incomplete or does not match the config.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The checkpoint folder or file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A device name is malformed, names a backend not built in, or a device that is absent.
    #[error("device `{name}`: {message}")]
    Device {
        /// The device as given (`--device`, `BURN_DEVICE`).
        name: String,
        /// What is wrong, and what to do.
        message: String,
    },
    /// The processes of an MPI job cannot work together (feature, launcher or configs).
    #[error("distributed job: {message}")]
    Distributed {
        /// What is wrong, and what to do.
        message: String,
    },
    /// A tensor's values could not be read back to the host.
    #[error("reading {what} back from the device: {message}")]
    TensorRead {
        /// Which tensor.
        what: &'static str,
        /// What Burn said.
        message: String,
    },
}

/// Result of this crate.
pub type Result<T, E = RuntimeError> = std::result::Result<T, E>;

/// Wraps an I/O error with its path and action.
pub fn io(
    path: impl Into<PathBuf>,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> RuntimeError {
    let path = path.into();
    move |source| RuntimeError::Io {
        path,
        action,
        source,
    }
}
