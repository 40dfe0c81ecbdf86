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

use burn::backend::DispatchDevice;
use burn::backend::flex::FlexTensor;
use burn::tensor::{Device, Shape, TensorData};

/// Whether tensors on `device` run on flex (with or without autodiff).
fn on_flex(device: &Device) -> bool {
    matches!(
        device.clone().inner().as_dispatch(),
        DispatchDevice::Flex(_)
    )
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
