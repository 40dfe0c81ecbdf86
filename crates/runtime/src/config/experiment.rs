//! The experiment config: one struct per section of `presets/egopat3dv2.toml`.
//!
//! Every section denies unknown fields, so a typo in a file or in `--set` is an error that names
//! the key; every field is required, so a standalone file must be complete (the presets are).

use std::path::PathBuf;

use egopat3d_data::LandmarkSource;
use serde::{Deserialize, Serialize};

pub use egopat3d_model::hand::LandmarkPairs;
pub use egopat3d_model::post::Distance;
pub use egopat3d_model::temporal::Temporal;

/// One resolved experiment: dataset, input, hand landmarks, network, heads, losses,
/// post-processing and training protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Dataset files and split names.
    pub data: DataConfig,
    /// Frame size and normalization.
    pub input: InputConfig,
    /// Where hand landmarks come from and how they become features.
    pub hand: HandSection,
    /// Backbone, width, hand branch and temporal model.
    pub model: ModelSection,
    /// Decoding of the bin heads.
    pub head: HeadSection,
    /// Which loss terms (and so which extra heads) are used.
    pub loss: LossSection,
    /// Hand-guided post-processing at inference.
    pub post: PostSection,
    /// Optimizer, schedule, batching and seed.
    pub train: TrainSection,
    /// How `test` and `predict` run the trained network (absent in configs saved before it
    /// existed: the defaults).
    #[serde(default)]
    pub inference: InferenceSection,
    /// The point-cloud rows' input and backbone (`model.network = "pointcloud"`; the defaults
    /// when absent).
    #[serde(default)]
    pub pointcloud: PointCloudSection,
}

/// `[data]`: the dataset (usually given on the command line instead) and split names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// EgoPAT3D (v1) HDF5 file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data: Option<PathBuf>,
    /// EgoPAT3Dv2 RGB HDF5 file (with `annotations`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rgb: Option<PathBuf>,
    /// EgoPAT3Dv2 annotation/transformation HDF5 file (with `rgb`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub annotations: Option<PathBuf>,
    /// Directory of the frame and landmark caches (default: `cache/` beside the output).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cache_dir: Option<PathBuf>,
    /// Split the model is trained on.
    pub train_split: String,
    /// Split the validation loss is computed on.
    pub val_split: String,
}

/// `[input]`: what the backbone sees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputConfig {
    /// Frames are resized to `size` x `size` (aspect not kept, as the reference).
    pub size: usize,
    /// Pixel normalization.
    pub normalize: Normalize,
}

/// Pixel normalization of the input frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Normalize {
    /// (x / 255 - mean) / std with ImageNet's mean and std.
    Imagenet,
    /// Raw 0..255 floats (reference quirk).
    None,
}

/// `[hand]`: the landmark source and the hand features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandSection {
    /// Where the landmarks come from.
    pub source: HandSource,
    /// Which landmark pass of the cache is read.
    pub mode: HandMode,
    /// How each landmark becomes two numbers of the 42-vector.
    pub landmark_pairs: LandmarkPairs,
    /// Landmark giving the 2D hand position (0..=20; reference 5, paper 8).
    pub position_landmark: usize,
    /// Directory of MediaPipe's .tflite files for `predict` (default: $EGOPAT3D_MEDIAPIPE_MODELS,
    /// else .cache/mediapipe-models; `--models` overrides).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub models_dir: Option<PathBuf>,
}

/// Where hand landmarks come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HandSource {
    /// The landmark cache's MediaPipe entries of `hand.mode`.
    Cache,
    /// The landmark cache's entries written from the synthetic set's ground truth.
    Synthetic,
    /// No landmarks: all-zero features, the hand never seen.
    None,
}

/// Which landmark pass of the cache is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HandMode {
    /// Video mode: tracking across frames.
    Track,
    /// A fresh detector per frame (reference).
    Static,
}

