//! Hand-landmark entries: one JSON file per (recording, landmark source), with a header
//! naming the format, the parameters and the entry count, checked on every read.

use std::collections::BTreeMap;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::Cache;
use super::key::entry_key;
use super::write_entry;
use crate::errors::{DataError, Result};
use crate::types::{DatasetSource, HandLandmarks};

const FORMAT: &str = "egopat3d-landmarks";
const VERSION: u32 = 1;

/// The hand landmarks of a recording's colour frames, keyed by 1-based frame (None: no hand).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordingLandmarks {
    /// Frame number -> landmarks of that frame.
    pub frames: BTreeMap<usize, Option<HandLandmarks>>,
}

/// The file written: header fields, then the landmarks.
#[derive(Serialize, Deserialize)]
struct Entry {
    format: String,
    version: u32,
    params: String,
    count: usize,
    landmarks: RecordingLandmarks,
}

impl Cache {
    fn landmarks_path(
        &self,
        source: &DatasetSource,
        scene: &str,
        recording: &str,
        params: &str,
    ) -> Result<PathBuf> {
        let group = source.layout().color_group(scene, recording);
        let key = entry_key(source.frames_file(), &group, params)?;
        Ok(self.root.join("landmarks").join(format!("{key}.json")))
    }

    /// Stores the landmarks of a recording computed by `params` (e.g. "synthetic-gt",
    /// "mediapipe:full:track:0.5:0.5"), replacing any earlier entry atomically.
    pub fn put_landmarks(
        &self,
        source: &DatasetSource,
        scene: &str,
        recording: &str,
        params: &str,
        landmarks: &RecordingLandmarks,
    ) -> Result<()> {
        let path = self.landmarks_path(source, scene, recording, params)?;
        let finite = landmarks.frames.values().flatten().all(|h| {
            h.score.is_finite()
                && h.xy.iter().flatten().all(|v| v.is_finite())
                && h.world.iter().flatten().all(|v| v.is_finite())
        });
        if !finite {
            return Err(DataError::CacheEncode {
                path,
                reason: format!("{scene}/{recording}: a landmark value is NaN or infinite"),
            });
        }
        let entry = Entry {
            format: FORMAT.to_string(),
            version: VERSION,
            params: params.to_string(),
            count: landmarks.frames.len(),
            landmarks: landmarks.clone(),
        };
        let bytes = serde_json::to_vec(&entry).map_err(|e| DataError::CacheEncode {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        write_entry(&path, |out| out.write_all(&bytes))
    }

    /// The landmarks stored for a recording and `params`; None when there is no entry or the
    /// entry does not check (truncated, other format), which is logged and left to be rebuilt.
    pub fn landmarks(
        &self,
        source: &DatasetSource,
        scene: &str,
        recording: &str,
        params: &str,
    ) -> Result<Option<RecordingLandmarks>> {
        let path = self.landmarks_path(source, scene, recording, params)?;
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(DataError::Cache {
                    path,
                    action: "reading a landmark entry",
                    source,
                });
            }
        };
        let problem = match serde_json::from_slice::<Entry>(&bytes) {
            Err(e) => format!("not a complete entry: {e}"),
            Ok(entry) if entry.format != FORMAT || entry.version != VERSION => {
                format!(
                    "format {} v{}, expected {FORMAT} v{VERSION}",
                    entry.format, entry.version
                )
            }
            Ok(entry) if entry.params != params => {
                format!("parameters {:?}, expected {params:?}", entry.params)
            }
            Ok(entry) if entry.count != entry.landmarks.frames.len() => format!(
                "header says {} frames, entry holds {}",
                entry.count,
                entry.landmarks.frames.len()
            ),
            Ok(entry) => return Ok(Some(entry.landmarks)),
        };
        tracing::warn!(
            "ignoring landmark cache entry {}: {problem}",
            path.display()
        );
        Ok(None)
    }
}
