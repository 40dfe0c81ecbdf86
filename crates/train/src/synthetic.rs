//! The synthetic benchmark as a training source: its ground-truth landmark sidecar copied into
//! the landmark cache (entry `synthetic-gt`), where `hand.source = "synthetic"` reads it.

use egopat3d_data::{Cache, RecordingLandmarks, SynthOutput, synth};

use egopat3d_runtime::config::SYNTHETIC_LANDMARKS;
use crate::error::Result;

/// Writes every recording's sidecar landmarks of `output` into `cache`.
pub fn fill_landmark_cache(output: &SynthOutput, cache: &Cache) -> Result<usize> {
    for r in &output.recordings {
        let frames = synth::read_landmarks_sidecar(&output.landmarks, &r.scene, &r.recording)
            ?;
        cache.put_landmarks(
            &output.source,
            &r.scene,
            &r.recording,
            SYNTHETIC_LANDMARKS,
            &RecordingLandmarks { frames },
        )?;
    }
    Ok(output.recordings.len())
}
