//! CONV_2D, DEPTHWISE_CONV_2D and FULLY_CONNECTED lowered onto egopat3d-kernels, with TFLite's
//! SAME / VALID padding and fused activations.

use egopat3d_kernels::{Conv2d, DepthwiseConv2d, Epilogue, Linear, Precision, Rows};
use tract_tflite::tflite::{ActivationFunctionType, Padding};

use super::ctx::{Ctx, PlanError};
use super::pointwise::Post;
use super::{Kernel, Lowered};
use crate::tflite::Options;

/// TFLite's padding along one axis: (before, after, output size). SAME puts the odd pixel after.
pub fn padding(
    cx: &Ctx,
    padding: Padding,
    input: usize,
    kernel: usize,
    stride: usize,
) -> Result<(usize, usize, usize), PlanError> {
    if stride == 0 || kernel == 0 {
        return Err(cx.bad(format!("kernel {kernel}, stride {stride}")));
    }
    match padding {
        Padding::SAME => {
            let out = input.div_ceil(stride);
            let total = ((out - 1) * stride + kernel).saturating_sub(input);
            Ok((total / 2, total - total / 2, out))
        }
        Padding::VALID if input >= kernel => Ok((0, 0, (input - kernel) / stride + 1)),
        Padding::VALID => Err(cx.bad(format!("VALID window {kernel} on {input}"))),
        other => Err(cx.unsupported(format!("padding {other:?}"))),
    }
}

/// A fused activation as a kernel epilogue where the kernel has one, else as a post op.
pub fn activation(
    cx: &Ctx,
    f: ActivationFunctionType,
    has_epilogue: bool,
) -> Result<(Epilogue, Option<Post>), PlanError> {
    Ok(match f {
        ActivationFunctionType::NONE => (Epilogue::None, None),
        ActivationFunctionType::RELU if has_epilogue => (Epilogue::Relu, None),
        ActivationFunctionType::RELU => (Epilogue::None, Some(Post::Clamp(0.0, f32::INFINITY))),
        ActivationFunctionType::RELU6 if has_epilogue => (clamp(0.0, 6.0), None),
        ActivationFunctionType::RELU6 => (Epilogue::None, Some(Post::Clamp(0.0, 6.0))),
        ActivationFunctionType::RELU_N1_TO_1 if has_epilogue => (clamp(-1.0, 1.0), None),
        ActivationFunctionType::RELU_N1_TO_1 => (Epilogue::None, Some(Post::Clamp(-1.0, 1.0))),
        other => return Err(cx.unsupported(format!("fused activation {other:?}"))),
    })
}

/// The clamp epilogue.
fn clamp(min: f32, max: f32) -> Epilogue {
    Epilogue::Clamp { min, max }
}

/// TFLite's output-major weights `[N, K...]` as `[K..., N]` (the kernels' layout).
fn outputs_last(w: &[f32], n: usize) -> Vec<f32> {
    let k = w.len() / n.max(1);
    (0..k * n).map(|i| w[(i % n) * k + i / n]).collect()
}

/// The bias (input 2) as `n` floats.
fn bias(cx: &Ctx, n: usize) -> Result<Vec<f32>, PlanError> {
    let b = cx.f32s(cx.input(2)?)?;
    if b.len() != n {
        return Err(cx.bad(format!("bias of {} values, expected {n}", b.len())));
    }
    Ok(b)
}

/// The window geometry shared by the convolutions: (input NHWC, per-axis padding and output).
struct Geometry {
    input: [usize; 4],
    pads: [usize; 4],
    output: [usize; 2],
}

fn geometry(
    cx: &Ctx,
    pad: Padding,
    kernel: [usize; 2],
    stride: [i32; 2],
    dilation: [i32; 2],
) -> Result<Geometry, PlanError> {
    if dilation != [1, 1] {
        return Err(cx.unsupported(format!("with dilation {dilation:?}")));
    }
    let input = cx.shape4(cx.activation(cx.input(0)?)?)?;
    let [sh, sw] = stride.map(|s| s.max(0) as usize);
    let (top, bottom, oh) = padding(cx, pad, input[1], kernel[0], sh)?;
    let (left, right, ow) = padding(cx, pad, input[2], kernel[1], sw)?;
    Ok(Geometry {
        input,
        pads: [top, left, bottom, right],
        output: [oh, ow],
    })
}

