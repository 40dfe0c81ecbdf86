//! torchvision's state-dict keys, generated here the way torchvision builds its modules,
//! rewritten by `torchvision_key_remap` onto ours: every key and shape must match.

use crate::backbone::{
    BackboneConfig, BackboneName, parameter_keys, torchvision_ignored, torchvision_key_remap,
};
use burn::tensor::Device;
use regex::Regex;
use std::collections::BTreeMap;

type Keys = BTreeMap<String, Vec<usize>>;

fn insert(keys: &mut Keys, name: String, shape: &[usize]) {
    assert!(
        keys.insert(name.clone(), shape.to_vec()).is_none(),
        "duplicate {name}"
    );
}

/// `torchvision.models.convnext.ConvNeXt(...).state_dict()` keys and shapes.
fn torchvision_convnext(dims: [usize; 4], depths: [usize; 4]) -> Keys {
    let mut k = Keys::new();
    let norm = |k: &mut Keys, p: &str, c: usize| {
        insert(k, format!("{p}.weight"), &[c]);
        insert(k, format!("{p}.bias"), &[c]);
    };
    insert(&mut k, "features.0.0.weight".into(), &[dims[0], 3, 4, 4]);
    insert(&mut k, "features.0.0.bias".into(), &[dims[0]]);
    norm(&mut k, "features.0.1", dims[0]);
    for (i, (&c, depth)) in dims.iter().zip(depths).enumerate() {
        let f = 2 * i + 1;
        for j in 0..depth {
            let p = format!("features.{f}.{j}");
            insert(&mut k, format!("{p}.layer_scale"), &[c, 1, 1]);
            insert(&mut k, format!("{p}.block.0.weight"), &[c, 1, 7, 7]);
            insert(&mut k, format!("{p}.block.0.bias"), &[c]);
            norm(&mut k, &format!("{p}.block.2"), c);
            insert(&mut k, format!("{p}.block.3.weight"), &[4 * c, c]);
            insert(&mut k, format!("{p}.block.3.bias"), &[4 * c]);
            insert(&mut k, format!("{p}.block.5.weight"), &[c, 4 * c]);
            insert(&mut k, format!("{p}.block.5.bias"), &[c]);
        }
        if i < 3 {
            norm(&mut k, &format!("features.{}.0", f + 1), c);
            insert(
                &mut k,
                format!("features.{}.1.weight", f + 1),
                &[dims[i + 1], c, 2, 2],
            );
            insert(&mut k, format!("features.{}.1.bias", f + 1), &[dims[i + 1]]);
        }
    }
    norm(&mut k, "classifier.0", dims[3]);
    insert(&mut k, "classifier.2.weight".into(), &[1000, dims[3]]);
    insert(&mut k, "classifier.2.bias".into(), &[1000]);
    k
}

/// `torchvision.models.resnet.ResNet(block, layers).state_dict()` keys and shapes.
fn torchvision_resnet(bottleneck: bool, layers: [usize; 4]) -> Keys {
    torchvision_resnet_of_width(bottleneck, layers, 64)
}

/// torchvision's ResNet keys with `w` planes in the stem and layer1 (64 in torchvision).
fn torchvision_resnet_of_width(bottleneck: bool, layers: [usize; 4], w: usize) -> Keys {
    let mut k = Keys::new();
    let bn = |k: &mut Keys, p: &str, c: usize| {
        for leaf in ["weight", "bias", "running_mean", "running_var"] {
            insert(k, format!("{p}.{leaf}"), &[c]);
        }
        insert(k, format!("{p}.num_batches_tracked"), &[]);
    };
    let expansion = if bottleneck { 4 } else { 1 };
    insert(&mut k, "conv1.weight".into(), &[w, 3, 7, 7]);
    bn(&mut k, "bn1", w);
    let mut inplanes = w;
    for (l, (planes, blocks)) in [w, 2 * w, 4 * w, 8 * w].into_iter().zip(layers).enumerate() {
        for j in 0..blocks {
            let p = format!("layer{}.{j}", l + 1);
            let out = planes * expansion;
            let convs: Vec<[usize; 4]> = if bottleneck {
                vec![
                    [planes, inplanes, 1, 1],
                    [planes, planes, 3, 3],
                    [out, planes, 1, 1],
                ]
            } else {
                vec![[planes, inplanes, 3, 3], [planes, planes, 3, 3]]
            };
            for (n, shape) in convs.iter().enumerate() {
                insert(&mut k, format!("{p}.conv{}.weight", n + 1), shape);
                bn(&mut k, &format!("{p}.bn{}", n + 1), shape[0]);
            }
            let stride = if j == 0 && l > 0 { 2 } else { 1 };
            if stride != 1 || inplanes != out {
                insert(
                    &mut k,
                    format!("{p}.downsample.0.weight"),
                    &[out, inplanes, 1, 1],
                );
                bn(&mut k, &format!("{p}.downsample.1"), out);
            }
            inplanes = out;
        }
    }
    insert(&mut k, "fc.weight".into(), &[1000, 8 * w * expansion]);
    insert(&mut k, "fc.bias".into(), &[1000]);
    k
}

