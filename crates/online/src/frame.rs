//! A frame as the caller hands it in, and its conversion to the network's and MediaPipe's inputs.

use egopat3d_data::HandLandmarks;
use image::imageops::FilterType;
use image::{DynamicImage, RgbImage};

use crate::error::{OnlineError, Result};
use crate::stream::StreamId;

/// Where a frame's hand landmarks come from.
// 420 bytes of landmarks beside a whole image: boxing them would save nothing that matters.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum LandmarkInput {
    /// Run MediaPipe Hands (tracking mode) on the frame.
    Detect,
    /// The caller's landmarks (None: no hand in this frame).
    Given(Option<HandLandmarks>),
}

/// One frame of a stream: any size, grey, RGB or RGBA (converted to 8-bit RGB).
#[derive(Debug, Clone)]
pub struct Frame {
    /// The image.
    pub image: DynamicImage,
    /// Its landmarks, or [`LandmarkInput::Detect`].
    pub landmarks: LandmarkInput,
    /// The caller's frame number, when frames are numbered: a gap is a dropped frame (logged,
    /// counted in the prediction, the hand tracker restarts); a number not after the previous
    /// one is an error for that stream.
    pub index: Option<u64>,
}

impl Frame {
    /// A frame whose landmarks MediaPipe Hands will find.
    pub fn new(image: DynamicImage) -> Self {
        Self {
            image,
            landmarks: LandmarkInput::Detect,
            index: None,
        }
    }

    /// The same frame with the caller's landmarks.
    pub fn with_landmarks(mut self, landmarks: Option<HandLandmarks>) -> Self {
        self.landmarks = LandmarkInput::Given(landmarks);
        self
    }

    /// The same frame with a frame number.
    pub fn with_index(mut self, index: u64) -> Self {
        self.index = Some(index);
        self
    }
}

/// Any image as 8-bit RGB; an empty image is an error of `stream`.
pub(crate) fn to_rgb(stream: StreamId, image: &DynamicImage) -> Result<RgbImage> {
    egopat3d_hands::to_rgb(image).map_err(|_| OnlineError::EmptyImage {
        stream,
        width: image.width(),
        height: image.height(),
    })
}

/// `size` x `size`, aspect not kept, with the filter the frame cache uses
/// (egopat3d_data::frames::RESIZE_FILTER, `triangle`), so a frame resized here equals the
/// trainer's and tester's frame bit for bit.
pub fn resize_square(rgb: &RgbImage, size: u32) -> RgbImage {
    image::imageops::resize(rgb, size, size, FilterType::Triangle)
}

/// Landmarks with a NaN or infinite coordinate are treated as no hand (with a warning).
pub(crate) fn sanitize(stream: StreamId, hand: Option<HandLandmarks>) -> Option<HandLandmarks> {
    let hand = hand?;
    if hand.xy.iter().flatten().all(|v| v.is_finite()) {
        Some(hand)
    } else {
        tracing::warn!(
            "stream {stream}: landmarks with NaN or infinite coordinates, treated as no hand"
        );
        None
    }
}
