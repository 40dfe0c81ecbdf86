//! HDF5 writing: the layout's files (and the landmark sidecar) and one rendered job into them.

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::error::SynthError;
use super::jobs::Job;
use super::plan::RecordingPlan;
use super::workers::FrameOut;
use super::writer::H5Writer;
use super::{extras, landmarks};
use crate::layout::Layout;
use crate::types::{DatasetSource, HandLandmarks};

/// The files being written for a layout.
pub(super) struct Outputs {
    /// v1: the data file; v2: the RGB file.
    frames: H5Writer,
    /// v2 only: the annotation/transformation file.
    annotations: Option<H5Writer>,
    /// The ground-truth landmark sidecar.
    sidecar: H5Writer,
}

impl Outputs {
    /// Starts the layout's files in `dir` under their released names, and the sidecar beside them.
    pub(super) fn create(dir: &Path, layout: Layout) -> Result<Outputs, SynthError> {
        let source = layout.source_in(dir);
        let (frames, annotations) = match &source {
            DatasetSource::V1 { data } => (H5Writer::create(data)?, None),
            DatasetSource::V2 { rgb, annotations } => {
                (H5Writer::create(rgb)?, Some(H5Writer::create(annotations)?))
            }
        };
        Ok(Outputs {
            frames,
            annotations,
            sidecar: H5Writer::create(&source.landmarks_sidecar())?,
        })
    }

    /// Closes every file and renames it into place: the dataset's files and the sidecar.
    pub(super) fn finish(self) -> Result<(DatasetSource, PathBuf), SynthError> {
        let frames = self.frames.finish()?;
        let source = match self.annotations.map(H5Writer::finish).transpose()? {
            None => DatasetSource::V1 { data: frames },
            Some(annotations) => DatasetSource::V2 {
                rgb: frames,
                annotations,
            },
        };
        Ok((source, self.sidecar.finish()?))
    }

    /// Where annotations and odometry go.
    fn meta(&self) -> &H5Writer {
        self.annotations.as_ref().unwrap_or(&self.frames)
    }

    /// Closes and deletes every partial file (after an error).
    pub(super) fn abandon(self) {
        self.frames.abandon();
        if let Some(a) = self.annotations {
            a.abandon();
        }
        self.sidecar.abandon();
    }
}

/// Annotation rows `[s, m, e, x1, y1, z1, x2, y2, z2]`, each target in the camera frame of its clip's start.
pub(super) fn annotation_rows(plan: &RecordingPlan) -> Vec<f64> {
    plan.lines
        .iter()
        .flat_map(|(a, b)| {
            let (ta, tb) = (plan.annotated_target(a), plan.annotated_target(b));
            [
                a.start as f64,
                a.end as f64,
                b.end as f64,
                ta[0],
                ta[1],
                ta[2],
                tb[0],
                tb[1],
                tb[2],
            ]
        })
        .collect()
}

/// Writes one rendered recording into the outputs.
pub(super) fn write_job(
    out: &Outputs,
    layout: Layout,
    job: &Job,
    frames: &[FrameOut],
) -> Result<(), SynthError> {
    let (scene, rec) = (job.scene.as_str(), job.recording.as_str());
    for (i, fr) in frames.iter().enumerate() {
        out.frames.write(
            &layout.color_path(scene, rec, i + 1),
            &[fr.bytes.len()],
            &fr.bytes,
        )?;
        if let Some((xyz, rgb)) = &fr.cloud {
            out.frames.write(
                &Layout::pointxyz_path(scene, rec, i + 1),
                &[xyz.len() / 3, 3],
                xyz,
            )?;
            out.frames.write(
                &Layout::pointcolor_path(scene, rec, i + 1),
                &[rgb.len() / 3, 3],
                rgb,
            )?;
        }
    }
    let poses = &job.plan.poses;
    for k in 0..job.plan.frames() {
        let m = poses[k].inverse().compose(&poses[k + 1]).to_matrix();
        out.meta().write(
            &layout.odometry_path(scene, rec, k),
            &[4, 4],
            m.as_flattened(),
        )?;
    }
    let rows = annotation_rows(&job.plan);
    out.meta().write(
        &Layout::annotation_path(&job.split, scene, rec),
        &[rows.len() / 9, 9],
        &rows,
    )?;
    if layout == Layout::V1 {
        let imu = extras::imu_rows(poses, &mut ChaCha8Rng::seed_from_u64(job.imu_seed));
        out.frames
            .write(&Layout::imu_path(scene, rec), &[imu.len() / 7, 7], &imu)?;
    }
    let lms: Vec<Option<HandLandmarks>> = frames.iter().map(|f| f.landmarks.clone()).collect();
    let tips: Vec<[f32; 3]> = frames.iter().map(|f| f.tip).collect();
    landmarks::write_recording(&out.sidecar, (scene, rec), &lms, &tips)
}
