//! torchvision ImageNet checkpoints (`convnext_tiny-983f1562.pth`, `resnet50-11ad3fa6.pth`, or
//! their `.safetensors`) into a [`Backbone`], the classifier dropped or kept per the config.

use std::path::Path;

use burn::tensor::Device;

use super::WeightsError;
use super::apply::{Mapped, apply_mapped};
use super::file::read_state_dict;
use super::names::torchvision_to_ours;
use crate::backbone::{Backbone, BackboneConfig, torchvision_ignored};

/// Our name of the backbone's last Linear (torchvision's classifier Linear).
pub fn classifier_field(config: &BackboneConfig) -> &'static str {
    if config.name.is_convnext() {
        "head"
    } else {
        "fc"
    }
}

/// Builds the backbone of `config` and loads a torchvision checkpoint into it.
pub fn load_torchvision_backbone(
    path: &Path,
    config: &BackboneConfig,
    device: &Device,
) -> Result<Backbone, WeightsError> {
    load_torchvision_into(config.init(device), config, path)
}

/// Loads a torchvision checkpoint into `backbone` (built from `config`). With
/// `config.classifier` the 1000-class Linear is loaded too; otherwise it is dropped and the
/// backbone's Linear(C -> D) keeps its initialisation (METHOD.md: the classifier is replaced).
pub fn load_torchvision_into(
    backbone: Backbone,
    config: &BackboneConfig,
    path: &Path,
) -> Result<Backbone, WeightsError> {
    let dict = read_state_dict(path)?;
    let rules = torchvision_to_ours(config.name, "");
    let head = format!("{}.", classifier_field(config));
    let tensors: Vec<Mapped> = dict
        .model_tensors()
        .into_iter()
        .filter(|(_, key, _)| !torchvision_ignored(key))
        .filter_map(|(source, key, mut tensor)| {
            tensor.name = rules.apply(&key);
            let replaced = !config.classifier && tensor.name.starts_with(&head);
            (!replaced).then_some(Mapped { source, tensor })
        })
        .collect();
    let what = format!("torchvision {} backbone", config.name);
    let keep_head = config.classifier;
    apply_mapped(backbone, tensors, path, &what, |ours| {
        !keep_head && ours.starts_with(&head)
    })
}
