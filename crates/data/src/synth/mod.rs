//! The synthetic egocentric benchmark: rendered table scenes with a reaching hand, written in the
//! released v1 or v2 HDF5 layouts, plus a `landmarks.hdf5` sidecar of ground-truth hand landmarks.

mod camera;
mod error;
mod extras;
mod geometry;
mod hand;
mod landmarks;
mod plan;
mod preset;
mod render;
mod scene;
mod shapes;
mod texture;
mod writer;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

pub use error::SynthError;
pub use landmarks::{read_landmarks_sidecar, sidecar_group};
pub use preset::{PresetParams, SynthPreset};

use crate::intrinsics::Intrinsics;
use crate::layout::{Layout, TRAIN_MAX_FRAMES};
use crate::types::{DatasetSource, HandLandmarks};
use plan::{RecordingPlan, RecordingSpec};
use scene::SceneStyle;
use writer::H5Writer;

/// Fraction of frames stored as PNG instead of JPEG.
const P_PNG: f64 = 0.1;
/// Fraction of visible-hand frames the "detector" misses anyway.
const P_MISS: f64 = 0.02;
/// JPEG quality of the stored frames.
const JPEG_QUALITY: u8 = 90;

/// What to generate and where.
#[derive(Debug, Clone)]
pub struct SynthConfig {
    pub preset: SynthPreset,
    pub seed: u64,
    pub layout: Layout,
    pub out_dir: PathBuf,
}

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
    /// Clips a loader yields per split: target z above the layout's threshold, annotrain capped at 25 frames.
    pub usable_clips_per_split: BTreeMap<String, usize>,
}

/// A recording to render: names, split, plan and per-frame coin flips.
struct Job {
    split: String,
    scene: String,
    recording: String,
    plan: RecordingPlan,
    /// Index f-1: colour frame f stored as PNG.
    png: Vec<bool>,
    /// Index f-1: the detector misses the hand on colour frame f.
    missed: Vec<bool>,
    imu_seed: u64,
}

/// One rendered colour frame, encoded, with its landmarks and (v1) point cloud.
struct FrameOut {
    bytes: Vec<u8>,
    landmarks: Option<HandLandmarks>,
    cloud: Option<(Vec<f32>, Vec<f32>)>,
}

/// SplitMix64 of a seed and two indices: independent streams per scene and recording.
fn mix(seed: u64, a: u64, b: u64) -> u64 {
    let mut z =
        seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The split a recording is written under: seen roles by index; unseen scenes alternate, in v2,
/// between `annotest_unseen` and `annotest_unseen_v1`.
fn split_name(seen_role: Option<usize>, unseen_index: usize, layout: Layout) -> &'static str {
    match (seen_role, layout) {
        (Some(0), _) => "annotrain",
        (Some(1), _) => "annovalidate",
        (Some(_), _) => "annotest",
        (None, Layout::V2) if unseen_index % 2 == 1 => "annotest_unseen_v1",
        (None, _) => "annotest_unseen",
    }
}