/// `[model]`: the network's shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    /// Which network of Table I: the RGB model (EgoPAT3Dv2 and its ablations) or EgoPAT3D's
    /// point-cloud one (absent: "rgb").
    #[serde(default)]
    pub network: Network,
    /// Backbone name as torchvision spells it (`convnext_tiny`, `resnet50`, ...).
    pub backbone: String,
    /// D, the feature width.
    pub width: usize,
    /// Whether the hand MLP and the fusion MLP are used.
    pub hand_input: bool,
    /// The temporal model.
    pub temporal: Temporal,
    /// Sinusoidal positional encoding of the temporal input.
    pub positional_encoding: bool,
    /// The Transformer variant's shape (`model.temporal = "transformer"`; the reference's
    /// defaults when absent).
    #[serde(default)]
    pub transformer: TransformerSection,
}

/// `model.network`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Network {
    /// Frames (+ hand landmarks): ConvNeXt or ResNet, the hand and fusion MLPs, the temporal model.
    #[default]
    Rgb,
    /// Point clouds (+ motion): PointConv and EgoPAT3D's `Baseline` (rows EgoPAT3D_VF, EgoPAT3D).
    PointCloud,
    /// Frames, hand landmarks, point clouds and motion: EgoPAT3Dv2 with EgoPAT3D's point-cloud
    /// encoder fused in (row EgoPAT3Dv2_Full, our design; needs the v1 file).
    Full,
}

impl Network {
    /// Whether the network reads point clouds (from the EgoPAT3D v1 file).
    pub fn reads_points(self) -> bool {
        matches!(self, Network::PointCloud | Network::Full)
    }
}

/// `[pointcloud]`: what the point-cloud networks (EgoPAT3D's, EgoPAT3Dv2_Full's encoder) read and
/// their backbone's scale.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointCloudSection {
    /// Points drawn per frame (the reference: 8192).
    #[serde(default = "PointCloudSection::default_points")]
    pub points: usize,
    /// "random" (the reference's uniform draw with replacement, seeded per run, epoch, clip and
    /// frame) or "stored" (the stored points in order; their count must equal `points`).
    #[serde(default = "PointCloudSection::default_sampling")]
    pub sampling: egopat3d_data::sensors::PointSampling,
    /// Whether the motion vector (odometry + IMU) is an input: EgoPAT3D true, EgoPAT3D_VF false.
    #[serde(default = "PointCloudSection::default_motion")]
    pub motion: bool,
    /// "pointconv" (the reference's PointConv, its last width `model.width`) or
    /// "pointconv_mini" (the CPU-scale one: fewer centroids, narrower MLPs, same structure).
    #[serde(default)]
    pub backbone: PointBackbone,
}

/// `pointcloud.backbone`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointBackbone {
    /// The reference's: 512 / 128 centroids, 32 / 64 neighbours, widths 64-64-128, 128-128-256,
    /// 256-512-D.
    #[default]
    Pointconv,
    /// The CPU-scale one: 128 / 32 centroids, 16 neighbours, widths 16-16-32, 32-32-64, 64-128-D.
    PointconvMini,
}

impl PointCloudSection {
    fn default_points() -> usize {
        egopat3d_data::sensors::PointCloudConfig::default().points
    }

    fn default_sampling() -> egopat3d_data::sensors::PointSampling {
        egopat3d_data::sensors::PointCloudConfig::default().sampling
    }

    fn default_motion() -> bool {
        true
    }

    /// The data side's view: points and sampling.
    pub fn sampling(&self) -> egopat3d_data::sensors::PointCloudConfig {
        egopat3d_data::sensors::PointCloudConfig {
            points: self.points,
            sampling: self.sampling,
        }
    }
}

impl Default for PointCloudSection {
    fn default() -> Self {
        Self {
            points: Self::default_points(),
            sampling: Self::default_sampling(),
            motion: Self::default_motion(),
            backbone: PointBackbone::default(),
        }
    }
}

