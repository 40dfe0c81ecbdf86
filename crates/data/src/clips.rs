//! The clip index: both clips of every annotation line, filtered as the reference loaders do,
//! with every clip that is not yielded listed with its reason.
//!
//! Order: scenes and recordings in HDF5 name order (what h5py's `keys()` yields for groups
//! without creation-order tracking, as the released files are), rows in array order, clip A
//! before clip B.

use std::collections::HashSet;
use std::fmt;

use serde::Serialize;

use crate::dataset::Dataset;
use crate::errors::Result;
pub use crate::layout::TRAIN_SPLIT;
use crate::layout::{Layout, TRAIN_MAX_FRAMES};
use crate::types::{Clip, ClipPart};

/// The clips a split's loader yields, and those it does not, with reasons.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ClipIndex {
    /// Yielded clips, in (scene, recording, row, part) order.
    pub clips: Vec<Clip>,
    /// Clips not yielded, in the same order.
    pub skipped: Vec<SkippedClip>,
}

/// A clip of an annotation line that the loader does not yield.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SkippedClip {
    /// Split name.
    pub split: String,
    /// Scene name.
    pub scene: String,
    /// Recording name.
    pub recording: String,
    /// Row of the annotation array.
    pub row: usize,
    /// Which half of the row.
    pub part: ClipPart,
    /// Why it is not yielded.
    pub reason: SkipReason,
}

/// Why a clip of an annotation line is not yielded.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum SkipReason {
    /// A frame index or target coordinate is NaN or infinite (column of the row).
    NonFinite {
        /// Column 0..9 of the row.
        column: usize,
    },
    /// A frame index is negative or not a whole number.
    NotFrameIndex {
        /// Column 0..9 of the row.
        column: usize,
        /// The value found.
        value: f64,
    },
    /// The clip ends before it starts.
    EndBeforeStart {
        /// Start index s.
        start: usize,
        /// End index e.
        end: usize,
    },
    /// The clip has no frames (end == start).
    Empty,
    /// The target's z is not above the layout's threshold (reference rule).
    TargetNotInFront {
        /// z of the target.
        z: f64,
        /// The threshold it must exceed.
        threshold: f64,
    },
    /// A training clip longer than [`TRAIN_MAX_FRAMES`] (reference rule, `annotrain` only).
    TooLongForTraining {
        /// n = end - start.
        frames: usize,
    },
    /// A colour frame or odometry matrix the clip needs is not in the recording.
    BeyondRecording {
        /// "colour frame" or "odometry index".
        what: &'static str,
        /// The first missing index.
        index: usize,
        /// HDF5 path that is missing.
        path: String,
    },
}

impl SkipReason {
    /// A short name of the reason's kind, for summaries.
    pub fn kind(&self) -> &'static str {
        match self {
            SkipReason::NonFinite { .. } => "NaN or infinite value",
            SkipReason::NotFrameIndex { .. } => "frame index not a whole number >= 0",
            SkipReason::EndBeforeStart { .. } => "end < start",
            SkipReason::Empty => "no frames (end == start)",
            SkipReason::TargetNotInFront { .. } => "target z not above threshold",
            SkipReason::TooLongForTraining { .. } => "training clip longer than 25 frames",
            SkipReason::BeyondRecording { .. } => "frame beyond the recording",
        }
    }
}

impl fmt::Display for SkipReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SkipReason::NonFinite { column } => write!(f, "column {column} is NaN or infinite"),
            SkipReason::NotFrameIndex { column, value } => {
                write!(
                    f,
                    "column {column} = {value} is not a frame index (whole number >= 0)"
                )
            }
            SkipReason::EndBeforeStart { start, end } => write!(f, "end {end} < start {start}"),
            SkipReason::Empty => write!(f, "no frames (end == start)"),
            SkipReason::TargetNotInFront { z, threshold } => {
                write!(f, "target z = {z} is not > {threshold}")
            }
            SkipReason::TooLongForTraining { frames } => {
                write!(f, "{frames} frames > {TRAIN_MAX_FRAMES} (training cap)")
            }
            SkipReason::BeyondRecording { what, index, path } => {
                write!(
                    f,
                    "{what} {index} is not in the recording (`{path}` missing)"
                )
            }
        }
    }
}

/// What a recording holds, to check that a clip's frames exist.
struct RecordingExtent {
    frames: HashSet<usize>,
    odometry: HashSet<usize>,
}

