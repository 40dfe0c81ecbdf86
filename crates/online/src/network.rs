//! The network a predictor runs, split where MediaPipe Hands can overlap it: the backbone needs
//! only the image, the rest of the step needs the landmarks too.

use burn::prelude::*;
use egopat3d_model::head::Heads;
use egopat3d_model::model::{Egopat3dNet, StreamState};
use egopat3d_model::output::StepOutput;
use egopat3d_model::temporal::TemporalNet;

use crate::error::Result;

/// A predictor's network (x, y, z heads only).
pub enum Network {
    /// Burn's module on its device.
    Burn(Egopat3dNet),
}

impl Network {
    /// Whether u_t reads the hand landmarks.
    pub fn hand_input(&self) -> bool {
        match self {
            Network::Burn(m) => m.hand.is_some(),
        }
    }

    /// Whether streams in one step must sit at the same frame index (Transformer history,
    /// positional encoding).
    pub fn frame_aligned(&self) -> bool {
        match self {
            Network::Burn(m) => {
                matches!(m.temporalnet, TemporalNet::Transformer(_)) || m.positional_encoding
            }
        }
    }

    /// v_t [B, D] of images [B, 3, H, W].
    pub fn visual(&self, image: Tensor<4>) -> Result<Tensor<2>> {
        match self {
            Network::Burn(m) => Ok(m.rgb_backbone.forward(image)),
        }
    }

    /// The rest of the step from v_t [B, D] and the landmark vectors [B, 42].
    pub fn step_visual(
        &self,
        state: Option<StreamState>,
        visual: Tensor<2>,
        landmarks: Tensor<2>,
    ) -> Result<(StreamState, StepOutput)> {
        match self {
            Network::Burn(m) => Ok(m.step_visual(state, visual, landmarks, Heads::Twr)?),
        }
    }
}
