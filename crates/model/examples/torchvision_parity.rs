//! Full-size torchvision parity (dev machine): imports the random-init `convnext_tiny` and
//! `resnet50` `.pth` files that scripts/make-parity-fixtures.py writes into `.cache/parity/`
//! and prints the max difference of the backbone output from PyTorch's; exits 1 above
//! 1e-4 x max(1, max |torch output|) (f32 keeps ~7 digits: ResNet-50's random-init logits reach
//! the hundreds).
//!
//! `cargo run -p egopat3d-model --example torchvision_parity [DIR]`

use std::path::PathBuf;
use std::process::ExitCode;

use burn::prelude::*;
use burn::store::bridge;
use egopat3d_model::backbone::{BackboneConfig, BackboneName};
use egopat3d_model::weights::{load_torchvision_backbone, read_state_dict};

const TOLERANCE: f32 = 1e-4;

fn main() -> ExitCode {
    let dir = std::env::args().nth(1).map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../.cache/parity"),
        PathBuf::from,
    );
    let device = Device::flex();
    let mut ok = true;
    for name in [BackboneName::ConvnextTiny, BackboneName::Resnet50] {
        let weights = dir.join(format!("{name}.pth"));
        let io = dir.join(format!("{name}_io.safetensors"));
        let config = BackboneConfig::new(name, 1024, true);
        let result = load_torchvision_backbone(&weights, &config, &device).and_then(|net| {
            let io = read_state_dict(&io)?.tensors;
            let tensor = |key: &str| io.get(key).cloned().and_then(|t| bridge::into_data(t).ok());
            let (Some(image), Some(output)) = (tensor("image"), tensor("output")) else {
                return Ok(None);
            };
            let ours = net.forward(Tensor::from_data(image, &device));
            let theirs = Tensor::<2>::from_data(output, &device);
            let scale = theirs.clone().abs().max().into_scalar::<f32>();
            let diff = (ours - theirs).abs().max().into_scalar::<f32>();
            Ok(Some((diff, scale)))
        });
        match result {
            Ok(Some((diff, scale))) => {
                println!(
                    "{name}: max |burn - torch| = {diff:e} (max |torch| = {scale:.3}, relative {:e})",
                    diff / scale
                );
                ok &= diff <= TOLERANCE * scale.max(1.0);
            }
            Ok(None) => {
                println!("{name}: {} lacks image/output", io.display());
                ok = false;
            }
            Err(err) => {
                println!("{name}: {err}");
                ok = false;
            }
        }
    }
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
