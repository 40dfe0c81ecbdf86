//! The trained network at inference through the CPU kernels of `egopat3d-kernels`: the same
//! streaming step as [`Egopat3dNet::step`] with `Heads::Target` (BatchNorm with its running
//! statistics, as on a non-autodiff device), its weights packed once in f32 or bf16.
//!
//! ConvNeXt backbones run on the kernels' channels-last executor, ResNets stay on Burn; the hand
//! and fusion MLPs, the LSTM and its initial-state MLPs and the x, y, z heads are kernel Linears
//! at M = B. Only the LSTM temporal model is covered: a Transformer model is
//! [`ModelError::Unsupported`], for the caller to keep running Burn.

mod backbone;
mod extract;
mod lstm;
mod mlp;
mod state;

pub use backbone::convnext_weights;
pub use egopat3d_kernels::Precision;
pub use egopat3d_kernels::linear::bf16_units;
pub use state::FastState;

use burn::prelude::*;

use crate::error::{ModelError, check_shape};
use crate::mlp::Mlp;
use crate::model::{Egopat3dNet, check_step_inputs};
use crate::output::StepOutput;
use crate::positional;
use crate::temporal::TemporalNet;
use backbone::FastBackbone;
use lstm::FastLstm;
use mlp::FastMlp;
use state::HostState;

/// phi and the fusion MLP: u_t = fine(v_t ++ hand(LM_t)).
#[derive(Debug, Clone)]
struct HandFusion {
    hand: FastMlp,
    fine: FastMlp,
}

/// [`Egopat3dNet`] (LSTM, x/y/z heads) on the kernels.
#[derive(Debug, Clone)]
pub struct FastNet {
    backbone: FastBackbone,
    fusion: Option<HandFusion>,
    lstm: Vec<FastLstm>,
    /// initiala{1,2}: u_1 -> the cell state of each layer.
    cells: Vec<FastMlp>,
    /// contin{1,2}: u_1 -> the hidden state of each layer.
    hiddens: Vec<FastMlp>,
    /// x, y, z.
    heads: [FastMlp; 3],
    positional_encoding: bool,
    width: usize,
    precision: Precision,
}

impl FastNet {
    /// Packs `model`'s weights (hand and time heads are not kept); a Transformer temporal model
    /// is [`ModelError::Unsupported`]. `model` stays as it is (see [`FastNet::from_model_owned`]).
    pub fn from_model(model: &Egopat3dNet, precision: Precision) -> Result<Self, ModelError> {
        Self::from_model_owned(model.clone(), precision)
    }

    /// [`FastNet::from_model`] that drops each Burn module as soon as it is packed, the largest
    /// (the heads) first, so the weights are never held twice in full: the peak memory of the
    /// conversion is the Burn model plus one packed head.
    pub fn from_model_owned(model: Egopat3dNet, precision: Precision) -> Result<Self, ModelError> {
        let Egopat3dNet {
            rgb_backbone,
            hand,
            fine,
            temporalnet,
            initiala1,
            initiala2,
            contin1,
            contin2,
            x,
            y,
            z,
            positional_encoding,
            width,
            pointcloud,
            handx,
            handy,
            time,
            ..
        } = model;
        // The auxiliary heads are not kept: freed before anything is packed.
        drop((handx, handy, time));
        if pointcloud.is_some() {
            return Err(ModelError::Unsupported {
                what: "EgoPAT3Dv2_Full's point-cloud encoder",
                reason: "the kernels run frames and landmarks only; run this model with Burn"
                    .into(),
            });
        }
        let TemporalNet::Lstm(stack) = temporalnet else {
            return Err(ModelError::Unsupported {
                what: "the Transformer temporal model",
                reason: "only the LSTM runs on the kernels; run this model with Burn".into(),
            });
        };
        let features = rgb_backbone.feature_dim();
        if features != width {
            return Err(ModelError::Unsupported {
                what: "this backbone",
                reason: format!("it gives {features} features, the model width is {width}"),
            });
        }
        // Each Burn block is moved in and dropped once its kernel copy exists.
        let mlp = |what: &str, m: Mlp| FastMlp::new(what, m, precision);
        let heads = [mlp("x", x)?, mlp("y", y)?, mlp("z", z)?];
        let lstm = stack
            .layers
            .into_iter()
            .enumerate()
            .map(|(k, layer)| FastLstm::new(&format!("temporalnet.layers.{k}"), &layer, precision))
            .collect::<Result<Vec<_>, _>>()?;
        let cells = vec![mlp("initiala1", initiala1)?, mlp("initiala2", initiala2)?];
        let hiddens = vec![mlp("contin1", contin1)?, mlp("contin2", contin2)?];
        let fusion = match (hand, fine) {
            (Some(hand), Some(fine)) => Some(HandFusion {
                hand: mlp("hand", hand)?,
                fine: mlp("fine", fine)?,
            }),
            _ => None,
        };
        Ok(Self {
            backbone: FastBackbone::new(rgb_backbone, precision)?,
            fusion,
            lstm,
            cells,
            hiddens,
            heads,
            positional_encoding,
            width,
            precision,
        })
    }

    /// The precision the weights were packed in.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// D, the feature width.
    pub fn width(&self) -> usize {
        self.width
    }

    /// G, the bins of each head.
    pub fn bins(&self) -> usize {
        self.heads[0].outputs()
    }

    /// Whether u_t reads the hand landmarks.
    pub fn hand_input(&self) -> bool {
        self.fusion.is_some()
    }

