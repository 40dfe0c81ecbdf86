//! What the network returns: raw head scores, and their decoding into positions, hand and time.

use burn::prelude::*;

use crate::head::Decoder;

/// Head scores of a whole clip, each [B, T, G]; the auxiliary heads are present when the model
/// has them and the caller asked for them.
#[derive(Debug, Clone)]
pub struct ClipOutput {
    /// x head on the temporal output.
    pub x: Tensor<3>,
    /// y head on the temporal output.
    pub y: Tensor<3>,
    /// z head on the temporal output.
    pub z: Tensor<3>,
    /// hand-x head on the visual feature.
    pub hand_x: Option<Tensor<3>>,
    /// hand-y head on the visual feature.
    pub hand_y: Option<Tensor<3>>,
    /// time head on the temporal output.
    pub time: Option<Tensor<3>>,
}

/// Head scores of one streamed frame, each [B, G].
#[derive(Debug, Clone)]
pub struct StepOutput {
    /// x head.
    pub x: Tensor<2>,
    /// y head.
    pub y: Tensor<2>,
    /// z head.
    pub z: Tensor<2>,
    /// hand-x head, when computed.
    pub hand_x: Option<Tensor<2>>,
    /// hand-y head, when computed.
    pub hand_y: Option<Tensor<2>>,
    /// time head, when computed.
    pub time: Option<Tensor<2>>,
}

impl ClipOutput {
    /// Decoded (x, y, z) in metres, [B, T, 3].
    pub fn position(&self, decoder: &Decoder) -> Tensor<3> {
        stack_decoded(decoder, [&self.x, &self.y, &self.z])
    }

    /// Decoded hand position (normalized image x, y), [B, T, 2].
    pub fn hand(&self, decoder: &Decoder) -> Option<Tensor<3>> {
        Some(stack_decoded(
            decoder,
            [self.hand_x.as_ref()?, self.hand_y.as_ref()?],
        ))
    }

    /// Decoded time fraction t/T, [B, T].
    pub fn time(&self, decoder: &Decoder) -> Option<Tensor<2>> {
        Some(decoder.decode(self.time.clone()?))
    }
}

impl StepOutput {
    /// Decoded (x, y, z) in metres, [B, 3].
    pub fn position(&self, decoder: &Decoder) -> Tensor<2> {
        stack_decoded_frame(decoder, [&self.x, &self.y, &self.z])
    }

    /// Decoded hand position, [B, 2].
    pub fn hand(&self, decoder: &Decoder) -> Option<Tensor<2>> {
        Some(stack_decoded_frame(
            decoder,
            [self.hand_x.as_ref()?, self.hand_y.as_ref()?],
        ))
    }

    /// Decoded time fraction, [B].
    pub fn time(&self, decoder: &Decoder) -> Option<Tensor<1>> {
        Some(decoder.decode_frame(self.time.clone()?))
    }
}

/// Decodes each [B, T, G] score tensor and stacks the values as the last axis.
pub(crate) fn stack_decoded<const N: usize>(
    decoder: &Decoder,
    heads: [&Tensor<3>; N],
) -> Tensor<3> {
    Tensor::stack(
        heads.iter().map(|s| decoder.decode((*s).clone())).collect(),
        2,
    )
}

fn stack_decoded_frame<const N: usize>(decoder: &Decoder, heads: [&Tensor<2>; N]) -> Tensor<2> {
    Tensor::stack(
        heads
            .iter()
            .map(|s| decoder.decode_frame((*s).clone()))
            .collect(),
        1,
    )
}
