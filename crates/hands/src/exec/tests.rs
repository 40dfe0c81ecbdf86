//! The executor on small graphs built by hand, against values worked out by hand: TFLite's
//! asymmetric SAME padding, fused PRELU, a standalone ADD with RELU6, both RESIZE_BILINEAR modes;
//! and the errors for an unsupported operator, a wrong tensor shape and a wrong input length.

use tract_tflite::tflite::{
    ActivationFunctionType, AddOptionsArgs, BuiltinOperator, Conv2DOptionsArgs, Padding,
    ResizeBilinearOptionsArgs, TensorType,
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
    let conv = Options::Conv2D(Conv2DOptionsArgs {
        padding: Padding::SAME,
        stride_w: 2,
        stride_h: 2,
        fused_activation_function: ActivationFunctionType::NONE,
        dilation_w_factor: 1,
        dilation_h_factor: 1,
    });
    g.ops = vec![
        op(BuiltinOperator::CONV_2D, &[0, 1, 2], 3, conv),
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
