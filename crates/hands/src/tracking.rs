//! The legacy Hands graph (hand_landmark_tracking_cpu): palm detection, ROIs, landmarks, tracking.

use image::RgbImage;

use crate::detected_hand::Hand;
use crate::engine::{EngineOptions, Workers};
use crate::error::HandsError;
use crate::landmark::LandmarkModel;
use crate::models::{Complexity, ModelFiles};
use crate::palm::PalmDetector;
use crate::rect::{NormRect, associate};

/// mp.solutions.hands.Hands' options, same names and defaults.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HandsOptions {
    /// Run palm detection on every frame (no tracking).
    pub static_image_mode: bool,
    /// Most hands reported (num_hands).
    pub max_num_hands: usize,
    /// Lite (0) or full (1) models.
    pub model_complexity: Complexity,
    /// Palm score threshold.
    pub min_detection_confidence: f32,
    /// Hand presence threshold.
    pub min_tracking_confidence: f32,
}

impl Default for HandsOptions {
    fn default() -> Self {
        HandsOptions {
            static_image_mode: false,
            max_num_hands: 2,
            model_complexity: Complexity::Full,
            min_detection_confidence: 0.5,
            min_tracking_confidence: 0.5,
        }
    }
}

impl HandsOptions {
    /// mp.solutions.hands' defaults with at most one hand, as the method reads landmarks ("at most
    /// one hand"; the authors' loader passes max_num_hands=1): what the landmark pass and the
    /// online predictor run. While that hand is tracked, palm detection is skipped.
    pub fn single_hand() -> Self {
        HandsOptions {
            max_num_hands: 1,
            ..Default::default()
        }
    }

    /// The landmark-cache name of these options, as the trainer reads it:
    /// `mediapipe:{lite|full}:{static|track}:{min_detection_confidence}:{min_tracking_confidence}`,
    /// with `:hands{n}` appended when `max_num_hands` is not 1 (the trainer reads the one-hand pass).
    pub fn params(&self) -> String {
        egopat3d_data::LandmarkSource::MediaPipe {
            complexity: self.model_complexity,
            static_image_mode: self.static_image_mode,
            min_detection_confidence: self.min_detection_confidence,
            min_tracking_confidence: self.min_tracking_confidence,
            max_num_hands: self.max_num_hands,
        }
        .entry_name()
    }
}

/// MediaPipe Hands on a stream of frames (or single images with `static_image_mode`).
pub struct Hands {
    options: HandsOptions,
    palm: PalmDetector,
    landmark: LandmarkModel,
    /// The workers both models run on; a frame's crops run there too.
    workers: Workers,
    /// ROIs from the previous frame's landmarks (PreviousLoopbackCalculator).
    previous: Vec<NormRect>,
}

impl Hands {
    /// Loads both models of `files` (use [`crate::model_files`] to find them) with the engine
    /// options of the environment ([`EngineOptions::from_env`]).
    pub fn new(files: &ModelFiles, options: HandsOptions) -> Result<Hands, HandsError> {
        Hands::with_engine(files, options, EngineOptions::from_env()?)
    }

    /// Loads both models of `files` to run on `engine`.
    pub fn with_engine(
        files: &ModelFiles,
        options: HandsOptions,
        engine: EngineOptions,
    ) -> Result<Hands, HandsError> {
        // One set of workers for both models (see `Workers`).
        let workers = Workers::new(engine)?;
        Ok(Hands {
            options,
            palm: PalmDetector::load(&files.palm, engine, workers.clone())?,
            landmark: LandmarkModel::load(&files.landmark, engine, workers.clone())?,
            workers,
            previous: Vec::new(),
        })
    }

    /// The options in use.
    pub fn options(&self) -> &HandsOptions {
        &self.options
    }

    /// Forgets the tracked hands (start of a new recording).
    pub fn reset(&mut self) {
        self.previous.clear();
    }

    /// Processes the next frame; returns the hands found, in MediaPipe's order.
    pub fn process(&mut self, image: &RgbImage) -> Result<Vec<Hand>, HandsError> {
        // The whole frame on the models' workers: one hand-over per frame, not one per model
        // run, and the crops in the cache of the thread that reads them.
        let workers = self.workers.clone();
        workers.install(|| self.process_here(image))
    }

    /// [`Hands::process`] on the calling thread.
    fn process_here(&mut self, image: &RgbImage) -> Result<Vec<Hand>, HandsError> {
        if image.width() == 0 || image.height() == 0 {
            return Err(HandsError::EmptyImage {
                width: image.width(),
                height: image.height(),
            });
        }
        let o = self.options;
        let size = (image.width(), image.height());
        let previous = if o.static_image_mode {
            Vec::new()
        } else {
            std::mem::take(&mut self.previous)
        };
        // Palm detection is skipped while at least max_num_hands hands are tracked; the association
        // also runs then, and drops a tracked ROI that a later one overlaps (IoU > 0.5).
        let palms = if previous.len() >= o.max_num_hands && !previous.is_empty() {
            Vec::new()
        } else {
            self.palm.detect(image, o.min_detection_confidence)?
        };
        let from_palms = palms
            .iter()
            .take(o.max_num_hands)
            .map(|d| NormRect::from_palm(d, size));
        let rects = associate(from_palms.chain(previous));
        let mut hands = Vec::new();
        for rect in &rects {
            if let Some(hand) = self.landmark.run(image, rect, o.min_tracking_confidence)? {
                hands.push(hand);
            }
        }
        if !o.static_image_mode {
            self.previous = hands
                .iter()
                .map(|h| NormRect::from_landmarks(&h.landmarks, size))
                .collect();
        }
        Ok(hands)
    }
}
