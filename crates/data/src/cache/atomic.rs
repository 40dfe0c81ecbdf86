//! The cache's atomic writes, with errors naming the cache entry.

use std::io::Write;
use std::path::Path;

use crate::errors::{DataError, Result};

/// Writes a cache entry through [`crate::atomic::write_with`].
pub(crate) fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    crate::atomic::write_with(path, write).map_err(|source| DataError::Cache {
        path: path.to_path_buf(),
        action: "writing a cache entry (temp file + rename)",
        source,
    })
}
