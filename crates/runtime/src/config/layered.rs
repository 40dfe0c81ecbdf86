//! Layered experiment configs: shipped preset -> config file -> overlays -> `--set key=value`.
//!
//! Every layer is a TOML table; a preset or file may name `extends = "preset"` to start from
//! another preset. Overrides are dotted keys (`input.normalize=none`), values parsed as TOML
//! literals (falling back to a plain string), so `--set train.epochs=3` is an integer.

use std::path::{Path, PathBuf};

use toml::{Table, Value};

use super::ConfigError;
use super::presets;

/// Where the layers of one experiment config come from.
#[derive(Debug, Clone, Default)]
pub struct ConfigSources {
    /// A shipped preset by name (`egopat3dv2`, `convnext_only`, ...).
    pub preset: Option<String>,
    /// A TOML file.
    pub file: Option<PathBuf>,
    /// Shipped overlays (`--scale cpu`), merged after the preset and file.
    pub overlays: Vec<String>,
    /// `key=value` overrides, applied last, in order.
    pub sets: Vec<String>,
}

/// Merges the layers into one TOML table (not yet checked against the config schema).
pub fn resolve_table(sources: &ConfigSources) -> Result<Table, ConfigError> {
    let mut table = match (&sources.preset, &sources.file) {
        (_, Some(file)) => {
            let base = sources.preset.as_deref();
            let own = read_file(file)?;
            with_extends(own, base, &file.display().to_string(), 0)?
        }
        (Some(name), None) => preset_table(name, 0)?,
        (None, None) => preset_table(presets::DEFAULT, 0)?,
    };
    for name in &sources.overlays {
        let text = presets::overlay_text(name).ok_or_else(|| ConfigError::UnknownOverlay {
            name: name.clone(),
            known: presets::overlay_names().join(", "),
        })?;
        let mut overlay = parse(text, &format!("overlay {name}"))?;
        scale_backbone(&table, &mut overlay);
        merge(&mut table, overlay);
    }
    for set in &sources.sets {
        apply_set(&mut table, set)?;
    }
    Ok(table)
}

fn read_file(path: &Path) -> Result<Table, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
        file: path.display().to_string(),
        source: e,
    })?;
    parse(&text, &path.display().to_string())
}

fn parse(text: &str, origin: &str) -> Result<Table, ConfigError> {
    text.parse::<Table>().map_err(|e| ConfigError::Parse {
        origin: origin.to_string(),
        message: e.to_string(),
    })
}

fn preset_table(name: &str, depth: usize) -> Result<Table, ConfigError> {
    let text = presets::text(name).ok_or_else(|| ConfigError::UnknownPreset {
        name: name.to_string(),
        known: presets::names().join(", "),
    })?;
    let own = parse(text, &format!("preset {name}"))?;
    with_extends(own, None, &format!("preset {name}"), depth)
}

/// Puts `own` on top of the preset it `extends` (or `fallback`), recursively.
fn with_extends(
    mut own: Table,
    fallback: Option<&str>,
    origin: &str,
    depth: usize,
) -> Result<Table, ConfigError> {
    if depth > 8 {
        return Err(ConfigError::Parse {
            origin: origin.to_string(),
            message: "`extends` chain is longer than 8 (a cycle?)".into(),
        });
    }
    let parent = match own.remove("extends") {
        Some(Value::String(name)) => Some(name),
        Some(other) => {
            return Err(ConfigError::Parse {
                origin: origin.to_string(),
                message: format!("`extends` must be a preset name string, got {other}"),
            });
        }
        None => fallback.map(str::to_string),
    };
    match parent {
        Some(name) => {
            let mut base = preset_table(&name, depth + 1)?;
            merge(&mut base, own);
            Ok(base)
        }
        None => Ok(own),
    }
}

/// An overlay's `model.backbone = "mini"` names the CPU-scale backbone of the family below it
/// (`convnext_mini` under a ConvNeXt, `resnet_mini` under a ResNet), so the ResNet rows stay
/// ResNets at CPU scale. An unknown backbone below is left for validation to name.
fn scale_backbone(below: &Table, overlay: &mut Table) {
    let Some(Value::Table(model)) = overlay.get_mut("model") else {
        return;
    };
    if model.get("backbone").and_then(Value::as_str) != Some("mini") {
        return;
    }
    let family = below
        .get("model")
        .and_then(|m| m.get("backbone"))
        .and_then(Value::as_str)
        .and_then(|name| name.parse::<egopat3d_model::backbone::BackboneName>().ok());
    match family {
        Some(name) => {
            model.insert(
                "backbone".into(),
                Value::String(name.mini().as_str().into()),
            );
        }
        None => {
            model.remove("backbone");
        }
    }
}

