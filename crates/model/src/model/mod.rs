//! The EgoPAT3Dv2 network (config section `[model]`), in the reference's module layout:
//! `rgb_backbone -> v_t`; `hand(LM_t) -> h_t`; `fine(v_t ++ h_t) -> u_t`; `temporalnet(u_1..u_t) -> o_t`
//! with the LSTM's state at t = 1 from `initiala{1,2}(u_1)` (cells) and `contin{1,2}(u_1)` (hidden);
//! `x, y, z, time (o_t)` and `handx, handy (v_t)`.
//!
//! EgoPAT3Dv2_Full (our design; Table I's row has no reference code) adds EgoPAT3D's point-cloud
//! encoder as `pointcloud(P_t, m_t) -> p_t` ([`crate::pointcloud::PointBranch`]) and widens the
//! fusion to `fine(v_t ++ h_t ++ p_t)`; everything else is the EgoPAT3Dv2 network.

use burn::nn::LstmState;
use burn::prelude::*;

mod state;

pub use state::StreamState;

use crate::backbone::{Backbone, BackboneConfig, BackboneName, keys};
use crate::error::{ModelError, check_shape};
use crate::hand::LANDMARK_FEATURES;
use crate::head::{HeadConfig, Heads};
use crate::mlp::{Mlp, MlpConfig};
use crate::output::{ClipOutput, StepOutput};
use crate::pointcloud::{PointBranch, PointClip, PointCloudModelConfig};
use crate::positional;
use crate::temporal::{
    StackedLstmConfig, Temporal, TemporalNet, TemporalState, TransformerConfig,
    learned_initial_state,
};

/// Config section `[model]`: the architecture. G comes from `[head]`.
#[derive(Config, Debug)]
pub struct ModelConfig {
    /// Image backbone (`model.backbone`), its classifier replaced by Linear(-> width).
    #[config(default = "BackboneName::ConvnextTiny")]
    pub backbone: BackboneName,
    /// D, the feature width (`model.width`; 1024 in the paper, smaller for CPU-scale runs).
    #[config(default = 1024)]
    pub width: usize,
    /// Whether the hand landmarks are an input (`model.hand_input`); without, u_t = v_t.
    #[config(default = true)]
    pub hand_input: bool,
    /// LSTM or causal Transformer (`model.temporal`).
    #[config(default = "Temporal::Lstm")]
    pub temporal: Temporal,
    /// Add the sinusoidal frame-index encoding to u_t (`model.positional_encoding`; the
    /// reference's Transformer always adds it, its LSTM only when configured).
    #[config(default = false)]
    pub positional_encoding: bool,
    /// Which heads exist: "target" (x, y, z), "target+hand", "target+time" or "target+hand+time".
    #[config(default = "Heads::TargetHandTime")]
    pub heads: Heads,
    /// The Transformer variant's shape (`model.transformer.*`).
    #[config(default = "TransformerConfig::new()")]
    pub transformer: TransformerConfig,
    /// EgoPAT3Dv2_Full's point-cloud encoder (its width must be `width`); none in the RGB rows.
    pub pointcloud: Option<PointCloudModelConfig>,
}

/// The network. Field names are the reference `Baseline_RGB`'s state_dict prefixes.
#[derive(Module, Debug)]
pub struct Egopat3dNet {
    /// psi: image -> v_t [B, D].
    pub rgb_backbone: Backbone,
    /// phi: landmarks -> h_t, Linear(42 -> 2D), BN, ReLU, Linear(2D -> D); absent without hand input.
    pub hand: Option<Mlp>,
    /// Fusion: v_t ++ h_t (++ p_t) -> u_t, Linear(2D (3D) -> D), BN, ReLU, Linear(D -> D); absent
    /// without hand and point-cloud input.
    pub fine: Option<Mlp>,
    /// EgoPAT3Dv2_Full's point-cloud encoder: point clouds (+ motion) -> p_t [B, T, D].
    pub pointcloud: Option<PointBranch>,
    /// The temporal model.
    pub temporalnet: TemporalNet,
    /// MLP_c1: u_1 -> cell state of LSTM layer 0, Linear(D -> 2D), BN, ReLU, Linear(2D -> D).
    pub initiala1: Mlp,
    /// MLP_c2: u_1 -> cell state of LSTM layer 1.
    pub initiala2: Mlp,
    /// MLP_h1: u_1 -> hidden state of LSTM layer 0, Linear(D -> 3D), BN, ReLU, Linear(3D -> D).
    pub contin1: Mlp,
    /// MLP_h2: u_1 -> hidden state of LSTM layer 1.
    pub contin2: Mlp,
    /// x head on o_t, Linear(D -> 5D), BN, ReLU, Linear(5D -> G).
    pub x: Mlp,
    /// y head on o_t.
    pub y: Mlp,
    /// z head on o_t.
    pub z: Mlp,
    /// hand-x head on v_t (Hand Position Loss).
    pub handx: Option<Mlp>,
    /// hand-y head on v_t.
    pub handy: Option<Mlp>,
    /// time head on o_t (Time Loss).
    pub time: Option<Mlp>,
    /// Whether u_t gets the sinusoidal encoding of t.
    pub positional_encoding: bool,
    /// D.
    pub width: usize,
}

