//! Threaded rendering: a job's frames rendered, encoded and observed on the available cores.

use super::error::SynthError;
use super::hand::TIP;
use super::jobs::Job;
use super::{encode, extras, landmarks, render};
use crate::intrinsics::Intrinsics;
use crate::types::HandLandmarks;

/// One rendered colour frame, encoded, with its landmarks and (v1) point cloud.
pub(super) struct FrameOut {
    pub bytes: Vec<u8>,
    pub landmarks: Option<HandLandmarks>,
    /// The index fingertip in this frame's camera (metres), seen or not.
    pub tip: [f32; 3],
    pub cloud: Option<(Vec<f32>, Vec<f32>)>,
}

/// Renders, encodes and observes colour frame `f` of a job.
fn render_frame(
    job: &Job,
    f: usize,
    k: &Intrinsics,
    cloud_points: Option<usize>,
) -> Result<FrameOut, SynthError> {
    let plan = &job.plan;
    let state = plan.hand_states[f];
    let shoulder = plan.head.shoulder();
    let arm = plan.hand.pose(
        state.tip,
        state.tip - shoulder,
        state.pitch,
        plan.hand.roll,
        shoulder,
    );
    let mut dynamic = Vec::new();
    plan.hand.solids(&arm, &mut dynamic);
    let cam = &plan.poses[f];
    let frame = render::render(&plan.scene, &dynamic, cam, k);
    let bytes = encode::encode(&frame, job.png[f - 1]).map_err(|source| SynthError::Encode {
        recording: job.recording.clone(),
        frame: f,
        source,
    })?;
    Ok(FrameOut {
        bytes,
        landmarks: landmarks::observe(&arm, cam, k, job.missed[f - 1]),
        tip: cam
            .apply_inverse(arm.joints[TIP])
            .to_array()
            .map(|v| v as f32),
        cloud: cloud_points.map(|n| extras::point_cloud(&frame, k, n)),
    })
}

/// Renders all frames of a job on the available cores, in frame order.
pub(super) fn render_job(
    job: &Job,
    k: &Intrinsics,
    cloud_points: Option<usize>,
    bar: &indicatif::ProgressBar,
) -> Result<Vec<FrameOut>, SynthError> {
    let n = job.plan.frames();
    let workers = std::thread::available_parallelism()
        .map_or(1, |w| w.get())
        .clamp(1, 8)
        .min(n.max(1));
    let mut done: Vec<(usize, Result<FrameOut, SynthError>)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                s.spawn(move || {
                    (1 + w..=n)
                        .step_by(workers)
                        .map(|f| {
                            let out = render_frame(job, f, k, cloud_points);
                            bar.inc(1);
                            (f, out)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    done.sort_by_key(|(f, _)| *f);
    done.into_iter().map(|(_, r)| r).collect()
}
