//! The online predictor: many streams, one frame at a time each; the frames handed in together
//! are batched into one network step (x, y, z heads only), decoded, post-processed per stream.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::time::{Duration, Instant};

use burn::prelude::*;
use egopat3d_data::HandLandmarks;
use egopat3d_hands::{Hands, HandsOptions, ModelFiles, model_files, models_dir};
use egopat3d_model::hand::{LANDMARK_FEATURES, LandmarkFeatures};
use egopat3d_model::head::{Decoder, HeadConfig, Heads};
use egopat3d_model::model::Egopat3dNet;
use egopat3d_model::post::{PostConfig, PostProcessor};
use egopat3d_runtime::config::{ExperimentConfig, Normalize};
use egopat3d_runtime::pixels::append_chw;
use egopat3d_runtime::{InferenceNet, InferenceState, checkpoint, model_config};
use image::RgbImage;

use crate::confidence::confidence;
use crate::error::{OnlineError, Result};
use crate::frame::{Frame, LandmarkInput, resize_square, sanitize, to_rgb};
use crate::prediction::{Prediction, project};
use crate::profile::Profile;
use crate::stream::{Stream, StreamId};

/// Side of the square frame MediaPipe Hands runs on, as the landmark cache's pass does.
const HANDS_FRAME_SIZE: u32 = egopat3d_data::DEFAULT_FRAME_SIZE;

/// MediaPipe Hands for streams whose frames come without landmarks.
#[derive(Debug, Clone)]
pub struct HandsSetup {
    /// The palm and landmark models.
    pub files: ModelFiles,
    /// Hands' options (tracking one hand by default).
    pub options: HandsOptions,
}

impl HandsSetup {
    /// Tracking-mode Hands for one hand ([`HandsOptions::single_hand`], as the landmark pass) from
    /// the models in `dir` (else $EGOPAT3D_MEDIAPIPE_MODELS, else .cache/mediapipe-models); None,
    /// with a warning, when the models are not there.
    pub fn find(dir: Option<&Path>) -> Option<HandsSetup> {
        let options = HandsOptions::single_hand();
        match model_files(&models_dir(dir), options.model_complexity) {
            Ok(files) => Some(HandsSetup { files, options }),
            Err(e) => {
                tracing::warn!("{e}");
                None
            }
        }
    }
}

/// How a predictor runs.
#[derive(Debug, Clone)]
pub struct PredictorOptions {
    /// MediaPipe Hands for frames without landmarks (None: such frames are an error).
    pub hands: Option<HandsSetup>,
    /// A stream that received no frame for this long is dropped (its next frame starts a new action).
    pub idle_timeout: Duration,
    /// Most frames in one network step (larger groups are split).
    pub max_batch: usize,
}

impl Default for PredictorOptions {
    fn default() -> Self {
        Self {
            hands: None,
            idle_timeout: Duration::from_secs(30),
            max_batch: 16,
        }
    }
}

/// A frame converted and resized, its landmarks given or still to be detected.
struct Prepared {
    stream: StreamId,
    pixels: Vec<f32>,
    landmarks: Landmarks,
    dropped: u64,
    /// Group of streams that may share one step (same first-frame-ness, same frame index when the
    /// temporal model needs it).
    group: usize,
}

/// A prepared frame's landmarks.
// 420 bytes of landmarks beside an image handle: boxing them would save nothing that matters.
#[allow(clippy::large_enum_variant)]
enum Landmarks {
    /// Given by the caller (None: the caller saw no hand).
    Given(Option<HandLandmarks>),
    /// Not needed: the network has no hand input and post-processing is off.
    NotNeeded,
    /// MediaPipe Hands runs on this 224 x 224 image (beside the backbone), `restart` after a gap.
    Detect { image: RgbImage, restart: bool },
}

/// The online predictor (see the module docs).
pub struct Predictor {
    network: InferenceNet,
    decoder: Decoder,
    head: HeadConfig,
    hand: LandmarkFeatures,
    post: PostConfig,
    size: usize,
    normalize: Normalize,
    device: Device,
    options: PredictorOptions,
    streams: HashMap<StreamId, Stream>,
    profile: Profile,
}

