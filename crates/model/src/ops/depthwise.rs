//! ConvNeXt's depthwise convolution: the forward pass is flex's own depthwise convolution, the
//! backward pass [`egopat3d_kernels::depthwise_grad`] instead of Burn's generic one (a grouped
//! transposed convolution for the input and an im2col convolution per channel for the weight).

use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::ops::{ConvOptions, ModuleOps};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, backend_extension};
use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::tensor::{Shape, Tensor};
use egopat3d_kernels::depthwise_grad::{DepthwiseShape, depthwise_backward};

use super::{flex_tensor, on_flex, values};

/// A stride-1 depthwise convolution with bias, one filter per channel.
#[backend_extension(Flex, Autodiff)]
pub trait DepthwiseBackend: Backend {
    /// `x` `[B, C, H, W]`, `weight` `[C, 1, k, k]`, `bias` `[C]`, zero `padding` on each side.
    fn depthwise_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        padding: usize,
    ) -> FloatTensor<Self>;
}

fn options(channels: usize, padding: usize) -> ConvOptions<2> {
    ConvOptions::new([1, 1], [padding, padding], [1, 1], channels)
}

impl DepthwiseBackend for Flex {
    fn depthwise_conv2d(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        padding: usize,
    ) -> FlexTensor {
        let channels = weight.layout().shape()[0];
        Flex::conv2d(x, weight, Some(bias), options(channels, padding))
    }
}

#[derive(Debug)]
struct DepthwiseGrad;

impl Backward<Flex, 3> for DepthwiseGrad {
    type State = (NodeId, NodeId, usize);

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let grad: FlexTensor = grads.consume::<Flex>(&ops.node);
        let (x_state, weight_state, padding) = ops.state;
        let x: FlexTensor = checkpointer.retrieve_node_output(x_state);
        let weight: FlexTensor = checkpointer.retrieve_node_output(weight_state);
        let dims = x.layout().shape().clone();
        let [batch, channels, height, width] = [dims[0], dims[1], dims[2], dims[3]];
        let kernel = weight.layout().shape()[2];
        let shape = DepthwiseShape {
            batch,
            channels,
            height,
            width,
            kernel,
            padding,
        };
        let g = depthwise_backward(shape, &values(&x), &values(&weight), &values(&grad))
            .unwrap_or_else(|e| panic!("depthwise backward: {e}"));
        if let Some(node) = node_x {
            grads.register::<Flex>(node.id, flex_tensor(g.input, dims.clone()));
        }
        if let Some(node) = node_weight {
            grads.register::<Flex>(
                node.id,
                flex_tensor(g.weight, weight.layout().shape().clone()),
            );
        }
        if let Some(node) = node_bias {
            grads.register::<Flex>(node.id, flex_tensor(g.bias, Shape::new([channels])));
        }
    }
}

impl<C: CheckpointStrategy> DepthwiseBackend for Autodiff<Flex, C> {
    fn depthwise_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        padding: usize,
    ) -> FloatTensor<Self> {
        let forward = |x: &FloatTensor<Self>, w: &FloatTensor<Self>, b: &FloatTensor<Self>| {
            Flex::depthwise_conv2d(
                x.primitive().clone(),
                w.primitive().clone(),
                b.primitive().clone(),
                padding,
            )
        };
        match DepthwiseGrad
            .prepare::<C>([x.node(), weight.node(), bias.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(mut prep) => {
                let state = (prep.checkpoint(&x), prep.checkpoint(&weight), padding);
                let output = forward(&x, &weight, &bias);
                prep.finish(state, output)
            }
            OpsKind::UnTracked(prep) => prep.finish(forward(&x, &weight, &bias)),
        }
    }
}

/// `conv` (a stride-1 depthwise `Conv2d` with bias and symmetric padding) applied to `x`: the
/// extension on flex, `Conv2d::forward` elsewhere.
pub fn depthwise_forward(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let [channels, per_group, kh, kw] = conv.weight.dims();
    let padding = match &conv.padding {
        PaddingConfig2d::Explicit(t, l, b, r) if t == l && l == b && b == r => Some(*t),
        _ => None,
    };
    let fits = per_group == 1
        && kh == kw
        && conv.groups == channels
        && conv.stride == [1, 1]
        && conv.dilation == [1, 1]
        && x.dims()[1] == channels;
    match (&conv.bias, padding) {
        (Some(bias), Some(padding))
            if fits && on_flex(&x.device()) && x.dtype() == burn::tensor::DType::F32 =>
        {
            Tensor::from_dispatch(<Dispatch as DepthwiseBackend>::depthwise_conv2d(
                x.into_dispatch(),
                conv.weight.val().into_dispatch(),
                bias.val().into_dispatch(),
                padding,
            ))
        }
        _ => conv.forward(x),
    }
}
