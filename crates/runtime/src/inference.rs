//! The trained network as `test` and `predict` run it (`[inference]`): Burn's module, or the
//! same weights packed for egopat3d's CPU kernels. Both are split where MediaPipe Hands can
//! overlap them: the backbone needs only the image, the rest of the step the landmarks too.

use burn::prelude::*;
use egopat3d_model::error::ModelError;
use egopat3d_model::fast::{FastNet, FastState, Precision};
use egopat3d_model::head::{Decoder, Heads};
use egopat3d_model::model::{Egopat3dNet, StreamState};
use egopat3d_model::output::StepOutput;
use egopat3d_model::temporal::TemporalNet;

use crate::config::{Engine, InferencePrecision, InferenceSection};
use crate::error::{Result, RuntimeError};

/// What a stream carries between frames: Burn's tensors or the kernels' host buffers, as the
/// engine that made it.
#[derive(Debug, Clone)]
pub enum InferenceState {
    /// Burn's LSTM or Transformer state.
    Burn(StreamState),
    /// The kernels' LSTM state, on the host.
    Kernels(FastState),
}

impl InferenceState {
    /// Index (0-based) of the stream's next frame.
    pub fn frame(&self) -> usize {
        match self {
            Self::Burn(s) => s.frame,
            Self::Kernels(s) => s.frame,
        }
    }

    /// Sets the index of the next frame (streams batched at different frames keep their own).
    pub fn set_frame(&mut self, frame: usize) {
        match self {
            Self::Burn(s) => s.frame = frame,
            Self::Kernels(s) => s.frame = frame,
        }
    }