impl Predictor {
    /// The predictor of `config` with the weights of `checkpoint` (a checkpoint folder, its
    /// model.bpk, a run folder, or the authors' .pth / .safetensors). Only the x, y, z heads are
    /// kept.
    pub fn from_checkpoint(
        config: &ExperimentConfig,
        checkpoint: &Path,
        options: PredictorOptions,
        device: &Device,
    ) -> Result<Self> {
        let model = if checkpoint::is_torch_file(checkpoint) {
            checkpoint::load_network(checkpoint, config, device)?
        } else {
            checkpoint::load_model(
                &checkpoint::locate(checkpoint)?,
                inference_model(config, device)?,
            )?
        };
        Self::new(config, model, options, device)
    }

    /// The predictor of `config` around `model` (its hand and time heads are dropped), run by
    /// the engine of `config.inference`.
    pub fn new(
        config: &ExperimentConfig,
        mut model: Egopat3dNet,
        options: PredictorOptions,
        device: &Device,
    ) -> Result<Self> {
        (model.handx, model.handy, model.time) = (None, None, None);
        let head = model_config::head_config(config);
        let post = model_config::post_config(config);
        post.validate()?;
        let hand = model_config::landmark_features(config);
        hand.validate()?;
        Ok(Self {
            network: InferenceNet::new(&config.inference, model, device)?,
            decoder: head.decoder(device)?,
            head,
            hand,
            post,
            size: config.input.size,
            normalize: config.input.normalize,
            device: device.clone(),
            options,
            streams: HashMap::new(),
            profile: Profile::default(),
        })
    }

    /// The network (x, y, z heads only).
    pub fn network(&self) -> &InferenceNet {
        &self.network
    }

    /// The camera intrinsics post-processing and projections use.
    pub fn intrinsics(&self) -> &egopat3d_data::Intrinsics {
        &self.post.intrinsics
    }

    /// Time per stage so far.
    pub fn profile(&self) -> &Profile {
        &self.profile
    }

    /// Clears the time per stage.
    pub fn reset_profile(&mut self) {
        self.profile = Profile::default();
    }

    /// Streams currently held.
    pub fn streams(&self) -> usize {
        self.streams.len()
    }

    /// A new action starts on `stream`: its next frame is the first (network state,
    /// post-processing and hand tracking start over).
    pub fn reset(&mut self, stream: StreamId) {
        let post = PostProcessor::new(self.post.clone());
        if let Some(s) = self.streams.get_mut(&stream) {
            s.reset(post);
        }
    }

    /// Forgets `stream` entirely.
    pub fn close(&mut self, stream: StreamId) {
        self.streams.remove(&stream);
    }

    /// Drops the streams idle for longer than the timeout; returns them.
    pub fn evict_idle(&mut self) -> Vec<StreamId> {
        let timeout = self.options.idle_timeout;
        let idle: Vec<StreamId> = self
            .streams
            .iter()
            .filter(|(_, s)| s.last_seen.elapsed() > timeout)
            .map(|(id, _)| *id)
            .collect();
        for id in &idle {
            tracing::info!("stream {id}: idle for more than {timeout:?}, evicted");
            self.streams.remove(id);
        }
        idle
    }

    /// One frame of one stream.
    pub fn predict(&mut self, stream: StreamId, frame: Frame) -> Result<Prediction> {
        self.step(vec![(stream, frame)])
            .pop()
            .map_or_else(|| Err(OnlineError::Evicted { stream }), |(_, r)| r)
    }

