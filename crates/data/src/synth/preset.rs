//! Sizes of the synthetic benchmark: `tiny` (tests, CI), `small` (minutes of CPU training), `full`.

use serde::{Deserialize, Serialize};

/// How big a synthetic benchmark to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SynthPreset {
    /// 3 seen scenes + 2 unseen, 44 clips, 320x180: seconds.
    Tiny,
    /// 6 seen + 2 unseen scenes, 272 clips, 384x216: a few minutes of CPU training.
    Small,
    /// 12 seen + 4 unseen scenes, about 1,300 clips, 448x252.
    Full,
}

/// The numbers a preset stands for.
#[derive(Debug, Clone)]
pub struct PresetParams {
    pub width: u32,
    pub height: u32,
    pub seen_scenes: usize,
    pub unseen_scenes: usize,
    /// Recordings of each seen scene in annotrain, annovalidate, annotest.
    pub seen_recordings: [usize; 3],
    /// Recordings of each unseen scene.
    pub unseen_recordings: usize,
    /// Annotation lines per recording (two clips each).
    pub lines: usize,
    /// Objects on the table, inclusive range.
    pub objects: (usize, usize),
    /// Fewest points of a frame's voxel-downsampled cloud (v1 files).
    pub cloud_points: usize,
}

impl SynthPreset {
    /// Every preset, smallest first.
    pub const ALL: [SynthPreset; 3] = [SynthPreset::Tiny, SynthPreset::Small, SynthPreset::Full];

    /// The preset's name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            SynthPreset::Tiny => "tiny",
            SynthPreset::Small => "small",
            SynthPreset::Full => "full",
        }
    }

    /// The numbers this preset stands for.
    pub fn params(self) -> PresetParams {
        match self {
            SynthPreset::Tiny => PresetParams {
                width: 320,
                height: 180,
                seen_scenes: 3,
                unseen_scenes: 2,
                seen_recordings: [1, 1, 1],
                unseen_recordings: 1,
                lines: 2,
                objects: (4, 5),
                cloud_points: 8192,
            },
            SynthPreset::Small => PresetParams {
                width: 384,
                height: 216,
                seen_scenes: 6,
                unseen_scenes: 2,
                seen_recordings: [3, 1, 1],
                unseen_recordings: 2,
                lines: 4,
                objects: (4, 6),
                cloud_points: 8192,
            },
            SynthPreset::Full => PresetParams {
                width: 448,
                height: 252,
                seen_scenes: 12,
                unseen_scenes: 4,
                seen_recordings: [5, 1, 2],
                unseen_recordings: 2,
                lines: 6,
                objects: (4, 7),
                cloud_points: 8192,
            },
        }
    }
}

impl std::str::FromStr for SynthPreset {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        SynthPreset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("unknown preset {s:?}: expected tiny, small or full"))
    }
}

/// Scene names in the style of the released ones; seen scenes are taken from the front.
pub const SEEN_SCENES: [&str; 12] = [
    "bathroomCabinet",
    "bathroomCounter",
    "bin",
    "desk",
    "drawer",
    "kitchenCounter",
    "kitchenCupboard",
    "kitchenSink",
    "microwave",
    "nightstand",
    "pantryShelf",
    "stoveTop",
];

/// Scenes never used for training.
pub const UNSEEN_SCENES: [&str; 4] = ["windowsillAC", "woodenTable", "smallBins", "diningTable"];
