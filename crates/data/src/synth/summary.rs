//! The summary of a written set: its files, recordings and clip counts (`synth.json`).

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Serialize;

use super::SynthConfig;
use super::jobs::Job;
use super::preset::{self, PresetParams, SynthPreset};
use crate::clips::check_span;
use crate::intrinsics::Intrinsics;
use crate::types::DatasetSource;

/// File name of the JSON description written beside the set.
const MANIFEST_FILE: &str = "synth.json";

/// One recording as written.
#[derive(Debug, Clone, Serialize)]
pub struct RecordingSummary {
    pub split: String,
    pub scene: String,
    pub recording: String,
    /// Colour frames 1..=frames.
    pub frames: usize,
    /// Clips in its annotation lines (two per line, including unannotated ones).
    pub clips: usize,
}

/// What `generate` wrote.
#[derive(Debug, Clone, Serialize)]
pub struct SynthOutput {
    /// The dataset files, as `--data` / `--rgb --annotations` name them.
    pub source: DatasetSource,
    /// The landmark sidecar (`landmarks/{scene}/{recording}/{xy,present,world}`).
    pub landmarks: PathBuf,
    /// A JSON description of this output (this struct).
    pub manifest: PathBuf,
    /// Intrinsics of the rendered frames (the Kinect values scaled to width x height).
    pub intrinsics: Intrinsics,
    pub width: u32,
    pub height: u32,
    pub preset: SynthPreset,
    pub seed: u64,
    pub seen_scenes: Vec<String>,
    pub unseen_scenes: Vec<String>,
    pub recordings: Vec<RecordingSummary>,
    /// All colour frames written.
    pub frames: usize,
    /// Clips written per split (both halves of every annotation line).
    pub clips_per_split: BTreeMap<String, usize>,
    /// Clips a loader yields per split (by [`check_span`]: target z above the layout's threshold,
    /// annotrain capped at 25 frames).
    pub usable_clips_per_split: BTreeMap<String, usize>,
}

/// The summary of what was written.
pub(super) fn summarize(
    cfg: &SynthConfig,
    p: &PresetParams,
    k: Intrinsics,
    jobs: &[Job],
    source: DatasetSource,
    landmarks: PathBuf,
) -> SynthOutput {
    let mut clips_per_split = BTreeMap::new();
    let mut usable = BTreeMap::new();
    for job in jobs {
        for c in job.plan.lines.iter().flat_map(|(a, b)| [a, b]) {
            *clips_per_split.entry(job.split.clone()).or_insert(0) += 1;
            let target = job.plan.annotated_target(c);
            let used = check_span(cfg.layout, &job.split, c.start, c.end, target).is_ok();
            *usable.entry(job.split.clone()).or_insert(0) += usize::from(used);
        }
    }
    SynthOutput {
        source,
        landmarks,
        manifest: cfg.out_dir.join(MANIFEST_FILE),
        intrinsics: k,
        width: p.width,
        height: p.height,
        preset: cfg.preset,
        seed: cfg.seed,
        seen_scenes: preset::SEEN_SCENES
            .iter()
            .take(p.seen_scenes)
            .map(|s| s.to_string())
            .collect(),
        unseen_scenes: preset::UNSEEN_SCENES
            .iter()
            .take(p.unseen_scenes)
            .map(|s| s.to_string())
            .collect(),
        recordings: jobs
            .iter()
            .map(|j| RecordingSummary {
                split: j.split.clone(),
                scene: j.scene.clone(),
                recording: j.recording.clone(),
                frames: j.plan.frames(),
                clips: 2 * j.plan.lines.len(),
            })
            .collect(),
        frames: jobs.iter().map(|j| j.plan.frames()).sum(),
        clips_per_split,
        usable_clips_per_split: usable,
    }
}
