//! Reading Burn modules' weights into plain host buffers (Burn's layouts), with eval-mode
//! BatchNorm folded into the Linear before it.

use burn::nn::{BatchNorm, LayerNorm, Linear};
use burn::prelude::*;
use egopat3d_kernels::convnext::NormWeights;
use egopat3d_kernels::{KernelError, LinearWeights, Precision, Rows};

use crate::error::ModelError;

/// The values of `tensor` as f32, row-major.
pub(crate) fn values<const R: usize>(
    what: &str,
    tensor: &Tensor<R>,
) -> Result<Vec<f32>, ModelError> {
    tensor
        .try_to_vec_as::<f32>()
        .map_err(|e| weights_error(what, e.to_string()))
}

/// The values of `tensor` as f32, row-major, taking its buffer without a copy where it is the
/// only owner (a parameter moved out of its module).
pub(crate) fn owned_values<const R: usize>(
    what: &str,
    tensor: Tensor<R>,
) -> Result<Vec<f32>, ModelError> {
    tensor
        .try_into_data_as::<f32>()
        .map_err(|e| weights_error(what, e.to_string()))?
        .try_into_vec::<f32>()
        .map_err(|e| weights_error(what, e.to_string()))
}

/// The values of an input tensor as f32, row-major (a failed read is [`ModelError::Input`]).
pub(crate) fn input_values<const R: usize>(
    what: &'static str,
    tensor: &Tensor<R>,
) -> Result<Vec<f32>, ModelError> {
    tensor
        .try_to_vec_as::<f32>()
        .map_err(|e| input_error(what, e.to_string()))
}

/// A [`ModelError::Input`] about `what`.
pub(crate) fn input_error(what: &'static str, reason: String) -> ModelError {
    ModelError::Input { what, reason }
}

/// A [`ModelError::FastWeights`] about `what`.
pub(crate) fn weights_error(what: &str, reason: String) -> ModelError {
    ModelError::FastWeights {
        what: what.to_string(),
        reason,
    }
}

/// A kernel's refusal of the weights, as a [`ModelError::FastWeights`].
pub(crate) fn kernel_error(what: &str, error: KernelError) -> ModelError {
    weights_error(what, error.to_string())
}

/// A Linear's weight `[inputs, outputs]` and bias, moved out of the module (without a copy).
pub(crate) fn linear(what: &str, linear: Linear) -> Result<LinearWeights, ModelError> {
    let weight = linear.weight.into_value();
    let [inputs, outputs] = weight.dims();
    let bias = match linear.bias {
        Some(b) => Some(owned_values(&format!("{what}.bias"), b.into_value())?),
        None => None,
    };
    Ok(LinearWeights {
        weight: owned_values(&format!("{what}.weight"), weight)?,
        bias,
        inputs,
        outputs,
    })
}

/// A LayerNorm's gamma and beta (zeros when it has no beta).
pub(crate) fn layer_norm(what: &str, norm: &LayerNorm) -> Result<NormWeights, ModelError> {
    let gamma = values(&format!("{what}.gamma"), &norm.gamma.val())?;
    let beta = match &norm.beta {
        Some(b) => values(&format!("{what}.beta"), &b.val())?,
        None => vec![0.0; gamma.len()],
    };
    Ok(NormWeights { gamma, beta })
}

/// `linear` followed by eval-mode `norm` as one Linear: with s = gamma / sqrt(var + eps),
/// W' = W s (per output column, in place) and b' = (b - mean) s + beta. Computed in f64.
pub(crate) fn fold_batch_norm(
    what: &str,
    linear: LinearWeights,
    norm: &BatchNorm,
) -> Result<LinearWeights, ModelError> {
    let read = |name: &str, t: Tensor<1>| values(&format!("{what}.norm.{name}"), &t);
    let gamma = read("gamma", norm.gamma.val())?;
    let beta = read("beta", norm.beta.val())?;
    let mean = read("running_mean", norm.running_mean.value_sync())?;
    let var = read("running_var", norm.running_var.value_sync())?;
    let n = linear.outputs;
    if [&gamma, &beta, &mean, &var].iter().any(|v| v.len() != n) {
        return Err(weights_error(
            what,
            format!("BatchNorm width differs from the Linear's {n} outputs"),
        ));
    }
    let scale: Vec<f64> = gamma
        .iter()
        .zip(&var)
        .map(|(&g, &v)| f64::from(g) / (f64::from(v) + norm.epsilon).sqrt())
        .collect();
    let mut weight = linear.weight;
    for row in weight.chunks_exact_mut(n) {
        row.iter_mut()
            .zip(&scale)
            .for_each(|(w, s)| *w = (f64::from(*w) * s) as f32);
    }
    let bias = (0..n)
        .map(|j| {
            let b = linear.bias.as_ref().map_or(0.0, |b| f64::from(b[j]));
            ((b - f64::from(mean[j])) * scale[j] + f64::from(beta[j])) as f32
        })
        .collect();
    Ok(LinearWeights {
        weight,
        bias: Some(bias),
        ..linear
    })
}

/// Packs host weights into a kernel Linear run at one row per stream (`Rows::Few`, or
/// `Rows::FewSparse` for a layer whose inputs come out of a ReLU).
pub(crate) fn pack(
    what: &str,
    weights: LinearWeights,
    precision: Precision,
    rows: Rows,
) -> Result<egopat3d_kernels::Linear, ModelError> {
    egopat3d_kernels::Linear::new(
        what,
        weights.weight,
        weights.bias.as_deref(),
        [weights.inputs, weights.outputs],
        precision,
        rows,
    )
    .map_err(|e| kernel_error(what, e))
}
