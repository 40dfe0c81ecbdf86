//! One stream's memory between frames: the network state, the post-processor, the hand tracker.

use std::fmt;
use std::time::Instant;

use egopat3d_hands::Hands;
use egopat3d_model::post::PostProcessor;
use egopat3d_runtime::InferenceState;

/// Names one independent stream (one camera, one wearer) of a [`crate::Predictor`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub struct StreamId(pub u64);

impl fmt::Display for StreamId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "#{}", self.0)
    }
}

/// What a stream carries from one frame to the next.
pub(crate) struct Stream {
    /// The network's temporal state (None before the first frame of an action).
    pub(crate) state: Option<InferenceState>,
    /// Streaming post-processing of the current action.
    pub(crate) post: PostProcessor,
    /// This stream's MediaPipe tracker, created at its first frame without landmarks.
    pub(crate) hands: Option<Hands>,
    /// Sequence number of the previous frame, when the caller numbers frames.
    pub(crate) last_index: Option<u64>,
    /// When the stream last received a frame.
    pub(crate) last_seen: Instant,
}

impl Stream {
    /// A stream at the start of an action.
    pub(crate) fn new(post: PostProcessor) -> Self {
        Self {
            state: None,
            post,
            hands: None,
            last_index: None,
            last_seen: Instant::now(),
        }
    }

    /// Index (0-based) of the next frame in the current action.
    pub(crate) fn frame(&self) -> usize {
        self.state.as_ref().map_or(0, InferenceState::frame)
    }

    /// Forgets the action: the next frame is its first (the hand tracker starts over too).
    pub(crate) fn reset(&mut self, post: PostProcessor) {
        self.state = None;
        self.post = post;
        self.last_index = None;
        if let Some(hands) = &mut self.hands {
            hands.reset();
        }
    }
}