/// Plans every recording of the preset.
fn plan_jobs(cfg: &SynthConfig, p: &PresetParams) -> Vec<Job> {
    let scenes = preset::SEEN_SCENES
        .iter()
        .take(p.seen_scenes)
        .map(|s| (s, true));
    let scenes = scenes.chain(
        preset::UNSEEN_SCENES
            .iter()
            .take(p.unseen_scenes)
            .map(|s| (s, false)),
    );
    let mut jobs = Vec::new();
    let mut first_train = true;
    let mut first_test = true;
    for (si, (scene, seen)) in scenes.enumerate() {
        let mut scene_rng = ChaCha8Rng::seed_from_u64(mix(cfg.seed, si as u64, u64::MAX));
        let style = SceneStyle::random(&mut scene_rng);
        let mut roles: Vec<Option<usize>> = if seen {
            p.seen_recordings
                .iter()
                .enumerate()
                .flat_map(|(role, &n)| std::iter::repeat_n(Some(role), n))
                .collect()
        } else {
            vec![None; p.unseen_recordings]
        };
        // Which recording of a scene lands in which split is random too.
        for i in (1..roles.len()).rev() {
            roles.swap(i, scene_rng.random_range(0..=i));
        }
        let unseen_index = si.saturating_sub(p.seen_scenes);
        for (ri, role) in roles.into_iter().enumerate() {
            let split = split_name(role, unseen_index, cfg.layout);
            let mut rng = ChaCha8Rng::seed_from_u64(mix(cfg.seed, si as u64, ri as u64));
            let spec = RecordingSpec {
                lines: p.lines,
                objects: rng.random_range(p.objects.0..=p.objects.1),
                force_long_first: split == "annotrain" && std::mem::take(&mut first_train),
                force_zero_last: split == "annotest" && std::mem::take(&mut first_test),
            };
            let plan = RecordingPlan::random(&style, &spec, &mut rng);
            let n = plan.frames();
            jobs.push(Job {
                split: split.to_string(),
                scene: scene.to_string(),
                recording: format!("{scene}_{}", ri + 1),
                png: (0..n).map(|_| rng.random_bool(P_PNG)).collect(),
                missed: (0..n).map(|_| rng.random_bool(P_MISS)).collect(),
                imu_seed: rng.random(),
                plan,
            });
        }
    }
    jobs
}

/// Renders, encodes and observes colour frame `f` of a job.
fn render_frame(
    job: &Job,
    f: usize,
    k: &Intrinsics,
    point_stride: Option<usize>,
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
    let bytes = encode(&frame, job.png[f - 1]).map_err(|source| SynthError::Encode {
        recording: job.recording.clone(),
        frame: f,
        source,
    })?;
    Ok(FrameOut {
        bytes,
        landmarks: landmarks::observe(&arm, cam, k, job.missed[f - 1]),
        cloud: point_stride.map(|s| extras::point_cloud(&frame, k, s)),
    })
}

/// JPEG (quality 90) or PNG bytes of a frame.
fn encode(frame: &render::Frame, png: bool) -> Result<Vec<u8>, image::ImageError> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    let (w, h) = (frame.width as u32, frame.height as u32);
    if png {
        image::codecs::png::PngEncoder::new(&mut out).write_image(
            &frame.rgb,
            w,
            h,
            image::ExtendedColorType::Rgb8,
        )?;
    } else {
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, JPEG_QUALITY).write_image(
            &frame.rgb,
            w,
            h,
            image::ExtendedColorType::Rgb8,
        )?;
    }
    Ok(out)
}

