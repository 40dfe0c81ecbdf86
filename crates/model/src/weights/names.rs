//! Key rules between the PyTorch state dicts (torchvision's, the authors' `Baseline_RGB`'s) and
//! our module paths, both ways. LSTM gate keys are [`super::lstm`]'s.

use regex::Regex;

use crate::backbone::{BackboneName, torchvision_ignored, torchvision_key_remap};

/// The authors' `nn.Sequential(Linear, BatchNorm1d, ReLU, Linear)` blocks, by field name.
pub const AUTHORS_MLPS: [&str; 12] = [
    "hand",
    "fine",
    "initiala1",
    "initiala2",
    "contin1",
    "contin2",
    "x",
    "y",
    "z",
    "handx",
    "handy",
    "time",
];

/// The point-cloud `Baseline`'s Sequential blocks besides those of [`AUTHORS_MLPS`].
pub const POINTCLOUD_MLPS: [&str; 2] = ["mlp_semantic", "mlp_geometry"];

/// Where the point-cloud `Baseline` keeps PointConv (its keys are ours unchanged).
pub const POINTCONV_PREFIX: &str = "backbone.";

/// Where the whole-model checkpoint keeps the backbone.
pub const BACKBONE_PREFIX: &str = "rgb_backbone.";

/// Sequential index -> our [`crate::mlp::Mlp`] field.
const MLP_FIELDS: [(&str, &str); 3] = [("0", "fc1"), ("1", "norm"), ("3", "fc2")];

/// Ordered regex rewrites.
pub struct Rules(Vec<(Regex, String)>);

impl Rules {
    fn new(rules: Vec<(String, String)>) -> Self {
        Self(
            rules
                .into_iter()
                .map(|(pattern, to)| {
                    // The patterns are built here from literals; a bad one is a bug in this file.
                    (Regex::new(&pattern).expect("valid key rule"), to)
                })
                .collect(),
        )
    }

    /// Rewrites `key` with every rule in turn.
    pub fn apply(&self, key: &str) -> String {
        self.0.iter().fold(key.to_string(), |key, (re, to)| {
            re.replace(&key, to.as_str()).into_owned()
        })
    }
}

/// torchvision keys (under `prefix`) -> ours.
pub fn torchvision_to_ours(name: BackboneName, prefix: &str) -> Rules {
    Rules::new(torchvision_key_remap(name, prefix))
}

/// Our backbone keys (under `prefix`) -> torchvision's; the inverse of [`torchvision_to_ours`].
pub fn ours_to_torchvision(name: BackboneName, prefix: &str) -> Rules {
    let p = format!("^({})", regex::escape(prefix));
    let rule = |from: &str, to: &str| (format!("{p}{from}"), format!("${{1}}{to}"));
    if !name.is_convnext() {
        return Rules::new(
            [("conv", "0"), ("bn", "1")]
                .into_iter()
                .map(|(field, index)| {
                    (
                        format!(r"{p}(layer\d\.\d+)\.downsample\.{field}\."),
                        format!("${{1}}${{2}}.downsample.{index}."),
                    )
                })
                .collect(),
        );
    }
    // Block fields first, while the key still says `stages`.
    let mut rules: Vec<(String, String)> = [
        ("dwconv", "0"),
        ("norm", "2"),
        ("pwconv1", "3"),
        ("pwconv2", "5"),
    ]
    .into_iter()
    .map(|(field, index)| {
        (
            format!(r"{p}(stages\.\d\.\d+)\.{field}\."),
            format!("${{1}}${{2}}.block.{index}."),
        )
    })
    .collect();
    rules.push(rule(r"stem\.conv\.", "features.0.0."));
    rules.push(rule(r"stem\.norm\.", "features.0.1."));
    for stage in 0..4 {
        rules.push(rule(
            &format!(r"stages\.{stage}\."),
            &format!("features.{}.", 2 * stage + 1),
        ));
    }
    for down in 0..3 {
        for (field, index) in [("norm", "0"), ("conv", "1")] {
            rules.push(rule(
                &format!(r"downsamples\.{down}\.{field}\."),
                &format!("features.{}.{index}.", 2 * down + 2),
            ));
        }
    }
    rules.push(rule(r"norm\.", "classifier.0."));
    rules.push(rule(r"head\.", "classifier.2."));
    Rules::new(rules)
}