/// `[model.transformer]`: the causal Transformer encoder of `EgoPAT3Dv2_Transformer`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransformerSection {
    /// Encoder layers.
    pub layers: usize,
    /// Attention heads (must divide `model.width`).
    pub n_heads: usize,
    /// Feed-forward width.
    pub d_ff: usize,
    /// Dropout on the input and inside every layer.
    pub dropout: f64,
}

impl Default for TransformerSection {
    /// The reference's: 2 layers, 8 heads, feed-forward 2048, dropout 0.5.
    fn default() -> Self {
        let t = egopat3d_model::temporal::TransformerConfig::new();
        Self {
            layers: t.layers,
            n_heads: t.n_heads,
            d_ff: t.d_ff,
            dropout: t.dropout,
        }
    }
}

/// `[head]`: the bin heads' decoding.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadSection {
    /// G, the number of bins over [-1, 1].
    pub bins: usize,
    /// Relative threshold (of the max) below which bins are zeroed.
    pub threshold: f64,
}

/// `[loss]`: the loss terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossSection {
    /// L^Hand (adds the hand-x / hand-y heads).
    pub hand: bool,
    /// L^Time (adds the time head).
    pub time: bool,
    /// Weight of L^Hand.
    pub hand_weight: f64,
    /// Weight of L^Time.
    pub time_weight: f64,
}

/// `[post]`: hand-guided post-processing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PostSection {
    /// Whether post-processing runs at test time.
    pub enabled: bool,
    /// The hand displacement measure.
    pub distance: Distance,
    /// Frames before blending starts.
    pub warmup: usize,
    /// The reference's integer 4K pixel truncation and clamp typo.
    pub integer_pixels: bool,
    /// Camera intrinsics the predictions are projected with (default: the Azure Kinect at 4K).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intrinsics: Option<egopat3d_data::Intrinsics>,
    /// Where the back-projection's depth comes from: the network's (the paper), or that pulled
    /// towards the hand's own metric depth from its world landmarks (`"hand"`, new here).
    #[serde(default)]
    pub depth: egopat3d_model::post::DepthSource,
}

/// `[inference]`: how `test` and `predict` run the trained network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InferenceSection {
    /// Which implementation runs the network.
    #[serde(default)]
    pub engine: Engine,
    /// Weight precision of the kernels engine.
    #[serde(default)]
    pub precision: InferencePrecision,
}

impl InferenceSection {
    /// The section `test` runs: `precision = "auto"` is exact f32 there (scores are compared with
    /// the reference's); an explicit precision is kept.
    pub fn exact(self) -> Self {
        let precision = match self.precision {
            InferencePrecision::Auto => InferencePrecision::F32,
            other => other,
        };
        Self { precision, ..self }
    }
}

/// The implementation that runs a trained network at inference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    /// egopat3d's CPU kernels (AVX-512 / AMX) on the same weights, when the device is the CPU
    /// and the network has an LSTM; otherwise Burn.
    #[default]
    Kernels,
    /// Burn's module on the configured device (the training code path).
    Burn,
}

/// Weight precision of the kernels engine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InferencePrecision {
    /// bf16 where the CPU has bf16 units (AMX, AVX512-BF16), else f32 (said in the log), for
    /// `predict` and `serve`; `test` runs exact f32.
    #[default]
    Auto,
    /// f32: the same numbers as Burn to rounding.
    F32,
    /// bf16 weights (and bf16 products on AMX): half the weight traffic, ~3 significant digits.
    /// On a CPU without bf16 units the f32 kernels run on the bf16-rounded weights (the same
    /// products, never slower than f32).
    Bf16,
}

