//! The synthetic egocentric benchmark: rendered table scenes with a reaching hand, written in the
//! released v1 or v2 HDF5 layouts, plus a `landmarks.hdf5` sidecar of ground-truth hand landmarks.
//!
//! [`generate`] plans the recordings (`jobs`), renders each one's frames on the available cores
//! (`workers`, `encode`), writes them into the layout's files (`output`) and describes the set
//! (`summary`).

mod camera;
mod encode;
mod error;
mod extras;
mod geometry;
mod hand;
mod jobs;
mod landmarks;
mod output;
mod plan;
mod preset;
mod render;
mod scene;
mod shapes;
mod summary;
mod texture;
mod workers;
mod writer;

#[cfg(test)]
mod tests;

use std::path::PathBuf;

pub use error::SynthError;
pub use landmarks::{read_hand_path, read_landmarks_sidecar, sidecar_group};
pub use preset::{PresetParams, SynthPreset};
pub use summary::{RecordingSummary, SynthOutput};

use crate::intrinsics::Intrinsics;
use crate::layout::Layout;
use crate::progress;
use output::Outputs;

/// What to generate and where.
#[derive(Debug, Clone)]
pub struct SynthConfig {
    pub preset: SynthPreset,
    pub seed: u64,
    pub layout: Layout,
    pub out_dir: PathBuf,
}

/// Generates the synthetic benchmark of `cfg` (deterministic in preset and seed) into `cfg.out_dir`.
pub fn generate(cfg: &SynthConfig) -> Result<SynthOutput, SynthError> {
    let p = cfg.preset.params();
    let k = Intrinsics::KINECT_4K.scaled_to(p.width, p.height);
    std::fs::create_dir_all(&cfg.out_dir).map_err(|source| SynthError::Io {
        path: cfg.out_dir.clone(),
        source,
    })?;
    let jobs = jobs::plan_jobs(cfg, &p);
    let total: usize = jobs.iter().map(|j| j.plan.frames()).sum();
    tracing::info!(
        "synth {}: {} recordings, {total} frames at {}x{}",
        cfg.preset.name(),
        jobs.len(),
        p.width,
        p.height
    );
    let bar = progress::bar(total as u64, "rendering", "frames");
    let cloud_points = (cfg.layout == Layout::V1).then_some(p.cloud_points);
    let out = Outputs::create(&cfg.out_dir, cfg.layout)?;
    let written = jobs.iter().try_for_each(|job| {
        let frames = workers::render_job(job, &k, cloud_points, &bar)?;
        output::write_job(&out, cfg.layout, job, &frames)
    });
    bar.finish_and_clear();
    if let Err(e) = written {
        out.abandon();
        return Err(e);
    }
    let (source, landmarks) = out.finish()?;
    let output = summary::summarize(cfg, &p, k, &jobs, source, landmarks);
    let json = serde_json::to_vec_pretty(&output).unwrap_or_default();
    crate::atomic::write(&output.manifest, &json).map_err(|source| SynthError::Io {
        path: output.manifest.clone(),
        source,
    })?;
    Ok(output)
}