impl Dataset {
    /// The clip index of `split` (any name of [`crate::SPLITS`]); a missing split group is an
    /// error, a bad annotation row a listed skip.
    pub fn clips(&self, split: &str) -> Result<ClipIndex> {
        let mut index = ClipIndex::default();
        for scene in self.scenes(split)? {
            for recording in self.recordings(split, &scene)? {
                let rows = self.annotations(split, &scene, &recording)?;
                let extent = RecordingExtent {
                    frames: self
                        .frame_numbers(&scene, &recording)?
                        .into_iter()
                        .collect(),
                    odometry: self
                        .odometry_indices(&scene, &recording)?
                        .into_iter()
                        .collect(),
                };
                for (row, values) in rows.iter().enumerate() {
                    for part in [ClipPart::A, ClipPart::B] {
                        let at = PartAt {
                            split,
                            scene: &scene,
                            recording: &recording,
                            part,
                        };
                        match self.check_part(&at, values, &extent) {
                            Ok((start, end, target)) => index.clips.push(Clip {
                                split: split.to_string(),
                                scene: scene.clone(),
                                recording: recording.clone(),
                                start,
                                end,
                                target,
                                row,
                                part,
                            }),
                            Err(reason) => index.skipped.push(SkippedClip {
                                split: split.to_string(),
                                scene: scene.clone(),
                                recording: recording.clone(),
                                row,
                                part,
                                reason,
                            }),
                        }
                    }
                }
            }
        }
        Ok(index)
    }

    /// The (start, end, target) of one half of an annotation line, or why it is not yielded.
    fn check_part(
        &self,
        at: &PartAt<'_>,
        values: &[f64; 9],
        extent: &RecordingExtent,
    ) -> std::result::Result<(usize, usize, [f64; 3]), SkipReason> {
        let (start_col, end_col, target_col) = match at.part {
            ClipPart::A => (0, 1, 3),
            ClipPart::B => (1, 2, 6),
        };
        for column in [
            start_col,
            end_col,
            target_col,
            target_col + 1,
            target_col + 2,
        ] {
            if !values[column].is_finite() {
                return Err(SkipReason::NonFinite { column });
            }
        }
        let start = frame_index(values[start_col], start_col)?;
        let end = frame_index(values[end_col], end_col)?;
        let target = [
            values[target_col],
            values[target_col + 1],
            values[target_col + 2],
        ];
        check_span(self.layout(), at.split, start, end, target)?;
        if let Some(k) = (start..end).find(|k| !extent.odometry.contains(k)) {
            return Err(SkipReason::BeyondRecording {
                what: "odometry index",
                index: k,
                path: self.odometry_path(at.scene, at.recording, k),
            });
        }
        if let Some(f) = (start + 1..=end).find(|f| !extent.frames.contains(f)) {
            return Err(SkipReason::BeyondRecording {
                what: "colour frame",
                index: f,
                path: self.frame_path(at.scene, at.recording, f),
            });
        }
        Ok((start, end, target))
    }
}

/// The reference loaders' rule on a clip's frame span and target, in order: frames
/// start+1 ..= end exist (end > start), the target's z is above the layout's threshold, and a
/// training clip has at most [`TRAIN_MAX_FRAMES`] frames. The loader also checks that the
/// values are finite frame indices and that the recording holds the frames.
pub fn check_span(
    layout: Layout,
    split: &str,
    start: usize,
    end: usize,
    target: [f64; 3],
) -> std::result::Result<(), SkipReason> {
    if end < start {
        return Err(SkipReason::EndBeforeStart { start, end });
    }
    if end == start {
        return Err(SkipReason::Empty);
    }
    let threshold = layout.target_z_threshold();
    if target[2] <= threshold {
        return Err(SkipReason::TargetNotInFront {
            z: target[2],
            threshold,
        });
    }
    let frames = end - start;
    if split == TRAIN_SPLIT && frames > TRAIN_MAX_FRAMES {
        return Err(SkipReason::TooLongForTraining { frames });
    }
    Ok(())
}

/// Which half of which recording's annotation line is being checked.
struct PartAt<'a> {
    split: &'a str,
    scene: &'a str,
    recording: &'a str,
    part: ClipPart,
}

/// A float annotation value as a frame index, or why it is not one.
fn frame_index(value: f64, column: usize) -> std::result::Result<usize, SkipReason> {
    if value < 0.0 || value.fract() != 0.0 || value > (1u64 << 52) as f64 {
        return Err(SkipReason::NotFrameIndex { column, value });
    }
    Ok(value as usize)
}
