//! From layered TOML to a checked [`ExperimentConfig`], and back to TOML for saving.

use std::path::Path;

use serde::de::DeserializeOwned;
use toml::{Table, Value};

use super::experiment::ExperimentConfig;
use super::layered::{ConfigSources, resolve_table};
use super::{ConfigError, validate};

/// The sections of the schema, in file order.
const SECTIONS: [&str; 10] = [
    "data",
    "input",
    "hand",
    "model",
    "head",
    "loss",
    "post",
    "train",
    "inference",
    "pointcloud",
];

/// File name of the resolved config saved beside checkpoints and result folders.
pub const SAVED_CONFIG: &str = "config.toml";

/// Merges the layers, checks every key against the schema and every value against its range.
pub fn resolve(sources: &ConfigSources) -> Result<ExperimentConfig, ConfigError> {
    from_table(resolve_table(sources)?)
}

/// Checks a merged table against the schema (naming the offending key) and validates values.
pub fn from_table(mut table: Table) -> Result<ExperimentConfig, ConfigError> {
    if let Some(unknown) = table.keys().find(|k| !SECTIONS.contains(&k.as_str())) {
        return Err(ConfigError::UnknownKey {
            key: unknown.clone(),
            message: format!("not a config section; sections are {}", SECTIONS.join(", ")),
        });
    }
    let config = ExperimentConfig {
        data: section(&mut table, "data")?,
        input: section(&mut table, "input")?,
        hand: section(&mut table, "hand")?,
        model: section(&mut table, "model")?,
        head: section(&mut table, "head")?,
        loss: section(&mut table, "loss")?,
        post: section(&mut table, "post")?,
        train: section(&mut table, "train")?,
        // Configs saved before `[inference]` existed lack it: its defaults.
        inference: if table.contains_key("inference") {
            section(&mut table, "inference")?
        } else {
            Default::default()
        },
        pointcloud: if table.contains_key("pointcloud") {
            section(&mut table, "pointcloud")?
        } else {
            Default::default()
        },
    };
    validate::check(&config)?;
    Ok(config)
}

/// Deserializes one section; an unknown or missing field is reported as `section.field`.
fn section<T: DeserializeOwned>(table: &mut Table, name: &str) -> Result<T, ConfigError> {
    let value = table.remove(name).ok_or_else(|| ConfigError::UnknownKey {
        key: name.to_string(),
        message: "section missing".into(),
    })?;
    let Value::Table(inner) = value else {
        return Err(ConfigError::UnknownKey {
            key: name.to_string(),
            message: "must be a table".into(),
        });
    };
    // Deserialize from text so a bad value's error carries a span pointing at its key.
    let text = toml::to_string(&inner).map_err(|e| ConfigError::UnknownKey {
        key: name.to_string(),
        message: e.to_string(),
    })?;
    toml::from_str::<T>(&text).map_err(|e| ConfigError::UnknownKey {
        key: format!("{name}.{}", offending_key(&text, &e)),
        message: e.message().to_string(),
    })
}

/// The key an error is about: the missing field's name, else the key of the line the error's
/// span starts on, else the first backquoted name in the message, else `?`.
fn offending_key(text: &str, e: &toml::de::Error) -> String {
    let from_span = e.span().and_then(|span| {
        let line_start = text[..span.start.min(text.len())]
            .rfind('\n')
            .map_or(0, |i| i + 1);
        let line = text[line_start..].lines().next()?;
        let (key, _) = line.split_once('=')?;
        Some(key.trim().to_string())
    });
    let quoted = e.message().split('`').nth(1).map(str::to_string);
    if e.message().starts_with("missing field") {
        return quoted.unwrap_or_else(|| "?".into());
    }
    from_span.or(quoted).unwrap_or_else(|| "?".into())
}

impl ExperimentConfig {
    /// The config as TOML, in schema order (what `--print-config` prints and checkpoints keep).
    pub fn to_toml(&self) -> String {
        // Serializing plain structs of strings, numbers and bools into TOML cannot fail.
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialize config: {e}\n"))
    }

    /// Whether `other` trains the same weights as this config: they differ at most in
    /// post-processing and in how the trained network is run (`[post]`, `[inference]`).
    pub fn trains_like(&self, other: &Self) -> bool {
        let mut other = other.clone();
        other.post = self.post.clone();
        other.inference = self.inference;
        *self == other
    }