    /// The next frame of each of several streams, batched into as few network steps as the
    /// streams' states allow. Results come back in the input order; a bad frame fails only its
    /// own stream. Idle streams are evicted first.
    pub fn step(&mut self, frames: Vec<(StreamId, Frame)>) -> Vec<(StreamId, Result<Prediction>)> {
        let busy: Vec<StreamId> = frames.iter().map(|(id, _)| *id).collect();
        self.streams.retain(|id, s| {
            busy.contains(id) || s.last_seen.elapsed() <= self.options.idle_timeout
        });
        let mut results: Vec<(StreamId, Option<Result<Prediction>>)> = Vec::new();
        let mut prepared: Vec<(usize, Prepared)> = Vec::new();
        for (i, (id, frame)) in frames.into_iter().enumerate() {
            let seen_before = results[..i].iter().any(|(other, _)| *other == id);
            results.push((id, None));
            let ready = if seen_before {
                Err(OnlineError::DuplicateFrame { stream: id })
            } else {
                self.prepare(id, frame)
            };
            match ready {
                Ok(p) => prepared.push((i, p)),
                Err(e) => results[i].1 = Some(Err(e)),
            }
        }
        let mut groups: BTreeMap<usize, Vec<(usize, Prepared)>> = BTreeMap::new();
        for (i, p) in prepared {
            groups.entry(p.group).or_default().push((i, p));
        }
        for (_, group) in groups {
            let mut rest = group;
            while !rest.is_empty() {
                let tail = rest.split_off(rest.len().min(self.options.max_batch.max(1)));
                let batch = std::mem::replace(&mut rest, tail);
                let order: Vec<usize> = batch.iter().map(|(i, _)| *i).collect();
                let streams: Vec<StreamId> = batch.iter().map(|(_, p)| p.stream).collect();
                match self.run_batch(batch.into_iter().map(|(_, p)| p).collect()) {
                    Ok(outs) => {
                        for (i, out) in order.into_iter().zip(outs) {
                            results[i].1 = Some(out);
                        }
                    }
                    Err(e) => {
                        tracing::warn!("network step of streams {streams:?} failed: {e}");
                        let source = std::sync::Arc::new(e);
                        for (i, stream) in order.into_iter().zip(streams) {
                            results[i].1 = Some(Err(OnlineError::NetworkStep {
                                stream,
                                source: source.clone(),
                            }));
                        }
                    }
                }
            }
        }
        results
            .into_iter()
            .map(|(id, r)| (id, r.unwrap_or(Err(OnlineError::Evicted { stream: id }))))
            .collect()
    }

    /// Colour conversion, resizing and normalization of one frame; its landmarks when given.
    fn prepare(&mut self, id: StreamId, frame: Frame) -> Result<Prepared> {
        let started = Instant::now();
        let post = PostProcessor::new(self.post.clone());
        let stream = self.streams.entry(id).or_insert_with(|| Stream::new(post));
        let rgb = to_rgb(id, &frame.image)?;
        let dropped = match (frame.index, stream.last_index) {
            (Some(now), Some(previous)) if now <= previous => {
                return Err(OnlineError::OutOfOrder {
                    stream: id,
                    previous,
                    got: now,
                });
            }
            (Some(now), Some(previous)) => now - previous - 1,
            _ => 0,
        };
        if dropped > 0 {
            tracing::warn!(
                "stream {id}: {dropped} frame(s) dropped before frame {:?}",
                frame.index
            );
        }
        let resized = resize_square(&rgb, self.size as u32);
        let mut pixels = Vec::with_capacity(3 * self.size * self.size);
        append_chw(resized.as_raw(), self.size, self.normalize, &mut pixels);
        let needs_hand = self.network.hand_input() || self.post.enabled;
        let landmarks = match frame.landmarks {
            LandmarkInput::Given(hand) => Landmarks::Given(sanitize(id, hand)),
            LandmarkInput::Detect if !needs_hand => Landmarks::NotNeeded,
            LandmarkInput::Detect if self.options.hands.is_none() => {
                return Err(OnlineError::NoLandmarkSource { stream: id });
            }
            LandmarkInput::Detect => Landmarks::Detect {
                image: if resized.width() == HANDS_FRAME_SIZE {
                    resized
                } else {
                    resize_square(&rgb, HANDS_FRAME_SIZE)
                },
                restart: dropped > 0,
            },
        };
        stream.last_index = frame.index.or(stream.last_index);
        stream.last_seen = Instant::now();
        let frame_index = stream.frame();
        let group = if self.network.frame_aligned() {
            frame_index
        } else {
            frame_index.min(1)
        };
        self.profile.preprocess += started.elapsed();
        Ok(Prepared {
            stream: id,
            pixels,
            landmarks,
            dropped,
            group,
        })
    }

