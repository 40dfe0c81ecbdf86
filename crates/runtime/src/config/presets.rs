//! The shipped presets (one TOML file per Table I row, in `presets/`) and overlays.

/// The default preset: the paper's EgoPAT3Dv2.
pub const DEFAULT: &str = "egopat3dv2";

/// (name, TOML text) of every shipped preset, by Table I name in lower case.
const PRESETS: &[(&str, &str)] = &[
    (
        "egopat3dv2",
        include_str!("../../../../presets/egopat3dv2.toml"),
    ),
    (
        "convnext_only",
        include_str!("../../../../presets/convnext_only.toml"),
    ),
    (
        "resnet50_only",
        include_str!("../../../../presets/resnet50_only.toml"),
    ),
    (
        "post+hand",
        include_str!("../../../../presets/post+hand.toml"),
    ),
    (
        "post+lhand+ltime",
        include_str!("../../../../presets/post+lhand+ltime.toml"),
    ),
    (
        "hand+lhand+ltime",
        include_str!("../../../../presets/hand+lhand+ltime.toml"),
    ),
    (
        "post+hand+lhand",
        include_str!("../../../../presets/post+hand+lhand.toml"),
    ),
    (
        "post+hand+ltime",
        include_str!("../../../../presets/post+hand+ltime.toml"),
    ),
    (
        "resnet101_replace",
        include_str!("../../../../presets/resnet101_replace.toml"),
    ),
    (
        "egopat3dv2_transformer",
        include_str!("../../../../presets/egopat3dv2_transformer.toml"),
    ),
    (
        "egopat3dv2_hand_depth",
        include_str!("../../../../presets/egopat3dv2_hand_depth.toml"),
    ),
    (
        "egopat3d_vf",
        include_str!("../../../../presets/egopat3d_vf.toml"),
    ),
    (
        "egopat3d",
        include_str!("../../../../presets/egopat3d.toml"),
    ),
    (
        "egopat3dv2_full",
        include_str!("../../../../presets/egopat3dv2_full.toml"),
    ),
];

/// (name, TOML text) of every shipped overlay (`--scale NAME`).
const OVERLAYS: &[(&str, &str)] = &[
    ("cpu", include_str!("../../../../presets/overlays/cpu.toml")),
    (
        "demo",
        include_str!("../../../../presets/overlays/demo.toml"),
    ),
];

/// Canonical form of a preset name: lower case, `_`/`-`/` ` between words, `+` kept
/// (so `Post+Hand`, `post+hand` and `EgoPAT3Dv2_Transformer` all resolve).
fn canonical(name: &str) -> String {
    name.trim().to_lowercase().replace(['-', ' '], "_")
}

/// The TOML text of a preset, if it exists.
pub fn text(name: &str) -> Option<&'static str> {
    let name = canonical(name);
    PRESETS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The TOML text of an overlay, if it exists.
pub fn overlay_text(name: &str) -> Option<&'static str> {
    let name = canonical(name);
    OVERLAYS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// Every preset name, in Table I order (the default first).
pub fn names() -> Vec<&'static str> {
    PRESETS.iter().map(|(n, _)| *n).collect()
}

/// Every overlay name.
pub fn overlay_names() -> Vec<&'static str> {
    OVERLAYS.iter().map(|(n, _)| *n).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_resolve_case_insensitively() {
        assert!(text("Post+Hand").is_some());
        assert!(text("EgoPAT3Dv2_Transformer").is_some());
        assert!(text("ResNet101_Replace").is_some());
        assert!(text("nonexistent").is_none());
        assert_eq!(names()[0], DEFAULT);
        // the 13 Table I rows besides Random and the hand-depth variant
        assert_eq!(names().len(), 14);
        assert!(text("EgoPAT3Dv2-Hand-Depth").is_some());
        assert!(text("EgoPAT3Dv2_Full").is_some());
    }

    #[test]
    fn every_preset_parses_as_toml() {
        for (name, t) in PRESETS.iter().chain(OVERLAYS) {
            t.parse::<toml::Table>()
                .unwrap_or_else(|e| panic!("preset {name}: {e}"));
        }
    }
}
