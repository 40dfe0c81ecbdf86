//! Errors of the synthetic benchmark writer and of the landmark sidecar reader.

use std::path::PathBuf;

/// What went wrong writing the synthetic benchmark or reading its landmark sidecar.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// An HDF5 call failed on `file` at HDF5 path `path`.
    #[error("{}: HDF5 path {path}: {source}", file.display())]
    Hdf5 {
        file: PathBuf,
        path: String,
        #[source]
        source: hdf5::Error,
    },
    /// A dataset exists but has the wrong dtype or shape.
    #[error("{}: HDF5 path {path}: expected {expected}, found {found}", file.display())]
    Format {
        file: PathBuf,
        path: String,
        expected: String,
        found: String,
    },
    /// A file-system operation failed.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A rendered frame could not be encoded.
    #[error("encoding colour frame {frame} of {recording}: {source}")]
    Encode {
        recording: String,
        frame: usize,
        #[source]
        source: image::ImageError,
    },
}

impl SynthError {
    /// Wraps an HDF5 error with the file and HDF5 path it concerns.
    pub fn hdf5(file: &std::path::Path, path: &str) -> impl FnOnce(hdf5::Error) -> SynthError {
        let (file, path) = (file.to_path_buf(), path.to_string());
        move |source| SynthError::Hdf5 { file, path, source }
    }
}