    /// The batch state of several streams (all of one engine), rows in their order.
    pub fn join(states: Vec<InferenceState>) -> Result<InferenceState> {
        let kernels = matches!(states.first(), Some(Self::Kernels(_)));
        let mixed = || ModelError::State {
            reason: "states of the Burn and the kernels engines in one batch".into(),
        };
        if kernels {
            let states = states
                .into_iter()
                .map(|s| match s {
                    Self::Kernels(s) => Ok(s),
                    Self::Burn(_) => Err(mixed()),
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok(Self::Kernels(FastState::join(states)?))
        } else {
            let states = states
                .into_iter()
                .map(|s| match s {
                    Self::Burn(s) => Ok(s),
                    Self::Kernels(_) => Err(mixed()),
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok(Self::Burn(StreamState::join(states)?))
        }
    }

    /// The per-stream states of a batch state of `b` streams.
    pub fn split(self, b: usize) -> Vec<InferenceState> {
        match self {
            Self::Burn(s) => s.split(b).into_iter().map(Self::Burn).collect(),
            Self::Kernels(s) => s.split().into_iter().map(Self::Kernels).collect(),
        }
    }
}

/// A trained network ready for inference (x, y, z heads).
pub enum InferenceNet {
    /// Burn's module on its device.
    Burn(Box<Egopat3dNet>),
    /// The kernels' packed weights.
    Kernels(Box<FastNet>),
}

impl InferenceNet {
    /// `model` run as `section` asks (an EgoPAT3Dv2_Full model is refused: it needs point
    /// clouds): the kernels when the engine is `kernels`, the device is the
    /// CPU (flex) and the model has an LSTM; Burn otherwise (said in the log). The Burn module is
    /// dropped part by part as its weights are packed.
    pub fn new(section: &InferenceSection, model: Egopat3dNet, device: &Device) -> Result<Self> {
        if model.pointcloud.is_some() {
            return Err(ModelError::Unsupported {
                what: "an EgoPAT3Dv2_Full model (model.network = \"full\")",
                reason: "it reads each frame's point cloud beside the frame, which a stream of \
                         frames does not carry; test it on a dataset with `egopat3d test`"
                    .into(),
            }
            .into());
        }
        if section.engine == Engine::Burn {
            return Ok(Self::Burn(Box::new(model)));
        }
        if *device != Device::flex() {
            if section.precision == InferencePrecision::Bf16 {
                tracing::warn!(
                    "inference on {device:?}: Burn in f32; inference.precision = \"bf16\" is the \
                     CPU kernels' (they run on flex only)"
                );
            } else {
                tracing::info!("inference on {device:?}: Burn (the kernels run on the CPU only)");
            }
            return Ok(Self::Burn(Box::new(model)));
        }
        if matches!(model.temporalnet, TemporalNet::Transformer(_)) {
            tracing::info!("a Transformer model: inference with Burn (the kernels cover the LSTM)");
            return Ok(Self::Burn(Box::new(model)));
        }
        let precision = match section.precision {
            InferencePrecision::F32 => Precision::F32,
            InferencePrecision::Bf16 => Precision::Bf16,
            InferencePrecision::Auto => match egopat3d_model::fast::bf16_units() {
                Some(units) => {
                    tracing::info!("inference.precision = auto: bf16 ({units} on this CPU)");
                    Precision::Bf16
                }
                None => {
                    tracing::info!("inference.precision = auto: f32 (this CPU has no bf16 units)");
                    Precision::F32
                }
            },
        };
        let net = FastNet::from_model_owned(model, precision)?;
        Ok(Self::Kernels(Box::new(net)))
    }

    /// What runs the network, in words ("kernels (f32)", "burn").
    pub fn describe(&self) -> String {
        match self {
            Self::Burn(_) => "burn".into(),
            Self::Kernels(net) => format!("kernels ({:?})", net.precision()).to_lowercase(),
        }
    }

    /// Whether u_t reads the hand landmarks.
    pub fn hand_input(&self) -> bool {
        match self {
            Self::Burn(m) => m.hand.is_some(),
            Self::Kernels(net) => net.hand_input(),
        }
    }

    /// Whether streams batched into one step must sit at the same frame index (Transformer
    /// history, positional encoding).
    pub fn frame_aligned(&self) -> bool {
        match self {
            Self::Burn(m) => {
                matches!(m.temporalnet, TemporalNet::Transformer(_)) || m.positional_encoding
            }
            Self::Kernels(net) => net.positional_encoding(),
        }
    }

    /// v_t [B, D] of images [B, 3, H, W].
    pub fn visual(&self, image: Tensor<4>) -> Result<Tensor<2>> {
        match self {
            Self::Burn(m) => Ok(m.rgb_backbone.forward(image)),
            Self::Kernels(net) => Ok(net.visual(image)?),
        }
    }

    /// The rest of the step from v_t [B, D] and the landmark vectors [B, 42].
    pub fn step_from_visual_feature(
        &self,
        state: Option<InferenceState>,
        visual: Tensor<2>,
        landmarks: Tensor<2>,
    ) -> Result<(InferenceState, StepOutput)> {
        let other = || ModelError::State {
            reason: format!(
                "a state of another engine given to the {} engine",
                self.describe()
            ),
        };
        match self {
            Self::Burn(m) => {
                let state = match state {
                    None => None,
                    Some(InferenceState::Burn(s)) => Some(s),
                    Some(InferenceState::Kernels(_)) => return Err(other().into()),
                };
                let (s, out) =
                    m.step_from_visual_feature(state, visual, landmarks, Heads::Target)?;
                Ok((InferenceState::Burn(s), out))
            }
            Self::Kernels(net) => {
                let state = match state {
                    None => None,
                    Some(InferenceState::Kernels(s)) => Some(s),
                    Some(InferenceState::Burn(_)) => return Err(other().into()),
                };
                let (s, out) = net.step_from_visual_feature(state, visual, landmarks)?;
                Ok((InferenceState::Kernels(s), out))
            }
        }
    }

    /// Decoded positions [T x 3] of one clip, images [1, T, 3, H, W] and landmarks [1, T, 42]:
    /// Burn's whole-clip forward, or the kernels' streaming step frame by frame (the same
    /// computation).
    pub fn clip_positions(
        &self,
        images: Tensor<5>,
        landmarks: Tensor<3>,
        decoder: &Decoder,
    ) -> Result<Vec<f32>> {
        let positions = match self {
            Self::Burn(m) => m
                .forward_clip(images, landmarks, Heads::Target)?
                .position(decoder)
                .into_data(),
            Self::Kernels(net) => {
                let [_, frames, _, _, _] = images.dims();
                let mut state = None;
                let mut steps = Vec::with_capacity(frames);
                for t in 0..frames {
                    let image = images.clone().narrow(1, t, 1).squeeze_dim(1);
                    let landmark = landmarks.clone().narrow(1, t, 1).squeeze_dim(1);
                    let (next, output) = net.step(state, image, landmark)?;
                    state = Some(next);
                    steps.push(output.position(decoder));
                }
                Tensor::cat(steps, 0).into_data()
            }
        };
        host_positions(positions)
    }
}

/// Decoded positions read back to the host, x y z per frame.
pub fn host_positions(positions: TensorData) -> Result<Vec<f32>> {
    positions
        .try_to_vec::<f32>()
        .map_err(|e| RuntimeError::TensorRead {
            what: "decoded positions",
            message: format!("{e:?}"),
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use egopat3d_model::backbone::BackboneName;
    use egopat3d_model::head::HeadConfig;
    use egopat3d_model::model::ModelConfig;

    fn small() -> Egopat3dNet {
        ModelConfig::new()
            .with_backbone(BackboneName::ConvnextMini)
            .with_width(16)
            .init(&HeadConfig::new().with_bins(8), &Device::flex())
            .unwrap()
    }

    #[test]
    fn auto_precision_is_bf16_only_with_bf16_units_and_exact_f32_in_test() {
        let auto = InferenceSection {
            engine: Engine::Kernels,
            precision: InferencePrecision::Auto,
        };
        let net = InferenceNet::new(&auto, small(), &Device::flex()).unwrap();
        let want = match egopat3d_model::fast::bf16_units() {
            Some(_) => "kernels (bf16)",
            None => "kernels (f32)",
        };
        assert_eq!(net.describe(), want);
        // `test` runs exact f32 under auto, and keeps an explicit choice.
        assert_eq!(auto.exact().precision, InferencePrecision::F32);
        let bf16 = InferenceSection {
            precision: InferencePrecision::Bf16,
            ..auto
        };
        assert_eq!(bf16.exact().precision, InferencePrecision::Bf16);
        let net = InferenceNet::new(&bf16.exact(), small(), &Device::flex()).unwrap();
        assert_eq!(net.describe(), "kernels (bf16)");
    }

    /// The streaming engine on the GPU backend (`$EGOPAT3D_TEST_GPU`, default `wgpu`; Mesa's
    /// lavapipe in CI) is Burn, and steps as Burn on flex does: the same weights and frames,
    /// every step's x, y and z scores within 1e-4 of their scale, the state kept on the device.
    #[cfg(feature = "wgpu")]
    #[test]
    fn the_streaming_engine_steps_on_the_gpu_as_on_flex() {
        use burn::module::Module;
        use burn::tensor::Distribution;
        let name = std::env::var("EGOPAT3D_TEST_GPU").unwrap_or_else(|_| "wgpu".into());
        let gpu = crate::device::open(&name).unwrap();
        let flex = Device::flex();
        let model = small();
        let kernels = InferenceSection {
            engine: Engine::Kernels,
            precision: InferencePrecision::Auto,
        };
        let burn = InferenceSection {
            engine: Engine::Burn,
            ..kernels
        };
        let on_flex = InferenceNet::new(&burn, model.clone(), &flex).unwrap();
        let on_gpu = InferenceNet::new(&kernels, model.fork(&gpu), &gpu).unwrap();
        assert_eq!(on_gpu.describe(), "burn", "the kernels are the CPU's alone");
        let (mut state_flex, mut state_gpu) = (None, None);
        for t in 0..3 {
            let image =
                Tensor::<4>::random([1, 3, 32, 32], Distribution::Uniform(-2.0, 2.0), &flex);
            let marks = Tensor::<2>::random([1, 42], Distribution::Uniform(0.0, 1.0), &flex);
            let step = |net: &InferenceNet, state, d: &Device| {
                let visual = net.visual(image.clone().to_device(d)).unwrap();
                net.step_from_visual_feature(state, visual, marks.clone().to_device(d))
                    .unwrap()
            };
            let (next_flex, out_flex) = step(&on_flex, state_flex.take(), &flex);
            let (next_gpu, out_gpu) = step(&on_gpu, state_gpu.take(), &gpu);
            for (what, a, b) in [
                ("x", out_flex.x, out_gpu.x),
                ("y", out_flex.y, out_gpu.y),
                ("z", out_flex.z, out_gpu.z),
            ] {
                let a = a.into_data().try_to_vec::<f32>().unwrap();
                let b = b.into_data().try_to_vec::<f32>().unwrap();
                let scale = a.iter().fold(0f32, |m, v| m.max(v.abs()));
                let worst = a
                    .iter()
                    .zip(&b)
                    .fold(0f32, |m, (p, q)| m.max((p - q).abs()));
                assert!(worst <= 1e-4 * scale, "step {t} {what}: {worst} of {scale}");
                eprintln!("step {t} {what}: within {:.1e} relative", worst / scale);
            }
            (state_flex, state_gpu) = (Some(next_flex), Some(next_gpu));
        }
    }
}
