//! EgoPAT3D's point-cloud network (the reference's `Baseline`; Table I rows EgoPAT3D_VF and
//! EgoPAT3D), config section `[pointcloud_model]`, in the reference's module layout:
//! `backbone(P_t) -> f_t` (PointConv, [`crate::pointconv`]); `mlp_semantic(f_t) -> s_t`;
//! with motion, `mlp_geometry(m_t) -> g_t` and `fine(s_t ++ g_t) -> u_t`, else `u_t = s_t`;
//! `temporalnet(u_1..u_t) -> o_t` with the LSTM's state at t = 1 from `initiala{1,2}(u_1)`
//! (cells) and `contin{1,2}(u_1)` (hidden); `x, y, z (o_t)`. Trained with the loss `Ori`.
//!
//! m_t is the 18-number motion vector: the 12 entries of frame t's own 3x4 odometry matrix,
//! row-major (not chained), then its 6 IMU values.
//!
//! ## EgoPAT3Dv2_Full
//!
//! Table I's EgoPAT3Dv2_Full (point cloud + motion + RGB) has no reference code. Our design keeps
//! the EgoPAT3Dv2 network ([`crate::model`]: ConvNeXt-Tiny, hand MLP, LSTM with the learned
//! initial state, x/y/z/hand/time heads, the full loss and the hand-guided post-processing) and
//! adds EgoPAT3D's point-cloud encoder ([`PointBranch`], the field `pointcloud` of
//! [`crate::model::Egopat3dNet`]) fused as EgoPAT3D fuses it: `p_t = fine(mlp_semantic(
//! backbone(P_t)) ++ mlp_geometry(m_t))` exactly as this module computes u_t (same widths and
//! field names under a `pointcloud.` prefix), and the EgoPAT3Dv2 fusion MLP widened from 2D to 3D
//! inputs: `u_t = fine(v_t ++ h_t ++ p_t)`, Linear(3D -> D), BN, ReLU, Linear(D -> D). The hand
//! head stays on v_t. At D = 1024 it adds [`FULL_EXTRA_PARAMETERS`] parameters to the EgoPAT3Dv2
//! network: the PointConv backbone (18,901,713), `mlp_semantic` (2,101,248), `mlp_geometry`
//! (2,141,184), the point-cloud `fine` (3,149,824) and 1024 x 1024 more weights in `fine`'s first
//! Linear (1,048,576).

use burn::prelude::*;

mod branch;

pub use branch::PointBranch;

use crate::error::ModelError;
use crate::head::HeadConfig;
use crate::mlp::{Mlp, MlpConfig};
use crate::output::ClipOutput;
use crate::pointconv::{PointConvBackbone, PointConvConfig};
use crate::temporal::{StackedLstm, StackedLstmConfig, learned_initial_state};
use branch::PointParts;

/// Width of the motion vector m_t: a 3x4 odometry matrix and 6 IMU values.
pub use egopat3d_data::sensors::MOTION_FEATURES;

/// Parameters EgoPAT3Dv2_Full adds to the EgoPAT3Dv2 network at D = 1024 (EgoPAT3D's point-cloud
/// branch with motion, without its LSTM, initial-state MLPs and heads, plus the 1024 x 1024
/// weights of the wider `fine`).
pub const FULL_EXTRA_PARAMETERS: usize = 27_342_545;

/// Config section `[pointcloud_model]`.
#[derive(Config, Debug)]
pub struct PointCloudModelConfig {
    /// The PointConv backbone (`pointconv.*`); its last width is D.
    #[config(default = "PointConvConfig::new()")]
    pub pointconv: PointConvConfig,
    /// Whether the motion vector is an input (`pointcloud_model.motion`; EgoPAT3D: true,
    /// EgoPAT3D_VF: false).
    #[config(default = true)]
    pub motion: bool,
}

