//! The reference's `TransformerPureEncoder`: dropout on the input, then a post-norm Transformer
//! encoder with a causal ("no peek") mask.

use burn::nn::attention::generate_autoregressive_mask;
use burn::nn::transformer::{
    TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput,
};
use burn::nn::{Dropout, DropoutConfig};
use burn::prelude::*;

/// Config section `[model.transformer]` (d_model is `model.width`).
#[derive(Config, Debug)]
pub struct TransformerConfig {
    /// Encoder layers.
    #[config(default = 2)]
    pub layers: usize,
    /// Attention heads (must divide `model.width`).
    #[config(default = 8)]
    pub n_heads: usize,
    /// Feed-forward width.
    #[config(default = 2048)]
    pub d_ff: usize,
    /// Dropout on the input and inside every layer (the reference's 0.5).
    #[config(default = 0.5)]
    pub dropout: f64,
}

/// Causal Transformer over the fused features.
#[derive(Module, Debug)]
pub struct CausalTransformer {
    /// The reference's `pos_encoder.dropout` (its sinusoid is `model.positional_encoding`).
    pub input_dropout: Dropout,
    /// The reference's `transformer_encoder` (post-norm, ReLU).
    pub encoder: TransformerEncoder,
}

impl TransformerConfig {
    /// Builds the encoder with d_model = `width`.
    pub fn init(&self, width: usize, device: &Device) -> CausalTransformer {
        CausalTransformer {
            input_dropout: DropoutConfig::new(self.dropout).init(),
            encoder: TransformerEncoderConfig::new(width, self.d_ff, self.n_heads, self.layers)
                .with_dropout(self.dropout)
                .with_norm_first(false)
                .with_activation(burn::nn::activation::ActivationConfig::Relu)
                .init(device),
        }
    }
}

impl CausalTransformer {
    /// [B, T, D] -> [B, T, D]; output t attends to inputs 1..=t only.
    pub fn forward(&self, input: Tensor<3>) -> Tensor<3> {
        let [batch, frames, _] = input.dims();
        let mask = generate_autoregressive_mask(batch, frames, &input.device());
        let input = self.input_dropout.forward(input);
        self.encoder
            .forward(TransformerEncoderInput::new(input).mask_attn(mask))
    }
}