    /// One network step over frames of one group, MediaPipe Hands running beside the backbone on
    /// another thread, then decoding and post-processing per stream.
    fn run_batch(&mut self, batch: Vec<Prepared>) -> Result<Vec<Result<Prediction>>> {
        let started = Instant::now();
        let (b, s) = (batch.len(), self.size);
        let pixels: Vec<f32> = batch
            .iter()
            .flat_map(|p| p.pixels.iter().copied())
            .collect();
        let image = Tensor::<4>::from_data(TensorData::new(pixels, [b, 3, s, s]), &self.device);
        let (network, streams, options) = (&self.network, &mut self.streams, &self.options);
        let detecting = batch
            .iter()
            .any(|p| matches!(p.landmarks, Landmarks::Detect { .. }));
        let (visual, (hands, hands_time)) = if detecting {
            std::thread::scope(|scope| {
                let detection = scope.spawn(|| landmarks(streams, options, &batch));
                let visual = network.visual(image);
                let hands = detection.join().unwrap_or_else(|_| {
                    let lost = |p: &Prepared| Err(OnlineError::HandsThread { stream: p.stream });
                    (batch.iter().map(lost).collect(), Duration::ZERO)
                });
                (visual, hands)
            })
        } else {
            (network.visual(image), landmarks(streams, options, &batch))
        };
        let visual = visual?;
        self.profile.hands += hands_time;
        let mut out: Vec<Option<Result<Prediction>>> = (0..b).map(|_| None).collect();
        let mut rows = Vec::with_capacity(b);
        let mut found = Vec::with_capacity(b);
        for (i, hand) in hands.into_iter().enumerate() {
            match hand {
                Ok(hand) => {
                    rows.push(i);
                    found.push(hand);
                }
                Err(e) => out[i] = Some(Err(e)),
            }
        }
        if !rows.is_empty() {
            let visual = if rows.len() == b {
                visual
            } else {
                let index: Vec<i64> = rows.iter().map(|&i| i as i64).collect();
                let index =
                    Tensor::<1, Int>::from_data(TensorData::new(index, [rows.len()]), &self.device);
                visual.select(0, index)
            };
            let ready: Vec<(&Prepared, Option<HandLandmarks>)> =
                rows.iter().map(|&i| &batch[i]).zip(found).collect();
            let predictions = self.finish(ready, visual, started)?;
            for (i, p) in rows.into_iter().zip(predictions) {
                out[i] = Some(p);
            }
        }
        Ok(out
            .into_iter()
            .zip(&batch)
            .map(|(p, f)| p.unwrap_or(Err(OnlineError::Evicted { stream: f.stream })))
            .collect())
    }

    /// The step after the backbone for frames whose landmarks are known, then decoding and
    /// post-processing per stream.
    fn finish(
        &mut self,
        ready: Vec<(&Prepared, Option<HandLandmarks>)>,
        visual: Tensor<2>,
        started: Instant,
    ) -> Result<Vec<Result<Prediction>>> {
        let b = ready.len();
        let features: Vec<f32> = ready
            .iter()
            .flat_map(|(_, hand)| self.hand.features(hand.as_ref()))
            .collect();
        let landmarks = Tensor::<2>::from_data(
            TensorData::new(features, [b, LANDMARK_FEATURES]),
            &self.device,
        );
        let states: Vec<Option<InferenceState>> = ready
            .iter()
            .map(|(p, _)| self.streams.get(&p.stream).and_then(|s| s.state.clone()))
            .collect();
        let (state, output) =
            self.network
                .step_from_visual_feature(join(states)?, visual, landmarks)?;
        let decoded = read(output.position(&self.decoder), "decoded positions")?;
        let scores = [&output.x, &output.y, &output.z].map(|t| read(t.clone(), "head scores"));
        let [sx, sy, sz] = scores;
        let (sx, sy, sz) = (sx?, sy?, sz?);
        let network = started.elapsed();
        let started = Instant::now();
        let bins = self.head.bins;
        let mut out = Vec::with_capacity(b);
        for (i, ((p, hand), mut next)) in ready.into_iter().zip(state.split(b)).enumerate() {
            let raw = [0, 1, 2].map(|c| f64::from(decoded[3 * i + c]));
            let Some(stream) = self.streams.get_mut(&p.stream) else {
                out.push(Err(OnlineError::Evicted { stream: p.stream }));
                continue;
            };
            let frame = stream.frame();
            // Streams of an unaligned group sit at different frames: each keeps its own count.
            next.set_frame(frame + 1);
            stream.state = Some(next);
            if raw.iter().any(|v| !v.is_finite()) {
                out.push(Err(OnlineError::NonFinite {
                    stream: p.stream,
                    value: raw,
                }));
                continue;
            }
            let position = self.hand.position(hand.as_ref());
            let hand_position = [f64::from(position[0]), f64::from(position[1])];
            let depth = self
                .post
                .hand_depth(hand.as_ref(), self.hand.position_landmark);
            let target = stream.post.step(raw, hand_position, depth);
            let range = i * bins..(i + 1) * bins;
            out.push(Ok(Prediction {
                frame,
                target,
                raw,
                projection: project(&self.post.intrinsics, target),
                hand_position: hand.is_some().then_some(hand_position),
                hand,
                confidence: confidence(
                    [&sx[range.clone()], &sy[range.clone()], &sz[range]],
                    self.head.threshold,
                ),
                dropped: p.dropped,
            }));
        }
        self.profile.network += network;
        self.profile.post += started.elapsed();
        self.profile.frames += out.len();
        self.profile.steps += 1;
        Ok(out)
    }
}

