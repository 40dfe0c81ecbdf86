//! Lowers a graph's operators, in order, to executor steps, fusing elementwise ops (ADD, PRELU,
//! LOGISTIC, RESHAPE) into the step that produces their input when nothing else reads it.

use tract_tflite::tflite::BuiltinOperator;

use super::conv::{activation, conv2d, depthwise, fully_connected, padding};
use super::ctx::{Ctx, PlanError};
use super::expand::{ExpandDepthwise, FUSE_MIN_BYTES};
use super::layout::{Concat, MaxPool, Mean, Pad, Resize, Window};
use super::pointwise::{self, Post};
use super::{FusedPosts, Kernel, Lowered, Step};
use crate::tflite::{Graph, Options};
use egopat3d_kernels::AlignedBuf;

/// The elementwise ops a producer can absorb: which input positions can be the main one.
fn main_positions(code: BuiltinOperator) -> &'static [usize] {
    match code {
        BuiltinOperator::ADD => &[0, 1],
        BuiltinOperator::PRELU | BuiltinOperator::LOGISTIC | BuiltinOperator::RESHAPE => &[0],
        _ => &[],
    }
}

/// The post ops of an elementwise op whose input `main` is already in the output buffer.
fn pointwise(cx: &Ctx, main: usize) -> Result<Vec<Post>, PlanError> {
    let x = cx.activation(cx.input(main)?)?;
    let shape = cx.shape(x);
    let out = cx.output()?;
    if cx.op.code == BuiltinOperator::RESHAPE {
        if cx.g.tensors[out].elements() != cx.g.tensors[x].elements() {
            return Err(cx.bad(format!("reshape of {shape:?} to {:?}", cx.shape(out))));
        }
        return Ok(Vec::new());
    }
    cx.check_shape(out, &shape)?;
    match cx.op.code {
        BuiltinOperator::ADD => {
            let Options::Add(o) = &cx.op.options else {
                return Err(cx.bad("without Add options"));
            };
            let other = cx.activation(cx.input(1 - main)?)?;
            if cx.shape(other) != shape {
                return Err(cx.unsupported(format!(
                    "of shapes {shape:?} and {:?} (only equal shapes)",
                    cx.shape(other)
                )));
            }
            let (_, clamp) = activation(cx, o.fused_activation_function, false)?;
            Ok(std::iter::once(Post::Add(other)).chain(clamp).collect())
        }
        BuiltinOperator::PRELU => {
            let alpha = cx.f32s(cx.input(1)?)?;
            if shape.last() != Some(&alpha.len()) {
                return Err(cx.unsupported(format!(
                    "with {} slopes on {shape:?} (only per-channel slopes)",
                    alpha.len()
                )));
            }
            Ok(vec![Post::Prelu(alpha)])
        }
        _ => Ok(vec![Post::Logistic]),
    }
}

fn pad(cx: &Ctx) -> Result<Lowered, PlanError> {
    let x = cx.activation(cx.input(0)?)?;
    let input = cx.shape4(x)?;
    let pads = cx.i32s(cx.input(1)?)?;
    if pads.len() != 8 || pads.iter().any(|&p| p < 0) {
        return Err(cx.bad(format!("paddings {pads:?}, expected 4 x 2 non-negative")));
    }
    let before = std::array::from_fn(|i| pads[2 * i] as usize);
    let output = std::array::from_fn(|i| input[i] + before[i] + pads[2 * i + 1] as usize);
    cx.check_shape(cx.output()?, &output)?;
    Ok(Lowered::plain(
        Kernel::Pad(Pad {
            input,
            before,
            output,
        }),
        vec![x],
    ))
}

fn concat(cx: &Ctx) -> Result<Lowered, PlanError> {
    let Options::Concatenation(o) = &cx.op.options else {
        return Err(cx.bad("without Concatenation options"));
    };
    let out = cx.output()?;
    let out_shape = cx.shape(out);
    let rank = out_shape.len() as i32;
    let axis = if o.axis < 0 { o.axis + rank } else { o.axis };
    if !(0..rank).contains(&axis) {
        return Err(cx.bad(format!("axis {} of rank {rank}", o.axis)));
    }
    let axis = axis as usize;
    let inputs = (0..cx.op.inputs.len())
        .map(|i| cx.activation(cx.input(i)?))
        .collect::<Result<Vec<_>, _>>()?;
    let mut expected = out_shape.clone();
    expected[axis] = 0;
    for &t in &inputs {
        let s = cx.shape(t);
        if s.len() != out_shape.len() || (0..s.len()).any(|d| d != axis && s[d] != out_shape[d]) {
            return Err(cx.bad(format!("input {s:?} does not fit output {out_shape:?}")));
        }
        expected[axis] += s[axis];
    }
    cx.check_shape(out, &expected)?;
    let (_, clamp) = activation(cx, o.fused_activation_function, false)?;
    let chunks = inputs
        .iter()
        .map(|&t| cx.shape(t)[axis..].iter().product())
        .collect();
    Ok(Lowered {
        kernel: Kernel::Concat(Concat {
            outer: out_shape[..axis].iter().product(),
            chunks,
        }),
        inputs,
        posts: clamp.into_iter().collect(),
    })
}