    /// Whether u_t gets the sinusoidal encoding of the frame index (streams batched into one
    /// step must then sit at the same frame).
    pub fn positional_encoding(&self) -> bool {
        self.positional_encoding
    }

    /// One streamed frame, exactly as [`Egopat3dNet::step`] with `Heads::Target` (the auxiliary
    /// outputs are `None`): image [B, 3, H, W] and landmarks [B, 42] -> state and x/y/z [B, G].
    /// The state stays on the host ([`FastState`]).
    pub fn step(
        &self,
        state: Option<FastState>,
        image: Tensor<4>,
        landmarks: Tensor<2>,
    ) -> Result<(FastState, StepOutput), ModelError> {
        let visual = self.visual(image)?;
        self.step_from_visual_feature(state, visual, landmarks)
    }

    /// v_t [B, D] of images [B, 3, H, W], on the images' device (a ConvNeXt backbone needs
    /// finite pixels and sides that are multiples of 32, else [`ModelError::Input`]).
    pub fn visual(&self, image: Tensor<4>) -> Result<Tensor<2>, ModelError> {
        let dims = image.dims();
        check_shape("image", &dims, &[None, Some(3), None, None], "[B, 3, H, W]")?;
        let v = self.backbone.forward(&image)?;
        Ok(host_tensor(v, [dims[0], self.width], &image.device()))
    }

    /// The rest of [`FastNet::step`] from v_t [B, D] and the landmarks [B, 42].
    pub fn step_from_visual_feature(
        &self,
        state: Option<FastState>,
        visual: Tensor<2>,
        landmarks: Tensor<2>,
    ) -> Result<(FastState, StepOutput), ModelError> {
        let [batch, _] = visual.dims();
        let d = self.width;
        check_step_inputs(&visual, &landmarks, d)?;
        let device = visual.device();
        let frame = state.as_ref().map_or(0, |s| s.frame);
        let fused = self.fuse(
            &extract::input_values("visual features", &visual)?,
            &extract::input_values("landmarks", &landmarks)?,
            frame,
            batch,
        );
        let previous = match state {
            Some(state) => self.check_state(state, batch)?,
            None => self.initial_state(&fused, batch),
        };
        let mut x = fused;
        let mut next = Vec::with_capacity(self.lstm.len());
        for (layer, state) in self.lstm.iter().zip(&previous) {
            let state = layer.step(&x, state, batch);
            x.clone_from(&state.hidden);
            next.push(state);
        }
        let [sx, sy, sz] = self
            .heads
            .each_ref()
            .map(|head| host_tensor(head.forward(&x, batch), [batch, head.outputs()], &device));
        let state = FastState {
            frame: frame + 1,
            batch,
            layers: next,
        };
        let output = StepOutput {
            x: sx,
            y: sy,
            z: sz,
            hand_x: None,
            hand_y: None,
            time: None,
        };
        Ok((state, output))
    }

    /// u_t [B, D] from v_t [B, D] and the landmarks [B, 42] of frame `frame`.
    fn fuse(&self, visual: &[f32], landmarks: &[f32], frame: usize, batch: usize) -> Vec<f32> {
        let d = self.width;
        let mut fused = match &self.fusion {
            Some(HandFusion { hand, fine }) => {
                let h = hand.forward(landmarks, batch);
                let joined: Vec<f32> = visual
                    .chunks_exact(d)
                    .zip(h.chunks_exact(hand.outputs()))
                    .flat_map(|(v, h)| v.iter().chain(h))
                    .copied()
                    .collect();
                debug_assert_eq!(joined.len(), batch * fine.inputs());
                fine.forward(&joined, batch)
            }
            None => visual.to_vec(),
        };
        if self.positional_encoding {
            let pe = positional::values(frame, 1, d);
            for row in fused.chunks_exact_mut(d) {
                row.iter_mut().zip(&pe).for_each(|(u, p)| *u += p);
            }
        }
        fused
    }

    /// The LSTM state at t = 1 from u_1 [B, D]: layer k gets (initiala{k}(u_1), contin{k}(u_1)).
    fn initial_state(&self, first: &[f32], batch: usize) -> Vec<HostState> {
        self.cells
            .iter()
            .zip(&self.hiddens)
            .map(|(c, h)| HostState {
                cell: c.forward(first, batch),
                hidden: h.forward(first, batch),
            })
            .collect()
    }

    /// A streamed state's layers, checked: one (cell, hidden) pair [B, D] per LSTM layer.
    fn check_state(&self, state: FastState, batch: usize) -> Result<Vec<HostState>, ModelError> {
        let layers = self.lstm.len();
        if state.layers.len() != layers {
            return Err(ModelError::Shape {
                what: "LSTM state",
                expected: format!("{layers} layers"),
                got: vec![state.layers.len()],
            });
        }
        let rows = batch * self.width;
        for l in &state.layers {
            if state.batch != batch || l.cell.len() != rows || l.hidden.len() != rows {
                return Err(ModelError::Shape {
                    what: "LSTM state",
                    expected: format!("[{batch}, {}] per layer (B as the image)", self.width),
                    got: vec![state.batch, l.cell.len() / state.batch.max(1)],
                });
            }
        }
        Ok(state.layers)
    }
}

/// A host buffer as a tensor of `shape` on `device`.
fn host_tensor(values: Vec<f32>, shape: [usize; 2], device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(values, shape), device)
}

#[cfg(test)]
mod tests;
