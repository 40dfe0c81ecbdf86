//! Serializes an edited [`Graph`] back into a TFLite flatbuffer for tract-tflite.

use std::collections::{BTreeMap, HashSet};

use flatbuffers::{FlatBufferBuilder, WIPOffset};
use tract_tflite::tflite::{
    AddOptions, Buffer, BufferArgs, BuiltinOperator, BuiltinOptions, ConcatenationOptions,
    Conv2DOptions, DepthwiseConv2DOptions, FullyConnectedOptions, Model, ModelArgs, MulOptions,
    Operator, OperatorArgs, OperatorCode, OperatorCodeArgs, PadOptions, PadOptionsArgs,
    Pool2DOptions, ReducerOptions, ResizeBilinearOptions, SubGraph, SubGraphArgs, Tensor,
    TensorArgs,
};

use super::graph::{Graph, Options};

fn options<'a>(
    fb: &mut FlatBufferBuilder<'a>,
    o: &Options,
) -> (
    BuiltinOptions,
    Option<WIPOffset<flatbuffers::UnionWIPOffset>>,
) {
    match o {
        Options::None => (BuiltinOptions::NONE, None),
        Options::Add(a) => (
            BuiltinOptions::AddOptions,
            Some(AddOptions::create(fb, a).as_union_value()),
        ),
        Options::Mul(a) => (
            BuiltinOptions::MulOptions,
            Some(MulOptions::create(fb, a).as_union_value()),
        ),
        Options::Conv2D(a) => (
            BuiltinOptions::Conv2DOptions,
            Some(Conv2DOptions::create(fb, a).as_union_value()),
        ),
        Options::DepthwiseConv2D(a) => (
            BuiltinOptions::DepthwiseConv2DOptions,
            Some(DepthwiseConv2DOptions::create(fb, a).as_union_value()),
        ),
        Options::FullyConnected(a) => (
            BuiltinOptions::FullyConnectedOptions,
            Some(FullyConnectedOptions::create(fb, a).as_union_value()),
        ),
        Options::Reducer(a) => (
            BuiltinOptions::ReducerOptions,
            Some(ReducerOptions::create(fb, a).as_union_value()),
        ),
        Options::Pool2D(a) => (
            BuiltinOptions::Pool2DOptions,
            Some(Pool2DOptions::create(fb, a).as_union_value()),
        ),
        Options::Concatenation(a) => (
            BuiltinOptions::ConcatenationOptions,
            Some(ConcatenationOptions::create(fb, a).as_union_value()),
        ),
        Options::Pad => (
            BuiltinOptions::PadOptions,
            Some(PadOptions::create(fb, &PadOptionsArgs {}).as_union_value()),
        ),
        Options::ResizeBilinear(a) => (
            BuiltinOptions::ResizeBilinearOptions,
            Some(ResizeBilinearOptions::create(fb, a).as_union_value()),
        ),
    }
}

/// Writes the graph as a one-subgraph TFLite model; constants no operator reads are left out.
pub fn write(g: &Graph) -> Vec<u8> {
    let mut fb = FlatBufferBuilder::with_capacity(1 << 20);
    let used: HashSet<i32> = g
        .ops
        .iter()
        .flat_map(|o| o.inputs.iter().chain(&o.outputs))
        .copied()
        .collect();

    let mut buffers = vec![Buffer::create(&mut fb, &BufferArgs { data: None })];
    let mut tensors = Vec::with_capacity(g.tensors.len());
    for (i, t) in g.tensors.iter().enumerate() {
        let buffer = match &t.data {
            Some(d) if used.contains(&(i as i32)) => {
                let data = fb.create_vector(d);
                buffers.push(Buffer::create(&mut fb, &BufferArgs { data: Some(data) }));
                (buffers.len() - 1) as u32
            }
            _ => 0,
        };
        let shape = fb.create_vector(&t.shape);
        let name = fb.create_string(&t.name);
        tensors.push(Tensor::create(
            &mut fb,
            &TensorArgs {
                shape: Some(shape),
                type_: t.dtype,
                buffer,
                name: Some(name),
                ..Default::default()
            },
        ));
    }

    let mut code_index: BTreeMap<i32, u32> = BTreeMap::new();
    let mut codes: Vec<BuiltinOperator> = Vec::new();
    let mut operators = Vec::with_capacity(g.ops.len());
    for op in &g.ops {
        let opcode_index = *code_index.entry(op.code.0).or_insert_with(|| {
            codes.push(op.code);
            (codes.len() - 1) as u32
        });
        let inputs = fb.create_vector(&op.inputs);
        let outputs = fb.create_vector(&op.outputs);
        let (builtin_options_type, builtin_options) = options(&mut fb, &op.options);
        operators.push(Operator::create(
            &mut fb,
            &OperatorArgs {
                opcode_index,
                inputs: Some(inputs),
                outputs: Some(outputs),
                builtin_options_type,
                builtin_options,
                ..Default::default()
            },
        ));
    }
    let codes: Vec<_> = codes
        .iter()
        .map(|&c| {
            OperatorCode::create(
                &mut fb,
                &OperatorCodeArgs {
                    deprecated_builtin_code: c.0.min(127) as i8,
                    builtin_code: c,
                    version: 1,
                    custom_code: None,
                },
            )
        })
        .collect();

    let tensors = fb.create_vector(&tensors);
    let operators = fb.create_vector(&operators);
    let inputs = fb.create_vector(&g.inputs);
    let outputs = fb.create_vector(&g.outputs);
    let subgraph = SubGraph::create(
        &mut fb,
        &SubGraphArgs {
            tensors: Some(tensors),
            inputs: Some(inputs),
            outputs: Some(outputs),
            operators: Some(operators),
            ..Default::default()
        },
    );
    let subgraphs = fb.create_vector(&[subgraph]);
    let codes = fb.create_vector(&codes);
    let buffers = fb.create_vector(&buffers);
    let model = Model::create(
        &mut fb,
        &ModelArgs {
            version: 3,
            operator_codes: Some(codes),
            subgraphs: Some(subgraphs),
            buffers: Some(buffers),
            ..Default::default()
        },
    );
    fb.finish(model, Some("TFL3"));
    fb.finished_data().to_vec()
}