/// Per-frame features before the temporal model.
struct Features {
    /// v_t, [B, T, D].
    visual: Tensor<3>,
    /// u_t (with the positional encoding when configured), [B, T, D].
    fused: Tensor<3>,
}

impl ModelConfig {
    /// Checks the widths (D > 0; even with the positional encoding; divisible by the attention heads).
    pub fn validate(&self, head: &HeadConfig) -> Result<(), ModelError> {
        head.validate()?;
        if self.width == 0 {
            return Err(ModelError::Config {
                key: "model.width",
                reason: "need a positive width".into(),
            });
        }
        if self.positional_encoding {
            positional::check_width(self.width)?;
        }
        if let Some(points) = &self.pointcloud
            && points.width() != self.width
        {
            return Err(ModelError::Config {
                key: "model.width",
                reason: format!(
                    "the point-cloud encoder's width {} differs from model.width = {}",
                    points.width(),
                    self.width
                ),
            });
        }
        let t = &self.transformer;
        if self.temporal == Temporal::Transformer
            && (t.n_heads == 0 || !self.width.is_multiple_of(t.n_heads))
        {
            return Err(ModelError::Config {
                key: "model.transformer.n_heads",
                reason: format!(
                    "{} heads do not divide model.width = {}",
                    t.n_heads, self.width
                ),
            });
        }
        Ok(())
    }

    /// The backbone this model uses (classifier replaced by Linear(-> D)).
    pub fn backbone_config(&self) -> BackboneConfig {
        BackboneConfig::new(self.backbone, self.width, false)
    }

    /// Builds the network with G = `head.bins` (parameters are allocated lazily, on first use).
    pub fn init(&self, head: &HeadConfig, device: &Device) -> Result<Egopat3dNet, ModelError> {
        self.validate(head)?;
        let d = self.width;
        let mlp =
            |d_input, d_hidden, d_output| MlpConfig::new(d_input, d_hidden, d_output).init(device);
        let head_mlp = || mlp(d, 5 * d, head.bins);
        let hand_head = || self.heads.hand().then(head_mlp);
        let inputs = 1 + usize::from(self.hand_input) + usize::from(self.pointcloud.is_some());
        Ok(Egopat3dNet {
            rgb_backbone: self.backbone_config().init(device),
            hand: self.hand_input.then(|| mlp(LANDMARK_FEATURES, 2 * d, d)),
            fine: (inputs > 1).then(|| mlp(inputs * d, d, d)),
            pointcloud: match &self.pointcloud {
                Some(points) => Some(points.init_branch(device)?),
                None => None,
            },
            temporalnet: match self.temporal {
                Temporal::Lstm => TemporalNet::Lstm(StackedLstmConfig::new(d).init(device)),
                Temporal::Transformer => TemporalNet::Transformer(self.transformer.init(d, device)),
            },
            initiala1: mlp(d, 2 * d, d),
            initiala2: mlp(d, 2 * d, d),
            contin1: mlp(d, 3 * d, d),
            contin2: mlp(d, 3 * d, d),
            x: head_mlp(),
            y: head_mlp(),
            z: head_mlp(),
            handx: hand_head(),
            handy: hand_head(),
            time: self.heads.time().then(head_mlp),
            positional_encoding: self.positional_encoding,
            width: d,
        })
    }
}

impl Egopat3dNet {
    /// Trainable parameters as PyTorch counts them (`sum(p.numel() for p in m.parameters())`;
    /// Burn's `num_params` also counts BatchNorm running statistics).
    pub fn parameter_count(&self) -> usize {
        keys::parameter_count(self)
    }

    /// Whole clip: images [B, T, 3, H, W] and landmark vectors [B, T, 42] -> head scores [B, T, G].
    /// `heads = Target` skips the hand and time heads (not needed at inference).
    pub fn forward_clip(
        &self,
        images: Tensor<5>,
        landmarks: Tensor<3>,
        heads: Heads,
    ) -> Result<ClipOutput, ModelError> {
        self.forward_inputs(images, landmarks, None, heads)
    }