fn max_pool(cx: &Ctx) -> Result<Lowered, PlanError> {
    let Options::Pool2D(o) = &cx.op.options else {
        return Err(cx.bad("without Pool2D options"));
    };
    let x = cx.activation(cx.input(0)?)?;
    let input = cx.shape4(x)?;
    let kernel = [o.filter_height, o.filter_width].map(|k| k.max(0) as usize);
    let stride = [o.stride_h, o.stride_w].map(|s| s.max(0) as usize);
    let (top, _, oh) = padding(cx, o.padding, input[1], kernel[0], stride[0])?;
    let (left, _, ow) = padding(cx, o.padding, input[2], kernel[1], stride[1])?;
    cx.check_shape(cx.output()?, &[input[0], oh, ow, input[3]])?;
    let (_, clamp) = activation(cx, o.fused_activation_function, false)?;
    Ok(Lowered {
        kernel: Kernel::MaxPool(MaxPool(Window {
            input,
            kernel,
            stride,
            pad: [top, left],
            output: [oh, ow],
        })),
        inputs: vec![x],
        posts: clamp.into_iter().collect(),
    })
}

fn mean(cx: &Ctx) -> Result<Lowered, PlanError> {
    let x = cx.activation(cx.input(0)?)?;
    let [n, h, w, c] = cx.shape4(x)?;
    let mut axes = cx.i32s(cx.input(1)?)?;
    axes.sort_unstable();
    if axes != [1, 2] {
        return Err(cx.unsupported(format!("over axes {axes:?} (only the spatial axes [1, 2])")));
    }
    let out = cx.output()?;
    if cx.g.tensors[out].elements() != n * c {
        return Err(cx.bad(format!(
            "output {:?} for input [{n}, {h}, {w}, {c}]",
            cx.shape(out)
        )));
    }
    Ok(Lowered::plain(
        Kernel::Mean(Mean {
            spatial: h * w,
            channels: c,
        }),
        vec![x],
    ))
}

fn resize(cx: &Ctx) -> Result<Lowered, PlanError> {
    let Options::ResizeBilinear(o) = &cx.op.options else {
        return Err(cx.bad("without ResizeBilinear options"));
    };
    let x = cx.activation(cx.input(0)?)?;
    let input = cx.shape4(x)?;
    let size = cx.i32s(cx.input(1)?)?;
    let &[oh, ow] = size.as_slice() else {
        return Err(cx.bad(format!("size {size:?}, expected [height, width]")));
    };
    if oh < 1 || ow < 1 || input[1] == 0 || input[2] == 0 {
        return Err(cx.bad(format!("resize of {input:?} to {size:?}")));
    }
    let output = [oh as usize, ow as usize];
    cx.check_shape(cx.output()?, &[input[0], output[0], output[1], input[3]])?;
    Ok(Lowered::plain(
        Kernel::Resize(Resize::new(
            input,
            output,
            o.align_corners,
            o.half_pixel_centers,
        )),
        vec![x],
    ))
}

fn lower(cx: &Ctx) -> Result<Lowered, PlanError> {
    match cx.op.code {
        BuiltinOperator::CONV_2D => conv2d(cx),
        BuiltinOperator::DEPTHWISE_CONV_2D => depthwise(cx),
        BuiltinOperator::FULLY_CONNECTED => fully_connected(cx),
        BuiltinOperator::PAD => pad(cx),
        BuiltinOperator::CONCATENATION => concat(cx),
        BuiltinOperator::MAX_POOL_2D => max_pool(cx),
        BuiltinOperator::MEAN => mean(cx),
        BuiltinOperator::RESIZE_BILINEAR => resize(cx),
        code if !main_positions(code).is_empty() => {
            let x = cx.input(0)?;
            Ok(Lowered {
                kernel: Kernel::Copy,
                inputs: vec![x],
                posts: pointwise(cx, 0)?,
            })
        }
        _ => Err(cx.unsupported("(not implemented by the native engine)")),
    }
}

