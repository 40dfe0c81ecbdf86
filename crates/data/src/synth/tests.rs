//! Tests of the whole generator: layout, determinism, geometry of targets, odometry and landmarks.

use std::path::Path;
use std::sync::OnceLock;

use super::jobs::plan_jobs;
use super::output::annotation_rows;
use super::writer::H5Writer;
use super::*;
use crate::dataset::Dataset;
use crate::layout::{TRAIN_MAX_FRAMES, TRAIN_SPLIT};
use crate::types::{DatasetSource, HandLandmarks};

fn generate_into(dir: &Path, layout: Layout, seed: u64) -> SynthOutput {
    let cfg = SynthConfig {
        preset: SynthPreset::Tiny,
        seed,
        layout,
        out_dir: dir.to_path_buf(),
    };
    generate(&cfg).unwrap_or_else(|e| panic!("generate failed: {e}"))
}

/// Tiny sets generated once per test process: (tempdir, output).
fn tiny(layout: Layout) -> &'static (tempfile::TempDir, SynthOutput) {
    static V1: OnceLock<(tempfile::TempDir, SynthOutput)> = OnceLock::new();
    static V2: OnceLock<(tempfile::TempDir, SynthOutput)> = OnceLock::new();
    let cell = if layout == Layout::V1 { &V1 } else { &V2 };
    cell.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let out = generate_into(dir.path(), layout, 7);
        (dir, out)
    })
}

fn meta_file(out: &SynthOutput) -> hdf5::File {
    let path = match &out.source {
        DatasetSource::V1 { data } => data,
        DatasetSource::V2 { annotations, .. } => annotations,
    };
    hdf5::File::open(path).expect("open annotation file")
}

fn frames_file(out: &SynthOutput) -> hdf5::File {
    let path = match &out.source {
        DatasetSource::V1 { data } => data,
        DatasetSource::V2 { rgb, .. } => rgb,
    };
    hdf5::File::open(path).expect("open frames file")
}

fn mat(file: &hdf5::File, path: &str) -> [[f64; 4]; 4] {
    let ds = file.dataset(path).expect(path);
    assert!(ds.dtype().unwrap().is::<f64>(), "{path} not float64");
    assert_eq!(ds.shape(), vec![4, 4], "{path}");
    let v = ds.read_raw::<f64>().unwrap();
    std::array::from_fn(|i| std::array::from_fn(|j| v[i * 4 + j]))
}

fn mul(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..4).map(|k| a[i][k] * b[k][j]).sum()))
}

/// Inverse of a rigid 4x4 (R^T, -R^T t), applied to a point.
fn apply_rigid_inverse(m: &[[f64; 4]; 4], p: [f64; 3]) -> [f64; 3] {
    let d = [p[0] - m[0][3], p[1] - m[1][3], p[2] - m[2][3]];
    std::array::from_fn(|j| (0..3).map(|i| m[i][j] * d[i]).sum())
}

/// Every clip of the output: (split, scene, recording, s, e, target).
fn clips(out: &SynthOutput) -> Vec<(String, String, String, usize, usize, [f64; 3])> {
    let file = meta_file(out);
    let mut all = Vec::new();
    for r in &out.recordings {
        let path = Layout::annotation_path(&r.split, &r.scene, &r.recording);
        let ds = file.dataset(&path).expect(&path);
        assert!(ds.dtype().unwrap().is::<f64>());
        let shape = ds.shape();
        assert_eq!((shape.len(), shape[1]), (2, 9), "{path}");
        let v = ds.read_raw::<f64>().unwrap();
        for row in v.chunks(9) {
            let (s, m, e) = (row[0] as usize, row[1] as usize, row[2] as usize);
            all.push((
                r.split.clone(),
                r.scene.clone(),
                r.recording.clone(),
                s,
                m,
                [row[3], row[4], row[5]],
            ));
            all.push((
                r.split.clone(),
                r.scene.clone(),
                r.recording.clone(),
                m,
                e,
                [row[6], row[7], row[8]],
            ));
        }
    }
    all
}

