//! What the trainer's tests share: a synth tiny set, the default preset at tiny width, and a
//! model's tensors as bytes.

use std::sync::OnceLock;

use burn::store::ModuleSnapshot;
use egopat3d_data::{Cache, Dataset, Layout, SynthConfig, SynthOutput, SynthPreset};
use egopat3d_runtime::config::{ConfigSources, ExperimentConfig, resolve};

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

/// The v2 tiny set, generated once per test process, with its landmark cache (`cache` in its
/// folder) filled from the sidecar.
pub fn tiny() -> &'static (tempfile::TempDir, SynthOutput) {
    static SET: OnceLock<(tempfile::TempDir, SynthOutput)> = OnceLock::new();
    SET.get_or_init(|| {
        let (dir, out) = tiny_set(Layout::V2, 3);
        let ds = Dataset::open(&out.source).unwrap();
        Cache::new(dir.path().join("cache"))
            .fill_landmarks_from_sidecar(&ds, &out.landmarks, &ds.splits())
            .unwrap();
        (dir, out)
    })
}

/// The default preset at tiny width (batch 4, synthetic landmarks), `epochs` epochs, then `extra`
/// `--set`s.
pub fn tiny_config(epochs: usize, extra: &[&str]) -> ExperimentConfig {
    cpu_config(
        None,
        &[
            "input.size=32",
            "model.width=8",
            "head.bins=16",
            "train.batch_size=4",
            "hand.source=synthetic",
        ],
        epochs,
        extra,
    )
}

/// `preset` (else the default) at CPU scale with the `--set`s `base`, `epochs` epochs, then `extra`.
pub fn cpu_config(
    preset: Option<&str>,
    base: &[&str],
    epochs: usize,
    extra: &[&str],
) -> ExperimentConfig {
    resolve(&ConfigSources {
        preset: preset.map(str::to_string),
        overlays: vec!["cpu".into()],
        sets: base
            .iter()
            .map(|s| s.to_string())
            .chain([format!("train.epochs={epochs}")])
            .chain(extra.iter().map(|s| s.to_string()))
            .collect(),
        ..Default::default()
    })
    .unwrap()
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
        let (worst, scale) = difference(&floats(x), &floats(y));
        assert!(
            worst <= relative * scale,
            "{name}: {what} differs by {worst} of {scale}"
        );
        largest = largest.max(worst / scale);
    }
    largest
}

/// The largest absolute difference of `a` and `b`, and `a`'s largest magnitude (at least 1e-6).
pub fn difference(a: &[f32], b: &[f32]) -> (f32, f32) {
    assert_eq!(a.len(), b.len(), "sizes");
    let scale = a.iter().fold(1e-6f32, |m, v| m.max(v.abs()));
    let worst = a.iter().zip(b).fold(0f32, |m, (p, q)| m.max((p - q).abs()));
    (worst, scale)
}