/// The network of `config` with only the heads inference needs (x, y, z).
pub fn inference_model(config: &ExperimentConfig, device: &Device) -> Result<Egopat3dNet> {
    let head = model_config::head_config(config);
    let model = model_config::model_config(config)
        .map_err(egopat3d_runtime::RuntimeError::from)?
        .with_heads(Heads::Target);
    Ok(model.init(&head, device)?)
}

/// The landmarks of every frame of a batch: given ones as they are, the others from each
/// stream's MediaPipe tracker (created at its first such frame, restarted after dropped frames);
/// also the time spent in Hands.
fn landmarks(
    streams: &mut HashMap<StreamId, Stream>,
    options: &PredictorOptions,
    batch: &[Prepared],
) -> (Vec<Result<Option<HandLandmarks>>>, Duration) {
    let started = Instant::now();
    let found = batch
        .iter()
        .map(|p| match &p.landmarks {
            Landmarks::Given(hand) => Ok(hand.clone()),
            Landmarks::NotNeeded => Ok(None),
            Landmarks::Detect { image, restart } => {
                let stream = streams
                    .get_mut(&p.stream)
                    .ok_or(OnlineError::Evicted { stream: p.stream })?;
                detect(stream, p.stream, options, image, *restart).map(|h| sanitize(p.stream, h))
            }
        })
        .collect();
    (found, started.elapsed())
}

/// MediaPipe Hands (tracking) on the 224 x 224 frame of `stream`, as the landmark cache's pass
/// does; the tracker restarts after dropped frames.
fn detect(
    stream: &mut Stream,
    id: StreamId,
    options: &PredictorOptions,
    image: &RgbImage,
    restart: bool,
) -> Result<Option<HandLandmarks>> {
    let setup = options
        .hands
        .as_ref()
        .ok_or(OnlineError::NoLandmarkSource { stream: id })?;
    let hands = match &mut stream.hands {
        Some(h) => h,
        none => none.insert(
            Hands::new(&setup.files, setup.options)
                .map_err(|source| OnlineError::Hands { stream: id, source })?,
        ),
    };
    if restart {
        hands.reset();
    }
    let found = hands
        .process(image)
        .map_err(|source| OnlineError::Hands { stream: id, source })?;
    Ok(found.first().map(HandLandmarks::from))
}

/// A tensor's values on the host.
fn read<const D: usize>(t: Tensor<D>, what: &'static str) -> Result<Vec<f32>> {
    t.into_data()
        .try_to_vec::<f32>()
        .map_err(|e| OnlineError::Readback {
            what,
            message: format!("{e:?}"),
        })
}

/// The batch state of streams of one group: none when all are at their first frame (the
/// grouping never mixes first frames with later ones; a mix is an error, never a silent restart).
fn join(states: Vec<Option<InferenceState>>) -> Result<Option<InferenceState>> {
    if states.iter().all(Option::is_none) {
        return Ok(None);
    }
    let Some(states) = states.into_iter().collect::<Option<Vec<_>>>() else {
        return Err(egopat3d_model::error::ModelError::State {
            reason: "streams at their first frame batched with streams past it".into(),
        }
        .into());
    };
    Ok(Some(InferenceState::join(states)?))
}
