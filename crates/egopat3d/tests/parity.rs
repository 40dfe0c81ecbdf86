//! Done-when of the online predictor: streaming a synthetic clip frame by frame gives the points
//! `egopat3d test` writes for that clip (+ post-processing) to 1e-6, with each inference engine
//! (Burn's whole-clip forward; the kernels' streaming step, f32 and bf16); and the engines agree.

#[path = "../../online/tests/common/mod.rs"]
mod common;

use burn::prelude::*;
use egopat3d_eval::{list_clips, read_clip};
use egopat3d_online::{Frame, FrameSource, Predictor, PredictorOptions, StreamId};
use egopat3d_runtime::config::{Engine, InferencePrecision, InferenceSection};
use egopat3d_train::{TestOptions, test};

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt()
}

/// Streams the longest annotest clip through the predictor and checks it against the tester's
/// result folder (both run by `config.inference`); returns the streamed points.
/// `egopat3d test` of the fixture's checkpoint on annotest into the fixture's folder `name`.
fn test_annotest(fx: &common::Fixture, name: &str) -> std::path::PathBuf {
    let out = fx.dir.path().join(name);
    let options = TestOptions {
        checkpoint: fx.run.clone(),
        split: "annotest".into(),
        out: out.clone(),
        no_post: false,
        overwrite: false,
        progress: false,
        ..Default::default()
    };
    test(
        &fx.config,
        &fx.dataset(),
        &fx.cache(),
        &options,
        &Device::flex(),
    )
    .unwrap();
    out
}

fn streamed_equals_tested(
    fx: &mut common::Fixture,
    engine: Engine,
    precision: InferencePrecision,
) -> Vec<[f64; 3]> {
    fx.config.inference = InferenceSection { engine, precision };
    let (dataset, cache, device) = (fx.dataset(), fx.cache(), Device::flex());
    let out = test_annotest(fx, &format!("results-{engine:?}-{precision:?}"));

    // The longest clip, so the post-processing's blending (after the warm-up) is exercised.
    let clips = dataset.clips("annotest").unwrap().clips;
    let (index, clip) = clips
        .iter()
        .enumerate()
        .max_by_key(|(_, c)| c.len())
        .unwrap();
    assert!(clip.len() > 3, "clip of {} frames", clip.len());
    let files = list_clips(&out)
        .unwrap()
        .into_iter()
        .find(|f| f.scene == clip.scene && f.recording == clip.recording && f.start == clip.start)
        .unwrap();
    let (tested, truth) = read_clip(&files).unwrap();

    let mut predictor =
        Predictor::from_checkpoint(&fx.config, &fx.run, PredictorOptions::default(), &device)
            .unwrap();
    let source =
        FrameSource::dataset_clip(&fx.config, fx.dataset(), &cache, "annotest", index).unwrap();
    assert_eq!(source.len(), tested.len());
    let mut blended = 0;
    let mut streamed_points = Vec::new();
    for i in 0..source.len() {
        let frame = source.frame(i).unwrap();
        let gt = frame.ground_truth.unwrap();
        let input = Frame {
            image: frame.image,
            landmarks: frame.landmarks,
            index: None,
        };
        let p = predictor.predict(StreamId(7), input).unwrap();
        assert_eq!(p.frame, i);
        for c in 0..3 {
            assert!(
                (gt[c] - truth[i][c]).abs() < 1e-9,
                "ground truth of frame {i}"
            );
            assert!(
                (p.target[c] - tested[i][c]).abs() < 1e-6,
                "frame {i}: streamed {:?} vs tested {:?}",
                p.target,
                tested[i]
            );
        }
        let (streamed, written) = (distance(p.target, gt), distance(tested[i], truth[i]));
        assert!(
            (streamed - written).abs() < 1e-6,
            "frame {i} error {streamed} vs {written}"
        );
        blended += usize::from(p.target != p.raw);
        streamed_points.push(p.target);
        assert!((0.0..=1.0).contains(&p.confidence));
    }
    assert!(blended > 0, "post-processing never moved a point");
    streamed_points
}

