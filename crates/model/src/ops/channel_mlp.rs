//! ConvNeXt's channel MLP (Linear C -> 4C, exact GELU, Linear 4C -> C, layer scale) as one
//! operation: both passes are [`egopat3d_kernels::channel_mlp`]'s, instead of Burn's seven
//! operations and their generic backward passes (more than half of a CPU-scale training step).

use std::sync::Arc;

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, backend_extension};
use burn::nn::Linear;
use burn::tensor::Tensor;
use burn::tensor::activation::gelu;
use egopat3d_kernels::channel_mlp::{
    MlpForward, MlpWeights, channel_mlp_backward, channel_mlp_forward as forward_kernel,
};

use super::{Saved, backward, flex_tensor, record, routed, values};

/// `γ ⊙ (gelu(x W1 + b1) W2 + b2)` over the last dimension of `x`.
#[backend_extension(Flex, Autodiff)]
pub trait ChannelMlpBackend: Backend {
    /// `x [.., C]`, `w1 [C, H]`, `b1 [H]`, `w2 [H, C]`, `b2 [C]`, `scale [C]`.
    fn channel_mlp(
        x: FloatTensor<Self>,
        w1: FloatTensor<Self>,
        b1: FloatTensor<Self>,
        w2: FloatTensor<Self>,
        b2: FloatTensor<Self>,
        scale: FloatTensor<Self>,
    ) -> FloatTensor<Self>;
}

/// `kernel(x, weights)` over flex tensors `[x, w1, b1, w2, b2, scale]`.
fn with_values<R>(inputs: &[FlexTensor; 6], kernel: impl FnOnce(&[f32], &MlpWeights) -> R) -> R {
    let [x, w1, b1, w2, b2, scale] = inputs.each_ref().map(values);
    let weights = MlpWeights {
        w1: &w1,
        b1: &b1,
        w2: &w2,
        b2: &b2,
        scale: &scale,
    };
    kernel(&x, &weights)
}

/// The forward kernel over flex tensors `[x, w1, b1, w2, b2, scale]`.
fn run(inputs: &[FlexTensor; 6]) -> MlpForward {
    with_values(inputs, forward_kernel).unwrap_or_else(|e| panic!("channel MLP forward: {e}"))
}

impl ChannelMlpBackend for Flex {
    fn channel_mlp(
        x: FlexTensor,
        w1: FlexTensor,
        b1: FlexTensor,
        w2: FlexTensor,
        b2: FlexTensor,
        scale: FlexTensor,
    ) -> FlexTensor {
        let shape = x.layout().shape().clone();
        flex_tensor(run(&[x, w1, b1, w2, b2, scale]).output, shape)
    }
}

/// What the backward pass keeps from the forward one: `h` (before GELU) and `z` (before the
/// layer scale).
#[derive(Clone, Debug)]
struct Intermediates {
    hidden: Arc<Vec<f32>>,
    branch: Arc<Vec<f32>>,
}

#[derive(Debug)]
struct ChannelMlpGrad;

impl Backward<Flex, 6> for ChannelMlpGrad {
    type State = Saved<Intermediates, 6>;

    fn backward(
        self,
        ops: Ops<Self::State, 6>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        backward(ops, grads, checkpointer, |inputs, grad, saved| {
            let g = with_values(&inputs, |x, w| {
                channel_mlp_backward(x, w, &saved.hidden, &saved.branch, &values(&grad))
            })
            .unwrap_or_else(|e| panic!("channel MLP backward: {e}"));
            let shape = |i: usize| inputs[i].layout().shape().clone();
            [g.input, g.w1, g.b1, g.w2, g.b2, g.scale]
                .into_iter()
                .enumerate()
                .map(|(i, values)| flex_tensor(values, shape(i)))
                .collect::<Vec<_>>()
                .try_into()
                .unwrap_or_else(|_| unreachable!("six gradients for six inputs"))
        });
    }
}

impl<C: CheckpointStrategy> ChannelMlpBackend for Autodiff<Flex, C> {
    fn channel_mlp(
        x: FloatTensor<Self>,
        w1: FloatTensor<Self>,
        b1: FloatTensor<Self>,
        w2: FloatTensor<Self>,
        b2: FloatTensor<Self>,
        scale: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        record::<_, C, _, 6>(ChannelMlpGrad, [x, w1, b1, w2, b2, scale], |inputs| {
            let shape = inputs[0].layout().shape().clone();
            let f = run(&inputs);
            let saved = Intermediates {
                hidden: Arc::new(f.hidden),
                branch: Arc::new(f.branch),
            };
            (flex_tensor(f.output, shape), saved)
        })
    }
}

/// `pw2(gelu(pw1(x))) * layer_scale` over the channels-last `x [B, H, W, C]` (`layer_scale`
/// `[C, 1, 1]`, as ConvNeXt's block holds it): the extension on flex for f32 with both biases,
/// Burn's modules elsewhere.
pub fn channel_mlp_forward(
    pw1: &Linear,
    pw2: &Linear,
    layer_scale: Tensor<3>,
    x: Tensor<4>,
) -> Tensor<4> {
    let [dim, _, _] = layer_scale.dims();
    match (&pw1.bias, &pw2.bias) {
        (Some(b1), Some(b2)) if routed(&x) => {
            Tensor::from_dispatch(<Dispatch as ChannelMlpBackend>::channel_mlp(
                x.into_dispatch(),
                pw1.weight.val().into_dispatch(),
                b1.val().into_dispatch(),
                pw2.weight.val().into_dispatch(),
                b2.val().into_dispatch(),
                layer_scale.reshape([dim]).into_dispatch(),
            ))
        }
        _ => pw2.forward(gelu(pw1.forward(x))) * layer_scale.reshape([1, 1, 1, dim]),
    }
}
