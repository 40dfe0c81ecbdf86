//! ConvNeXt's depthwise convolution: the forward pass is flex's own depthwise convolution, the
//! backward pass [`egopat3d_kernels::depthwise_grad`] instead of Burn's generic one (a grouped
//! transposed convolution for the input and an im2col convolution per channel for the weight).

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};
use burn::backend::flex::FlexTensor;
use burn::backend::ops::{ConvOptions, ModuleOps};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, backend_extension};
use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::tensor::{Shape, Tensor};
use egopat3d_kernels::depthwise_grad::{DepthwiseShape, depthwise_backward};

use super::{Saved, backward, flex_tensor, record, routed, values};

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
    type State = Saved<usize, 3>;

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        backward(ops, grads, checkpointer, |[x, weight, _], grad, padding| {
            let dims = x.layout().shape().clone();
            let shape = DepthwiseShape {
                batch: dims[0],
                channels: dims[1],
                height: dims[2],
                width: dims[3],
                kernel: weight.layout().shape()[2],
                padding,
            };
            let g = depthwise_backward(shape, &values(&x), &values(&weight), &values(&grad))
                .unwrap_or_else(|e| panic!("depthwise backward: {e}"));
            [
                flex_tensor(g.input, dims.clone()),
                flex_tensor(g.weight, weight.layout().shape().clone()),
                flex_tensor(g.bias, Shape::new([dims[1]])),
            ]
        });
    }
}

impl<C: CheckpointStrategy> DepthwiseBackend for Autodiff<Flex, C> {
    fn depthwise_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        padding: usize,
    ) -> FloatTensor<Self> {
        record::<_, C, _, 3>(DepthwiseGrad, [x, weight, bias], |[x, weight, bias]| {
            (Flex::depthwise_conv2d(x, weight, bias, padding), padding)
        })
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
        (Some(bias), Some(padding)) if fits && routed(&x) => {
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
