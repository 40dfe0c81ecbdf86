//! The full-size network's streaming step (ConvNeXt-Tiny, D = 1024, G = 5120, 224x224, batch 1,
//! random weights, x/y/z heads) on Burn's flex backend and on the kernels (`FastNet`, f32 and
//! bf16): ms per step at a frame after the first, of the backbone alone and of the rest alone
//! (hand MLPs, LSTM, heads, from a computed v_t), and the largest |difference| of the x/y/z
//! scores from Burn's over 8 streamed frames.
//!
//! Run: `cargo bench -p egopat3d-model --bench fast`.

use std::time::Instant;

use burn::tensor::{Device, Distribution, Tensor};
use egopat3d_model::fast::{FastNet, FastState, Precision};
use egopat3d_model::hand::LANDMARK_FEATURES;
use egopat3d_model::head::{Decoder, HeadConfig, Heads};
use egopat3d_model::model::{ModelConfig, StreamState};
use egopat3d_model::output::StepOutput;

mod common;
use common::median_ms;

const SIZE: usize = 224;
const FRAMES: usize = 8;

/// A streamed state of either engine.
#[derive(Clone)]
enum State {
    /// Burn's, in tensors.
    Burn(StreamState),
    /// The kernels', on the host.
    Fast(FastState),
}

impl State {
    /// Burn's state (each runner gets back only the states it made).
    fn burn(state: Option<State>) -> Option<StreamState> {
        state.map(|s| match s {
            State::Burn(s) => s,
            State::Fast(_) => panic!("a kernels state given to the Burn runner"),
        })
    }

    /// The kernels' state.
    fn fast(state: Option<State>) -> Option<FastState> {
        state.map(|s| match s {
            State::Fast(s) => s,
            State::Burn(_) => panic!("a Burn state given to a kernels runner"),
        })
    }
}

/// A step from the previous state, an image (or v_t) and the landmarks.
type Step<'a, const R: usize> =
    Box<dyn Fn(Option<State>, Tensor<R>, Tensor<2>) -> (State, StepOutput) + 'a>;

/// One way of running the step.
struct Runner<'a> {
    name: String,
    /// The whole step from the image.
    step: Step<'a, 4>,
    /// The backbone alone.
    visual: Box<dyn Fn(Tensor<4>) -> Tensor<2> + 'a>,
    /// The rest of the step from v_t.
    rest: Step<'a, 2>,
}

/// The scores of each frame, streamed from the start.
fn stream(step: &Step<4>, frames: &[(Tensor<4>, Tensor<2>)]) -> Vec<StepOutput> {
    let mut state = None;
    frames
        .iter()
        .map(|(image, landmarks)| {
            let (next, out) = step(state.take(), image.clone(), landmarks.clone());
            state = Some(next);
            out
        })
        .collect()
}

/// max |a - b| over all entries.
fn max_abs<const R: usize>(a: &Tensor<R>, b: &Tensor<R>) -> f32 {
    (a.clone() - b.clone()).abs().max().into_scalar::<f32>()
}

/// Over all frames: max |a - b| of the x, y, z scores, that over max |b|, and max |a - b| of
/// the decoded positions (m).
fn difference(a: &[StepOutput], b: &[StepOutput], decoder: &Decoder) -> [f32; 3] {
    let [mut diff, mut scale, mut position] = [0.0f32; 3];
    for (a, b) in a.iter().zip(b) {
        for (s, r) in [(&a.x, &b.x), (&a.y, &b.y), (&a.z, &b.z)] {
            diff = diff.max(max_abs(s, r));
            scale = scale.max(r.clone().abs().max().into_scalar::<f32>());
        }
        position = position.max(max_abs(&a.position(decoder), &b.position(decoder)));
    }
    [diff, diff / scale, position]
}

fn main() {
    let device = Device::flex();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "device flex, {threads} hardware threads, batch 1, {SIZE}x{SIZE}, median of 7 after 2 warm-up runs"
    );
    let head = HeadConfig::new();
    let net = ModelConfig::new()
        .with_heads(Heads::Target)
        .init(&head, &device)
        .expect("the default config is valid");
    let decoder = head.decoder(&device).expect("the default head is valid");
    let frames: Vec<(Tensor<4>, Tensor<2>)> = (0..FRAMES)
        .map(|_| {
            let image = Tensor::random([1, 3, SIZE, SIZE], Distribution::Normal(0.0, 1.0), &device);
            let landmarks = Tensor::random(
                [1, LANDMARK_FEATURES],
                Distribution::Uniform(0.0, 1.0),
                &device,
            );
            (image, landmarks)
        })
        .collect();
    let burn_step: Step<4> = Box::new(|s, i, l| {
        let (s, out) = net
            .step(State::burn(s), i, l, Heads::Target)
            .expect("valid inputs");
        (State::Burn(s), out)
    });
    // Also materializes Burn's lazily initialized parameters before they are packed.
    let reference = stream(&burn_step, &frames);
    let fast = [Precision::F32, Precision::Bf16].map(|precision| {
        let start = Instant::now();
        let fast =
            FastNet::from_model(&net, precision).expect("the default model runs on the kernels");
        let seconds = start.elapsed().as_secs_f64();
        println!("FastNet::from_model {precision:?}: {seconds:.2} s (weights read and packed)");
        fast
    });
    let mut runners = vec![Runner {
        name: "burn (flex)".into(),
        step: burn_step,
        visual: Box::new(|i| net.rgb_backbone.forward(i)),
        rest: Box::new(|s, v, l| {
            let (s, out) = net
                .step_from_visual_feature(State::burn(s), v, l, Heads::Target)
                .expect("valid inputs");
            (State::Burn(s), out)
        }),
    }];
    runners.extend(fast.iter().map(|f| Runner {
        name: format!("fast {:?}", f.precision()),
        step: Box::new(move |s, i, l| {
            let (s, out) = f.step(State::fast(s), i, l).expect("valid inputs");
            (State::Fast(s), out)
        }),
        visual: Box::new(move |i| f.visual(i).expect("valid inputs")),
        rest: Box::new(move |s, v, l| {
            let (s, out) = f
                .step_from_visual_feature(State::fast(s), v, l)
                .expect("valid inputs");
            (State::Fast(s), out)
        }),
    }));

    println!(
        "{:<12} {:>9} {:>12} {:>8}   max |score - burn| (relative), max |position - burn| m",
        "runner", "step ms", "backbone ms", "rest ms"
    );
    for runner in &runners {
        let (image, landmarks) = frames[1].clone();
        let (state, _) = (runner.step)(None, frames[0].0.clone(), frames[0].1.clone());
        let step = median_ms(2, 7, || {
            let (_, out) = (runner.step)(Some(state.clone()), image.clone(), landmarks.clone());
            drop(out.x.into_data());
        });
        let backbone = median_ms(2, 7, || drop((runner.visual)(image.clone()).into_data()));
        let visual = (runner.visual)(image.clone());
        let rest = median_ms(2, 7, || {
            let (_, out) = (runner.rest)(Some(state.clone()), visual.clone(), landmarks.clone());
            drop(out.x.into_data());
        });
        let [diff, relative, position] =
            difference(&stream(&runner.step, &frames), &reference, &decoder);
        println!(
            "{:<12} {step:9.1} {backbone:12.1} {rest:8.1}   {diff:.3e} ({relative:.2e}), {position:.2e}",
            runner.name
        );
    }
}
