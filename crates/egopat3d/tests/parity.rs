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
fn streamed_equals_tested(
    fx: &mut common::Fixture,
    engine: Engine,
    precision: InferencePrecision,
) -> Vec<[f64; 3]> {
    fx.config.inference = InferenceSection { engine, precision };
    let (dataset, cache, device) = (fx.dataset(), fx.cache(), Device::flex());
    let out = fx
        .dir
        .path()
        .join(format!("results-{engine:?}-{precision:?}"));
    let options = TestOptions {
        checkpoint: fx.run.clone(),
        split: "annotest".into(),
        out: out.clone(),
        no_post: false,
        overwrite: false,
        progress: false,
    };
    test(&fx.config, &dataset, &cache, &options, &device).unwrap();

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
    // f32 kernels: Burn's numbers to rounding; bf16: ~3 significant digits of the head scores.
    assert!(
        most(&burn, &kernels) < 1e-4,
        "kernels f32 vs burn: {}",
        most(&burn, &kernels)
    );
    assert!(
        most(&burn, &bf16) < 2e-2,
        "kernels bf16 vs burn: {}",
        most(&burn, &bf16)
    );
}
