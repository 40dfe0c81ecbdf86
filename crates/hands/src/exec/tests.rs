//! The executor on small graphs built by hand, against values worked out by hand: TFLite's
//! asymmetric SAME padding, fused PRELU, a standalone ADD with RELU6, both RESIZE_BILINEAR modes;
//! a 1x1 expansion and depthwise conv run band by band against plain f64 loops; and the errors for
//! an unsupported operator, a wrong tensor shape and a wrong input length.

use tract_tflite::tflite::{
    ActivationFunctionType, AddOptionsArgs, BuiltinOperator, Conv2DOptionsArgs,
    DepthwiseConv2DOptionsArgs, Padding, ResizeBilinearOptionsArgs, TensorType,
};

use super::{Executor, PlanError};
use crate::engine::{Engine, EngineOptions, Network};
use crate::error::HandsError;
use crate::tflite::{self, Graph, OpDef, Options};

fn floats(v: &[f32]) -> Option<Vec<u8>> {
    Some(v.iter().flat_map(|x| x.to_le_bytes()).collect())
}

/// A graph with tensor 0 the input of `input` shape and the given output tensor.
fn graph(input: &[i32], output: i32) -> Graph {
    let mut g = Graph {
        tensors: Vec::new(),
        ops: Vec::new(),
        inputs: vec![0],
        outputs: vec![output],
    };
    g.add_tensor("input".into(), input.to_vec(), TensorType::FLOAT32, None);
    g
}

fn op(code: BuiltinOperator, inputs: &[i32], output: i32, options: Options) -> OpDef {
    OpDef {
        code,
        inputs: inputs.to_vec(),
        outputs: vec![output],
        options,
    }
}

fn run(g: &Graph, input: &[f32]) -> Vec<f32> {
    let mut exec = Executor::new(g).unwrap();
    exec.run(input).remove(0)
}

/// CONV_2D options: SAME padding, `stride` both ways, `activation` fused, no dilation.
fn conv_options(stride: i32, activation: ActivationFunctionType) -> Options {
    Options::Conv2D(Conv2DOptionsArgs {
        padding: Padding::SAME,
        stride_w: stride,
        stride_h: stride,
        fused_activation_function: activation,
        dilation_w_factor: 1,
        dilation_h_factor: 1,
    })
}

/// A 2x2 stride-2 SAME convolution (all-one weights, bias -10) of a 3x3 image holding 1..9, then
/// PRELU with slope 0.5. SAME pads 1 pixel after (bottom, right), none before.
fn conv_prelu(out_channels: i32) -> Graph {
    let mut g = graph(&[1, 3, 3, 1], 4);
    g.add_tensor(
        "w".into(),
        vec![1, 2, 2, 1],
        TensorType::FLOAT32,
        floats(&[1.0; 4]),
    );
    g.add_tensor("b".into(), vec![1], TensorType::FLOAT32, floats(&[-10.0]));
    g.add_tensor(
        "conv".into(),
        vec![1, 2, 2, out_channels],
        TensorType::FLOAT32,
        None,
    );
    g.add_tensor("prelu".into(), vec![1, 2, 2, 1], TensorType::FLOAT32, None);
    g.add_tensor(
        "alpha".into(),
        vec![1, 1, 1],
        TensorType::FLOAT32,
        floats(&[0.5]),
    );
    g.ops = vec![
        op(
            BuiltinOperator::CONV_2D,
            &[0, 1, 2],
            3,
            conv_options(2, ActivationFunctionType::NONE),
        ),
        op(BuiltinOperator::PRELU, &[3, 5], 4, Options::None),
    ];
    g
}

#[test]
fn same_padding_puts_the_odd_pixel_after_and_prelu_fuses() {
    let image: Vec<f32> = (1..=9).map(|v| v as f32).collect();
    // Windows: {1,2,4,5} = 12, {3,6} = 9, {7,8} = 15, {9} = 9; minus 10; PRELU halves negatives.
    assert_eq!(run(&conv_prelu(1), &image), [2.0, -0.5, 5.0, -0.5]);
    assert_eq!(Executor::new(&conv_prelu(1)).unwrap().steps.len(), 1);
}

/// Deterministic values in [-1, 1).
fn values(len: usize, seed: usize) -> Vec<f32> {
    (0..len)
        .map(|i| (((i * 7919 + seed * 104_729) % 2001) as f32 - 1000.0) / 1000.0)
        .collect()
}

