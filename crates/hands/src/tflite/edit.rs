//! The three load-time graph edits that let tract-tflite run MediaPipe's models exactly:
//! fold float16 DEQUANTIZE into float32 constants, PRELU as max/min/mul/add, MEAN as
//! average-pool + reshape (tract-tflite's MEAN rounds its divisor).

use half::f16;
use tract_tflite::tflite::{
    ActivationFunctionType, AddOptionsArgs, BuiltinOperator, MulOptionsArgs, Padding,
    Pool2DOptionsArgs, TensorType,
};

use super::graph::{Graph, OpDef, Options, ReadError};

fn f32_bytes(values: impl Iterator<Item = f32>) -> Vec<u8> {
    values.flat_map(f32::to_le_bytes).collect()
}

/// Replaces every DEQUANTIZE of a constant float16 tensor by a float32 constant.
pub fn fold_dequantize(g: &mut Graph) -> Result<(), ReadError> {
    let mut kept = Vec::with_capacity(g.ops.len());
    for op in std::mem::take(&mut g.ops) {
        if op.code != BuiltinOperator::DEQUANTIZE {
            kept.push(op);
            continue;
        }
        let (&[src], &[dst]) = (op.inputs.as_slice(), op.outputs.as_slice()) else {
            return Err("DEQUANTIZE with other than one input and one output".into());
        };
        let input = &g.tensors[src as usize];
        let (TensorType::FLOAT16, Some(data)) = (input.dtype, &input.data) else {
            return Err(format!(
                "DEQUANTIZE of tensor {} which is not a float16 constant",
                input.name
            ));
        };
        let values = data
            .chunks_exact(2)
            .map(|b| f16::from_le_bytes([b[0], b[1]]).to_f32());
        let folded = f32_bytes(values);
        let out = &mut g.tensors[dst as usize];
        if out.elements() * 4 != folded.len() {
            return Err(format!(
                "DEQUANTIZE output {} has a shape that does not match its input",
                out.name
            ));
        }
        out.dtype = TensorType::FLOAT32;
        out.data = Some(folded);
    }
    g.ops = kept;
    Ok(())
}

fn zero_scalar(g: &mut Graph, name: &str) -> i32 {
    g.add_tensor(
        format!("{name}/zero"),
        vec![1],
        TensorType::FLOAT32,
        Some(f32_bytes([0.0].into_iter())),
    )
}

fn prelu_ops(g: &mut Graph, op: OpDef) -> Result<Vec<OpDef>, ReadError> {
    let (&[x, alpha], &[out]) = (op.inputs.as_slice(), op.outputs.as_slice()) else {
        return Err("PRELU with other than two inputs and one output".into());
    };
    let t = &g.tensors[out as usize];
    let (name, shape) = (t.name.clone(), t.shape.clone());
    let zero = zero_scalar(g, &name);
    let pos = g.add_tensor(
        format!("{name}/pos"),
        shape.clone(),
        TensorType::FLOAT32,
        None,
    );
    let neg = g.add_tensor(
        format!("{name}/neg"),
        shape.clone(),
        TensorType::FLOAT32,
        None,
    );
    let scaled = g.add_tensor(format!("{name}/scaled"), shape, TensorType::FLOAT32, None);
    let none = ActivationFunctionType::NONE;
    let binary = |code, inputs: [i32; 2], output: i32, options| OpDef {
        code,
        inputs: inputs.to_vec(),
        outputs: vec![output],
        options,
    };
    Ok(vec![
        binary(BuiltinOperator::MAXIMUM, [x, zero], pos, Options::None),
        binary(BuiltinOperator::MINIMUM, [x, zero], neg, Options::None),
        binary(
            BuiltinOperator::MUL,
            [neg, alpha],
            scaled,
            Options::Mul(MulOptionsArgs {
                fused_activation_function: none,
            }),
        ),
        binary(
            BuiltinOperator::ADD,
            [pos, scaled],
            out,
            Options::Add(AddOptionsArgs {
                fused_activation_function: none,
                pot_scale_int16: false,
            }),
        ),
    ])
}

fn mean_ops(g: &mut Graph, op: OpDef) -> Result<Vec<OpDef>, ReadError> {
    let (&[x, axes], &[out]) = (op.inputs.as_slice(), op.outputs.as_slice()) else {
        return Err("MEAN with other than two inputs and one output".into());
    };
    let input = &g.tensors[x as usize];
    let axes_t = &g.tensors[axes as usize];
    let axes: Vec<i32> = match (&axes_t.data, axes_t.dtype) {
        (Some(d), TensorType::INT32) => d
            .chunks_exact(4)
            .map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect(),
        _ => return Err("MEAN with non-constant axes".into()),
    };
    let &[n, h, w, c] = input.shape.as_slice() else {
        return Err(format!(
            "MEAN over a rank-{} tensor (expected NHWC)",
            input.shape.len()
        ));
    };
    let mut sorted = axes.clone();
    sorted.sort_unstable();
    if sorted != [1, 2] {
        return Err(format!(
            "MEAN over axes {axes:?} (expected the spatial axes [1, 2])"
        ));
    }
    let t = &g.tensors[out as usize];
    let (name, out_shape) = (t.name.clone(), t.shape.clone());
    let pooled = g.add_tensor(
        format!("{name}/pooled"),
        vec![n, 1, 1, c],
        TensorType::FLOAT32,
        None,
    );
    let shape_bytes = out_shape.iter().flat_map(|d| d.to_le_bytes()).collect();
    let shape = g.add_tensor(
        format!("{name}/shape"),
        vec![out_shape.len() as i32],
        TensorType::INT32,
        Some(shape_bytes),
    );
    Ok(vec![
        OpDef {
            code: BuiltinOperator::AVERAGE_POOL_2D,
            inputs: vec![x],
            outputs: vec![pooled],
            options: Options::Pool2D(Pool2DOptionsArgs {
                padding: Padding::VALID,
                stride_w: 1,
                stride_h: 1,
                filter_width: w,
                filter_height: h,
                fused_activation_function: ActivationFunctionType::NONE,
            }),
        },
        OpDef {
            code: BuiltinOperator::RESHAPE,
            inputs: vec![pooled, shape],
            outputs: vec![out],
            options: Options::None,
        },
    ])
}

/// Rewrites PRELU as max(x,0) + alpha*min(x,0) and MEAN over H,W as an average pool + reshape.
pub fn rewrite_unsupported(g: &mut Graph) -> Result<(), ReadError> {
    let mut ops = Vec::with_capacity(g.ops.len());
    for op in std::mem::take(&mut g.ops) {
        match op.code {
            BuiltinOperator::PRELU => ops.extend(prelu_ops(g, op)?),
            BuiltinOperator::MEAN => ops.extend(mean_ops(g, op)?),
            _ => ops.push(op),
        }
    }
    g.ops = ops;
    Ok(())
}

/// Fails when a float32 constant holds NaN or infinity (a corrupt model file).
pub fn check_finite(g: &Graph) -> Result<(), ReadError> {
    for t in &g.tensors {
        if let (TensorType::FLOAT32, Some(d)) = (t.dtype, &t.data) {
            let bad = d
                .chunks_exact(4)
                .any(|b| !f32::from_le_bytes([b[0], b[1], b[2], b[3]]).is_finite());
            if bad {
                return Err(format!(
                    "weights of tensor {} are not finite (corrupt model file)",
                    t.name
                ));
            }
        }
    }
    Ok(())
}
