//! The authors' EgoPAT3Dv2 checkpoints: `{epoch, model_state_dict, optimizer_state_dict}` of
//! their `Baseline_RGB` module, or of their point-cloud `Baseline` (or a bare state dict), with
//! `module.`/`_orig_mod.` prefixes.

use std::path::Path;

use burn::tensor::Device;

use super::apply::{Mapped, apply_mapped};
use super::file::read_state_dict;
use super::lstm::{self, Packed};
use super::names::{AuthorsToOurs, Unmapped, pointcloud_to_ours};
use super::{StateDict, WeightsError};
use crate::head::HeadConfig;
use crate::model::{Egopat3dNet, ModelConfig};
use crate::pointcloud::{PointCloudModelConfig, PointCloudNet};
use crate::temporal::Temporal;

/// Builds the network of `model` and `head` and loads an authors' checkpoint into it
/// (`.pth` from `torch.save`, or `.safetensors`); every parameter and BatchNorm running
/// statistic must be provided, and every tensor of the file must find its place.
pub fn load_authors_checkpoint(
    path: &Path,
    model: &ModelConfig,
    head: &HeadConfig,
    device: &Device,
) -> Result<Egopat3dNet, WeightsError> {
    if model.temporal != Temporal::Lstm {
        return Err(WeightsError::Unsupported {
            path: path.to_path_buf(),
            reason: "the authors' Baseline_RGB has an LSTM; set model.temporal = \"lstm\"".into(),
        });
    }
    let net = model.init(head, device)?;
    let dict = read_state_dict(path)?;
    let rules = AuthorsToOurs::new(model.backbone);
    let tensors = authors_tensors(&dict, |key| rules.map(key))?;
    let what = format!(
        "EgoPAT3Dv2 model (backbone {}, width {}, {} bins, hand input {}, heads {:?})",
        model.backbone, model.width, head.bins, model.hand_input, model.heads
    );
    apply_mapped(net, tensors, path, &what, |_| false)
}

/// Builds EgoPAT3D's point-cloud network of `model` and `head` and loads an authors' checkpoint
/// of their `Baseline` into it, with the same strictness as [`load_authors_checkpoint`].
pub fn load_authors_pointcloud_checkpoint(
    path: &Path,
    model: &PointCloudModelConfig,
    head: &HeadConfig,
    device: &Device,
) -> Result<PointCloudNet, WeightsError> {
    let net = model.init(head, device)?;
    let dict = read_state_dict(path)?;
    let tensors = authors_tensors(&dict, pointcloud_to_ours)?;
    let what = format!(
        "EgoPAT3D point-cloud model (width {}, {} bins, motion {})",
        model.width(),
        head.bins,
        model.motion
    );
    apply_mapped(net, tensors, path, &what, |_| false)
}

/// The file's model tensors under our names (LSTM gates split); counters and tables that have no
/// counterpart by design are left out, anything else unknown is kept under its own name so that
/// it is reported as unexpected.
fn authors_tensors(
    dict: &StateDict,
    rules: impl Fn(&str) -> Result<String, Unmapped>,
) -> Result<Vec<Mapped>, WeightsError> {
    let mut mapped = Vec::new();
    for (source, key, tensor) in dict.model_tensors() {
        if let Some(packed) = Packed::parse(&key) {
            let gates = lstm::split(&packed, &tensor).map_err(|reason| WeightsError::Tensor {
                path: dict.path.clone(),
                key: source.clone(),
                reason,
            })?;
            mapped.extend(
                gates
                    .into_iter()
                    .zip(lstm::GATES)
                    .map(|(tensor, gate)| Mapped {
                        source: format!("{source}[{gate}]"),
                        tensor,
                    }),
            );
            continue;
        }
        let ours = match rules(&key) {
            Ok(ours) => ours,
            Err(Unmapped::Counter | Unmapped::Positional) => continue,
            Err(_) => key.clone(),
        };
        let mut tensor = tensor;
        tensor.name = ours;
        mapped.push(Mapped { source, tensor });
    }
    Ok(mapped)
}
