//! Why a weights file could not be read, mapped, applied or written.

use std::path::PathBuf;

use super::apply::Mismatch;
use crate::error::ModelError;

/// A failure to import or export weights; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The file could not be read as a checkpoint of its format.
    #[error("cannot read weights file {path}: {reason}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the reader said.
        reason: String,
    },
    /// The extension names no format we read.
    #[error("weights file {path}: unknown format (expected .pth, .pt, .bin or .safetensors)")]
    Format {
        /// The file.
        path: PathBuf,
    },
    /// A tensor in the file has a layout the mapping cannot use.
    #[error("weights file {path}: tensor `{key}`: {reason}")]
    Tensor {
        /// The file.
        path: PathBuf,
        /// The key in the file.
        key: String,
        /// What was expected.
        reason: String,
    },
    /// The file's keys do not fit the module.
    #[error("weights file {path} does not fit the {what}:\n{mismatch}")]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What was being loaded (e.g. `convnext_tiny backbone`).
        what: String,
        /// Missing, unexpected and mis-shaped keys.
        mismatch: Mismatch,
    },
    /// The model config is invalid or names a variant the authors' module does not have.
    #[error("weights file {path}: {reason}")]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The model could not be built.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The output file could not be written.
    #[error("cannot write {path}: {reason}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}
