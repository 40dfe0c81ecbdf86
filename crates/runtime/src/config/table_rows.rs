//! Test: each shipped preset differs from `egopat3dv2` in exactly the switches its Table I row names.

use std::collections::BTreeMap;

use toml::Value;

use super::{ConfigSources, presets, resolve};

/// The config of a preset as dotted key -> TOML value.
fn flat(preset: &str) -> BTreeMap<String, Value> {
    let config = resolve(&ConfigSources {
        preset: Some(preset.into()),
        ..Default::default()
    })
    .unwrap_or_else(|e| panic!("{preset}: {e}"));
    let table: toml::Table = config
        .to_toml()
        .parse()
        .unwrap_or_else(|e| panic!("{preset}: {e}"));
    let mut out = BTreeMap::new();
    for (section, v) in table {
        if let Value::Table(t) = v {
            for (k, v) in t {
                out.insert(format!("{section}.{k}"), v);
            }
        }
    }
    out
}

#[test]
fn presets_differ_from_default_exactly_in_their_row_switches() {
    let f = Value::Boolean(false);
    let t = Value::Boolean(true);
    let s = |x: &str| Value::String(x.into());
    let no_hand_no_post_ori = [
        ("model.hand_input", f.clone()),
        ("loss.hand", f.clone()),
        ("loss.time", f.clone()),
        ("post.enabled", f.clone()),
    ];
    let expected: Vec<(&str, Vec<(&str, Value)>)> = vec![
        ("egopat3dv2", vec![]),
        ("convnext_only", no_hand_no_post_ori.to_vec()),
        (
            "resnet50_only",
            [
                no_hand_no_post_ori.as_slice(),
                &[("model.backbone", s("resnet50"))],
            ]
            .concat(),
        ),
        (
            "post+hand",
            vec![("loss.hand", f.clone()), ("loss.time", f.clone())],
        ),
        ("post+lhand+ltime", vec![("model.hand_input", f.clone())]),
        ("hand+lhand+ltime", vec![("post.enabled", f.clone())]),
        ("post+hand+lhand", vec![("loss.time", f.clone())]),
        ("post+hand+ltime", vec![("loss.hand", f.clone())]),
        (
            "resnet101_replace",
            vec![("model.backbone", s("resnet101"))],
        ),
        (
            "egopat3dv2_transformer",
            // The authors' Baseline_RGB_Transformer always adds the positional encoding.
            vec![
                ("model.temporal", s("transformer")),
                ("model.positional_encoding", t.clone()),
            ],
        ),
        // not a Table I row: the hand's own depth in post-processing (issue #17's lever)
        (
            "egopat3dv2_hand_depth",
            vec![
                ("post.depth", s("hand")),
                ("hand.position_landmark", Value::Integer(8)),
            ],
        ),
        (
            "egopat3d_vf",
            [
                no_hand_no_post_ori.as_slice(),
                &[
                    ("model.network", s("pointcloud")),
                    ("hand.source", s("none")),
                    ("pointcloud.motion", f.clone()),
                ],
            ]
            .concat(),
        ),
        (
            "egopat3d",
            [
                no_hand_no_post_ori.as_slice(),
                &[
                    ("model.network", s("pointcloud")),
                    ("hand.source", s("none")),
                ],
            ]
            .concat(),
        ),
        ("egopat3dv2_full", vec![("model.network", s("full"))]),
    ];
    assert_eq!(
        expected.iter().map(|(n, _)| *n).collect::<Vec<_>>(),
        presets::names(),
        "every shipped preset has a Table I row here"
    );
    let base = flat(presets::DEFAULT);
    // The default is the paper's full model.
    assert_eq!(base["model.hand_input"], t);
    assert_eq!(base["post.enabled"], t);
    assert_eq!(base["model.backbone"], s("convnext_tiny"));
    assert_eq!(base["model.width"], Value::Integer(1024));
    assert_eq!(base["head.bins"], Value::Integer(5120));
    for (name, switches) in expected {
        let this = flat(name);
        assert_eq!(
            this.keys().collect::<Vec<_>>(),
            base.keys().collect::<Vec<_>>(),
            "{name}"
        );
        let diff: BTreeMap<String, Value> = this
            .into_iter()
            .filter(|(k, v)| base.get(k) != Some(v))
            .collect();
        let want: BTreeMap<String, Value> = switches
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
        assert_eq!(diff, want, "preset {name}");
    }
}
