//! The synth tiny set with its landmark cache, a tiny-width config and a random-init checkpoint
//! written by the runtime's checkpoint writer, shared by the integration tests (the online
//! crate's and, through `#[path]`, the binary's predict-equals-test check).

#![allow(dead_code)]

use std::path::PathBuf;

use burn::prelude::*;
use egopat3d_data::{Cache, Dataset, Layout, SynthConfig, SynthOutput, SynthPreset};
use egopat3d_runtime::checkpoint::{self, TrainState};
use egopat3d_runtime::config::{ConfigSources, ExperimentConfig, resolve};
use egopat3d_runtime::model_config::init_model;
use egopat3d_runtime::optimizer::optimizer;

/// A synth tiny set, its cache, a config and a checkpoint of a random-init model.
pub struct Fixture {
    pub dir: tempfile::TempDir,
    pub set: SynthOutput,
    pub config: ExperimentConfig,
    pub run: PathBuf,
}

impl Fixture {
    pub fn dataset(&self) -> Dataset {
        Dataset::open(&self.set.source).unwrap()
    }

    pub fn cache(&self) -> Cache {
        Cache::new(self.dir.path().join("cache"))
    }
}

/// The default preset at tiny width (post-processing on, with the synth camera's intrinsics).
pub fn tiny_config(set: &SynthOutput, sets: &[&str]) -> ExperimentConfig {
    let mut config = resolve(&ConfigSources {
        overlays: vec!["cpu".into()],
        sets: [
            "input.size=32",
            "model.width=8",
            "head.bins=16",
            "hand.source=synthetic",
            "post.warmup=2",
        ]
        .iter()
        .chain(sets)
        .map(|s| s.to_string())
        .collect(),
        ..Default::default()
    })
    .unwrap();
    config.post.intrinsics = Some(set.intrinsics);
    config
}

/// One fixture per test process, shared by its tests.
pub fn shared_fixture() -> &'static Fixture {
    static FIXTURE: std::sync::OnceLock<Fixture> = std::sync::OnceLock::new();
    FIXTURE.get_or_init(|| fixture(&[]))
}

fn generate(dir: &tempfile::TempDir) -> SynthOutput {
    egopat3d_data::synth::generate(&SynthConfig {
        preset: SynthPreset::Tiny,
        seed: 5,
        layout: Layout::V2,
        out_dir: dir.path().join("synth"),
    })
    .unwrap()
}

/// Generates the set and writes the checkpoint of `tiny_config(sets)`.
pub fn fixture(sets: &[&str]) -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let set = generate(&dir);
    let cache = Cache::new(dir.path().join("cache"));
    let dataset = Dataset::open(&set.source).unwrap();
    cache
        .fill_landmarks_from_sidecar(&dataset, &set.landmarks, &dataset.splits())
        .unwrap();
    let config = tiny_config(&set, sets);
    let run = dir.path().join("run");
    let model = init_model(&config, &Device::flex()).unwrap();
    let state = TrainState {
        epochs_done: 1,
        steps: 0,
        seed: config.train.seed,
        metrics: Vec::new(),
    };
    checkpoint::save(&run, &model, &optimizer(&config), &state, &config).unwrap();
    Fixture {
        dir,
        set,
        config,
        run,
    }
}
