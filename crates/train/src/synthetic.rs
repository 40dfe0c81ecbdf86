//! The synthetic benchmark as a training source: its ground-truth landmark sidecar copied into
//! the landmark cache (entry `synthetic-gt`), where `hand.source = "synthetic"` reads it.

use egopat3d_data::{Cache, Dataset, SynthOutput};

use crate::error::Result;

/// Writes every recording's sidecar landmarks of `output` into `cache` (those already cached are
/// kept); the number of recordings covered.
pub fn fill_landmark_cache(output: &SynthOutput, cache: &Cache) -> Result<usize> {
    let ds = Dataset::open(&output.source)?;
    let fill = cache.fill_landmarks_from_sidecar(&ds, &output.landmarks, &ds.splits())?;
    Ok(fill.recordings_written + fill.recordings_cached)
}