/// An operator's name with its first input's, weights' (if constant) and output's shapes.
fn label(cx: &Ctx) -> String {
    let shape = |i: usize| cx.op.inputs.get(i).map(|&t| cx.shape(t as usize));
    let weights = match cx.op.code {
        BuiltinOperator::CONV_2D
        | BuiltinOperator::DEPTHWISE_CONV_2D
        | BuiltinOperator::FULLY_CONNECTED => shape(1).map(|s| format!(" w{s:?}")),
        _ => None,
    };
    format!(
        "{} {:?}{} -> {:?}",
        cx.name(),
        shape(0).unwrap_or_default(),
        weights.unwrap_or_default(),
        cx.output().map(|t| cx.shape(t)).unwrap_or_default()
    )
}

/// Whether `last` is a 1x1 expansion (a Linear over every pixel, nothing fused after it) whose
/// output, read by the depthwise op of `cx` alone (`inputs`), is large enough to compute band by
/// band ([`FUSE_MIN_BYTES`]).
fn expands_into(last: &Step, inputs: &[usize], readers: &[usize], cx: &Ctx) -> bool {
    let &[x] = inputs else { return false };
    let Kernel::Linear { rows, linear, .. } = &last.kernel else {
        return false;
    };
    let shape = cx.shape(x);
    last.output == x
        && readers[x] == 1
        && last.posts.is_empty()
        && shape.len() == 4
        && *rows == shape[0] * shape[1] * shape[2]
        && linear.outputs() == shape[3]
        && cx.g.tensors[x].elements() * 4 >= FUSE_MIN_BYTES
}

/// The steps that compute `g`, in its operator order.
pub fn build(g: &Graph) -> Result<Vec<Step>, PlanError> {
    // Readers per tensor; graph outputs count as one more so they are never fused away.
    let mut readers = vec![0usize; g.tensors.len()];
    for t in g.ops.iter().flat_map(|op| &op.inputs).chain(&g.outputs) {
        readers[*t as usize] += 1;
    }
    let mut steps: Vec<Step> = Vec::with_capacity(g.ops.len());
    for (index, op) in g.ops.iter().enumerate() {
        let cx = Ctx { g, index, op };
        let output = cx.output()?;
        let fusable = steps.last().and_then(|last| {
            main_positions(op.code).iter().copied().find(|&p| {
                op.inputs
                    .get(p)
                    .is_some_and(|&t| t as usize == last.output && readers[t as usize] == 1)
            })
        });
        match (fusable, steps.last_mut()) {
            (Some(main), Some(last)) => {
                for post in pointwise(&cx, main)? {
                    pointwise::push(&mut last.posts, post);
                }
                last.output = output;
                last.label = format!("{} +{}", last.label, cx.name());
            }
            _ => {
                let Lowered {
                    kernel,
                    inputs,
                    posts,
                } = lower(&cx)?;
                // The step that computes the input (not necessarily the last one: the ops
                // between never read it, as it has one reader).
                let producer = inputs
                    .first()
                    .and_then(|&x| steps.iter_mut().rev().find(|s| s.output == x));
                let kernel = match (kernel, producer) {
                    (
                        Kernel::Depthwise {
                            conv,
                            input,
                            epilogue,
                        },
                        Some(last),
                    ) if expands_into(last, &inputs, &readers, &cx) => {
                        // The expansion and the depthwise op become one banded step, where the
                        // expansion was.
                        let Kernel::Linear {
                            linear,
                            epilogue: expand_epilogue,
                            ..
                        } = std::mem::replace(&mut last.kernel, Kernel::Copy)
                        else {
                            unreachable!("checked by expands_into")
                        };
                        last.kernel = Kernel::ExpandDepthwise(Box::new(ExpandDepthwise {
                            expand: linear,
                            expand_epilogue,
                            depthwise: conv,
                            depthwise_epilogue: epilogue,
                            input,
                            band: AlignedBuf::default(),
                        }));
                        last.output = output;
                        last.posts = posts;
                        last.label = format!("{} +{}", last.label, label(&cx));
                        continue;
                    }
                    (kernel, _) => kernel,
                };
                steps.push(Step {
                    label: label(&cx),
                    kernel,
                    inputs,
                    output,
                    fused: FusedPosts::default(),
                    posts,
                });
            }
        }
    }
    // Linear and Conv kernels add the residual and apply PRELU in their own output pass.
    for step in &mut steps {
        if matches!(step.kernel, Kernel::Linear { .. } | Kernel::Conv { .. }) {
            step.fused = FusedPosts::take(&mut step.posts);
        }
    }
    Ok(steps)
}