/// A 1x1 CONV_2D (8 -> 160 channels, RELU6) on a 48x40 image, then a `k`x`k` stride-`s` SAME
/// DEPTHWISE_CONV_2D (RELU): the expanded tensor is 1.2 MB, so the pair runs band by band.
fn expand_depthwise(k: usize, s: usize) -> (Graph, [usize; 4]) {
    let (h, w, cin, c): (usize, usize, usize, usize) = (48, 40, 8, 160);
    let (oh, ow) = (h.div_ceil(s), w.div_ceil(s));
    let mut g = graph(&[1, h as i32, w as i32, cin as i32], 5);
    let dims = |v: &[usize]| v.iter().map(|&d| d as i32).collect::<Vec<_>>();
    g.add_tensor(
        "w1".into(),
        dims(&[c, 1, 1, cin]),
        TensorType::FLOAT32,
        floats(&values(c * cin, 1)),
    );
    g.add_tensor(
        "b1".into(),
        dims(&[c]),
        TensorType::FLOAT32,
        floats(&values(c, 2)),
    );
    g.add_tensor(
        "expanded".into(),
        dims(&[1, h, w, c]),
        TensorType::FLOAT32,
        None,
    );
    g.add_tensor(
        "w2".into(),
        dims(&[1, k, k, c]),
        TensorType::FLOAT32,
        floats(&values(k * k * c, 3)),
    );
    g.add_tensor(
        "out".into(),
        dims(&[1, oh, ow, c]),
        TensorType::FLOAT32,
        None,
    );
    g.add_tensor(
        "b2".into(),
        dims(&[c]),
        TensorType::FLOAT32,
        floats(&values(c, 4)),
    );
    let conv = conv_options(1, ActivationFunctionType::RELU6);
    let depthwise = Options::DepthwiseConv2D(DepthwiseConv2DOptionsArgs {
        padding: Padding::SAME,
        stride_w: s as i32,
        stride_h: s as i32,
        depth_multiplier: 1,
        fused_activation_function: ActivationFunctionType::RELU,
        dilation_w_factor: 1,
        dilation_h_factor: 1,
    });
    g.ops = vec![
        op(BuiltinOperator::CONV_2D, &[0, 1, 2], 3, conv),
        op(BuiltinOperator::DEPTHWISE_CONV_2D, &[3, 4, 6], 5, depthwise),
    ];
    (g, [h, w, cin, c])
}

/// The same pair in f64 loops (TFLite SAME: the odd padding pixel after).
fn expand_depthwise_reference(
    x: &[f32],
    [h, w, cin, c]: [usize; 4],
    k: usize,
    s: usize,
) -> Vec<f64> {
    let (w1, b1, w2, b2) = (
        values(c * cin, 1),
        values(c, 2),
        values(k * k * c, 3),
        values(c, 4),
    );
    let mut mid = vec![0.0f64; h * w * c];
    for p in 0..h * w {
        for o in 0..c {
            let sum: f64 = (0..cin)
                .map(|i| f64::from(x[p * cin + i]) * f64::from(w1[o * cin + i]))
                .sum::<f64>()
                + f64::from(b1[o]);
            mid[p * c + o] = sum.clamp(0.0, 6.0);
        }
    }
    let (oh, ow) = (h.div_ceil(s), w.div_ceil(s));
    let pad = |size: usize, out: usize| ((out - 1) * s + k).saturating_sub(size) / 2;
    let (top, left) = (pad(h, oh), pad(w, ow));
    let mut out = Vec::with_capacity(oh * ow * c);
    for oy in 0..oh {
        for ox in 0..ow {
            for ch in 0..c {
                let mut sum = f64::from(b2[ch]);
                for ky in 0..k {
                    for kx in 0..k {
                        let (iy, ix) = (
                            (oy * s + ky) as isize - top as isize,
                            (ox * s + kx) as isize - left as isize,
                        );
                        if iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < w {
                            sum += mid[(iy as usize * w + ix as usize) * c + ch]
                                * f64::from(w2[(ky * k + kx) * c + ch]);
                        }
                    }
                }
                out.push(sum.max(0.0));
            }
        }
    }
    out
}

#[test]
fn expansion_and_depthwise_run_band_by_band() {
    for (k, s) in [(3, 2), (5, 1), (3, 1)] {
        let (g, dims) = expand_depthwise(k, s);
        let mut exec = Executor::new(&g).unwrap();
        assert_eq!(exec.steps.len(), 1, "k{k} s{s}: one fused step");
        let x = values(dims[0] * dims[1] * dims[2], 5);
        let got = exec.run(&x).remove(0);
        let want = expand_depthwise_reference(&x, dims, k, s);
        assert_eq!(got.len(), want.len());
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(
                (f64::from(*g) - w).abs() <= 1e-4 * (1.0 + w.abs()),
                "k{k} s{s} at {i}: {g} vs {w}"
            );
        }
    }
}