/// The network; field names are the reference `Baseline`'s state_dict prefixes.
#[derive(Module, Debug)]
pub struct PointCloudNet {
    /// PointConv: points -> f_t [B, D].
    pub backbone: PointConvBackbone,
    /// f_t -> s_t, Linear(D -> D), BN, ReLU, Linear(D -> D).
    pub mlp_semantic: Mlp,
    /// m_t -> g_t, Linear(18 -> 2D), BN, ReLU, Linear(2D -> D); absent without motion.
    pub mlp_geometry: Option<Mlp>,
    /// s_t ++ g_t -> u_t, Linear(2D -> D), BN, ReLU, Linear(D -> D); absent without motion.
    pub fine: Option<Mlp>,
    /// `nn.LSTM(D, D, 2)`.
    pub temporalnet: StackedLstm,
    /// u_1 -> cell state of LSTM layer 0, Linear(D -> 2D), BN, ReLU, Linear(2D -> D).
    pub initiala1: Mlp,
    /// u_1 -> cell state of LSTM layer 1.
    pub initiala2: Mlp,
    /// u_1 -> hidden state of LSTM layer 0, Linear(D -> 3D), BN, ReLU, Linear(3D -> D).
    pub contin1: Mlp,
    /// u_1 -> hidden state of LSTM layer 1.
    pub contin2: Mlp,
    /// x head on o_t, Linear(D -> 5D), BN, ReLU, Linear(5D -> G).
    pub x: Mlp,
    /// y head on o_t.
    pub y: Mlp,
    /// z head on o_t.
    pub z: Mlp,
}

/// A batch of point-cloud clips padded to T frames of N points.
#[derive(Debug, Clone)]
pub struct PointClip {
    /// Coordinates in the frame's camera, metres, [B, T, N, 3].
    pub xyz: Tensor<4>,
    /// Colours, RGB in [0, 1], [B, T, N, 3].
    pub colour: Tensor<4>,
    /// Motion vectors m_t, [B, T, 18]; required exactly when the model has the motion branch.
    pub motion: Option<Tensor<3>>,
}

impl PointCloudModelConfig {
    /// The CPU-scale network of the same structure ([`PointConvConfig::cpu_scale`], D = `width`).
    pub fn cpu_scale(width: usize, motion: bool) -> Self {
        Self::new()
            .with_pointconv(PointConvConfig::cpu_scale(width))
            .with_motion(motion)
    }

    /// D, the feature width.
    pub fn width(&self) -> usize {
        self.pointconv.width()
    }

    /// Builds the network with G = `head.bins`.
    pub fn init(&self, head: &HeadConfig, device: &Device) -> Result<PointCloudNet, ModelError> {
        head.validate()?;
        let d = self.width();
        let mlp = |i, h, o| MlpConfig::new(i, h, o).init(device);
        Ok(PointCloudNet {
            backbone: self.pointconv.init(device)?,
            mlp_semantic: mlp(d, d, d),
            mlp_geometry: self.motion.then(|| mlp(MOTION_FEATURES, 2 * d, d)),
            fine: self.motion.then(|| mlp(2 * d, d, d)),
            temporalnet: StackedLstmConfig::new(d).init(device),
            initiala1: mlp(d, 2 * d, d),
            initiala2: mlp(d, 2 * d, d),
            contin1: mlp(d, 3 * d, d),
            contin2: mlp(d, 3 * d, d),
            x: mlp(d, 5 * d, head.bins),
            y: mlp(d, 5 * d, head.bins),
            z: mlp(d, 5 * d, head.bins),
        })
    }
}

impl PointCloudNet {
    /// Trainable parameters as PyTorch counts them (BatchNorm running statistics excluded).
    pub fn parameter_count(&self) -> usize {
        crate::backbone::keys::parameter_count(self)
    }

    /// Whole clips -> x/y/z head scores [B, T, G] (no hand or time heads). In training mode each
    /// frame is its own BatchNorm batch, as the reference calls every block once per frame.
    pub fn forward_clip(
        &self,
        clip: &PointClip,
        pointconv: &PointConvConfig,
    ) -> Result<ClipOutput, ModelError> {
        let fused = PointParts {
            backbone: &self.backbone,
            mlp_semantic: &self.mlp_semantic,
            mlp_geometry: self.mlp_geometry.as_ref(),
            fine: self.fine.as_ref(),
        }
        .encode(clip, pointconv)?;
        let first = fused.clone().narrow(1, 0, 1).squeeze_dim::<2>(1);
        let states = learned_initial_state(
            [&self.initiala1, &self.initiala2],
            [&self.contin1, &self.contin2],
            first,
        );
        let (temporal, _) = self.temporalnet.forward(fused, states);
        Ok(ClipOutput {
            x: self.x.forward_frames(temporal.clone()),
            y: self.y.forward_frames(temporal.clone()),
            z: self.z.forward_frames(temporal),
            hand_x: None,
            hand_y: None,
            time: None,
        })
    }
}

#[cfg(test)]
mod tests;