fn torchvision_keys(name: BackboneName) -> Keys {
    match name {
        BackboneName::ConvnextTiny => torchvision_convnext([96, 192, 384, 768], [3, 3, 9, 3]),
        BackboneName::ConvnextSmall => torchvision_convnext([96, 192, 384, 768], [3, 3, 27, 3]),
        BackboneName::ConvnextBase => torchvision_convnext([128, 256, 512, 1024], [3, 3, 27, 3]),
        BackboneName::ConvnextMini => torchvision_convnext([16, 32, 64, 128], [1, 1, 1, 1]),
        BackboneName::Resnet18 => torchvision_resnet(false, [2, 2, 2, 2]),
        BackboneName::Resnet34 => torchvision_resnet(false, [3, 4, 6, 3]),
        BackboneName::Resnet50 => torchvision_resnet(true, [3, 4, 6, 3]),
        BackboneName::Resnet101 => torchvision_resnet(true, [3, 4, 23, 3]),
        BackboneName::Resnet152 => torchvision_resnet(true, [3, 8, 36, 3]),
        BackboneName::ResnetMini => torchvision_resnet_of_width(true, [1, 1, 1, 1], 8),
    }
}

/// Applies the rewrites in order, as burn-store's `KeyRemapper` does.
fn remap(rules: &[(Regex, String)], key: &str) -> String {
    rules.iter().fold(key.to_string(), |key, (from, to)| {
        from.replace_all(&key, to.as_str()).into_owned()
    })
}

fn compiled(name: BackboneName, prefix: &str) -> Vec<(Regex, String)> {
    torchvision_key_remap(name, prefix)
        .into_iter()
        .map(|(from, to)| (Regex::new(&from).unwrap(), to))
        .collect()
}

fn check_maps_onto_ours(name: BackboneName, prefix: &str) {
    let ours: Keys = parameter_keys(&BackboneConfig::new(name, 7, true).init(&Device::flex()))
        .into_iter()
        .map(|k| (format!("{prefix}{}", k.name), k.shape))
        .collect();
    let rules = compiled(name, prefix);
    let mapped: Keys = torchvision_keys(name)
        .into_iter()
        .filter(|(key, _)| !torchvision_ignored(key))
        .map(|(key, shape)| (remap(&rules, &format!("{prefix}{key}")), shape))
        .collect();
    assert_eq!(mapped, ours, "{name} with prefix {prefix:?}");
}

#[test]
fn the_torchvision_key_generator_matches_torchvision() {
    // len(state_dict()) and parameter totals of torchvision's convnext_tiny and resnet50.
    let count = |keys: &Keys| -> usize {
        keys.iter()
            .filter(|(k, _)| !k.contains("running_") && !k.contains("num_batches"))
            .map(|(_, s)| s.iter().product::<usize>())
            .sum()
    };
    let tiny = torchvision_keys(BackboneName::ConvnextTiny);
    assert_eq!((tiny.len(), count(&tiny)), (182, 28_589_128));
    let r50 = torchvision_keys(BackboneName::Resnet50);
    assert_eq!((r50.len(), count(&r50)), (320, 25_557_032));
    assert_eq!(count(&torchvision_keys(BackboneName::Resnet18)), 11_689_512);
}

#[test]
fn every_torchvision_key_maps_onto_ours_with_its_shape() {
    for name in BackboneName::ALL {
        check_maps_onto_ours(name, "");
    }
}

#[test]
fn remap_works_under_a_module_prefix() {
    check_maps_onto_ours(BackboneName::ConvnextTiny, "rgb_backbone.");
    check_maps_onto_ours(BackboneName::Resnet50, "rgb_backbone.");
    check_maps_onto_ours(BackboneName::ConvnextTiny, "_orig_mod.module.rgb_backbone.");
}

#[test]
fn remap_leaves_other_modules_alone() {
    let rules = compiled(BackboneName::ConvnextTiny, "rgb_backbone.");
    for key in [
        "hand.0.weight",
        "x.3.bias",
        "fine.features.0.0.weight",
        "classifier.2.weight",
    ] {
        assert_eq!(remap(&rules, key), key);
    }
    let rules = compiled(BackboneName::Resnet50, "rgb_backbone.");
    assert_eq!(
        remap(&rules, "other.layer1.0.downsample.0.weight"),
        "other.layer1.0.downsample.0.weight"
    );
}

#[test]
fn ours_are_named_as_documented() {
    let keys: Vec<String> = parameter_keys(
        &BackboneConfig::new(BackboneName::ConvnextMini, 7, false).init(&Device::flex()),
    )
    .into_iter()
    .map(|k| k.name)
    .collect();
    for expected in [
        "stem.conv.weight",
        "stem.norm.weight",
        "stages.0.0.dwconv.weight",
        "stages.3.0.pwconv2.bias",
        "stages.2.0.layer_scale",
        "downsamples.2.conv.weight",
        "norm.bias",
        "head.weight",
    ] {
        assert!(
            keys.iter().any(|k| k == expected),
            "{expected} not in {keys:?}"
        );
    }
}
