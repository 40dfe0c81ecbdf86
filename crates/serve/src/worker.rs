//! The predictor's thread: takes every stream's waiting frame at once, runs them as one batched
//! step of the online predictor, and sends each stream its prediction (and the driving
//! stream's to the robot).

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::mpsc::Sender;

use egopat3d_online::{Prediction, Predictor, StreamId};
use tokio::sync::mpsc::error::TrySendError;
use tokio_tungstenite::tungstenite::Message;

use crate::mailbox::{Job, Mailbox};
use crate::protocol::ServerMessage;
use crate::stats::StreamStats;
use crate::view::{FrameView, ViewSender};

/// Where a stream's replies go.
pub struct Link {
    /// The connection's outgoing messages (bounded: a client that does not read loses replies,
    /// counted, and slows nobody).
    pub outbox: tokio::sync::mpsc::Sender<Message>,
    /// The stream's counters.
    pub stats: Arc<StreamStats>,
    /// Whether its predictions drive the robot.
    pub drives: bool,
}

impl Link {
    /// Sends without waiting; a full outbox drops the message (counted as unsent).
    pub fn send(&self, message: &ServerMessage) {
        match self.outbox.try_send(Message::text(message.to_json())) {
            Ok(()) | Err(TrySendError::Closed(_)) => {}
            Err(TrySendError::Full(_)) => StreamStats::bump(&self.stats.unsent),
        }
    }
}

/// A prediction handed to whatever drives the robot (a timestamped point in the camera frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Published {
    /// Its stream.
    pub stream: StreamId,
    /// The frame's capture time (client clock, s).
    pub t: f64,
    /// The target, camera frame (m).
    pub target: [f64; 3],
    /// Its confidence, in [0, 1].
    pub confidence: f64,
}

/// Runs until the mailbox stops.
pub fn run(
    mut predictor: Predictor,
    mailbox: Arc<Mailbox>,
    drive: Option<Sender<Published>>,
    view: Option<ViewSender>,
) {
    let mut links: HashMap<StreamId, Link> = HashMap::new();
    let mut drive = drive;
    while let Some(batch) = mailbox.take() {
        links.extend(batch.opened);
        let mut jobs: Vec<Job> = Vec::with_capacity(batch.jobs.len());
        for job in batch.jobs {
            if links.contains_key(&job.stream) {
                if job.reset {
                    predictor.reset(job.stream);
                }
                jobs.push(job);
            }
        }
        // the view draws on its own thread: it gets its own copy of each image
        let mut images = Vec::new();
        if view.is_some() {
            images = jobs.iter().map(|j| j.frame.image.to_rgb8()).collect();
        }
        let mut images = images.into_iter();
        let (frames, metas): (Vec<_>, Vec<_>) = jobs
            .into_iter()
            .map(|j| ((j.stream, j.frame), (j.t, j.index, j.received)))
            .unzip();
        let results = if frames.is_empty() {
            Vec::new()
        } else {
            predictor.step(frames)
        };
        for ((stream, result), (t, index, received)) in results.into_iter().zip(metas) {
            let image = images.next();
            let Some(link) = links.get(&stream) else {
                continue;
            };
            match result {
                Ok(p) => {
                    StreamStats::bump(&link.stats.predicted);
                    let latency_ms = 1e3 * received.elapsed().as_secs_f64();
                    link.send(&prediction_message(&p, t, index, latency_ms, link));
                    if let (Some(view), Some(image)) = (&view, image) {
                        view.frame(FrameView {
                            stream: stream.0,
                            time_ns: unix_ns(),
                            image,
                            prediction: p.clone(),
                            truth: None,
                            latency_ms: Some(latency_ms),
                            drops: Some(link.stats.drops()),
                        });
                    }
                    if link.drives {
                        let point = Published {
                            stream,
                            t,
                            target: p.target,
                            confidence: p.confidence,
                        };
                        if drive.as_ref().is_some_and(|d| d.send(point).is_err()) {
                            tracing::warn!("the robot no longer takes predictions");
                            drive = None;
                        }
                    }
                }
                Err(e) => link.send(&ServerMessage::error(
                    "prediction_failed",
                    e.to_string(),
                    Some(t),
                )),
            }
        }
        for stream in batch.closed {
            predictor.close(stream);
            links.remove(&stream);
            if let Some(board) = view.as_ref().and_then(|v| v.board()) {
                board.close(stream.0);
            }
        }
    }
}

/// The `prediction` message of `p`.
fn prediction_message(
    p: &Prediction,
    t: f64,
    index: u64,
    latency_ms: f64,
    link: &Link,
) -> ServerMessage {
    ServerMessage::Prediction {
        t,
        index,
        frame: p.frame,
        target: p.target,
        raw: p.raw,
        pixel: p.projection,
        hand: p.hand_position,
        landmarks: p.hand.as_ref().map(|h| h.xy.to_vec()),
        confidence: p.confidence,
        latency_ms,
        gap: p.dropped,
        drops: link.stats.drops(),
    }
}

/// Now, ns since the Unix epoch.
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
