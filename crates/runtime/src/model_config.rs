//! Conversions from the experiment config into the model crate's config structs.

use burn::prelude::Device;
use egopat3d_model::backbone::BackboneName;
use egopat3d_model::hand::LandmarkFeatures;
use egopat3d_model::head::{HeadConfig, Heads};
use egopat3d_model::loss::{LossConfig, LossKind};
use egopat3d_model::model::{Egopat3dNet, ModelConfig};
use egopat3d_model::network::Network;
use egopat3d_model::pointcloud::PointCloudModelConfig;
use egopat3d_model::pointconv::PointConvConfig;
use egopat3d_model::post::PostConfig;
use egopat3d_model::temporal::TransformerConfig;

use crate::config::{ConfigError, ExperimentConfig, PointBackbone};
use crate::error::Result;
use crate::seed::{materialize, mix_seed, seeded};

/// `[hand]` -> the model's landmark features and hand position.
pub fn landmark_features(c: &ExperimentConfig) -> LandmarkFeatures {
    LandmarkFeatures::new()
        .with_landmark_pairs(c.hand.landmark_pairs)
        .with_position_landmark(c.hand.position_landmark)
}

/// `[head]` -> bins and threshold.
pub fn head_config(c: &ExperimentConfig) -> HeadConfig {
    HeadConfig::new()
        .with_bins(c.head.bins)
        .with_threshold(c.head.threshold)
}

/// Which heads the network needs: hand-x/hand-y with L^Hand, time with L^Time.
pub fn heads(c: &ExperimentConfig) -> Heads {
    Heads::for_losses(c.loss.hand, c.loss.time)
}

/// `[loss]` -> the model's loss: "Ori" without both new terms, else the full loss with the weight
/// of a switched-off term set to 0 (which drops that term and its head).
pub fn loss_config(c: &ExperimentConfig) -> LossConfig {
    let l = &c.loss;
    let kind = if l.hand || l.time {
        LossKind::Full
    } else {
        LossKind::Ori
    };
    LossConfig::new()
        .with_kind(kind)
        .with_hand_weight(if l.hand { l.hand_weight } else { 0.0 })
        .with_time_weight(if l.time { l.time_weight } else { 0.0 })
}

/// `[post]` -> post-processing (intrinsics default to the Azure Kinect at 4K).
pub fn post_config(c: &ExperimentConfig) -> PostConfig {
    let p = &c.post;
    let intrinsics = p.intrinsics.unwrap_or_default();
    PostConfig::new()
        .with_enabled(p.enabled)
        .with_distance(p.distance)
        .with_warmup(p.warmup)
        .with_integer_pixels(p.integer_pixels)
        .with_intrinsics(intrinsics)
        .with_depth(p.depth)
}

/// `[model.transformer]` -> the Transformer variant's shape.
pub fn transformer_config(c: &ExperimentConfig) -> TransformerConfig {
    let t = &c.model.transformer;
    TransformerConfig::new()
        .with_layers(t.layers)
        .with_n_heads(t.n_heads)
        .with_d_ff(t.d_ff)
        .with_dropout(t.dropout)
}

/// `[model]` (+ the heads the losses need, and EgoPAT3Dv2_Full's point-cloud encoder) -> the
/// network's architecture.
pub fn model_config(c: &ExperimentConfig) -> Result<ModelConfig, ConfigError> {
    let backbone = c
        .model
        .backbone
        .parse::<BackboneName>()
        .map_err(|e| ConfigError::Invalid {
            key: "model.backbone".into(),
            message: e.to_string(),
        })?;
    Ok(ModelConfig::new()
        .with_backbone(backbone)
        .with_width(c.model.width)
        .with_hand_input(c.model.hand_input)
        .with_temporal(c.model.temporal)
        .with_positional_encoding(c.model.positional_encoding)
        .with_transformer(transformer_config(c))
        .with_heads(heads(c))
        .with_pointcloud(
            (c.model.network == crate::config::Network::Full).then(|| pointcloud_model_config(c)),
        ))
}

/// The network of `config` on `device`, its parameters initialized from the config's seed.
pub fn init_model(config: &ExperimentConfig, device: &Device) -> Result<Egopat3dNet> {
    let head = head_config(config);
    let model = model_config(config)?;
    Ok(seeded(device, init_seed(config), || {
        model.init(&head, device).inspect(materialize)
    })?)
}

/// `[pointcloud]` and `model.width` -> EgoPAT3D's point-cloud network (D = `model.width`).
pub fn pointcloud_model_config(c: &ExperimentConfig) -> PointCloudModelConfig {
    let d = c.model.width;
    let pointconv = match c.pointcloud.backbone {
        PointBackbone::Pointconv => {
            let mut p = PointConvConfig::new();
            if let Some(last) = p.sa3.mlp.last_mut() {
                *last = d;
            }
            p
        }
        PointBackbone::PointconvMini => PointConvConfig::cpu_scale(d),
    };
    PointCloudModelConfig::new()
        .with_pointconv(pointconv)
        .with_motion(c.pointcloud.motion)
}

/// The network `model.network` names (RGB, point cloud, or EgoPAT3Dv2_Full: the RGB network
/// with the point-cloud encoder), initialized from the config's seed.
pub fn init_network(config: &ExperimentConfig, device: &Device) -> Result<Network> {
    match config.model.network {
        crate::config::Network::Rgb | crate::config::Network::Full => {
            Ok(Network::Rgb(init_model(config, device)?))
        }
        crate::config::Network::PointCloud => {
            let head = head_config(config);
            let model = pointcloud_model_config(config);
            Ok(Network::PointCloud(seeded(
                device,
                init_seed(config),
                || model.init(&head, device).inspect(materialize),
            )?))
        }
    }
}

/// The seed of a network's initial parameters.
fn init_seed(config: &ExperimentConfig) -> u64 {
    mix_seed(&[config.train.seed, 0x494E_4954])
}
