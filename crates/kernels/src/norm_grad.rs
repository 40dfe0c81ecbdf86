//! The backward pass of LayerNorm over the last dimension, for training: per row the mean and
//! reciprocal standard deviation again, then `dx = rstd (g γ - mean(g γ) - x̂ mean(g γ x̂))`, and
//! the sums `dγ = Σ g x̂`, `dβ = Σ g` over rows. Rows run in fixed blocks of [`ROWS_PER_TASK`],
//! one rayon task each, and the blocks' partial sums are added in block order, so the result does
//! not depend on the thread count. Burn's generic backward differentiates each of the ten tensor
//! operations its LayerNorm is written in, one pass over the tensor each.

use rayon::prelude::*;

use crate::error::KernelError;

/// Rows per task (and per partial sum of dγ and dβ).
pub const ROWS_PER_TASK: usize = 64;

/// The gradients of a LayerNorm.
#[derive(Clone, Debug, PartialEq)]
pub struct LayerNormGrads {
    /// Of the input, its shape (rows x width, row-major).
    pub input: Vec<f32>,
    /// Of γ, `[width]`.
    pub gamma: Vec<f32>,
    /// Of β, `[width]`.
    pub beta: Vec<f32>,
}

/// The gradients of `y = (x - mean) / sqrt(var + epsilon) * gamma + beta` over rows of
/// `gamma.len()` values, given `grad` = dL/dy (the biased variance, as torch and Burn).
pub fn layer_norm_backward(
    x: &[f32],
    gamma: &[f32],
    grad: &[f32],
    epsilon: f32,
) -> Result<LayerNormGrads, KernelError> {
    let width = gamma.len();
    if width == 0 || !x.len().is_multiple_of(width) || grad.len() != x.len() {
        return Err(KernelError::InputShape {
            what: "layer norm backward".into(),
            detail: format!(
                "input of {} and output gradient of {} values for rows of {width}",
                x.len(),
                grad.len()
            ),
        });
    }
    let mut input = vec![0f32; x.len()];
    let block = ROWS_PER_TASK * width;
    let partial: Vec<(Vec<f32>, Vec<f32>)> = input
        .par_chunks_mut(block)
        .zip(x.par_chunks(block).zip(grad.par_chunks(block)))
        .map(|(dx, (xs, gs))| {
            let (mut dgamma, mut dbeta) = (vec![0f32; width], vec![0f32; width]);
            let mut xhat = vec![0f32; width];
            for ((dx, x), g) in dx
                .chunks_exact_mut(width)
                .zip(xs.chunks_exact(width))
                .zip(gs.chunks_exact(width))
            {
                let n = width as f32;
                let mean = x.iter().sum::<f32>() / n;
                let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / n;
                let rstd = 1.0 / (var + epsilon).sqrt();
                let (mut a, mut b) = (0f32, 0f32);
                for i in 0..width {
                    xhat[i] = (x[i] - mean) * rstd;
                    let gg = g[i] * gamma[i];
                    a += gg;
                    b += gg * xhat[i];
                    dgamma[i] += g[i] * xhat[i];
                    dbeta[i] += g[i];
                }
                let (a, b) = (a / n, b / n);
                for i in 0..width {
                    dx[i] = rstd * (g[i] * gamma[i] - a - xhat[i] * b);
                }
            }
            (dgamma, dbeta)
        })
        .collect();
    let (mut dgamma, mut dbeta) = (vec![0f32; width], vec![0f32; width]);
    for (pg, pb) in &partial {
        for i in 0..width {
            dgamma[i] += pg[i];
            dbeta[i] += pb[i];
        }
    }
    Ok(LayerNormGrads {
        input,
        gamma: dgamma,
        beta: dbeta,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_values::uniform as values;

    /// L = sum(y * weights) of the LayerNorm in f64.
    fn loss(x: &[f64], gamma: &[f64], beta: &[f64], weights: &[f64], eps: f64) -> f64 {
        let w = gamma.len();
        x.chunks(w)
            .zip(weights.chunks(w))
            .map(|(row, wt)| {
                let mean = row.iter().sum::<f64>() / w as f64;
                let var = row.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / w as f64;
                (0..w)
                    .map(|i| ((row[i] - mean) / (var + eps).sqrt() * gamma[i] + beta[i]) * wt[i])
                    .sum::<f64>()
            })
            .sum()
    }

    #[test]
    fn gradients_match_central_differences() {
        let eps = 1e-6;
        // 130 rows: two full blocks and a partial one.
        for (rows, width) in [(130, 5), (3, 16), (1, 1)] {
            let x = values(rows * width, 7);
            let gamma = values(width, 8);
            let beta = values(width, 9);
            let weights = values(rows * width, 10);
            let got = layer_norm_backward(&x, &gamma, &weights, eps as f32).unwrap();
            let d = |v: &[f32]| v.iter().map(|&a| a as f64).collect::<Vec<_>>();
            let (x, gamma, beta, weights) = (d(&x), d(&gamma), d(&beta), d(&weights));
            let h = 1e-4;
            let diff = |f: &dyn Fn(f64) -> f64| (f(h) - f(-h)) / (2.0 * h);
            for i in 0..x.len() {
                let want = diff(&|e| {
                    let mut x = x.clone();
                    x[i] += e;
                    loss(&x, &gamma, &beta, &weights, eps)
                });
                assert!(
                    (got.input[i] as f64 - want).abs() < 1e-4,
                    "{rows}x{width} dx[{i}]"
                );
            }
            for i in 0..width {
                let want_g = diff(&|e| {
                    let mut g = gamma.clone();
                    g[i] += e;
                    loss(&x, &g, &beta, &weights, eps)
                });
                let want_b = diff(&|e| {
                    let mut b = beta.clone();
                    b[i] += e;
                    loss(&x, &gamma, &b, &weights, eps)
                });
                assert!((got.gamma[i] as f64 - want_g).abs() < 1e-4, "dgamma[{i}]");
                assert!((got.beta[i] as f64 - want_b).abs() < 1e-4, "dbeta[{i}]");
            }
        }
    }

    #[test]
    fn ragged_input_is_named() {
        let e = layer_norm_backward(&[0.0; 7], &[1.0; 3], &[0.0; 7], 1e-6).unwrap_err();
        assert!(e.to_string().contains("rows of 3"), "{e}");
    }
}
