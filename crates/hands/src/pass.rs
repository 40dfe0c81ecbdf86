//! The dataset pass: MediaPipe Hands over every frame the loader will use, recording by recording
//! in frame order with tracking, into the landmark cache (one entry per recording, so an
//! interrupted pass resumes where it stopped).

use std::collections::{BTreeMap, BTreeSet};

use egopat3d_data::{Cache, DEFAULT_FRAME_SIZE, Dataset, HandLandmarks, RecordingLandmarks};
use image::RgbImage;

use crate::error::HandsError;
use crate::tracking::Hands;

/// Why the pass stopped.
#[derive(Debug, thiserror::Error)]
pub enum PassError {
    /// Reading the dataset or the cache failed.
    #[error(transparent)]
    Data(#[from] egopat3d_data::DataError),
    /// Running MediaPipe failed.
    #[error("{scene}/{recording} frame {frame}: {source}")]
    Hands {
        scene: String,
        recording: String,
        frame: usize,
        source: HandsError,
    },
}

/// The frames of one recording the loader reads.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingFrames {
    pub scene: String,
    pub recording: String,
    /// 1-based colour frame numbers, ascending.
    pub frames: BTreeSet<usize>,
}

/// What the pass did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PassReport {
    /// Recordings whose cache entry already held every frame.
    pub recordings_cached: usize,
    /// Recordings computed now.
    pub recordings_computed: usize,
    /// Frames the loader uses, over all recordings.
    pub frames: usize,
    /// Of those, frames with a hand.
    pub frames_with_hand: usize,
}

/// Every frame of every clip of `splits`, grouped by recording in (scene, recording) order.
pub fn loader_frames(ds: &Dataset, splits: &[String]) -> Result<Vec<RecordingFrames>, PassError> {
    let mut by_recording: BTreeMap<(String, String), BTreeSet<usize>> = BTreeMap::new();
    for split in splits {
        for clip in ds.clips(split)?.clips {
            by_recording
                .entry((clip.scene.clone(), clip.recording.clone()))
                .or_default()
                .extend(clip.frames());
        }
    }
    Ok(by_recording
        .into_iter()
        .map(|((scene, recording), frames)| RecordingFrames {
            scene,
            recording,
            frames,
        })
        .collect())
}

fn count_hands(entry: &RecordingLandmarks, frames: &BTreeSet<usize>) -> usize {
    frames
        .iter()
        .filter(|f| matches!(entry.frames.get(f), Some(Some(_))))
        .count()
}

/// Runs `hands` over `recordings` (frames as the network sees them, 224x224) and stores each
/// recording's landmarks under `hands.options().params()`; recordings already complete in the
/// cache are skipped. Tracking restarts at every recording and at every gap in the frame numbers.
/// `on_frame` is called after each frame (for a progress bar), also for cached ones.
pub fn fill_landmarks(
    ds: &Dataset,
    cache: &Cache,
    recordings: &[RecordingFrames],
    hands: &mut Hands,
    mut on_frame: impl FnMut(),
) -> Result<PassReport, PassError> {
    let params = hands.options().params();
    let source = ds.source().clone();
    let mut report = PassReport::default();
    for rec in recordings {
        report.frames += rec.frames.len();
        let cached = cache.landmarks(&source, &rec.scene, &rec.recording, &params)?;
        if let Some(entry) = cached
            .as_ref()
            .filter(|e| rec.frames.iter().all(|f| e.frames.contains_key(f)))
        {
            report.recordings_cached += 1;
            report.frames_with_hand += count_hands(entry, &rec.frames);
            rec.frames.iter().for_each(|_| on_frame());
            continue;
        }
        // Frames an earlier pass (another split) stored are recomputed with these, in order.
        let mut todo = rec.frames.clone();
        todo.extend(cached.iter().flat_map(|e| e.frames.keys().copied()));
        let mut entry = RecordingLandmarks::default();
        let mut previous = None;
        for &frame in &todo {
            if previous.is_none_or(|p| p + 1 != frame) {
                hands.reset();
            }
            previous = Some(frame);
            let fail = |source| PassError::Hands {
                scene: rec.scene.clone(),
                recording: rec.recording.clone(),
                frame,
                source,
            };
            let size = DEFAULT_FRAME_SIZE;
            let raw = ds.frame_rgb(&rec.scene, &rec.recording, frame, size)?;
            let image = RgbImage::from_raw(size, size, raw).ok_or_else(|| {
                fail(HandsError::EmptyImage {
                    width: size,
                    height: size,
                })
            })?;
            let found = hands.process(&image).map_err(fail)?;
            entry
                .frames
                .insert(frame, found.first().map(HandLandmarks::from));
            if rec.frames.contains(&frame) {
                on_frame();
            }
        }
        cache.put_landmarks(&source, &rec.scene, &rec.recording, &params, &entry)?;
        report.recordings_computed += 1;
        report.frames_with_hand += count_hands(&entry, &rec.frames);
        tracing::debug!(scene = %rec.scene, recording = %rec.recording, frames = todo.len(), "landmarks stored");
    }
    Ok(report)
}