#[test]
fn files_have_the_documented_paths_dtypes_and_shapes() {
    for layout in [Layout::V1, Layout::V2] {
        let (dir, out) = tiny(layout);
        let frames = frames_file(out);
        let meta = meta_file(out);
        let (mut jpeg, mut png) = (0, 0);
        for r in &out.recordings {
            for f in 1..=r.frames {
                let path = layout.color_path(&r.scene, &r.recording, f);
                let ds = frames.dataset(&path).expect(&path);
                assert!(
                    ds.dtype().unwrap().is::<u8>() && ds.shape().len() == 1,
                    "{path}"
                );
                let bytes = ds.read_raw::<u8>().unwrap();
                match bytes[..4] {
                    [0xFF, 0xD8, 0xFF, _] => jpeg += 1,
                    [0x89, b'P', b'N', b'G'] => png += 1,
                    _ => panic!("{path}: neither JPEG nor PNG"),
                }
                if f == 1 || f == r.frames {
                    let img = image::load_from_memory(&bytes).unwrap();
                    assert_eq!((img.width(), img.height()), (320, 180));
                }
            }
            assert!(
                frames
                    .dataset(&layout.color_path(&r.scene, &r.recording, r.frames + 1))
                    .is_err()
            );
            assert!(
                frames
                    .dataset(&layout.color_path(&r.scene, &r.recording, 0))
                    .is_err()
            );
            for k in 0..r.frames {
                mat(&meta, &layout.odometry_path(&r.scene, &r.recording, k));
            }
            assert!(
                meta.dataset(&layout.odometry_path(&r.scene, &r.recording, r.frames))
                    .is_err()
            );
            if layout == Layout::V1 {
                let imu = frames
                    .dataset(&Layout::imu_path(&r.scene, &r.recording))
                    .unwrap();
                assert_eq!(imu.shape()[1], 7);
                let rows = imu.read_raw::<f64>().unwrap();
                assert_eq!(rows[0], 0.0);
                assert_eq!(rows[rows.len() - 7], r.frames as f64);
                for f in [1, r.frames] {
                    for p in [
                        Layout::pointxyz_path(&r.scene, &r.recording, f),
                        Layout::pointcolor_path(&r.scene, &r.recording, f),
                    ] {
                        let ds = frames.dataset(&p).expect(&p);
                        let shape = ds.shape();
                        // Voxel-downsampled to at least 8192 of the 320 x 180 pixels.
                        assert!(
                            shape[1] == 3 && (8192..320 * 180).contains(&shape[0]),
                            "{p}: {shape:?}"
                        );
                        let values = ds.read_raw::<f32>().unwrap();
                        assert!(values.iter().all(|v| v.is_finite()), "{p}");
                        if p.contains("pointcolor") {
                            assert!(values.iter().all(|v| (0.0..=1.0).contains(v)), "{p}");
                        }
                    }
                }
            }
            let lm = read_landmarks_sidecar(&out.landmarks, &r.scene, &r.recording).unwrap();
            assert_eq!(
                lm.keys().copied().collect::<Vec<_>>(),
                (1..=r.frames).collect::<Vec<_>>()
            );
        }
        assert!(jpeg > 4 * png && png > 0, "jpeg {jpeg} png {png}");
        let splits: Vec<&String> = out.clips_per_split.keys().collect();
        let want: &[&str] = match layout {
            Layout::V1 => &["annotest", "annotest_unseen", "annotrain", "annovalidate"],
            Layout::V2 => &[
                "annotest",
                "annotest_unseen",
                "annotest_unseen_v1",
                "annotrain",
                "annovalidate",
            ],
        };
        assert_eq!(splits, want);
        // Nothing half-written is left behind.
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.contains("partial")), "{names:?}");
        assert!(names.contains(&"synth.json".to_string()));
    }
}

#[test]
fn generation_is_deterministic_and_seeded() {
    let (_, first) = tiny(Layout::V2);
    let dir = tempfile::tempdir().unwrap();
    let again = generate_into(dir.path(), Layout::V2, 7);
    let files = |o: &SynthOutput| match &o.source {
        DatasetSource::V2 { rgb, annotations } => {
            vec![rgb.clone(), annotations.clone(), o.landmarks.clone()]
        }
        DatasetSource::V1 { data } => vec![data.clone(), o.landmarks.clone()],
    };
    for (a, b) in files(first).iter().zip(files(&again)) {
        assert!(
            std::fs::read(a).unwrap() == std::fs::read(&b).unwrap(),
            "{} differs from {}",
            a.display(),
            b.display()
        );
    }
    let other = tempfile::tempdir().unwrap();
    let cfg = SynthConfig {
        preset: SynthPreset::Tiny,
        seed: 8,
        layout: Layout::V2,
        out_dir: other.path().to_path_buf(),
    };
    let p = cfg.preset.params();
    let targets = |seed| {
        let jobs = plan_jobs(
            &SynthConfig {
                seed,
                ..cfg.clone()
            },
            &p,
        );
        jobs.iter()
            .map(|j| annotation_rows(&j.plan))
            .collect::<Vec<_>>()
    };
    assert_ne!(targets(7), targets(8));
}

