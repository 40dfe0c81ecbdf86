//! Range checks of a deserialized config; every error names the offending key.

use egopat3d_model::error::ModelError;

use super::ConfigError;
use super::experiment::ExperimentConfig;

/// An error about one key.
fn invalid(key: &str, message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_string(),
        message: message.into(),
    }
}

/// Checks every value that the types alone do not constrain.
pub fn check(c: &ExperimentConfig) -> Result<(), ConfigError> {
    let d = &c.data;
    match (&d.data, &d.rgb, &d.annotations) {
        (Some(_), None, None) | (None, Some(_), Some(_)) | (None, None, None) => {}
        (Some(_), _, _) => {
            return Err(invalid(
                "data.data",
                "give either data (v1) or rgb + annotations (v2), not both",
            ));
        }
        _ => return Err(invalid("data.rgb", "rgb and annotations go together")),
    }
    if c.input.size < 32 {
        return Err(invalid(
            "input.size",
            format!(
                "must be >= 32 (the backbone downsamples 32x), got {}",
                c.input.size
            ),
        ));
    }
    for (key, w) in [
        ("loss.hand_weight", c.loss.hand_weight),
        ("loss.time_weight", c.loss.time_weight),
    ] {
        if !(w.is_finite() && w >= 0.0) {
            return Err(invalid(key, format!("must be finite and >= 0, got {w}")));
        }
    }
    model_checks(c)?;
    pointcloud_checks(c)?;
    let t = &c.train;
    for (key, v) in [
        ("train.epochs", t.epochs),
        ("train.batch_size", t.batch_size),
        ("train.clip_frames", t.clip_frames),
        ("train.step_size", t.step_size),
        ("train.accumulate", t.accumulate),
    ] {
        if v == 0 {
            return Err(invalid(key, "must be >= 1"));
        }
    }
    for name in &t.devices {
        crate::device::parse(name).map_err(|e| invalid("train.devices", e.to_string()))?;
    }
    if !(t.lr.is_finite() && t.lr > 0.0) {
        return Err(invalid(
            "train.lr",
            format!("must be finite and > 0, got {}", t.lr),
        ));
    }
    if !(t.weight_decay.is_finite() && t.weight_decay >= 0.0) {
        return Err(invalid(
            "train.weight_decay",
            format!("must be finite and >= 0, got {}", t.weight_decay),
        ));
    }
    if t.betas.iter().any(|b| !(*b >= 0.0 && *b < 1.0)) {
        return Err(invalid(
            "train.betas",
            format!("each must be in [0, 1), got {:?}", t.betas),
        ));
    }
    if !(t.gamma.is_finite() && t.gamma > 0.0) {
        return Err(invalid(
            "train.gamma",
            format!("must be finite and > 0, got {}", t.gamma),
        ));
    }
    Ok(())
}

/// The point-cloud networks draw at least one point; EgoPAT3D's trains with the loss `Ori` alone
/// and has no hand input.
fn pointcloud_checks(c: &ExperimentConfig) -> Result<(), ConfigError> {
    if !c.model.network.reads_points() {
        return Ok(());
    }
    if c.pointcloud.points == 0 {
        return Err(invalid("pointcloud.points", "must be >= 1"));
    }
    if c.model.network == super::Network::Full {
        return Ok(());
    }
    for (key, on) in [
        ("loss.hand", c.loss.hand),
        ("loss.time", c.loss.time),
        ("model.hand_input", c.model.hand_input),
        ("post.enabled", c.post.enabled),
    ] {
        if on {
            return Err(invalid(
                key,
                "must be false with model.network = \"pointcloud\" (EgoPAT3D's network has the \
                 x/y/z heads alone, the loss Ori, no hand input or post-processing)",
            ));
        }
    }
    Ok(())
}

/// The model crate's own checks of `[model]`, `[head]`, `[hand]` and `[post]`.
fn model_checks(c: &ExperimentConfig) -> Result<(), ConfigError> {
    let as_config = |e: ModelError| match e {
        ModelError::Config { key, reason } => invalid(key, reason),
        other => invalid("model", other.to_string()),
    };
    let head = crate::model_config::head_config(c);
    crate::model_config::model_config(c)?
        .validate(&head)
        .map_err(as_config)?;
    crate::model_config::landmark_features(c)
        .validate()
        .map_err(as_config)?;
    crate::model_config::post_config(c)
        .validate()
        .map_err(as_config)
}

#[cfg(test)]
mod tests {
    use crate::config::{ConfigSources, resolve};

    fn err(set: &str) -> String {
        resolve(&ConfigSources {
            sets: vec![set.to_string()],
            ..Default::default()
        })
        .unwrap_err()
        .to_string()
    }

    #[test]
    fn out_of_range_values_name_their_key() {
        for (set, key) in [
            ("head.bins=1", "head.bins"),
            ("head.threshold=0", "head.threshold"),
            ("head.threshold=1.5", "head.threshold"),
            ("model.backbone=convnext_huge", "model.backbone"),
            ("hand.position_landmark=21", "hand.position_landmark"),
            ("train.lr=-1", "train.lr"),
            ("train.betas=[0.9, 1.0]", "train.betas"),
            ("train.batch_size=0", "train.batch_size"),
            ("train.accumulate=0", "train.accumulate"),
            ("train.devices=[\"flex\", \"tpu\"]", "train.devices"),
            ("input.size=8", "input.size"),
            ("data.rgb=a.hdf5", "data.rgb"),
        ] {
            let e = err(set);
            assert!(e.contains(key), "--set {set}: {e}");
        }
    }

    #[test]
    fn threshold_one_is_allowed() {
        resolve(&ConfigSources {
            sets: vec!["head.threshold=1.0".into()],
            ..Default::default()
        })
        .unwrap();
    }
}
