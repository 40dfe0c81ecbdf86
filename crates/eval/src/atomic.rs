//! Atomic file writes for result folders and reports (the data crate's temp file + rename).

use std::path::Path;

use crate::error::{Result, io};

/// Writes `bytes` to `path` so a reader sees the old file or the whole new one, never a part.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    egopat3d_data::atomic::write(path, bytes).map_err(io(path))
}
