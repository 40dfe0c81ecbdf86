//! What `egopat3d data inspect` reports: one record per yielded clip (with per-frame ground
//! truth) and a per-split summary (clip counts, length histogram, skipped clips and reasons).

use std::collections::BTreeMap;
use std::fmt;

use serde::Serialize;

use crate::clips::{ClipIndex, SkippedClip};
use crate::dataset::Dataset;
use crate::errors::Result;
use crate::types::Clip;

/// Skipped clips listed one per line in the summary (the rest are counted).
pub const SKIPPED_LISTED: usize = 50;

/// Width of the length histogram's bins, in frames.
pub const HISTOGRAM_BIN: usize = 10;

/// One yielded clip as `--json` prints it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClipRecord {
    /// Split name.
    pub split: String,
    /// Scene name.
    pub scene: String,
    /// Recording name.
    pub recording: String,
    /// s.
    pub start: usize,
    /// e.
    pub end: usize,
    /// Target in the camera frame of frame s.
    pub target: [f64; 3],
    /// Per-frame ground truth, one point per colour frame s+1 ..= e.
    pub gt: Vec<[f64; 3]>,
}

impl Dataset {
    /// The record of one clip, with its ground truth.
    pub fn clip_record(&self, clip: &Clip) -> Result<ClipRecord> {
        Ok(ClipRecord {
            split: clip.split.clone(),
            scene: clip.scene.clone(),
            recording: clip.recording.clone(),
            start: clip.start,
            end: clip.end,
            target: clip.target,
            gt: self.ground_truth(clip)?,
        })
    }
}

/// The summary of one split's clip index.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitSummary {
    /// Split name.
    pub split: String,
    /// Clips yielded.
    pub clips: usize,
    /// Recordings with at least one yielded clip.
    pub recordings: usize,
    /// (first length of the bin, clips) for bins of [`HISTOGRAM_BIN`] frames: 1-10, 11-20, ...
    pub histogram: Vec<(usize, usize)>,
    /// Shortest, longest and mean clip length (frames), None without clips.
    pub lengths: Option<(usize, usize, f64)>,
    /// Clips not yielded, with reasons.
    pub skipped: Vec<SkippedClip>,
}

impl SplitSummary {
    /// Summarizes a split's clip index.
    pub fn new(split: &str, index: &ClipIndex) -> SplitSummary {
        let mut bins = BTreeMap::new();
        for clip in &index.clips {
            *bins.entry((clip.len() - 1) / HISTOGRAM_BIN).or_insert(0) += 1;
        }
        let histogram = match bins.last_key_value() {
            Some((&last, _)) => (0..=last)
                .map(|b| (b * HISTOGRAM_BIN + 1, bins.get(&b).copied().unwrap_or(0)))
                .collect(),
            None => Vec::new(),
        };
        let lens = index.clips.iter().map(Clip::len);
        let lengths = match (lens.clone().min(), lens.clone().max()) {
            (Some(min), Some(max)) => Some((
                min,
                max,
                lens.sum::<usize>() as f64 / index.clips.len() as f64,
            )),
            _ => None,
        };
        let mut recordings: Vec<_> = index
            .clips
            .iter()
            .map(|c| (&c.scene, &c.recording))
            .collect();
        recordings.dedup();
        SplitSummary {
            split: split.to_string(),
            clips: index.clips.len(),
            recordings: recordings.len(),
            histogram,
            lengths,
            skipped: index.skipped.clone(),
        }
    }
}

impl fmt::Display for SplitSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{}: {} clips from {} recordings, {} skipped",
            self.split,
            self.clips,
            self.recordings,
            self.skipped.len()
        )?;
        if let Some((min, max, mean)) = self.lengths {
            writeln!(f, "  length: min {min}, max {max}, mean {mean:.1} frames")?;
        }
        let top = self.histogram.iter().map(|b| b.1).max().unwrap_or(0).max(1);
        for &(lo, count) in &self.histogram {
            let bar = "#".repeat((count * 40).div_ceil(top));
            writeln!(
                f,
                "  {lo:>4}-{:<4} {count:>7} {bar}",
                lo + HISTOGRAM_BIN - 1
            )?;
        }
        let mut kinds: BTreeMap<&str, usize> = BTreeMap::new();
        for s in &self.skipped {
            *kinds.entry(s.reason.kind()).or_insert(0) += 1;
        }
        for (kind, count) in kinds {
            writeln!(f, "  skipped, {kind}: {count}")?;
        }
        for s in self.skipped.iter().take(SKIPPED_LISTED) {
            writeln!(
                f,
                "    {}/{}/{} row {} clip {:?}: {}",
                s.split, s.scene, s.recording, s.row, s.part, s.reason
            )?;
        }
        if self.skipped.len() > SKIPPED_LISTED {
            writeln!(
                f,
                "    ... and {} more",
                self.skipped.len() - SKIPPED_LISTED
            )?;
        }
        Ok(())
    }
}