/// `[train]`: the training protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainSection {
    /// Number of epochs.
    pub epochs: usize,
    /// Clips per optimizer step.
    pub batch_size: usize,
    /// Fixed clip window; longer train clips are dropped, shorter ones padded.
    pub clip_frames: usize,
    /// Initial learning rate.
    pub lr: f64,
    /// L2 weight decay added to the gradient (torch.optim.Adam, not AdamW).
    pub weight_decay: f64,
    /// Adam's (beta1, beta2).
    pub betas: [f64; 2],
    /// StepLR step, epochs.
    pub step_size: usize,
    /// StepLR factor.
    pub gamma: f64,
    /// Linear learning-rate warm-up over the first this many optimizer steps of the run: step k
    /// (0-based) trains at (k + 1) / warmup_steps of the StepLR rate; 0 (the default, the
    /// paper's): none.
    #[serde(default)]
    pub warmup_steps: usize,
    /// The checkpoint a run folder stands for in `test`, `predict` and `serve`.
    #[serde(default)]
    pub select: Select,
    /// Seed of initialization, shuffling and stochastic layers.
    pub seed: u64,
    /// Micro-batches of `batch_size` clips each device runs per optimizer step, their gradients
    /// summed (gradient accumulation).
    #[serde(default = "one")]
    pub accumulate: usize,
    /// Devices the micro-batches are spread over (`flex`, `wgpu:0`, `cuda:1`, ...), the first
    /// holding the model and the optimizer; empty: the one device the run is given.
    #[serde(default)]
    pub devices: Vec<String>,
    /// The device the run trained on, as `train` recorded it in the run's config (`--device`
    /// or `BURN_DEVICE` chooses it; a preset leaves it unset).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<String>,
}

/// `train.select`: which epoch's weights a finished run is tested and served with.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Select {
    /// The last epoch's.
    Last,
    /// The epoch with the lowest validation loss, kept as `checkpoints/best/` (the authors
    /// tested chosen epochs besides the 30th; the validation split is there to choose them).
    #[default]
    ValLoss,
}

/// One micro-batch per step: plain training.
fn one() -> usize {
    1
}

impl DataConfig {
    /// The dataset these keys name, if complete.
    pub fn source(&self) -> Option<egopat3d_data::DatasetSource> {
        use egopat3d_data::DatasetSource;
        DatasetSource::from_paths(
            self.data.as_ref(),
            self.rgb.as_ref(),
            self.annotations.as_ref(),
        )
    }

    /// Points the keys at `source` (replacing what was there).
    pub fn set_source(&mut self, source: egopat3d_data::DatasetSource) {
        use egopat3d_data::DatasetSource;
        (self.data, self.rgb, self.annotations) = match source {
            DatasetSource::V1 { data } => (Some(data), None, None),
            DatasetSource::V2 { rgb, annotations } => (None, Some(rgb), Some(annotations)),
        };
    }
}

impl HandSection {
    /// The landmark cache entry name (`params`) of this config, None when `hand.source = "none"`.
    pub fn cache_params(&self) -> Option<String> {
        let source = match self.source {
            HandSource::None => return None,
            HandSource::Synthetic => LandmarkSource::SyntheticGroundTruth,
            HandSource::Cache => LandmarkSource::mediapipe_default(self.mode == HandMode::Static),
        };
        Some(source.entry_name())
    }
}

impl TrainSection {
    /// The learning rate of a (0-based) epoch: StepLR stepped once per epoch.
    pub fn lr_at(&self, epoch: usize) -> f64 {
        self.lr * self.gamma.powi((epoch / self.step_size) as i32)
    }

    /// The learning rate of the run's (0-based) optimizer step `step`, in (0-based) `epoch`:
    /// the StepLR rate scaled by the linear warm-up.
    pub fn lr_at_step(&self, epoch: usize, step: usize) -> f64 {
        let warm = self.warmup_steps;
        let ramp = if step < warm {
            (step + 1) as f64 / warm as f64
        } else {
            1.0
        };
        self.lr_at(epoch) * ramp
    }

    /// Micro-batches per optimizer step: `accumulate` on each of the devices.
    pub fn micro_batches(&self) -> usize {
        self.accumulate * self.devices.len().max(1)
    }
}
