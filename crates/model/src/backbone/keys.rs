//! State-dict keys: our parameters named the PyTorch way, and the rewrites that turn
//! torchvision's keys into ours.
//!
//! Loading a torchvision checkpoint is: rewrite each key with [`torchvision_key_remap`] (in order;
//! burn-store's `PytorchStore::with_key_remapping` does exactly this), skip the keys
//! [`torchvision_ignored`] names, and let burn-store's `PyTorchToBurnAdapter` do the rest (it
//! transposes Linear weights and renames norm `weight`/`bias` to `gamma`/`beta`). Enum variant
//! names ([`super::Backbone`], [`super::resnet::ResidualBlock`]) never appear in these keys.

use super::BackboneName;
use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::Tensor;

/// One parameter or running statistic, named and shaped as PyTorch would hold it.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct ParamKey {
    /// Dotted path, e.g. `stages.0.1.norm.weight` (norm `gamma`/`beta` as `weight`/`bias`).
    pub name: String,
    /// Shape in PyTorch's layout (Linear weights `[out, in]`).
    pub shape: Vec<usize>,
    /// A parameter (`module.parameters()` in PyTorch), not a BatchNorm running statistic.
    pub trainable: bool,
}

/// The number of trainable parameters, as PyTorch's `sum(p.numel() for p in m.parameters())`.
///
/// Burn's `Module::num_params` also counts BatchNorm running statistics (torch buffers), so it
/// exceeds torchvision's published counts for every network with BatchNorm.
pub fn parameter_count<M: Module>(module: &M) -> usize {
    parameter_keys(module)
        .iter()
        .filter(|key| key.trainable)
        .map(|key| key.shape.iter().product::<usize>())
        .sum()
}

/// The parameters and running statistics of `module`, named and shaped the PyTorch way (what
/// burn-store's `BurnToPyTorchAdapter` exports), without initializing lazy parameters.
pub fn parameter_keys<M: Module>(module: &M) -> Vec<ParamKey> {
    let mut collector = KeyCollector::default();
    module.visit(&mut collector);
    collector.keys
}

/// Whether a torchvision key has no counterpart here by design: BatchNorm's
/// `num_batches_tracked` counter (Burn's BatchNorm always uses its momentum).
pub fn torchvision_ignored(key: &str) -> bool {
    key.ends_with(".num_batches_tracked")
}

/// Regex rewrites `(pattern, replacement)`, applied in order, that turn the torchvision
/// state-dict keys of `name` into this crate's, for keys that start with `prefix` (`""` for a
/// torchvision file, e.g. `"rgb_backbone."` for the authors' whole-model checkpoint).
pub fn torchvision_key_remap(name: BackboneName, prefix: &str) -> Vec<(String, String)> {
    let p = format!("^({})", regex_escape(prefix));
    let rule = |from: String, to: &str| (format!("{p}{from}"), format!("${{1}}{to}"));
    if !name.is_convnext() {
        return [("0", "conv"), ("1", "bn")]
            .into_iter()
            .map(|(index, field)| {
                (
                    format!(r"{p}(layer\d\.\d+)\.downsample\.{index}\."),
                    format!("${{1}}${{2}}.downsample.{field}."),
                )
            })
            .collect();
    }
    let mut rules = vec![
        rule(r"features\.0\.0\.".into(), "stem.conv."),
        rule(r"features\.0\.1\.".into(), "stem.norm."),
    ];
    for stage in 0..4 {
        let feature = 2 * stage + 1;
        rules.push(rule(
            format!(r"features\.{feature}\."),
            &format!("stages.{stage}."),
        ));
    }
    for down in 0..3 {
        let feature = 2 * down + 2;
        for (index, field) in [("0", "norm"), ("1", "conv")] {
            rules.push(rule(
                format!(r"features\.{feature}\.{index}\."),
                &format!("downsamples.{down}.{field}."),
            ));
        }
    }
    for (index, field) in [
        ("0", "dwconv"),
        ("2", "norm"),
        ("3", "pwconv1"),
        ("5", "pwconv2"),
    ] {
        rules.push((
            format!(r"{p}(stages\.\d\.\d+)\.block\.{index}\."),
            format!("${{1}}${{2}}.{field}."),
        ));
    }
    rules.push(rule(r"classifier\.0\.".into(), "norm."));
    rules.push(rule(r"classifier\.2\.".into(), "head."));
    rules
}

/// Escapes the regex metacharacters of a literal module path.
fn regex_escape(literal: &str) -> String {
    let mut escaped = String::with_capacity(literal.len());
    for c in literal.chars() {
        if r"\.+*?()|[]{}^$#&-~".contains(c) {
            escaped.push('\\');
        }
        escaped.push(c);
    }
    escaped
}

/// Walks a module, tracking the dotted path and the struct type that holds each parameter.
#[derive(Default)]
struct KeyCollector {
    /// `(name, container type)` of every entered module, enum variants left out.
    stack: Vec<(String, String)>,
    keys: Vec<ParamKey>,
}

impl ModuleVisitor for KeyCollector {
    fn enter_module(&mut self, name: &str, container_type: &str) {
        self.stack
            .push((name.to_string(), container_type.to_string()));
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.stack.pop();
    }

    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let mut shape = param.lazy_shape().dims::<D>().to_vec();
        let holder = self.stack.last().map(|(_, ty)| ty.as_str()).unwrap_or("");
        let mut parts: Vec<&str> = self
            .stack
            .iter()
            .filter(|(_, ty)| !ty.starts_with("Enum:"))
            .map(|(name, _)| name.as_str())
            .collect();
        let trainable = !(holder == "Struct:BatchNorm"
            && matches!(parts.last(), Some(&("running_mean" | "running_var"))));
        let leaf = parts.last_mut();
        match (holder, leaf) {
            ("Struct:LayerNorm" | "Struct:BatchNorm", Some(leaf)) if *leaf == "gamma" => {
                *leaf = "weight"
            }
            ("Struct:LayerNorm" | "Struct:BatchNorm", Some(leaf)) if *leaf == "beta" => {
                *leaf = "bias"
            }
            ("Struct:Linear", Some(leaf)) if *leaf == "weight" => shape.reverse(),
            _ => {}
        }
        self.keys.push(ParamKey {
            name: parts.join("."),
            shape,
            trainable,
        });
    }
}