fn mlp_rules(from_torch: bool) -> Rules {
    let names = AUTHORS_MLPS
        .iter()
        .chain(&POINTCLOUD_MLPS)
        .copied()
        .collect::<Vec<_>>()
        .join("|");
    Rules::new(
        MLP_FIELDS
            .iter()
            .map(|&(index, field)| {
                let (from, to) = if from_torch {
                    (index, field)
                } else {
                    (field, index)
                };
                (format!(r"^({names})\.{from}\."), format!("${{1}}.{to}."))
            })
            .collect(),
    )
}

/// The authors' `Baseline_RGB` keys (no LSTM gates) -> ours, for a model on `backbone`.
pub struct AuthorsToOurs {
    backbone: Rules,
    mlps: Rules,
}

impl AuthorsToOurs {
    /// The rules for a model on `backbone`.
    pub fn new(backbone: BackboneName) -> Self {
        Self {
            backbone: torchvision_to_ours(backbone, BACKBONE_PREFIX),
            mlps: mlp_rules(true),
        }
    }

    /// Our key for an authors' key, or why it has none.
    pub fn map(&self, key: &str) -> Result<String, Unmapped> {
        if torchvision_ignored(key) {
            return Err(Unmapped::Counter);
        }
        if key.starts_with(BACKBONE_PREFIX) {
            return Ok(self.backbone.apply(key));
        }
        let head = key.split('.').next().unwrap_or("");
        if AUTHORS_MLPS.contains(&head) {
            return Ok(self.mlps.apply(key));
        }
        if head == "pe" {
            return Err(Unmapped::Positional);
        }
        Err(Unmapped::Unknown)
    }
}

/// The authors' point-cloud `Baseline` keys (no LSTM gates) -> ours: PointConv's unchanged, the
/// Sequential blocks as in `Baseline_RGB`.
pub fn pointcloud_to_ours(key: &str) -> Result<String, Unmapped> {
    if torchvision_ignored(key) {
        return Err(Unmapped::Counter);
    }
    if key.starts_with(POINTCONV_PREFIX) {
        return Ok(key.to_string());
    }
    let head = key.split('.').next().unwrap_or("");
    if AUTHORS_MLPS.contains(&head) || POINTCLOUD_MLPS.contains(&head) {
        return Ok(mlp_rules(true).apply(key));
    }
    if head == "pe" {
        return Err(Unmapped::Positional);
    }
    Err(Unmapped::Unknown)
}

/// Our keys (no LSTM gates) -> the authors' `Baseline_RGB` keys.
pub struct OursToAuthors {
    backbone: Rules,
    mlps: Rules,
}

impl OursToAuthors {
    /// The rules for a model on `backbone`.
    pub fn new(backbone: BackboneName) -> Self {
        Self {
            backbone: ours_to_torchvision(backbone, BACKBONE_PREFIX),
            mlps: mlp_rules(false),
        }
    }

    /// The authors' key for one of ours.
    pub fn map(&self, key: &str) -> String {
        if key.starts_with(BACKBONE_PREFIX) {
            self.backbone.apply(key)
        } else {
            self.mlps.apply(key)
        }
    }
}

/// Why a key of a file is not loaded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unmapped {
    /// BatchNorm's `num_batches_tracked` step counter (Burn's BatchNorm keeps none).
    Counter,
    /// The reference's sinusoidal positional-encoding table (recomputed, not learned).
    Positional,
    /// A classifier torchvision trained for ImageNet, replaced by Linear(C -> D).
    Classifier,
    /// Optimizer state of a training checkpoint.
    Optimizer,
    /// No rule knows the key.
    Unknown,
}

impl Unmapped {
    /// The reason, in words.
    pub fn reason(self) -> &'static str {
        match self {
            Unmapped::Counter => "not loaded: BatchNorm step counter (Burn keeps none)",
            Unmapped::Positional => "not loaded: sinusoidal encoding table, recomputed",
            Unmapped::Classifier => {
                "ImageNet classifier: dropped for Linear(C -> D), loaded only with classifier = true"
            }
            Unmapped::Optimizer => "not loaded: optimizer state",
            Unmapped::Unknown => "no counterpart in egopat3d's network",
        }
    }
}
