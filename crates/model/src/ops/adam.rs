//! Adam's step on flex as one operation: [`egopat3d_kernels::adam`] in place over the
//! parameter's and the moments' own buffers, instead of Burn's dozen tensor operations (1.5 s of
//! a full-size training step, most of it fresh buffers' page faults).

use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Dispatch, Flex, backend_extension};
use burn::tensor::Tensor;
pub use egopat3d_kernels::adam::AdamStep;
use egopat3d_kernels::adam::adam_update;

use super::{flex_tensor, values};

/// One Adam step over a parameter, its gradient and its moments.
#[backend_extension(Flex)]
pub trait AdamBackend: Backend {
    /// `(param, moment_1, moment_2)` after the step.
    fn adam_step(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment_1: FloatTensor<Self>,
        moment_2: FloatTensor<Self>,
        step: AdamStep,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);
}

/// `t`'s values to update in place: its own buffer when that holds exactly them (copied first
/// if another tensor shares it), else a contiguous copy.
fn writable(t: &mut FlexTensor) -> &mut [f32] {
    if t.layout().contiguous_offsets() != Some((0, t.storage::<f32>().len())) {
        *t = flex_tensor(values(t).into_owned(), t.layout().shape().clone());
    }
    t.storage_mut::<f32>()
}

impl AdamBackend for Flex {
    fn adam_step(
        mut param: FlexTensor,
        grad: FlexTensor,
        mut moment_1: FlexTensor,
        mut moment_2: FlexTensor,
        step: AdamStep,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        let grad = values(&grad);
        adam_update(
            writable(&mut param),
            &grad,
            writable(&mut moment_1),
            writable(&mut moment_2),
            &step,
        )
        .unwrap_or_else(|e| panic!("Adam step: {e}"));
        (param, moment_1, moment_2)
    }
}

/// One Adam step over f32 tensors on flex (those [`super::routed`] accepts): the parameter and
/// its moments `[m, v]` after it.
pub fn adam_step<const D: usize>(
    param: Tensor<D>,
    grad: Tensor<D>,
    [moment_1, moment_2]: [Tensor<D>; 2],
    step: AdamStep,
) -> (Tensor<D>, [Tensor<D>; 2]) {
    let (param, moment_1, moment_2) = <Dispatch as AdamBackend>::adam_step(
        param.into_dispatch(),
        grad.into_dispatch(),
        moment_1.into_dispatch(),
        moment_2.into_dispatch(),
        step,
    );
    (
        Tensor::from_dispatch(param),
        [
            Tensor::from_dispatch(moment_1),
            Tensor::from_dispatch(moment_2),
        ],
    )
}
