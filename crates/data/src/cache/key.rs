//! Cache keys: a hash of the file's identity, the HDF5 object and the parameters.

use std::path::Path;
use std::time::UNIX_EPOCH;

use sha2::{Digest, Sha256};

use crate::errors::{DataError, Result};

/// Version of the key scheme and entry formats; bump to orphan every old entry.
const SCHEME: &str = "egopat3d-cache-1";

/// Hex SHA-256 of (canonical path, size, mtime of `file`, `object`, `params`).
pub(crate) fn entry_key(file: &Path, object: &str, params: &str) -> Result<String> {
    let missing = || DataError::MissingFile {
        file: file.to_path_buf(),
        expected: "the dataset file whose derived data is cached".to_string(),
    };
    let canonical = file.canonicalize().map_err(|_| missing())?;
    let meta = std::fs::metadata(&canonical).map_err(|_| missing())?;
    let mtime = meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos());
    let mut h = Sha256::new();
    for part in [
        SCHEME,
        &canonical.to_string_lossy(),
        &meta.len().to_string(),
        &mtime.to_string(),
        object,
        params,
    ] {
        h.update(part.as_bytes());
        h.update([0u8]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}
