//! EgoPAT3D's point-cloud encoder up to its temporal model, `P_t (, m_t) -> u_t`, as the
//! `Baseline` runs it before its LSTM and as EgoPAT3Dv2_Full fuses it with the RGB features.

use burn::prelude::*;

use super::{MOTION_FEATURES, PointClip, PointCloudModelConfig};
use crate::error::{ModelError, check_shape};
use crate::mlp::{Mlp, MlpConfig};
use crate::pointconv::{Geometry, PointConvBackbone, PointConvConfig};

/// The encoder's modules, borrowed from the network that holds them (the `Baseline`'s fields
/// sit at its top level, EgoPAT3Dv2_Full's in a [`PointBranch`]).
pub(crate) struct PointParts<'a> {
    pub backbone: &'a PointConvBackbone,
    pub mlp_semantic: &'a Mlp,
    pub mlp_geometry: Option<&'a Mlp>,
    pub fine: Option<&'a Mlp>,
}

/// EgoPAT3D's point-cloud encoder as one module of EgoPAT3Dv2_Full (`pointcloud.*`), in the
/// `Baseline`'s field names.
#[derive(Module, Debug)]
pub struct PointBranch {
    /// PointConv: points -> f_t [B, D].
    pub backbone: PointConvBackbone,
    /// f_t -> s_t, Linear(D -> D), BN, ReLU, Linear(D -> D).
    pub mlp_semantic: Mlp,
    /// m_t -> g_t, Linear(18 -> 2D), BN, ReLU, Linear(2D -> D); absent without motion.
    pub mlp_geometry: Option<Mlp>,
    /// s_t ++ g_t -> p_t, Linear(2D -> D), BN, ReLU, Linear(D -> D); absent without motion.
    pub fine: Option<Mlp>,
    /// The backbone's sampling, grouping and density parameters (not saved: from the config).
    #[module(skip)]
    pub pointconv: PointConvConfig,
}

impl PointCloudModelConfig {
    /// The encoder alone (D = the backbone's last width).
    pub fn init_branch(&self, device: &Device) -> Result<PointBranch, ModelError> {
        let d = self.width();
        let mlp = |i, h, o| MlpConfig::new(i, h, o).init(device);
        Ok(PointBranch {
            backbone: self.pointconv.init(device)?,
            mlp_semantic: mlp(d, d, d),
            mlp_geometry: self.motion.then(|| mlp(MOTION_FEATURES, 2 * d, d)),
            fine: self.motion.then(|| mlp(2 * d, d, d)),
            pointconv: self.pointconv.clone(),
        })
    }
}

impl PointBranch {
    /// Whole clips -> p_t [B, T, D].
    pub fn forward(&self, clip: &PointClip) -> Result<Tensor<3>, ModelError> {
        PointParts {
            backbone: &self.backbone,
            mlp_semantic: &self.mlp_semantic,
            mlp_geometry: self.mlp_geometry.as_ref(),
            fine: self.fine.as_ref(),
        }
        .encode(clip, &self.pointconv)
    }
}

impl PointParts<'_> {
    /// Whole clips -> u_t [B, T, D]. In training mode each frame is its own BatchNorm batch, as
    /// the reference calls every block once per frame.
    pub fn encode(
        &self,
        clip: &PointClip,
        pointconv: &PointConvConfig,
    ) -> Result<Tensor<3>, ModelError> {
        let [batch, frames, n, _] = clip.xyz.dims();
        check_shape(
            "point xyz",
            &clip.xyz.dims(),
            &[None, None, None, Some(3)],
            "[B, T, N, 3]",
        )?;
        check_shape(
            "point colour",
            &clip.colour.dims(),
            &[
                Some(batch),
                Some(frames),
                Some(n),
                Some(pointconv.point_features),
            ],
            "[B, T, N, F] (B, T, N as the xyz)",
        )?;
        if frames == 0 || n == 0 {
            return Err(ModelError::Shape {
                what: "point xyz",
                expected: "at least one frame of at least one point".into(),
                got: clip.xyz.dims().to_vec(),
            });
        }
        let device = clip.xyz.device();
        let features = if self.mlp_semantic.uses_batch_statistics(&device) {
            let per_frame = (0..frames)
                .map(|t| {
                    let frame = |x: &Tensor<4>| x.clone().narrow(1, t, 1).squeeze_dim::<3>(1);
                    self.backbone
                        .forward(frame(&clip.xyz), frame(&clip.colour), pointconv)
                })
                .collect::<Result<Vec<_>, _>>()?;
            Tensor::stack(per_frame, 1)
        } else {
            let fold = |x: &Tensor<4>| {
                let [_, _, _, c] = x.dims();
                x.clone().reshape([batch * frames, n, c])
            };
            let geometry = Geometry::compute(fold(&clip.xyz), pointconv, pointconv.geometry)?;
            let f = self
                .backbone
                .forward_geometry(fold(&clip.colour), &geometry);
            let [_, d] = f.dims();
            f.reshape([batch, frames, d])
        };
        self.fuse(features, clip.motion.clone(), batch, frames)
    }

    /// f [B, T, D] (and m [B, T, 18]) -> u [B, T, D].
    fn fuse(
        &self,
        features: Tensor<3>,
        motion: Option<Tensor<3>>,
        batch: usize,
        frames: usize,
    ) -> Result<Tensor<3>, ModelError> {
        let semantic = self.mlp_semantic.forward_frames(features);
        match (self.mlp_geometry, self.fine, motion) {
            (Some(geometry), Some(fine), Some(motion)) => {
                check_shape(
                    "motion",
                    &motion.dims(),
                    &[Some(batch), Some(frames), Some(MOTION_FEATURES)],
                    "[B, T, 18] (B, T as the points)",
                )?;
                let g = geometry.forward_frames(motion);
                Ok(fine.forward_frames(Tensor::cat(vec![semantic, g], 2)))
            }
            (None, _, None) => Ok(semantic),
            (Some(_), _, None) => Err(ModelError::Shape {
                what: "motion",
                expected: "[B, T, 18]: this model has the motion branch".into(),
                got: Vec::new(),
            }),
            (_, _, Some(motion)) => Err(ModelError::Shape {
                what: "motion",
                expected: "none: this model was built without the motion branch".into(),
                got: motion.dims().to_vec(),
            }),
        }
    }
}
