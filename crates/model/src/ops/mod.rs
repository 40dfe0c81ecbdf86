//! Burn backend extensions for the training hot spots Burn's generic autodiff runs slowly on
//! `flex`: the depthwise convolution and LayerNorm (flex's own forward pass, a hand-written
//! gradient of `egopat3d-kernels` backward) and ConvNeXt's channel MLP (kernels both ways), each
//! checked against Burn's autodiff in [`tests`]; and Adam's step in one pass (checked against
//! Burn's Adam where the runtime's optimizer uses it). On other devices the layers run Burn's
//! own modules unchanged.

mod adam;
mod channel_mlp;
mod depthwise;
mod layer_norm;
#[cfg(test)]
mod tests;

pub use adam::{AdamBackend, AdamStep, adam_step};
pub use channel_mlp::{ChannelMlpBackend, channel_mlp_forward};
pub use depthwise::{DepthwiseBackend, depthwise_forward};
pub use layer_norm::{LayerNormBackend, layer_norm_forward};

use std::borrow::Cow;

use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, DispatchDevice, Flex};
use burn::tensor::{DType, Device, Shape, Tensor, TensorData};

/// What an extension of `N` inputs keeps for its backward pass: its inputs' checkpoints and what
/// its forward pass computed for it.
type Saved<S, const N: usize> = ([NodeId; N], S);

/// An extension of `N` inputs on flex's autodiff graph: `forward` on flex's tensors gives the
/// output and the state `op` (its backward pass) needs, recorded over the inputs when any is
/// tracked.
fn record<O, C, S, const N: usize>(
    op: O,
    inputs: [FloatTensor<Autodiff<Flex, C>>; N],
    forward: impl FnOnce([FlexTensor; N]) -> (FlexTensor, S),
) -> FloatTensor<Autodiff<Flex, C>>
where
    O: Backward<Flex, N, State = Saved<S, N>>,
    C: CheckpointStrategy,
    S: Clone + Send + std::fmt::Debug + 'static,
{
    let primitives = inputs.each_ref().map(|t| t.primitive().clone());
    match op
        .prepare::<C>(inputs.each_ref().map(|t| t.node()))
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(mut prep) => {
            let checkpoints = inputs.each_ref().map(|t| prep.checkpoint(t));
            let (output, state) = forward(primitives);
            prep.finish((checkpoints, state), output)
        }
        OpsKind::UnTracked(prep) => prep.finish(forward(primitives).0),
    }
}

/// The backward pass of a [`record`]ed extension: `gradients(inputs, output gradient, state)`
/// gives those of the inputs, in their order; the tracked ones are registered.
fn backward<S, const N: usize>(
    ops: Ops<Saved<S, N>, N>,
    grads: &mut Gradients,
    checkpointer: &mut Checkpointer,
    gradients: impl FnOnce([FlexTensor; N], FlexTensor, S) -> [FlexTensor; N],
) {
    let output_grad = grads.consume::<Flex>(&ops.node);
    let (checkpoints, state) = ops.state;
    let inputs = checkpoints.map(|id| checkpointer.retrieve_node_output(id));
    for (parent, grad) in ops
        .parents
        .into_iter()
        .zip(gradients(inputs, output_grad, state))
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
pub fn routed<const D: usize>(x: &Tensor<D>) -> bool {
    on_flex(&x.device()) && x.dtype() == DType::F32
}

/// A flex tensor's values, in its logical (row-major) order: borrowed when it is contiguous.
fn values(t: &FlexTensor) -> Cow<'_, [f32]> {
    if let Some(values) = t.as_slice::<f32>() {
        return Cow::Borrowed(values);
    }
    Cow::Owned(
        t.to_contiguous()
            .into_data()
            .try_into_vec::<f32>()
            .unwrap_or_else(|e| {
                // The extensions are only routed here for the f32 parameters Burn's modules hold.
                panic!("a backend extension expected an f32 tensor: {e:?}")
            }),
    )
}

/// A flex tensor of `values` in `shape`.
fn flex_tensor(values: Vec<f32>, shape: Shape) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}
