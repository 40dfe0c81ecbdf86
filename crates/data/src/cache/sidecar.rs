//! The landmark cache filled from a synthetic set's own ground truth (its `landmarks.hdf5`
//! sidecar), the entry `hand.source = "synthetic"` reads: one entry per recording, so an
//! interrupted fill resumes where it stopped.

use std::collections::BTreeSet;
use std::path::Path;

use super::Cache;
use super::landmark_source::SYNTHETIC_GROUND_TRUTH;
use super::landmarks::RecordingLandmarks;
use crate::dataset::Dataset;
use crate::errors::{DataError, Result};
use crate::progress;
use crate::synth::read_landmarks_sidecar;

/// What [`Cache::fill_landmarks_from_sidecar`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SidecarFill {
    /// Recordings copied from the sidecar now.
    pub recordings_written: usize,
    /// Recordings whose entry was already in the cache.
    pub recordings_cached: usize,
    /// Colour frames of the recordings copied now.
    pub frames: usize,
    /// Of those, frames with a hand.
    pub frames_with_hand: usize,
}

impl Cache {
    /// Copies the ground-truth landmarks of every recording of `splits` in `ds` from the
    /// synthetic sidecar `sidecar` (see [`crate::DatasetSource::landmarks_sidecar`]) into the
    /// entry [`SYNTHETIC_GROUND_TRUTH`], with a progress bar over recordings; recordings already
    /// cached are skipped. A missing sidecar or a recording it lacks is an error naming the file.
    pub fn fill_landmarks_from_sidecar(
        &self,
        ds: &Dataset,
        sidecar: &Path,
        splits: &[String],
    ) -> Result<SidecarFill> {
        if !sidecar.is_file() {
            return Err(DataError::MissingFile {
                file: sidecar.to_path_buf(),
                expected: "the synthetic set's ground-truth landmark sidecar, written by \
                           `egopat3d synth` beside its dataset files"
                    .to_string(),
            });
        }
        let mut recordings = BTreeSet::new();
        for split in splits {
            for scene in ds.scenes(split)? {
                for recording in ds.recordings(split, &scene)? {
                    recordings.insert((scene.clone(), recording));
                }
            }
        }
        let bar = progress::bar(
            recordings.len() as u64,
            "landmark cache from the sidecar",
            "recordings",
        );
        let mut fill = SidecarFill::default();
        let params = SYNTHETIC_GROUND_TRUTH;
        for (scene, recording) in &recordings {
            bar.inc(1);
            if self
                .landmarks(ds.source(), scene, recording, params)?
                .is_some()
            {
                fill.recordings_cached += 1;
                continue;
            }
            let frames = read_landmarks_sidecar(sidecar, scene, recording)?;
            fill.frames += frames.len();
            fill.frames_with_hand += frames.values().flatten().count();
            let entry = RecordingLandmarks { frames };
            self.put_landmarks(ds.source(), scene, recording, params, &entry)?;
            fill.recordings_written += 1;
        }
        bar.finish_and_clear();
        Ok(fill)
    }
}
