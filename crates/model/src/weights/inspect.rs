//! `egopat3d weights inspect`: every key of a file, its shape and dtype, and where it goes.

use std::path::Path;

use super::file::read_state_dict;
use super::lstm::{GATES, Packed};
use super::names::{AuthorsToOurs, BACKBONE_PREFIX, Unmapped, torchvision_to_ours};
use super::{StateDict, WeightsError};
use crate::backbone::{BackboneName, torchvision_ignored};

/// What a file holds, as far as the keys tell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// A whole EgoPAT3Dv2 `Baseline_RGB` state dict (or a training checkpoint of one), on a
    /// ConvNeXt or ResNet backbone.
    Authors(BackboneFamily),
    /// A torchvision classifier.
    Torchvision(BackboneFamily),
    /// Neither.
    Unknown,
}

/// ConvNeXt or ResNet: the key rules differ only by family.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackboneFamily {
    /// torchvision ConvNeXt (`features.*`, `classifier.*`).
    ConvNeXt,
    /// torchvision ResNet (`conv1`, `layer1..4`, `fc`).
    ResNet,
}

impl BackboneFamily {
    /// A backbone of this family (the rules are the same for all members).
    fn representative(self) -> BackboneName {
        match self {
            BackboneFamily::ConvNeXt => BackboneName::ConvnextTiny,
            BackboneFamily::ResNet => BackboneName::Resnet50,
        }
    }
}

/// One key of the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyReport {
    /// The key as stored.
    pub key: String,
    /// Its shape.
    pub shape: Vec<usize>,
    /// Its dtype, e.g. `F32`.
    pub dtype: String,
    /// Our module path(s) it is loaded into, or why it is not.
    pub maps_to: Result<Vec<String>, &'static str>,
}

/// The report of a whole file.
#[derive(Debug, Clone)]
pub struct FileReport {
    /// What the keys say the file is.
    pub kind: FileKind,
    /// Every key, sorted.
    pub keys: Vec<KeyReport>,
}

/// Reads `path` and reports every key.
pub fn inspect_file(path: &Path) -> Result<FileReport, WeightsError> {
    Ok(inspect(&read_state_dict(path)?))
}

/// Classifies a file by its (unwrapped) model keys.
pub fn file_kind(dict: &StateDict) -> FileKind {
    let keys: Vec<String> = dict
        .model_tensors()
        .into_iter()
        .map(|(_, k, _)| k)
        .collect();
    let has = |prefix: &str| keys.iter().any(|k| k.starts_with(prefix));
    let family = |prefix: &str| {
        if has(&format!("{prefix}features.0.0.")) {
            Some(BackboneFamily::ConvNeXt)
        } else if has(&format!("{prefix}layer1.")) {
            Some(BackboneFamily::ResNet)
        } else {
            None
        }
    };
    if let Some(f) = family(BACKBONE_PREFIX) {
        FileKind::Authors(f)
    } else if let Some(f) = family("") {
        FileKind::Torchvision(f)
    } else {
        FileKind::Unknown
    }
}

/// Reports every key of `dict`.
pub fn inspect(dict: &StateDict) -> FileReport {
    let kind = file_kind(dict);
    let model: std::collections::HashMap<String, String> = dict
        .model_tensors()
        .into_iter()
        .map(|(source, key, _)| (source, key))
        .collect();
    let keys = dict
        .tensors
        .iter()
        .map(|(source, tensor)| KeyReport {
            key: source.clone(),
            shape: tensor.shape.to_vec(),
            dtype: format!("{:?}", tensor.dtype),
            maps_to: match model.get(source) {
                None => Err(Unmapped::Optimizer.reason()),
                Some(key) => map_key(kind, key).map_err(Unmapped::reason),
            },
        })
        .collect();
    FileReport { kind, keys }
}

/// Our path(s) for an unwrapped key of a file of `kind`.
fn map_key(kind: FileKind, key: &str) -> Result<Vec<String>, Unmapped> {
    match kind {
        FileKind::Authors(family) => {
            if let Some(packed) = Packed::parse(key) {
                return Ok(GATES.iter().map(|g| packed.gate_key(g)).collect());
            }
            AuthorsToOurs::new(family.representative())
                .map(key)
                .map(|k| vec![k])
        }
        FileKind::Torchvision(family) => {
            if torchvision_ignored(key) {
                return Err(Unmapped::Counter);
            }
            let ours = torchvision_to_ours(family.representative(), "").apply(key);
            if ours.starts_with("head.") || ours.starts_with("fc.") {
                return Err(Unmapped::Classifier);
            }
            Ok(vec![ours])
        }
        FileKind::Unknown => Err(Unmapped::Unknown),
    }
}
