//! A training step across the ranks of an MPI job: the gradients summed across ranks before every
//! rank takes the same optimizer step.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::TensorData;
use egopat3d_runtime::world::World;

/// `grads` of `model` summed over the ranks (a parameter no micro-batch of this rank reached
/// counts as zeros here; one no rank reached stays without a gradient). The sums are made on the
/// host in f32, as the gradients are, and put back on `device` as `GradientsParams::to_device`
/// would.
pub fn sum_across<M: Module>(
    world: &World,
    model: &M,
    mut grads: GradientsParams,
    host: &Device,
    device: &Device,
) -> GradientsParams {
    if world.size() == 1 {
        return grads;
    }
    let mut flatten = Flatten {
        grads: &mut grads,
        values: Vec::new(),
        present: Vec::new(),
    };
    model.visit(&mut flatten);
    // One all-reduce: the gradients, then a 1 per parameter the rank reached.
    let (mut values, reached) = (flatten.values, flatten.present.len());
    values.extend(flatten.present);
    world.sum(&mut values);
    let (values, present) = values.split_at(values.len() - reached);
    let mut rebuild = Rebuild {
        grads: &mut grads,
        values,
        present,
        offset: 0,
        index: 0,
        host,
        device,
    };
    model.visit(&mut rebuild);
    grads
}

/// Takes every trainable parameter's gradient out of `grads`, in the module's order.
struct Flatten<'a> {
    grads: &'a mut GradientsParams,
    values: Vec<f32>,
    present: Vec<f32>,
}

impl ModuleVisitor for Flatten<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if !param.is_require_grad() {
            return;
        }
        let numel = param.val().shape().num_elements();
        match self.grads.remove::<D>(param.id) {
            Some(grad) => {
                let data = grad.into_data().convert::<f32>();
                self.values.extend(data.iter::<f32>());
                self.present.push(1.0);
            }
            None => {
                self.values.extend(std::iter::repeat_n(0.0, numel));
                self.present.push(0.0);
            }
        }
    }
}

/// Puts the summed gradients back, in the order [`Flatten`] took them.
struct Rebuild<'a> {
    grads: &'a mut GradientsParams,
    values: &'a [f32],
    present: &'a [f32],
    offset: usize,
    index: usize,
    host: &'a Device,
    device: &'a Device,
}

impl ModuleVisitor for Rebuild<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if !param.is_require_grad() {
            return;
        }
        let shape = param.val().shape();
        let numel = shape.num_elements();
        let values = &self.values[self.offset..self.offset + numel];
        self.offset += numel;
        let reached = self.present[self.index] > 0.0;
        self.index += 1;
        if reached {
            let data = TensorData::new(values.to_vec(), shape);
            let grad = Tensor::<D>::from_data(data, self.host).to_device(self.device);
            self.grads.register::<D>(param.id, grad);
        }
    }
}
