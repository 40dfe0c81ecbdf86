//! Stochastic depth (Huang et al. 2016) in torchvision's "row" mode.

use burn::module::{Flag, Module, Param};
use burn::tensor::{Distribution, Tensor};

/// Drops a residual branch for whole samples at random while training, like
/// `torchvision.ops.StochasticDepth(p, "row")`; the identity at inference.
///
/// Training means: the layer's `training` flag is set and the input lives on an autodiff device
/// (the rule Burn's `Dropout` and `BatchNorm` follow).
#[derive(Module, Debug)]
pub struct StochasticDepth {
    /// Probability of dropping the branch for one sample.
    pub prob: f64,
    /// Whether to behave as during training (cleared by `freeze`).
    pub training: Param<Flag>,
}

impl StochasticDepth {
    /// A stochastic-depth layer that drops with probability `prob` (in `[0, 1]`).
    pub fn new(prob: f64) -> Self {
        Self {
            prob,
            training: Param::from_bool(true),
        }
    }

    /// Scales each sample of `x` (`[B, ...]`) by `Bernoulli(1 - p) / (1 - p)` while training.
    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        if self.prob == 0.0 || !self.training.is_enabled() || !x.device().is_autodiff() {
            return x;
        }
        let survival = 1.0 - self.prob;
        let mut shape = [1; D];
        shape[0] = x.dims()[0];
        let noise = Tensor::<D>::random(shape, Distribution::Bernoulli(survival), &x.device());
        let noise = if survival > 0.0 {
            noise.div_scalar(survival)
        } else {
            noise
        };
        x * noise
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;

    #[test]
    fn identity_at_inference() {
        let device = Device::flex();
        let x = Tensor::<2>::ones([8, 3], &device);
        let y = StochasticDepth::new(0.5).forward(x.clone());
        assert_eq!(y.into_data(), x.into_data());
    }

    #[test]
    fn drops_or_rescales_whole_rows_while_training() {
        let device = Device::flex().autodiff();
        device.seed(7);
        let x = Tensor::<2>::ones([64, 5], &device);
        let y: Vec<f32> = StochasticDepth::new(0.5)
            .forward(x)
            .into_data()
            .try_to_vec()
            .unwrap();
        let rows: Vec<&[f32]> = y.chunks(5).collect();
        for row in &rows {
            assert!(row.iter().all(|v| *v == row[0]), "row not uniform: {row:?}");
            assert!(
                row[0] == 0.0 || (row[0] - 2.0).abs() < 1e-6,
                "bad scale {}",
                row[0]
            );
        }
        let dropped = rows.iter().filter(|r| r[0] == 0.0).count();
        assert!((10..=54).contains(&dropped), "dropped {dropped} of 64");
    }
}
