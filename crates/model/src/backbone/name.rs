//! The backbone names the configs and the command line accept.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A torchvision backbone architecture (plus a CPU-scale ConvNeXt and ResNet of the same shapes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackboneName {
    /// torchvision `convnext_tiny`: dims 96..768, depths [3, 3, 9, 3].
    ConvnextTiny,
    /// torchvision `convnext_small`: dims 96..768, depths [3, 3, 27, 3].
    ConvnextSmall,
    /// torchvision `convnext_base`: dims 128..1024, depths [3, 3, 27, 3].
    ConvnextBase,
    /// torchvision `resnet18`: BasicBlock, layers [2, 2, 2, 2].
    Resnet18,
    /// torchvision `resnet34`: BasicBlock, layers [3, 4, 6, 3].
    Resnet34,
    /// torchvision `resnet50`: Bottleneck, layers [3, 4, 6, 3].
    Resnet50,
    /// torchvision `resnet101`: Bottleneck, layers [3, 4, 23, 3].
    Resnet101,
    /// torchvision `resnet152`: Bottleneck, layers [3, 8, 36, 3].
    Resnet152,
    /// A CPU-scale ConvNeXt (dims [16, 32, 64, 128], depths [1, 1, 1, 1]); not in torchvision.
    ConvnextMini,
    /// A CPU-scale ResNet (Bottleneck, layers [1, 1, 1, 1], planes 8..64, so 32..256 channels out
    /// of the layers); not in torchvision.
    ResnetMini,
}

/// A backbone name that is not one of [`BackboneName::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown backbone `{given}`; expected one of: {expected}")]
pub struct UnknownBackbone {
    /// The name that was given.
    pub given: String,
    /// The accepted names, comma-separated.
    pub expected: String,
}

impl BackboneName {
    /// Every backbone, in the order of the help text.
    pub const ALL: [BackboneName; 10] = [
        BackboneName::ConvnextTiny,
        BackboneName::ConvnextSmall,
        BackboneName::ConvnextBase,
        BackboneName::Resnet18,
        BackboneName::Resnet34,
        BackboneName::Resnet50,
        BackboneName::Resnet101,
        BackboneName::Resnet152,
        BackboneName::ConvnextMini,
        BackboneName::ResnetMini,
    ];

    /// The name as torchvision (and configs) spell it, e.g. `convnext_tiny`.
    pub fn as_str(self) -> &'static str {
        match self {
            BackboneName::ConvnextTiny => "convnext_tiny",
            BackboneName::ConvnextSmall => "convnext_small",
            BackboneName::ConvnextBase => "convnext_base",
            BackboneName::Resnet18 => "resnet18",
            BackboneName::Resnet34 => "resnet34",
            BackboneName::Resnet50 => "resnet50",
            BackboneName::Resnet101 => "resnet101",
            BackboneName::Resnet152 => "resnet152",
            BackboneName::ConvnextMini => "convnext_mini",
            BackboneName::ResnetMini => "resnet_mini",
        }
    }

    /// The CPU-scale backbone of this one's family: `convnext_mini` for a ConvNeXt,
    /// `resnet_mini` for a ResNet.
    pub fn mini(self) -> BackboneName {
        if self.is_convnext() {
            BackboneName::ConvnextMini
        } else {
            BackboneName::ResnetMini
        }
    }

    /// Whether this is a ConvNeXt (else a ResNet).
    pub fn is_convnext(self) -> bool {
        matches!(
            self,
            BackboneName::ConvnextTiny
                | BackboneName::ConvnextSmall
                | BackboneName::ConvnextBase
                | BackboneName::ConvnextMini
        )
    }
}

impl fmt::Display for BackboneName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.as_str())
    }
}

impl FromStr for BackboneName {
    type Err = UnknownBackbone;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        BackboneName::ALL
            .into_iter()
            .find(|name| name.as_str() == s)
            .ok_or_else(|| UnknownBackbone {
                given: s.to_string(),
                expected: BackboneName::ALL.map(BackboneName::as_str).join(", "),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_str_display_and_serde_agree_for_every_name() {
        for name in BackboneName::ALL {
            assert_eq!(name.as_str().parse::<BackboneName>(), Ok(name));
            assert_eq!(name.to_string(), name.as_str());
            let json = format!("\"{}\"", name.as_str());
            assert_eq!(serde_json::to_string(&name).unwrap(), json);
            assert_eq!(serde_json::from_str::<BackboneName>(&json).unwrap(), name);
        }
    }

    #[test]
    fn unknown_name_lists_the_accepted_ones() {
        let err = "convnext_huge".parse::<BackboneName>().unwrap_err();
        assert_eq!(err.given, "convnext_huge");
        assert!(err.to_string().contains("convnext_tiny"));
        assert!(err.to_string().contains("resnet152"));
    }
}