/// CONV_2D: weights [Cout, kh, kw, Cin]; a 1x1 stride-1 convolution is one [Cin, Cout] product.
pub fn conv2d(cx: &Ctx) -> Result<Lowered, PlanError> {
    let Options::Conv2D(o) = &cx.op.options else {
        return Err(cx.bad("without Conv2D options"));
    };
    let w_t = cx.input(1)?;
    let [cout, kh, kw, cin] = cx.shape4(w_t)?;
    let w = cx.f32s(w_t)?;
    let b = bias(cx, cout)?;
    let geo = geometry(
        cx,
        o.padding,
        [kh, kw],
        [o.stride_h, o.stride_w],
        [o.dilation_h_factor, o.dilation_w_factor],
    )?;
    let [n, h, wd, c] = geo.input;
    if c != cin {
        return Err(cx.bad(format!("input has {c} channels, weights {cin}")));
    }
    let [oh, ow] = geo.output;
    cx.check_shape(cx.output()?, &[n, oh, ow, cout])?;
    let (epilogue, post) = activation(cx, o.fused_activation_function, true)?;
    let what = format!("op{}", cx.index);
    // [Cout, kh, kw, Cin] -> [kh, kw, Cin, Cout] (for 1x1: [Cin, Cout]).
    let hwio = outputs_last(&w, cout);
    let kernel = if [kh, kw, oh, ow] == [1, 1, h, wd] {
        let rows = n * h * wd;
        let linear = Linear::new(
            &what,
            hwio,
            Some(&b),
            [cin, cout],
            Precision::F32,
            Rows::of(rows),
        )
        .map_err(|e| cx.bad(e))?;
        Kernel::Linear {
            linear,
            rows,
            epilogue,
        }
    } else {
        let conv = Conv2d::new(
            &what,
            hwio,
            Some(&b),
            cin,
            cout,
            [kh, kw],
            [o.stride_h as usize, o.stride_w as usize],
            geo.pads,
            Precision::F32,
        )
        .map_err(|e| cx.bad(e))?;
        Kernel::Conv {
            conv,
            input: [n, h, wd],
            epilogue,
            cols: Vec::new(),
        }
    };
    Ok(Lowered {
        kernel,
        inputs: vec![cx.input(0)?],
        posts: post.into_iter().collect(),
    })
}

/// DEPTHWISE_CONV_2D with depth multiplier 1: weights [1, kh, kw, C].
pub fn depthwise(cx: &Ctx) -> Result<Lowered, PlanError> {
    let Options::DepthwiseConv2D(o) = &cx.op.options else {
        return Err(cx.bad("without DepthwiseConv2D options"));
    };
    let w_t = cx.input(1)?;
    let [one, kh, kw, cw] = cx.shape4(w_t)?;
    let geo = geometry(
        cx,
        o.padding,
        [kh, kw],
        [o.stride_h, o.stride_w],
        [o.dilation_h_factor, o.dilation_w_factor],
    )?;
    let [n, h, wd, c] = geo.input;
    if one != 1 || cw != c || o.depth_multiplier > 1 {
        return Err(cx.unsupported(format!(
            "with weights [{one}, {kh}, {kw}, {cw}] on {c} channels (depth multiplier {})",
            o.depth_multiplier
        )));
    }
    let [oh, ow] = geo.output;
    cx.check_shape(cx.output()?, &[n, oh, ow, c])?;
    let (epilogue, post) = activation(cx, o.fused_activation_function, true)?;
    let conv = DepthwiseConv2d::new(
        &format!("op{}", cx.index),
        &cx.f32s(w_t)?,
        Some(&bias(cx, c)?),
        c,
        [kh, kw],
        [o.stride_h as usize, o.stride_w as usize],
        geo.pads,
    )
    .map_err(|e| cx.bad(e))?;
    Ok(Lowered {
        kernel: Kernel::Depthwise {
            conv,
            input: [n, h, wd],
            epilogue,
        },
        inputs: vec![cx.input(0)?],
        posts: post.into_iter().collect(),
    })
}

/// FULLY_CONNECTED with DEFAULT weights [N, K]: rows of K inputs times the transposed weights.
pub fn fully_connected(cx: &Ctx) -> Result<Lowered, PlanError> {
    let Options::FullyConnected(o) = &cx.op.options else {
        return Err(cx.bad("without FullyConnected options"));
    };
    if o.weights_format.0 != 0 {
        return Err(cx.unsupported(format!("weights format {:?}", o.weights_format)));
    }
    let x = cx.activation(cx.input(0)?)?;
    let w_t = cx.input(1)?;
    let &[nout, k] = cx.shape(w_t).as_slice() else {
        return Err(cx.bad("weights of rank other than 2"));
    };
    let elements = cx.g.tensors[x].elements();
    if k == 0 || !elements.is_multiple_of(k) {
        return Err(cx.bad(format!("{elements} inputs are not rows of {k}")));
    }
    let rows = elements / k;
    let out = cx.output()?;
    if cx.g.tensors[out].elements() != rows * nout {
        return Err(cx.bad(format!(
            "output {:?}, the operator gives {rows} x {nout}",
            cx.shape(out)
        )));
    }
    let wt = outputs_last(&cx.f32s(w_t)?, nout);
    let (epilogue, post) = activation(cx, o.fused_activation_function, true)?;
    let linear = Linear::new(
        &format!("op{}", cx.index),
        wt,
        Some(&bias(cx, nout)?),
        [k, nout],
        Precision::F32,
        Rows::of(rows),
    )
    .map_err(|e| cx.bad(e))?;
    Ok(Lowered {
        kernel: Kernel::Linear {
            linear,
            rows,
            epilogue,
        },
        inputs: vec![x],
        posts: post.into_iter().collect(),
    })
}
