//! The disk cache of derived data: decoded, resized frames (one pack file per recording) and
//! hand landmarks (one entry per recording and landmark source).
//!
//! Entries are named by a hash of (canonical file path, file size, mtime, HDF5 path,
//! parameters), so a changed file or parameter never reads an old entry. Every entry is
//! written to a temporary file in the same folder and renamed into place; a reader checks
//! each entry's header and length and ignores (with a warning) anything that does not check.

mod frame_pack;
mod key;
mod landmark_source;
mod landmarks;
mod sidecar;

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

pub use landmark_source::{Complexity, LandmarkSource, SYNTHETIC_GROUND_TRUTH};
pub use landmarks::RecordingLandmarks;
pub use sidecar::SidecarFill;

use crate::errors::{DataError, Result};
use frame_pack::FramePack;

/// Environment variable naming the cache root.
pub const CACHE_ENV: &str = "EGOPAT3D_CACHE";

/// A disk cache rooted at one folder; share one `Cache` between loader threads.
#[derive(Debug)]
pub struct Cache {
    root: PathBuf,
    /// Pack files already opened and checked, by path.
    packs: Mutex<HashMap<PathBuf, Arc<FramePack>>>,
    /// One lock per pack path, so a recording is filled once even with many loader threads.
    fills: Mutex<HashMap<PathBuf, Arc<Mutex<()>>>>,
}

impl Cache {
    /// A cache rooted at `root` (created on first write).
    pub fn new(root: impl Into<PathBuf>) -> Cache {
        Cache {
            root: root.into(),
            packs: Mutex::default(),
            fills: Mutex::default(),
        }
    }

    /// `$EGOPAT3D_CACHE`, or `./.cache/egopat3d`.
    pub fn default_root() -> PathBuf {
        std::env::var_os(CACHE_ENV)
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(".cache/egopat3d"))
    }

    /// The cache's root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }
}

/// Writes a cache entry through [`crate::atomic::write_with`], errors naming the entry.
fn write_entry(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    crate::atomic::write_with(path, write).map_err(|source| DataError::Cache {
        path: path.to_path_buf(),
        action: "writing a cache entry (temp file + rename)",
        source,
    })
}
