//! Key rules both ways for every backbone, and LSTM gate split/pack.

use std::collections::BTreeMap;

use burn::store::burn_pack::{Bytes, Tensor as PackTensor};
use burn::tensor::{DType, Device};

use super::lstm::{self, Packed};
use super::names::{AuthorsToOurs, OursToAuthors, ours_to_torchvision, torchvision_to_ours};
use crate::backbone::{BackboneConfig, BackboneName, parameter_keys};
use crate::head::HeadConfig;
use crate::model::ModelConfig;

#[test]
fn every_model_key_goes_to_the_authors_name_and_back() {
    let device = Device::flex();
    for name in [BackboneName::ConvnextMini, BackboneName::Resnet18] {
        let net = ModelConfig::new()
            .with_backbone(name)
            .with_width(8)
            .init(&HeadConfig::new().with_bins(4), &device)
            .unwrap();
        let (there, back) = (OursToAuthors::new(name), AuthorsToOurs::new(name));
        for key in parameter_keys(&net) {
            if key.name.starts_with("temporalnet.") {
                continue;
            }
            let theirs = there.map(&key.name);
            assert!(
                !theirs.contains("fc1") && !theirs.contains("stages"),
                "{theirs}"
            );
            assert_eq!(back.map(&theirs).as_deref(), Ok(key.name.as_str()));
        }
    }
}

#[test]
fn every_backbone_key_goes_to_torchvision_and_back() {
    let device = Device::flex();
    for name in BackboneName::ALL {
        let backbone = BackboneConfig::new(name, 8, true).init(&device);
        let (there, back) = (ours_to_torchvision(name, ""), torchvision_to_ours(name, ""));
        for key in parameter_keys(&backbone) {
            let theirs = there.apply(&key.name);
            assert_eq!(back.apply(&theirs), key.name, "{name}: {theirs}");
        }
    }
}

#[test]
fn lstm_gates_split_in_torch_order_and_pack_back() {
    let values: Vec<f32> = (0..8 * 3).map(|v| v as f32).collect(); // [4H = 8, in = 3]
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    let packed = Packed::parse("temporalnet.weight_hh_l1").unwrap();
    let tensor = PackTensor::new(
        packed.key(),
        DType::F32,
        vec![8, 3],
        None,
        Bytes::from_bytes_vec(bytes.clone()),
    );
    let gates = lstm::split(&packed, &tensor).unwrap();
    assert_eq!(
        gates[1].name,
        "temporalnet.layers.1.forget_gate.hidden_transform.weight"
    );
    assert_eq!(gates[2].shape.to_vec(), vec![2, 3]);
    let g: Vec<u8> = gates[2].to_bytes().unwrap().to_vec();
    assert_eq!(g, bytes[2 * 6 * 4..3 * 6 * 4].to_vec()); // rows 4..6 are g
    assert!(
        lstm::split(
            &packed,
            &PackTensor::new(
                packed.key(),
                DType::F32,
                vec![6, 1],
                None,
                Bytes::from_bytes_vec(vec![0; 24])
            )
        )
        .is_err()
    );

    // Pack needs all four parts of all four packed tensors of a layer.
    let mut ours: BTreeMap<String, PackTensor> = BTreeMap::new();
    for (leaf, side) in [
        ("weight", "ih"),
        ("weight", "hh"),
        ("bias", "ih"),
        ("bias", "hh"),
    ] {
        let p = Packed::parse(&format!("temporalnet.{leaf}_{side}_l0")).unwrap();
        let t = PackTensor::new(
            p.key(),
            DType::F32,
            vec![8, 3],
            None,
            Bytes::from_bytes_vec(bytes.clone()),
        );
        for gate in lstm::split(&p, &t).unwrap() {
            ours.insert(gate.name.clone(), gate);
        }
    }
    lstm::pack(&mut ours).unwrap();
    assert_eq!(ours.len(), 4);
    let back = &ours["temporalnet.weight_hh_l0"];
    assert_eq!(back.shape.to_vec(), vec![8, 3]);
    assert_eq!(back.to_bytes().unwrap().to_vec(), bytes);
}