#[test]
fn clips_follow_the_released_rules() {
    let (_, out) = tiny(Layout::V1);
    let all = clips(out);
    assert!((36..=48).contains(&all.len()), "{} clips", all.len());
    for (_, _, rec, s, e, _) in &all {
        assert!((8..=115).contains(&(e - s)), "{rec} {s}..{e}");
    }
    assert!(
        all.iter()
            .any(|c| c.0 == TRAIN_SPLIT && c.4 - c.3 > TRAIN_MAX_FRAMES),
        "no over-long training clip"
    );
    assert!(all.iter().any(|c| c.5[2] == 0.0), "no unannotated clip");
    let ds = Dataset::open(&out.source).unwrap();
    for split in ds.splits() {
        let yielded = ds.clips(&split).unwrap().clips.len();
        assert_eq!(
            Some(&yielded),
            out.usable_clips_per_split.get(&split),
            "{split}"
        );
    }
    let seen_in_unseen = all
        .iter()
        .any(|c| c.0.starts_with("annotest_unseen") && out.seen_scenes.contains(&c.1));
    assert!(!seen_in_unseen);
    // The target is not a function of clip index: first clips of different recordings point at different places.
    let firsts: Vec<[f64; 3]> = out
        .recordings
        .iter()
        .map(|r| all.iter().find(|c| c.2 == r.recording).unwrap().5)
        .collect();
    let mean_x = firsts.iter().map(|t| t[0]).sum::<f64>() / firsts.len() as f64;
    let var_x = firsts.iter().map(|t| (t[0] - mean_x).powi(2)).sum::<f64>() / firsts.len() as f64;
    assert!(
        var_x.sqrt() > 0.03,
        "targets barely vary: sd {}",
        var_x.sqrt()
    );
}

#[test]
fn odometry_is_rigid_and_chains_to_the_rendering_cameras() {
    let (_, out) = tiny(Layout::V2);
    let meta = meta_file(out);
    let cfg = SynthConfig {
        preset: SynthPreset::Tiny,
        seed: 7,
        layout: Layout::V2,
        out_dir: out.manifest.clone(),
    };
    let jobs = plan_jobs(&cfg, &cfg.preset.params());
    for (r, job) in out.recordings.iter().zip(&jobs) {
        assert_eq!(r.recording, job.recording);
        let odo: Vec<_> = (0..r.frames)
            .map(|k| mat(&meta, &Layout::V2.odometry_path(&r.scene, &r.recording, k)))
            .collect();
        for m in &odo {
            for i in 0..3 {
                for j in 0..3 {
                    let rtr: f64 = (0..3).map(|k| m[k][i] * m[k][j]).sum();
                    assert!((rtr - f64::from(u8::from(i == j))).abs() < 1e-9);
                }
            }
            assert_eq!(m[3], [0.0, 0.0, 0.0, 1.0]);
        }
        for (a, b) in job
            .plan
            .lines
            .iter()
            .flat_map(|(a, b)| [(a.start, a.end), (b.start, b.end)])
            .zip(
                job.plan
                    .lines
                    .iter()
                    .flat_map(|(a, b)| [a.target, b.target]),
            )
        {
            let (s, e) = a;
            let target = job.plan.poses[s].apply_inverse(b).to_array();
            let mut o = odo[s];
            for i in 0..e - s {
                if i > 0 {
                    o = mul(&o, &odo[s + i]);
                }
                // DATASET.md: P_i = O_i^-1 [x y z 1], in the camera of colour frame s+1+i.
                let gt = apply_rigid_inverse(&o, target);
                let direct = job.plan.poses[s + 1 + i].apply_inverse(b).to_array();
                for c in 0..3 {
                    assert!(
                        (gt[c] - direct[c]).abs() < 1e-9,
                        "{} frame {}",
                        r.recording,
                        s + 1 + i
                    );
                }
            }
        }
    }
}

