//! [`Mlp`] (Linear, BatchNorm, ReLU, Linear) in eval mode as two kernel Linears, the second
//! skipping the zeros the ReLU leaves.

use egopat3d_kernels::{Epilogue, Linear, Precision, Rows};

use super::extract;
use crate::error::ModelError;
use crate::mlp::Mlp;

/// Linear with the BatchNorm folded in and ReLU as its epilogue, then Linear.
#[derive(Debug, Clone)]
pub(crate) struct FastMlp {
    fc1: Linear,
    fc2: Linear,
}

impl FastMlp {
    /// From the Burn block (`what` names it in errors); BatchNorm uses its running statistics.
    /// The block is moved in: each Linear's weights are read without a copy and dropped once
    /// packed.
    pub(crate) fn new(what: &str, mlp: Mlp, precision: Precision) -> Result<Self, ModelError> {
        let Mlp { fc1, norm, fc2, .. } = mlp;
        let fc1 = extract::linear(&format!("{what}.fc1"), fc1)?;
        let fc1 = extract::fold_batch_norm(what, fc1, &norm)?;
        let fc1 = extract::pack(&format!("{what}.fc1"), fc1, precision, Rows::Few)?;
        let fc2 = extract::linear(&format!("{what}.fc2"), fc2)?;
        Ok(Self {
            fc1,
            // Its inputs are fc1's ReLU outputs: about half of them zero, whose rows it skips.
            fc2: extract::pack(&format!("{what}.fc2"), fc2, precision, Rows::FewSparse)?,
        })
    }

    /// Input features.
    pub(crate) fn inputs(&self) -> usize {
        self.fc1.inputs()
    }

    /// Output features.
    pub(crate) fn outputs(&self) -> usize {
        self.fc2.outputs()
    }

    /// `x` [m, inputs] -> [m, outputs].
    pub(crate) fn forward(&self, x: &[f32], m: usize) -> Vec<f32> {
        let mut hidden = vec![0.0; m * self.fc1.outputs()];
        self.fc1.forward(x, m, &mut hidden, Epilogue::Relu);
        let mut out = vec![0.0; m * self.fc2.outputs()];
        self.fc2.forward(&hidden, m, &mut out, Epilogue::None);
        out
    }
}
