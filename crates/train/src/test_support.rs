//! What the trainer's tests share: a synth tiny set and a model's tensors as bytes.

use burn::store::ModuleSnapshot;
use egopat3d_data::{Layout, SynthConfig, SynthOutput, SynthPreset};

/// A synth tiny set of `layout` from `seed` in a new temp folder.
pub fn tiny_set(layout: Layout, seed: u64) -> (tempfile::TempDir, SynthOutput) {
    let dir = tempfile::tempdir().unwrap();
    let out = egopat3d_data::synth::generate(&SynthConfig {
        preset: SynthPreset::Tiny,
        seed,
        layout,
        out_dir: dir.path().join("synth"),
    })
    .unwrap();
    (dir, out)
}

/// (path, bytes) of every tensor of a module, sorted by path.
pub fn tensors(model: &impl ModuleSnapshot) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = model
        .collect(None, None, false)
        .into_iter()
        .map(|t| (t.name.clone(), t.to_bytes().unwrap().to_vec()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}
