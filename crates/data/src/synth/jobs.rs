//! Planning: every recording of a preset as a render job, with its split, plan and coin flips.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::SynthConfig;
use super::plan::{RecordingPlan, RecordingSpec};
use super::preset::{self, PresetParams};
use super::scene::SceneStyle;
use crate::layout::{
    Layout, TEST_SPLIT, TRAIN_SPLIT, UNSEEN_SPLIT, UNSEEN_V1_SPLIT, VALIDATE_SPLIT,
};

/// Fraction of frames stored as PNG instead of JPEG.
const P_PNG: f64 = 0.1;
/// Fraction of visible-hand frames the "detector" misses anyway.
const P_MISS: f64 = 0.02;

/// A recording to render: names, split, plan and per-frame coin flips.
pub(super) struct Job {
    pub split: String,
    pub scene: String,
    pub recording: String,
    pub plan: RecordingPlan,
    /// Index f-1: colour frame f stored as PNG.
    pub png: Vec<bool>,
    /// Index f-1: the detector misses the hand on colour frame f.
    pub missed: Vec<bool>,
    pub imu_seed: u64,
}

/// SplitMix64 of a seed and two indices: independent streams per scene and recording.
fn mix(seed: u64, a: u64, b: u64) -> u64 {
    let mut z =
        seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The split a recording is written under: seen roles by index; unseen scenes alternate, in v2,
/// between `annotest_unseen` and `annotest_unseen_v1`.
fn split_name(seen_role: Option<usize>, unseen_index: usize, layout: Layout) -> &'static str {
    match (seen_role, layout) {
        (Some(0), _) => TRAIN_SPLIT,
        (Some(1), _) => VALIDATE_SPLIT,
        (Some(_), _) => TEST_SPLIT,
        (None, Layout::V2) if unseen_index % 2 == 1 => UNSEEN_V1_SPLIT,
        (None, _) => UNSEEN_SPLIT,
    }
}

/// Plans every recording of the preset.
pub(super) fn plan_jobs(cfg: &SynthConfig, p: &PresetParams) -> Vec<Job> {
    let scenes = preset::SEEN_SCENES
        .iter()
        .take(p.seen_scenes)
        .map(|s| (s, true));
    let scenes = scenes.chain(
        preset::UNSEEN_SCENES
            .iter()
            .take(p.unseen_scenes)
            .map(|s| (s, false)),
    );
    let mut jobs = Vec::new();
    let mut first_train = true;
    let mut first_test = true;
    for (si, (scene, seen)) in scenes.enumerate() {
        let mut scene_rng = ChaCha8Rng::seed_from_u64(mix(cfg.seed, si as u64, u64::MAX));
        let style = SceneStyle::random(&mut scene_rng);
        let mut roles: Vec<Option<usize>> = if seen {
            p.seen_recordings
                .iter()
                .enumerate()
                .flat_map(|(role, &n)| std::iter::repeat_n(Some(role), n))
                .collect()
        } else {
            vec![None; p.unseen_recordings]
        };
        // Which recording of a scene lands in which split is random too.
        for i in (1..roles.len()).rev() {
            roles.swap(i, scene_rng.random_range(0..=i));
        }
        let unseen_index = si.saturating_sub(p.seen_scenes);
        for (ri, role) in roles.into_iter().enumerate() {
            let split = split_name(role, unseen_index, cfg.layout);
            let mut rng = ChaCha8Rng::seed_from_u64(mix(cfg.seed, si as u64, ri as u64));
            let spec = RecordingSpec {
                lines: p.lines,
                objects: rng.random_range(p.objects.0..=p.objects.1),
                force_long_first: split == TRAIN_SPLIT && std::mem::take(&mut first_train),
                force_zero_last: split == TEST_SPLIT && std::mem::take(&mut first_test),
            };
            let plan = RecordingPlan::random(&style, &spec, &mut rng);
            let n = plan.frames();
            jobs.push(Job {
                split: split.to_string(),
                scene: scene.to_string(),
                recording: format!("{scene}_{}", ri + 1),
                png: (0..n).map(|_| rng.random_bool(P_PNG)).collect(),
                missed: (0..n).map(|_| rng.random_bool(P_MISS)).collect(),
                imu_seed: rng.random(),
                plan,
            });
        }
    }
    jobs
}
