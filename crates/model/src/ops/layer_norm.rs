//! LayerNorm over the last dimension: the forward pass is flex's fused LayerNorm, the backward
//! pass [`egopat3d_kernels::norm_grad`] instead of the gradients of the ten tensor operations
//! Burn's autodiff writes it in.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};
use burn::backend::flex::FlexTensor;
use burn::backend::ops::ModuleOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, backend_extension};
use burn::nn::LayerNorm;
use burn::tensor::{Shape, Tensor};
use egopat3d_kernels::norm_grad::layer_norm_backward;

use super::{Saved, backward, flex_tensor, record, routed, values};

/// LayerNorm with a bias over the last dimension.
#[backend_extension(Flex, Autodiff)]
pub trait LayerNormBackend: Backend {
    /// `(x - mean) / sqrt(var + epsilon) * gamma + beta` over the last dimension of `x`.
    fn layer_norm_affine(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        epsilon: f64,
    ) -> FloatTensor<Self>;
}

impl LayerNormBackend for Flex {
    fn layer_norm_affine(
        x: FlexTensor,
        gamma: FlexTensor,
        beta: FlexTensor,
        epsilon: f64,
    ) -> FlexTensor {
        Flex::layer_norm(x, gamma, Some(beta), epsilon)
    }
}

#[derive(Debug)]
struct LayerNormGrad;

impl Backward<Flex, 3> for LayerNormGrad {
    type State = Saved<f64, 3>;

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        backward(ops, grads, checkpointer, |[x, gamma, _], grad, epsilon| {
            let width = Shape::new([gamma.layout().shape()[0]]);
            let g =
                layer_norm_backward(&values(&x), &values(&gamma), &values(&grad), epsilon as f32)
                    .unwrap_or_else(|e| panic!("layer norm backward: {e}"));
            [
                flex_tensor(g.input, x.layout().shape().clone()),
                flex_tensor(g.gamma, width.clone()),
                flex_tensor(g.beta, width),
            ]
        });
    }
}

impl<C: CheckpointStrategy> LayerNormBackend for Autodiff<Flex, C> {
    fn layer_norm_affine(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        epsilon: f64,
    ) -> FloatTensor<Self> {
        record::<_, C, _, 3>(LayerNormGrad, [x, gamma, beta], |[x, gamma, beta]| {
            (Flex::layer_norm_affine(x, gamma, beta, epsilon), epsilon)
        })
    }
}

/// `norm` (with a bias, its epsilon `epsilon`: Burn keeps it private) applied to `x`: the
/// extension on flex for f32, `LayerNorm::forward` elsewhere.
pub fn layer_norm_forward<const D: usize>(
    norm: &LayerNorm,
    epsilon: f64,
    x: Tensor<D>,
) -> Tensor<D> {
    match &norm.beta {
        Some(beta) if routed(&x) => {
            Tensor::from_dispatch(<Dispatch as LayerNormBackend>::layer_norm_affine(
                x.into_dispatch(),
                norm.gamma.val().into_dispatch(),
                beta.val().into_dispatch(),
                epsilon,
            ))
        }
        _ => norm.forward(x),
    }
}