#[test]
fn the_hand_stops_at_the_annotated_target() {
    let (_, out) = tiny(Layout::V1);
    let meta = meta_file(out);
    let k = out.intrinsics;
    let (mut checked, mut usable) = (0, 0);
    for (_, scene, rec, s, e, target) in clips(out) {
        if target[2] <= 0.0 {
            continue;
        }
        usable += 1;
        // The target in the camera of colour frame f (DATASET.md's chain of odometry).
        let in_frame = |f: usize| {
            let mut o = mat(&meta, &Layout::V1.odometry_path(&scene, &rec, s));
            for j in s + 1..f {
                o = mul(&o, &mat(&meta, &Layout::V1.odometry_path(&scene, &rec, j)));
            }
            k.project_normalized(apply_rigid_inverse(&o, target))
                .expect("target in front of the camera")
        };
        let [u, v] = in_frame(e);
        assert!(
            (0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v),
            "{rec} {s}..{e}: target at ({u}, {v})"
        );
        let lm = read_landmarks_sidecar(&out.landmarks, &scene, &rec).unwrap();
        let dist = |h: &HandLandmarks, j: usize, [u, v]: [f64; 2]| {
            ((f64::from(h.xy[j][0]) - u).powi(2) + (f64::from(h.xy[j][1]) - v).powi(2)).sqrt()
        };
        if let Some(Some(h)) = lm.get(&e) {
            checked += 1;
            assert!(
                dist(h, 8, [u, v]) < 1e-4,
                "{rec} {s}..{e}: fingertip {} from target",
                dist(h, 8, [u, v])
            );
            let d5 = dist(h, 5, [u, v]);
            assert!(
                d5 < 0.15 && d5 > 0.01,
                "{rec} {s}..{e}: index MCP {d5} from target"
            );
        }
        // The hand has already stopped on the target two frames before the end.
        if let Some(Some(h)) = lm.get(&(e - 2)) {
            let d = dist(h, 8, in_frame(e - 2));
            assert!(
                d < 1e-4,
                "{rec} {s}..{e}: fingertip {d} from target at frame {}",
                e - 2
            );
        }
        // ... but was still far from it early in a reach from rest.
        if let Some(Some(h)) = lm.get(&(s + 2)) {
            assert!(
                dist(h, 8, in_frame(s + 2)) > 1e-3,
                "{rec} {s}..{e}: no motion"
            );
        }
    }
    assert!(
        checked * 10 >= usable * 7,
        "hand seen at the end of only {checked} of {usable} clips"
    );
    // Some frames have no hand (out of view, cropped, or missed).
    let (_, scene, rec, ..) = &clips(out)[0];
    let lm = read_landmarks_sidecar(&out.landmarks, scene, rec).unwrap();
    assert!(lm.values().any(Option::is_none) && lm.values().any(Option::is_some));
}

#[test]
fn the_fingertip_path_ends_on_the_target_in_the_clip_poses() {
    let (_, out) = tiny(Layout::V2);
    let dataset = Dataset::open(&out.source).unwrap();
    let apply = |m: &[[f64; 4]; 4], p: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|r| m[r][0] * p[0] + m[r][1] * p[1] + m[r][2] * p[2] + m[r][3])
    };
    let far = |a: [f64; 3], b: [f64; 3]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
    let mut clips = 0;
    for split in dataset.splits() {
        for clip in dataset.clips(&split).unwrap().clips {
            let poses = dataset.clip_poses(&clip).unwrap();
            let truth = dataset.ground_truth(&clip).unwrap();
            assert_eq!(poses.len(), clip.len());
            // O_i maps step i's camera into frame `start`: the per-frame truth goes back to the target.
            for (o, gt) in poses.iter().zip(&truth) {
                assert!(far(apply(o, *gt), clip.target) < 1e-9);
            }
            let tips = read_hand_path(&out.landmarks, &clip.scene, &clip.recording).unwrap();
            let at = |step: usize| apply(&poses[step], tips[clip.start + step]);
            let end = at(clip.len() - 1);
            assert!(far(end, clip.target) < 1e-5, "{clip:?}: tip ends {end:?}");
            clips += 1;
        }
    }
    assert!(clips > 0);
    let err = read_hand_path(&out.landmarks, "no-scene", "no-rec").unwrap_err();
    assert!(err.to_string().contains("no-scene/no-rec/tip"), "{err}");
}