    /// [`Egopat3dNet::forward_clip`] of EgoPAT3Dv2_Full, with the clips' point clouds (and motion).
    pub fn forward_full_clip(
        &self,
        images: Tensor<5>,
        landmarks: Tensor<3>,
        points: &PointClip,
        heads: Heads,
    ) -> Result<ClipOutput, ModelError> {
        self.forward_inputs(images, landmarks, Some(points), heads)
    }

    /// The whole-clip forward of either.
    fn forward_inputs(
        &self,
        images: Tensor<5>,
        landmarks: Tensor<3>,
        points: Option<&PointClip>,
        heads: Heads,
    ) -> Result<ClipOutput, ModelError> {
        let [batch, frames, _, _, _] = images.dims();
        check_shape(
            "images",
            &images.dims(),
            &[None, None, Some(3), None, None],
            "[B, T, 3, H, W]",
        )?;
        check_shape(
            "landmarks",
            &landmarks.dims(),
            &[Some(batch), Some(frames), Some(LANDMARK_FEATURES)],
            "[B, T, 42] (B, T as the images)",
        )?;
        if frames == 0 {
            return Err(ModelError::Shape {
                what: "images",
                expected: "at least one frame".into(),
                got: images.dims().to_vec(),
            });
        }
        let visual = Tensor::stack(
            images
                .iter_dim(1)
                .map(|frame| self.rgb_backbone.forward(frame.squeeze_dim(1)))
                .collect(),
            1,
        );
        let points = match points {
            Some(clip) => {
                check_shape(
                    "point xyz",
                    &clip.xyz.dims(),
                    &[Some(batch), Some(frames), None, None],
                    "[B, T, N, 3] (B, T as the images)",
                )?;
                Some(self.point_features(clip)?)
            }
            None => None,
        };
        let features = self.fuse_clip(visual, landmarks, points, 0)?;
        let temporal = match &self.temporalnet {
            TemporalNet::Lstm(lstm) => {
                let first = features.fused.clone().narrow(1, 0, 1).squeeze_dim(1);
                lstm.forward(features.fused.clone(), self.initial_state(first))
                    .0
            }
            TemporalNet::Transformer(transformer) => transformer.forward(features.fused.clone()),
        };
        let aux = |wanted: bool, head: &Option<Mlp>, input: &Tensor<3>| {
            wanted
                .then(|| head.as_ref().map(|h| h.forward_frames(input.clone())))
                .flatten()
        };
        Ok(ClipOutput {
            x: self.x.forward_frames(temporal.clone()),
            y: self.y.forward_frames(temporal.clone()),
            z: self.z.forward_frames(temporal.clone()),
            hand_x: aux(heads.hand(), &self.handx, &features.visual),
            hand_y: aux(heads.hand(), &self.handy, &features.visual),
            time: aux(heads.time(), &self.time, &temporal),
        })
    }

    /// One streamed frame: image [B, 3, H, W] and landmark vector [B, 42], with the state of the
    /// previous frame (`None` at the first frame) -> new state and head scores [B, G].
    /// The same computation as [`Egopat3dNet::forward_clip`] frame by frame.
    pub fn step(
        &self,
        state: Option<StreamState>,
        image: Tensor<4>,
        landmarks: Tensor<2>,
        heads: Heads,
    ) -> Result<(StreamState, StepOutput), ModelError> {
        check_shape(
            "image",
            &image.dims(),
            &[None, Some(3), None, None],
            "[B, 3, H, W]",
        )?;
        let visual = self.rgb_backbone.forward(image);
        self.step_from_visual_feature(state, visual, landmarks, heads)
    }