#[test]
fn unfused_add_with_relu6() {
    let mut g = graph(&[1, 1, 1, 4], 1);
    g.add_tensor("sum".into(), vec![1, 1, 1, 4], TensorType::FLOAT32, None);
    let add = Options::Add(AddOptionsArgs {
        fused_activation_function: ActivationFunctionType::RELU6,
        pot_scale_int16: false,
    });
    g.ops = vec![op(BuiltinOperator::ADD, &[0, 0], 1, add)];
    assert_eq!(run(&g, &[1.0, 2.0, -3.0, 4.0]), [2.0, 4.0, 0.0, 6.0]);
}

fn resize(align_corners: bool, half_pixel_centers: bool) -> Vec<f32> {
    let mut g = graph(&[1, 1, 2, 1], 2);
    let size = Some([1i32, 4].iter().flat_map(|v| v.to_le_bytes()).collect());
    g.add_tensor("size".into(), vec![2], TensorType::INT32, size);
    g.add_tensor(
        "resized".into(),
        vec![1, 1, 4, 1],
        TensorType::FLOAT32,
        None,
    );
    let options = Options::ResizeBilinear(ResizeBilinearOptionsArgs {
        align_corners,
        half_pixel_centers,
    });
    g.ops = vec![op(BuiltinOperator::RESIZE_BILINEAR, &[0, 1], 2, options)];
    run(&g, &[0.0, 4.0])
}

#[test]
fn resize_bilinear_follows_tflite_sampling() {
    // Half-pixel centres sample at -0.25, 0.25, 0.75, 1.25 (clamped to the edge pixels).
    assert_eq!(resize(false, true), [0.0, 1.0, 3.0, 4.0]);
    // Align corners samples at 0, 1/3, 2/3, 1.
    let got = resize(true, false);
    let expected = [0.0, 4.0 / 3.0, 8.0 / 3.0, 4.0];
    assert!(
        got.iter().zip(expected).all(|(g, e)| (g - e).abs() < 1e-6),
        "{got:?}"
    );
    // Neither: 0, 0.5, 1, 1.5.
    assert_eq!(resize(false, false), [0.0, 2.0, 4.0, 4.0]);
}

fn load_native(
    g: &Graph,
    dir: &std::path::Path,
) -> (std::path::PathBuf, Result<Network, HandsError>) {
    let path = dir.join("model.tflite");
    std::fs::write(&path, tflite::write(g)).unwrap();
    let options = EngineOptions {
        engine: Engine::Native,
        threads: 1,
    };
    let net = Network::load_with(&path, "test", [1, 3, 3, 1], &[4], options);
    (path, net)
}

#[test]
fn unsupported_ops_and_wrong_shapes_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();

    let mut square = conv_prelu(1);
    square.ops[1].code = BuiltinOperator::SQUARE;
    assert!(matches!(
        Executor::new(&square),
        Err(PlanError::Unsupported { index: 1, ref op }) if op.starts_with("SQUARE")
    ));
    let (path, net) = load_native(&square, dir.path());
    let err = net.err().expect("SQUARE must be refused");
    let text = err.to_string();
    assert!(
        matches!(err, HandsError::UnsupportedOp { index: 1, .. }),
        "{text}"
    );
    assert!(
        text.contains("SQUARE") && text.contains(&path.display().to_string()),
        "{text}"
    );

    // The convolution's output declared with 2 channels where the weights give 1.
    let (_, net) = load_native(&conv_prelu(2), dir.path());
    let err = net.err().expect("wrong shape must be refused");
    assert!(
        matches!(err, HandsError::BadModel { .. }) && err.to_string().contains("[1, 2, 2, 2]"),
        "{err}"
    );

    let (_, net) = load_native(&conv_prelu(1), dir.path());
    let mut net = net.unwrap();
    assert_eq!(
        net.run(vec![1.0; 9]).unwrap(),
        [vec![-6.0 * 0.5, -8.0 * 0.5, -8.0 * 0.5, -9.0 * 0.5]]
    );
    assert!(matches!(
        net.run(vec![1.0; 8]),
        Err(HandsError::Inference { .. })
    ));
}
