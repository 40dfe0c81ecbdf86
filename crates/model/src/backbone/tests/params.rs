//! Parameter counts against torchvision's published numbers.

use crate::backbone::{Backbone, BackboneConfig, BackboneName, parameter_keys};
use burn::module::Module;
use burn::tensor::Device;

/// `sum(p.numel() for p in torchvision.models.NAME().parameters())`.
const TORCHVISION_PARAMS: [(BackboneName, usize); 8] = [
    (BackboneName::ConvnextTiny, 28_589_128),
    (BackboneName::ConvnextSmall, 50_223_688),
    (BackboneName::ConvnextBase, 88_591_464),
    (BackboneName::Resnet18, 11_689_512),
    (BackboneName::Resnet34, 21_797_672),
    (BackboneName::Resnet50, 25_557_032),
    (BackboneName::Resnet101, 44_549_160),
    (BackboneName::Resnet152, 60_192_808),
];

/// Width of the pooled feature each torchvision classifier Linear reads.
fn pooled_dim(name: BackboneName) -> usize {
    match name {
        BackboneName::ConvnextTiny | BackboneName::ConvnextSmall => 768,
        BackboneName::ConvnextBase => 1024,
        BackboneName::Resnet18 | BackboneName::Resnet34 => 512,
        BackboneName::ConvnextMini => 128,
        _ => 2048,
    }
}

/// Elements of BatchNorm running statistics, which Burn's `num_params` counts and torch does not.
fn running_stats(backbone: &Backbone) -> usize {
    parameter_keys(backbone)
        .iter()
        .filter(|k| k.name.ends_with("running_mean") || k.name.ends_with("running_var"))
        .map(|k| k.shape.iter().product::<usize>())
        .sum()
}

#[test]
fn classifier_counts_equal_torchvision() {
    let device = Device::flex();
    for (name, expected) in TORCHVISION_PARAMS {
        let backbone = BackboneConfig::new(name, 1024, true).init(&device);
        assert_eq!(backbone.parameter_count(), expected, "{name}");
        let burn_count = backbone.num_params() - running_stats(&backbone);
        assert_eq!(
            burn_count, expected,
            "{name}: Burn's num_params less running stats"
        );
    }
}

#[test]
fn replaced_head_counts_swap_the_1000_way_linear() {
    let device = Device::flex();
    for (name, with_classifier) in TORCHVISION_PARAMS {
        let c = pooled_dim(name);
        let d = 1024;
        let expected = with_classifier - (c * 1000 + 1000) + (c * d + d);
        let backbone = BackboneConfig::new(name, d, false).init(&device);
        assert_eq!(backbone.parameter_count(), expected, "{name}");
        assert_eq!(backbone.feature_dim(), d);
    }
}

#[test]
fn counting_does_not_materialize_parameters() {
    let device = Device::flex();
    let backbone = BackboneConfig::new(BackboneName::ConvnextBase, 1024, true).init(&device);
    let _ = backbone.parameter_count();
    let _ = backbone.num_params();
    let crate::backbone::Backbone::ConvNeXt(net) = &backbone else {
        panic!("convnext_base is a ConvNeXt");
    };
    assert!(!net.head.weight.is_initialized());
    assert!(!net.stages[2][26].pwconv1.weight.is_initialized());
}

/// Multiply-accumulates at 224 x 224 against torchvision's published `_ops` (GFLOPS as its
/// weights' metadata writes them: MACs of convolutions and Linears) for the three ConvNeXts.
#[test]
fn convnext_macs_match_torchvisions_published_operations() {
    for (name, published) in [
        (BackboneName::ConvnextTiny, 4.456),
        (BackboneName::ConvnextSmall, 8.684),
        (BackboneName::ConvnextBase, 15.355),
    ] {
        let macs = BackboneConfig::new(name, 1000, true).macs(224).unwrap();
        assert!(
            (macs / 1e9 - published).abs() < 1e-3,
            "{name:?}: {macs} MACs, torchvision publishes {published} G"
        );
    }
    assert_eq!(
        BackboneConfig::new(BackboneName::Resnet50, 1000, true).macs(224),
        None
    );
}
