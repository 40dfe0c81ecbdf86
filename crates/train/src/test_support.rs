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

/// Asserts that two tensor lists (as [`tensors`] returns them) name the same tensors and agree to
/// `relative` of each tensor's largest value; returns the largest difference, so relative.
pub fn assert_close(
    a: &[(String, Vec<u8>)],
    b: &[(String, Vec<u8>)],
    relative: f32,
    what: &str,
) -> f32 {
    assert_eq!(
        a.iter().map(|t| &t.0).collect::<Vec<_>>(),
        b.iter().map(|t| &t.0).collect::<Vec<_>>()
    );
    let floats = |bytes: &[u8]| -> Vec<f32> {
        bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    };
    let mut largest = 0.0f32;
    for ((name, x), (_, y)) in a.iter().zip(b) {
        let (x, y) = (floats(x), floats(y));
        let scale = x.iter().fold(1e-6f32, |m, v| m.max(v.abs()));
        let worst = x
            .iter()
            .zip(&y)
            .fold(0.0f32, |m, (p, q)| m.max((p - q).abs()));
        assert!(
            worst <= relative * scale,
            "{name}: {what} differs by {worst} of {scale}"
        );
        largest = largest.max(worst / scale);
    }
    largest
}
