//! Burn backend extensions for the training hot spots Burn's generic autodiff runs slowly on
//! `flex`: each forward pass is flex's own operation, each backward pass a kernel of
//! `egopat3d-kernels` with a hand-written gradient, checked against Burn's autodiff in
//! [`tests`]. On other devices the layers run Burn's own modules unchanged.

mod depthwise;
mod layer_norm;
#[cfg(test)]
mod tests;

pub use depthwise::{DepthwiseBackend, depthwise_forward};
pub use layer_norm::{LayerNormBackend, layer_norm_forward};

use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, DispatchDevice, Flex};
use burn::tensor::{DType, Device, Shape, Tensor, TensorData};

/// What a three-input extension (input, weight, bias) keeps for its backward pass: the input's
/// and the weight's checkpoints, and its own parameter.
type Saved<P> = (NodeId, NodeId, P);

/// A three-input extension on flex's autodiff graph: `forward(x, weight, bias, param)` on flex,
/// with `op` (its backward pass) recorded over the three when any is tracked.
fn record<O, C, P>(
    op: O,
    [x, weight, bias]: [FloatTensor<Autodiff<Flex, C>>; 3],
    param: P,
    forward: fn(FlexTensor, FlexTensor, FlexTensor, P) -> FlexTensor,
) -> FloatTensor<Autodiff<Flex, C>>
where
    O: Backward<Flex, 3, State = Saved<P>>,
    C: CheckpointStrategy,
    P: Clone + Send + std::fmt::Debug + 'static,
{
    let run = |p: P| {
        forward(
            x.primitive().clone(),
            weight.primitive().clone(),
            bias.primitive().clone(),
            p,
        )
    };
    match op
        .prepare::<C>([x.node(), weight.node(), bias.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(mut prep) => {
            let state = (prep.checkpoint(&x), prep.checkpoint(&weight), param.clone());
            prep.finish(state, run(param))
        }
        OpsKind::UnTracked(prep) => prep.finish(run(param)),
    }
}

/// The backward pass of a [`record`]ed extension: `gradients(x, weight, output gradient, param)`
/// gives those of the input, the weight and the bias; the tracked ones are registered.
fn backward<P>(
    ops: Ops<Saved<P>, 3>,
    grads: &mut Gradients,
    checkpointer: &mut Checkpointer,
    gradients: impl FnOnce(FlexTensor, FlexTensor, FlexTensor, P) -> [FlexTensor; 3],
) {
    let output_grad = grads.consume::<Flex>(&ops.node);
    let (x, weight, param) = ops.state;
    let x = checkpointer.retrieve_node_output(x);
    let weight = checkpointer.retrieve_node_output(weight);
    for (parent, grad) in ops
        .parents
        .into_iter()
        .zip(gradients(x, weight, output_grad, param))
    {
        if let Some(node) = parent {
            grads.register::<Flex>(node.id, grad);
        }
    }
}

/// Whether tensors on `device` run on flex (with or without autodiff).
fn on_flex(device: &Device) -> bool {
    matches!(
        device.clone().inner().as_dispatch(),
        DispatchDevice::Flex(_)
    )
}

/// Whether `x` may take an extension: an f32 tensor on flex.
fn routed<const D: usize>(x: &Tensor<D>) -> bool {
    on_flex(&x.device()) && x.dtype() == DType::F32
}

/// A flex tensor's values, in its logical (row-major) order.
fn values(t: &FlexTensor) -> Vec<f32> {
    t.to_contiguous()
        .into_data()
        .try_into_vec::<f32>()
        .unwrap_or_else(|e| {
            // The extensions are only routed here for the f32 parameters Burn's modules hold.
            panic!("a backend extension expected an f32 tensor: {e:?}")
        })
}

/// A flex tensor of `values` in `shape`.
fn flex_tensor(values: Vec<f32>, shape: Shape) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}