#[test]
fn a_rendered_frame_shows_the_scene_and_the_hand() {
    let (_, out) = tiny(Layout::V1);
    let frames = frames_file(out);
    let all = clips(out);
    let (_, scene, rec, _, e, _) = all.iter().find(|c| c.5[2] > 0.0).unwrap();
    let bytes = frames
        .dataset(&Layout::V1.color_path(scene, rec, *e))
        .unwrap()
        .read_raw::<u8>()
        .unwrap();
    let img = image::load_from_memory(&bytes).unwrap().to_rgb8();
    let lm = read_landmarks_sidecar(&out.landmarks, scene, rec).unwrap();
    if let Ok(dir) = std::env::var("EGOPAT3D_SYNTH_PREVIEW") {
        img.save(Path::new(&dir).join("synth_frame.png")).unwrap();
        println!("{scene} {rec} frame {e}: {:?}", lm.get(e));
        let mid = e.saturating_sub(e / 3).max(1);
        let bytes = frames
            .dataset(&Layout::V1.color_path(scene, rec, mid))
            .unwrap()
            .read_raw::<u8>()
            .unwrap();
        image::load_from_memory(&bytes)
            .unwrap()
            .save(Path::new(&dir).join("synth_mid.png"))
            .unwrap();
        println!("mid frame {mid}: {:?}", lm.get(&mid));
    }
    // Many distinct colours (textured scene), and the image is neither black nor blown out.
    let mut colours: Vec<[u8; 3]> = img
        .pixels()
        .map(|p| [p[0] >> 3, p[1] >> 3, p[2] >> 3])
        .collect();
    colours.sort_unstable();
    colours.dedup();
    assert!(colours.len() > 300, "{} colours", colours.len());
    let mean: f64 = img
        .pixels()
        .map(|p| f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2]))
        .sum::<f64>()
        / (3.0 * 320.0 * 180.0);
    assert!((50.0..220.0).contains(&mean), "mean brightness {mean}");
}

#[test]
fn sidecar_errors_name_the_file_and_path() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("none.hdf5");
    let e = read_landmarks_sidecar(&missing, "desk", "desk_1")
        .unwrap_err()
        .to_string();
    assert!(e.contains("none.hdf5"), "{e}");
    let bad = dir.path().join("bad.hdf5");
    let w = H5Writer::create(&bad).unwrap();
    w.write("landmarks/desk/desk_1/present", &[2], &[1u8, 0])
        .unwrap();
    w.write("landmarks/desk/desk_1/xy", &[2, 21, 2], &[0f64; 84])
        .unwrap();
    w.finish().unwrap();
    let e = read_landmarks_sidecar(&bad, "desk", "desk_1").unwrap_err();
    assert!(
        matches!(e, SynthError::Format { ref path, .. } if path == "landmarks/desk/desk_1/xy"),
        "{e}"
    );
    let e = read_landmarks_sidecar(&bad, "desk", "desk_2")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("landmarks/desk/desk_2/present") && e.contains("bad.hdf5"),
        "{e}"
    );
    // An output folder that cannot be created is an error, not a panic.
    let file = dir.path().join("file");
    std::fs::write(&file, b"x").unwrap();
    let cfg = SynthConfig {
        preset: SynthPreset::Tiny,
        seed: 1,
        layout: Layout::V1,
        out_dir: file.join("sub"),
    };
    assert!(matches!(generate(&cfg), Err(SynthError::Io { .. })));
}

#[test]
fn the_landmark_cache_fills_from_the_sidecar_and_resumes() {
    use crate::cache::{Cache, LandmarkSource};
    let (_, out) = tiny(Layout::V2);
    let ds = Dataset::open(&out.source).unwrap();
    assert_eq!(out.source.landmarks_sidecar(), out.landmarks);
    let root = tempfile::tempdir().unwrap();
    let cache = Cache::new(root.path());
    let first = vec![TRAIN_SPLIT.to_string()];
    let fill = cache
        .fill_landmarks_from_sidecar(&ds, &out.landmarks, &first)
        .unwrap();
    let train: Vec<_> = out
        .recordings
        .iter()
        .filter(|r| r.split == TRAIN_SPLIT)
        .collect();
    assert_eq!(
        (fill.recordings_written, fill.recordings_cached),
        (train.len(), 0)
    );
    assert_eq!(fill.frames, train.iter().map(|r| r.frames).sum::<usize>());
    assert!(fill.frames_with_hand > 0 && fill.frames_with_hand <= fill.frames);
    let params = LandmarkSource::SyntheticGroundTruth.entry_name();
    for r in &train {
        let cached = cache
            .landmarks(&out.source, &r.scene, &r.recording, &params)
            .unwrap()
            .unwrap();
        let sidecar = read_landmarks_sidecar(&out.landmarks, &r.scene, &r.recording).unwrap();
        assert_eq!(cached.frames, sidecar);
    }
    // Resumed over every split: the training recordings are kept, the rest written.
    let fill = cache
        .fill_landmarks_from_sidecar(&ds, &out.landmarks, &ds.splits())
        .unwrap();
    assert_eq!(fill.recordings_cached, train.len());
    assert_eq!(fill.recordings_written, out.recordings.len() - train.len());
    let missing = root.path().join("elsewhere/landmarks.hdf5");
    let err = cache
        .fill_landmarks_from_sidecar(&ds, &missing, &first)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("elsewhere/landmarks.hdf5") && err.contains("sidecar"),
        "{err}"
    );
}