#[test]
fn streamed_predictions_match_the_tester_to_1e_6_with_each_engine() {
    let mut fx = common::fixture(&[]);
    let burn = streamed_equals_tested(&mut fx, Engine::Burn, InferencePrecision::F32);
    let kernels = streamed_equals_tested(&mut fx, Engine::Kernels, InferencePrecision::F32);
    let bf16 = streamed_equals_tested(&mut fx, Engine::Kernels, InferencePrecision::Bf16);
    let most = |a: &[[f64; 3]], b: &[[f64; 3]]| {
        a.iter()
            .zip(b)
            .map(|(p, q)| distance(*p, *q))
            .fold(0.0, f64::max)
    };
    // f32 kernels: Burn's numbers to rounding.
    assert!(
        most(&burn, &kernels) < 1e-4,
        "kernels f32 vs burn: {}",
        most(&burn, &kernels)
    );
    // bf16: ~3 significant digits of the head scores. The decode keeps the bins above half the
    // best score, a step: a bin that bf16's rounding carries across it moves that frame's point
    // by centimetres on this untrained model (one frame of 46 here, 4.1 cm; the others under
    // 0.8 mm). So: nearly every frame within a millimetre, none beyond 5 cm.
    let mut moved: Vec<f64> = burn
        .iter()
        .zip(&bf16)
        .map(|(p, q)| distance(*p, *q))
        .collect();
    moved.sort_by(f64::total_cmp);
    let (p95, largest) = (moved[moved.len() * 95 / 100], moved[moved.len() - 1]);
    assert!(
        p95 < 1e-3 && largest < 5e-2,
        "kernels bf16 vs burn: 95th percentile {p95} m, largest {largest} m"
    );
}

/// Every `.txt` file under `dir`, relative to it, sorted.
fn result_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    fn walk(dir: &std::path::Path, root: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, root, out);
            } else if path.extension().is_some_and(|e| e == "txt") {
                out.push(path.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

/// The numbers of a result file, row by row.
fn rows(path: &std::path::Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            l.split(|c: char| c == ',' || c.is_whitespace())
                .filter(|v| !v.is_empty())
                .map(|v| {
                    v.parse()
                        .unwrap_or_else(|e| panic!("{}: `{v}`: {e}", path.display()))
                })
                .collect()
        })
        .collect()
}

#[test]
fn test_writes_the_result_folder_committed_for_its_fixture() {
    // `tests/fixtures/result-folder`: what `egopat3d test` wrote for this fixture (synth tiny
    // seed 5, the tiny-width default preset, a random-init checkpoint, the kernels engine in
    // f32). First written at 2ebe124, before the configs, checkpoints and engines moved to the
    // runtime crate, and matched to 1e-6 m by every commit since; written again when the
    // generator's hand speed was capped (MAX_HAND_SPEED), which changes the synthetic set. The
    // same files, the same rows, the same points to 1e-6 m.
    let fx = common::fixture(&[]);
    let out = test_annotest(&fx, "results");
    let before =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/result-folder");
    let files = result_files(&before);
    assert_eq!(files.len(), 22, "the committed folder");
    assert_eq!(result_files(&out), files, "the same clip files");
    let mut worst = 0.0f64;
    for file in &files {
        let (old, new) = (rows(&before.join(file)), rows(&out.join(file)));
        assert_eq!(old.len(), new.len(), "{}: rows", file.display());
        for (a, b) in old.iter().zip(&new) {
            assert_eq!(a.len(), b.len(), "{}: columns", file.display());
            for (x, y) in a.iter().zip(b) {
                worst = worst.max((x - y).abs());
            }
        }
    }
    assert!(worst < 1e-6, "largest difference {worst} m");
}