    /// [`Egopat3dNet::step`] from the backbone's output v_t [B, D] (so that the backbone can run
    /// while the landmarks are still being detected).
    pub fn step_from_visual_feature(
        &self,
        state: Option<StreamState>,
        visual: Tensor<2>,
        landmarks: Tensor<2>,
        heads: Heads,
    ) -> Result<(StreamState, StepOutput), ModelError> {
        check_step_inputs(&visual, &landmarks, self.width)?;
        let frame = state.as_ref().map_or(0, |s| s.frame);
        let features = self.fuse_clip(
            visual.unsqueeze_dim(1),
            landmarks.unsqueeze_dim(1),
            None,
            frame,
        )?;
        let (visual, fused) = (features.visual.squeeze_dim::<2>(1), features.fused);
        let (temporal, memory) = match (&self.temporalnet, state.map(|s| s.temporal)) {
            (TemporalNet::Lstm(lstm), previous) => {
                let states = match previous {
                    Some(TemporalState::Lstm(states)) => states,
                    _ => self.initial_state(fused.clone().squeeze_dim(1)),
                };
                let (output, states) = lstm.forward(fused, states);
                (output.squeeze_dim::<2>(1), TemporalState::Lstm(states))
            }
            (TemporalNet::Transformer(transformer), previous) => {
                let mut history = match previous {
                    Some(TemporalState::Transformer(history)) => history,
                    _ => Vec::new(),
                };
                history.push(fused);
                let seen = history.len();
                let output =
                    transformer
                        .forward(Tensor::cat(history.clone(), 1))
                        .narrow(1, seen - 1, 1);
                (
                    output.squeeze_dim::<2>(1),
                    TemporalState::Transformer(history),
                )
            }
        };
        let aux = |wanted: bool, head: &Option<Mlp>, input: &Tensor<2>| {
            wanted
                .then(|| head.as_ref().map(|h| h.forward(input.clone())))
                .flatten()
        };
        let output = StepOutput {
            x: self.x.forward(temporal.clone()),
            y: self.y.forward(temporal.clone()),
            z: self.z.forward(temporal.clone()),
            hand_x: aux(heads.hand(), &self.handx, &visual),
            hand_y: aux(heads.hand(), &self.handy, &visual),
            time: aux(heads.time(), &self.time, &temporal),
        };
        let state = StreamState {
            frame: frame + 1,
            temporal: memory,
        };
        Ok((state, output))
    }

    /// The LSTM state at t = 1 from u_1 [B, D]: layer k gets (cell, hidden) =
    /// (initiala{k}(u_1), contin{k}(u_1)).
    pub fn initial_state(&self, first: Tensor<2>) -> Vec<LstmState<2>> {
        learned_initial_state(
            [&self.initiala1, &self.initiala2],
            [&self.contin1, &self.contin2],
            first,
        )
    }

    /// p [B, T, D] of point-cloud clips, by the point-cloud encoder.
    fn point_features(&self, clip: &PointClip) -> Result<Tensor<3>, ModelError> {
        match &self.pointcloud {
            Some(branch) => branch.forward(clip),
            None => Err(ModelError::Shape {
                what: "point clouds",
                expected: "none: this network has no point-cloud encoder".into(),
                got: clip.xyz.dims().to_vec(),
            }),
        }
    }

    /// v [B, T, D], landmarks [B, T, 42] and point features p [B, T, D] of frames `start..` ->
    /// (v, u). The point features are required exactly when the network has the encoder.
    fn fuse_clip(
        &self,
        visual: Tensor<3>,
        landmarks: Tensor<3>,
        points: Option<Tensor<3>>,
        start: usize,
    ) -> Result<Features, ModelError> {
        if self.pointcloud.is_some() && points.is_none() {
            return Err(ModelError::Shape {
                what: "point clouds",
                expected: "each frame's point cloud: EgoPAT3Dv2_Full reads them beside the frames \
                           (whole clips only, not streamed frame by frame)"
                    .into(),
                got: Vec::new(),
            });
        }
        let fused = match &self.fine {
            Some(fine) => {
                let hand = self.hand.as_ref().map(|h| h.forward_frames(landmarks));
                let inputs = std::iter::once(visual.clone()).chain(hand).chain(points);
                fine.forward_frames(Tensor::cat(inputs.collect(), 2))
            }
            None => visual.clone(),
        };
        let fused = if self.positional_encoding {
            let [_, frames, width] = fused.dims();
            let pe = positional::encoding(start, frames, width, &fused.device());
            fused + pe.unsqueeze_dim(0)
        } else {
            fused
        };
        Ok(Features { visual, fused })
    }
}

/// Checks a step's inputs after the backbone: v_t [B, D] and landmarks [B, 42].
pub(crate) fn check_step_inputs(
    visual: &Tensor<2>,
    landmarks: &Tensor<2>,
    width: usize,
) -> Result<(), ModelError> {
    let [batch, _] = visual.dims();
    check_shape(
        "visual features",
        &visual.dims(),
        &[None, Some(width)],
        "[B, D]",
    )?;
    check_shape(
        "landmarks",
        &landmarks.dims(),
        &[Some(batch), Some(LANDMARK_FEATURES)],
        "[B, 42] (B as the image)",
    )
}

#[cfg(test)]
mod tests;