/// Renders all frames of a job on the available cores, in frame order.
fn render_job(
    job: &Job,
    k: &Intrinsics,
    point_stride: Option<usize>,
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
                            let out = render_frame(job, f, k, point_stride);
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

/// The files being written for a layout.
struct Outputs {
    /// v1: the data file; v2: the RGB file.
    frames: H5Writer,
    /// v2 only: the annotation/transformation file.
    annotations: Option<H5Writer>,
    sidecar: H5Writer,
}

impl Outputs {
    fn create(dir: &Path, layout: Layout) -> Result<Outputs, SynthError> {
        let frames = H5Writer::create(&dir.join(match layout {
            Layout::V1 => "dataset.hdf5",
            Layout::V2 => "RGB_dataset.hdf5",
        }))?;
        let annotations = match layout {
            Layout::V1 => None,
            Layout::V2 => Some(H5Writer::create(
                &dir.join("annotation_transformation.hdf5"),
            )?),
        };
        Ok(Outputs {
            frames,
            annotations,
            sidecar: H5Writer::create(&dir.join("landmarks.hdf5"))?,
        })
    }

    /// Where annotations and odometry go.
    fn meta(&self) -> &H5Writer {
        self.annotations.as_ref().unwrap_or(&self.frames)
    }

    fn abandon(self) {
        self.frames.abandon();
        if let Some(a) = self.annotations {
            a.abandon();
        }
        self.sidecar.abandon();
    }
}

/// Annotation rows `[s, m, e, x1, y1, z1, x2, y2, z2]`, each target in the camera frame of its clip's start.
fn annotation_rows(plan: &RecordingPlan) -> Vec<f64> {
    let in_start_frame = |c: &plan::ClipPlan| {
        if c.unannotated {
            [0.0; 3]
        } else {
            plan.poses[c.start].apply_inverse(c.target).to_array()
        }
    };
    plan.lines
        .iter()
        .flat_map(|(a, b)| {
            let (ta, tb) = (in_start_frame(a), in_start_frame(b));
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
fn write_job(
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
    landmarks::write_recording(&out.sidecar, scene, rec, &lms)
}

/// Writes `bytes` to `path` via a temporary file and a rename.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SynthError> {
    crate::atomic::write(path, bytes).map_err(|source| SynthError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Generates the synthetic benchmark of `cfg` (deterministic in preset and seed) into `cfg.out_dir`.
pub fn generate(cfg: &SynthConfig) -> Result<SynthOutput, SynthError> {
    let p = cfg.preset.params();
    let k = Intrinsics::KINECT_4K.scaled_to(p.width, p.height);
    std::fs::create_dir_all(&cfg.out_dir).map_err(|source| SynthError::Io {
        path: cfg.out_dir.clone(),
        source,
    })?;
    let jobs = plan_jobs(cfg, &p);
    let total: usize = jobs.iter().map(|j| j.plan.frames()).sum();
    tracing::info!(
        "synth {}: {} recordings, {total} frames at {}x{}",
        cfg.preset.name(),
        jobs.len(),
        p.width,
        p.height
    );
    let bar = indicatif::ProgressBar::new(total as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "rendering {bar:40} {pos}/{len} frames {per_sec} ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let stride = (cfg.layout == Layout::V1).then_some(p.point_stride);
    let out = Outputs::create(&cfg.out_dir, cfg.layout)?;
    let written = jobs.iter().try_for_each(|job| {
        let frames = render_job(job, &k, stride, &bar)?;
        write_job(&out, cfg.layout, job, &frames)
    });
    bar.finish_and_clear();
    if let Err(e) = written {
        out.abandon();
        return Err(e);
    }
    let frames_file = out.frames.finish()?;
    let annotations = out.annotations.map(H5Writer::finish).transpose()?;
    let landmarks = out.sidecar.finish()?;
    let source = match annotations {
        None => DatasetSource::V1 { data: frames_file },
        Some(annotations) => DatasetSource::V2 {
            rgb: frames_file,
            annotations,
        },
    };
    let output = summarize(cfg, &p, k, &jobs, source, landmarks);
    let json = serde_json::to_vec_pretty(&output).unwrap_or_default();
    write_atomic(&output.manifest, &json)?;
    Ok(output)
}

/// The summary of what was written.
fn summarize(
    cfg: &SynthConfig,
    p: &PresetParams,
    k: Intrinsics,
    jobs: &[Job],
    source: DatasetSource,
    landmarks: PathBuf,
) -> SynthOutput {
    let mut clips_per_split = BTreeMap::new();
    let mut usable = BTreeMap::new();
    let threshold = cfg.layout.target_z_threshold();
    for job in jobs {
        for c in job.plan.lines.iter().flat_map(|(a, b)| [a, b]) {
            *clips_per_split.entry(job.split.clone()).or_insert(0) += 1;
            let z = if c.unannotated {
                0.0
            } else {
                job.plan.poses[c.start].apply_inverse(c.target).z
            };
            let capped = job.split == "annotrain" && c.end - c.start > TRAIN_MAX_FRAMES;
            *usable.entry(job.split.clone()).or_insert(0) += usize::from(z > threshold && !capped);
        }
    }
    SynthOutput {
        source,
        landmarks,
        manifest: cfg.out_dir.join("synth.json"),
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