    /// Reads a saved resolved config (no layering), checked like any other.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        resolve(&ConfigSources {
            file: Some(path.to_path_buf()),
            ..Default::default()
        })
    }

    /// Writes the config as `dir/config.toml` atomically (temp file + rename).
    pub fn save_beside(&self, dir: &Path) -> Result<(), ConfigError> {
        egopat3d_data::atomic::write(&dir.join(SAVED_CONFIG), self.to_toml().as_bytes()).map_err(
            |e| ConfigError::Read {
                file: dir.join(SAVED_CONFIG).display().to_string(),
                source: e,
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::presets;

    fn sources(preset: &str, sets: &[&str]) -> ConfigSources {
        ConfigSources {
            preset: Some(preset.into()),
            sets: sets.iter().map(|s| s.to_string()).collect(),
            ..Default::default()
        }
    }

    #[test]
    fn only_post_processing_and_inference_keep_the_training_the_same() {
        let base = resolve(&sources("egopat3dv2", &[])).unwrap();
        let like = |preset: &str, sets: &[&str]| {
            base.trains_like(&resolve(&sources(preset, sets)).unwrap())
        };
        assert!(like("hand+lhand+ltime", &[]));
        assert!(like(
            "egopat3dv2",
            &["post.depth=hand", "inference.precision=bf16"]
        ));
        // the hand point is also the target of L^Hand
        assert!(!like("egopat3dv2_hand_depth", &[]));
        assert!(!like("egopat3dv2", &["hand.position_landmark=8"]));
        assert!(!like("post+hand", &[]));
        assert!(!like("egopat3dv2", &["train.seed=2"]));
        assert!(!like("egopat3dv2", &["train.select=last"]));
    }

    #[test]
    fn every_preset_and_the_cpu_overlay_resolve() {
        for name in presets::names() {
            resolve(&sources(name, &[])).unwrap_or_else(|e| panic!("{name}: {e}"));
            let mut s = sources(name, &[]);
            s.overlays.push("cpu".into());
            resolve(&s).unwrap_or_else(|e| panic!("{name} --scale cpu: {e}"));
        }
    }

    #[test]
    fn typo_in_set_names_the_key() {
        let e = resolve(&sources("egopat3dv2", &["input.nrmalize=none"])).unwrap_err();
        assert!(e.to_string().contains("input.nrmalize"), "{e}");
        let e = resolve(&sources("egopat3dv2", &["inptu.size=3"])).unwrap_err();
        assert!(e.to_string().contains("inptu"), "{e}");
    }

    #[test]
    fn bad_enum_value_names_the_key() {
        let e = resolve(&sources("egopat3dv2", &["input.normalize=imagenett"])).unwrap_err();
        assert!(e.to_string().contains("input"), "{e}");
        assert!(e.to_string().contains("imagenett"), "{e}");
    }

    #[test]
    fn set_overrides_apply() {
        let c = resolve(&sources(
            "egopat3dv2",
            &[
                "input.normalize=none",
                "train.epochs=3",
                "hand.landmark_pairs=xx",
            ],
        ))
        .unwrap();
        assert_eq!(c.input.normalize, crate::config::Normalize::None);
        assert_eq!(c.train.epochs, 3);
        assert_eq!(c.hand.landmark_pairs, crate::config::LandmarkPairs::Xx);
    }

    #[test]
    fn warmup_ramps_the_step_lr_linearly_then_follows_steplr() {
        // The CPU overlay: lr 1e-3, StepLR step 5, gamma 0.7; warm-up over 4 optimizer steps.
        let mut s = sources("egopat3dv2", &["train.warmup_steps=4"]);
        s.overlays.push("cpu".into());
        let t = resolve(&s).unwrap().train;
        let got: Vec<f64> = [
            (0, 0),
            (0, 1),
            (0, 2),
            (0, 3),
            (0, 4),
            (4, 40),
            (5, 50),
            (10, 99),
        ]
        .iter()
        .map(|&(epoch, step)| t.lr_at_step(epoch, step))
        .collect();
        let want = [2.5e-4, 5e-4, 7.5e-4, 1e-3, 1e-3, 1e-3, 7e-4, 4.9e-4];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-15, "{got:?} vs {want:?}");
        }
        // The paper's protocol has none: every step trains at the StepLR rate.
        let plain = resolve(&sources("egopat3dv2", &[])).unwrap().train;
        assert_eq!(plain.warmup_steps, 0);
        assert_eq!(plain.lr_at_step(0, 0), plain.lr);
    }

    #[test]
    fn toml_round_trip_is_identity() {
        let mut s = sources(
            "post+hand",
            &["post.intrinsics={fx=1.0,fy=2.0,cx=3.0,cy=4.0,width=5.0,height=6.0}"],
        );
        s.overlays.push("cpu".into());
        let c = resolve(&s).unwrap();
        let dir = tempfile::tempdir().unwrap();
        c.save_beside(dir.path()).unwrap();
        let back = ExperimentConfig::load(&dir.path().join(SAVED_CONFIG)).unwrap();
        assert_eq!(back, c);
    }
}
