//! Sinusoidal positional encoding of the frame index (the reference's `PositionalEncoding`).

use burn::prelude::*;

use crate::error::ModelError;

/// pe[t, 2i] = sin(t w_i), pe[t, 2i+1] = cos(t w_i), w_i = exp(-2i ln(10000) / D), computed in f32
/// as torch does. Positions past the reference's table of 100 use the same formula.
pub fn encoding(start: usize, frames: usize, width: usize, device: &Device) -> Tensor<2> {
    let data = values(start, frames, width);
    Tensor::from_data(TensorData::new(data, [frames, width]), device)
}

/// The values of [`encoding`] on the host, row-major [frames, width].
pub fn values(start: usize, frames: usize, width: usize) -> Vec<f32> {
    let mut data = vec![0.0f32; frames * width];
    let scale = (-(10000.0f64).ln() / width as f64) as f32;
    for t in 0..frames {
        let position = (start + t) as f32;
        for i in (0..width).step_by(2) {
            let rate = (i as f32 * scale).exp();
            let angle = position * rate;
            data[t * width + i] = angle.sin();
            if i + 1 < width {
                data[t * width + i + 1] = angle.cos();
            }
        }
    }
    data
}

/// The encoding needs pairs of features.
pub(crate) fn check_width(width: usize) -> Result<(), ModelError> {
    if width % 2 == 1 {
        return Err(ModelError::Config {
            key: "model.positional_encoding",
            reason: format!("the sinusoidal encoding needs an even model.width, got {width}"),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sinusoid_values_by_hand() {
        let width = 4;
        let pe = encoding(2, 2, width, &Device::flex())
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        // Positions 2 and 3; rates 1 and 10000^(-2/4) = 0.01.
        let want = [
            2f64.sin(),
            2f64.cos(),
            0.02f64.sin(),
            0.02f64.cos(),
            3f64.sin(),
            3f64.cos(),
            0.03f64.sin(),
            0.03f64.cos(),
        ];
        for (g, w) in pe.iter().zip(want) {
            assert!((*g as f64 - w).abs() < 1e-6, "{g} vs {w}");
        }
        assert!(check_width(5).is_err() && check_width(6).is_ok());
    }
}
