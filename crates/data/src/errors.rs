//! Errors of the data crate: each names the file, the HDF5 path and what was expected.

use std::path::PathBuf;

/// Everything that can go wrong reading a dataset or a cache.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file does not exist (or cannot be seen).
    #[error("{file}: file not found (expected {expected})")]
    MissingFile {
        /// The path given.
        file: PathBuf,
        /// What the file should have been.
        expected: String,
    },
    /// The file exists but HDF5 cannot open it.
    #[error("{file}: cannot open as HDF5 (expected {expected}): {source}")]
    Open {
        /// The path given.
        file: PathBuf,
        /// What the file should have been.
        expected: String,
        /// The HDF5 library's message.
        source: hdf5::Error,
    },
    /// A group the layout requires is absent.
    #[error("{file}: missing group `{path}` (expected {expected})")]
    MissingGroup {
        /// HDF5 file.
        file: PathBuf,
        /// HDF5 path of the group.
        path: String,
        /// What the group should hold.
        expected: String,
    },
    /// A dataset the layout requires is absent.
    #[error("{file}: missing dataset `{path}` (expected {expected})")]
    MissingDataset {
        /// HDF5 file.
        file: PathBuf,
        /// HDF5 path of the dataset.
        path: String,
        /// What the dataset should hold.
        expected: String,
    },
    /// The object at a path is a group where a dataset was expected, or the other way round.
    #[error("{file}: `{path}` is not a {expected_kind} (expected {expected})")]
    WrongKind {
        /// HDF5 file.
        file: PathBuf,
        /// HDF5 path.
        path: String,
        /// "group" or "dataset".
        expected_kind: &'static str,
        /// What the object should hold.
        expected: String,
    },
    /// A dataset has the wrong element type.
    #[error("{file}: dataset `{path}` has dtype {found}, expected {expected}")]
    WrongDtype {
        /// HDF5 file.
        file: PathBuf,
        /// HDF5 path.
        path: String,
        /// The dtype required.
        expected: String,
        /// The dtype found.
        found: String,
    },
    /// A dataset has the wrong shape.
    #[error("{file}: dataset `{path}` has shape {found:?}, expected {expected}")]
    WrongShape {
        /// HDF5 file.
        file: PathBuf,
        /// HDF5 path.
        path: String,
        /// The shape required.
        expected: String,
        /// The shape found.
        found: Vec<usize>,
    },
    /// A dataset holds values that cannot be used (NaN, a singular transform, ...).
    #[error("{file}: dataset `{path}`: {problem} (expected {expected})")]
    BadValue {
        /// HDF5 file.
        file: PathBuf,
        /// HDF5 path.
        path: String,
        /// What is wrong.
        problem: String,
        /// What was expected.
        expected: String,
    },
    /// The HDF5 library failed reading an object that exists.
    #[error("{file}: reading `{path}` failed: {source}")]
    Read {
        /// HDF5 file.
        file: PathBuf,
        /// HDF5 path.
        path: String,
        /// The HDF5 library's message.
        source: hdf5::Error,
    },
    /// Encoded frame bytes are not a readable JPEG or PNG.
    #[error("{file}: frame `{path}` is not a decodable JPEG/PNG image: {reason}")]
    BadImage {
        /// HDF5 file.
        file: PathBuf,
        /// HDF5 path of the frame.
        path: String,
        /// The decoder's message.
        reason: String,
    },
    /// An annotation row that cannot form a clip (NaN, end < start, ...), when asked for directly.
    #[error("{file}: annotation `{path}` row {row}: {reason}")]
    BadAnnotation {
        /// HDF5 file.
        file: PathBuf,
        /// HDF5 path of the annotation array.
        path: String,
        /// Row of the array.
        row: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// A colour frame or odometry index beyond what the recording holds.
    #[error(
        "{file}: `{path}` does not exist: {what} {index} is beyond the recording ({available})"
    )]
    BeyondRecording {
        /// HDF5 file.
        file: PathBuf,
        /// HDF5 path that was asked for.
        path: String,
        /// "colour frame" or "odometry index".
        what: &'static str,
        /// The index asked for.
        index: usize,
        /// What the recording holds, in words.
        available: String,
    },
    /// A parameter outside what the reader accepts.
    #[error("invalid {name} {value} (expected {expected})")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: String,
        /// What is accepted.
        expected: String,
    },
    /// Reading or writing the disk cache failed.
    #[error("cache {path}: {action} failed: {source}")]
    Cache {
        /// Cache file or folder.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// A value that cannot be written to the cache (e.g. a non-finite landmark).
    #[error("cache {path}: cannot encode entry: {reason}")]
    CacheEncode {
        /// Cache file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The synthetic set's landmark sidecar could not be read (names the file and HDF5 path).
    #[error(transparent)]
    Sidecar(#[from] crate::synth::SynthError),
}

/// Result of the data crate.
pub type Result<T> = std::result::Result<T, DataError>;
