//! A Linear layer's weights as plain buffers in Burn's layout, before [`super::Linear`] packs them.

/// A Linear layer's weights: `weight` `[inputs, outputs]` (Burn's layout), `bias` `[outputs]`.
#[derive(Debug, Clone, Default)]
pub struct LinearWeights {
    /// `[inputs, outputs]`.
    pub weight: Vec<f32>,
    /// `[outputs]`.
    pub bias: Option<Vec<f32>>,
    /// Input features.
    pub inputs: usize,
    /// Output features.
    pub outputs: usize,
}