/// Deep-merges `top` into `base`: tables merge key by key, anything else replaces.
fn merge(base: &mut Table, top: Table) {
    for (key, value) in top {
        match (base.get_mut(&key), value) {
            (Some(Value::Table(b)), Value::Table(t)) => merge(b, t),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

/// Applies one `dotted.key=value` override.
pub fn apply_set(table: &mut Table, set: &str) -> Result<(), ConfigError> {
    let bad = |message: &str| ConfigError::BadSet {
        set: set.to_string(),
        message: message.to_string(),
    };
    let (key, raw) = set
        .split_once('=')
        .ok_or_else(|| bad("expected key=value"))?;
    let path: Vec<&str> = key.trim().split('.').collect();
    if path.iter().any(|p| p.is_empty()) {
        return Err(bad("empty key segment"));
    }
    let value = parse_value(raw.trim());
    let (last, parents) = path.split_last().ok_or_else(|| bad("empty key"))?;
    let mut node = table;
    for part in parents {
        let entry = node
            .entry(part.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        node = match entry {
            Value::Table(t) => t,
            _ => return Err(bad(&format!("`{part}` is a value, not a section"))),
        };
    }
    node.insert(last.to_string(), value);
    Ok(())
}

/// A TOML literal when it parses as one (`3`, `1e-4`, `true`, `[1, 2]`), else a plain string.
fn parse_value(raw: &str) -> Value {
    format!("v = {raw}")
        .parse::<Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_parses_literals_and_strings() {
        let mut t = Table::new();
        apply_set(&mut t, "train.epochs=3").unwrap();
        apply_set(&mut t, "train.lr=1e-4").unwrap();
        apply_set(&mut t, "input.normalize=none").unwrap();
        apply_set(&mut t, "post.enabled=false").unwrap();
        assert_eq!(t["train"]["epochs"].as_integer(), Some(3));
        assert_eq!(t["train"]["lr"].as_float(), Some(1e-4));
        assert_eq!(t["input"]["normalize"].as_str(), Some("none"));
        assert_eq!(t["post"]["enabled"].as_bool(), Some(false));
    }

    #[test]
    fn set_rejects_malformed() {
        let mut t = Table::new();
        assert!(apply_set(&mut t, "novalue").is_err());
        assert!(apply_set(&mut t, "a..b=1").is_err());
        apply_set(&mut t, "a=1").unwrap();
        let e = apply_set(&mut t, "a.b=2").unwrap_err().to_string();
        assert!(e.contains("a.b=2") && e.contains("not a section"), "{e}");
    }

    #[test]
    fn the_cpu_overlay_keeps_each_backbone_family() {
        for (preset, want) in [
            ("egopat3dv2", "convnext_mini"),
            ("convnext_only", "convnext_mini"),
            ("resnet50_only", "resnet_mini"),
            ("resnet101_replace", "resnet_mini"),
        ] {
            let table = resolve_table(&ConfigSources {
                preset: Some(preset.into()),
                overlays: vec!["cpu".into()],
                ..Default::default()
            })
            .unwrap();
            assert_eq!(table["model"]["backbone"].as_str(), Some(want), "{preset}");
        }
        // A --set after the overlay still wins.
        let table = resolve_table(&ConfigSources {
            preset: Some("resnet50_only".into()),
            overlays: vec!["cpu".into()],
            sets: vec!["model.backbone=convnext_mini".into()],
            ..Default::default()
        })
        .unwrap();
        assert_eq!(table["model"]["backbone"].as_str(), Some("convnext_mini"));
    }

    #[test]
    fn merge_is_deep() {
        let mut base: Table = "[a]\nx = 1\ny = 2\n[b]\nz = 3".parse().unwrap();
        let top: Table = "[a]\ny = 5".parse().unwrap();
        merge(&mut base, top);
        assert_eq!(base["a"]["x"].as_integer(), Some(1));
        assert_eq!(base["a"]["y"].as_integer(), Some(5));
        assert_eq!(base["b"]["z"].as_integer(), Some(3));
    }
}
