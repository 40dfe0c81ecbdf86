//! What the browser page shows (`GET /state.json`): per stream its latest picture with the
//! prediction it came with, the target's recent trail, its FPS, latency and drops; the robot's
//! TCP and ball.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use base64::Engine;
use serde::Serialize;

use crate::protocol::Drops;
use crate::view::{FrameView, RobotView};

/// Targets kept in a stream's trail.
const TRAIL: usize = 90;

/// The window FPS is measured over.
const FPS_WINDOW: Duration = Duration::from_secs(2);

/// The page's state, shared by the view (writer) and the HTTP handler (reader).
#[derive(Default)]
pub struct Board {
    state: Mutex<State>,
}

#[derive(Default)]
struct State {
    streams: BTreeMap<u64, Panel>,
    robot: Option<RobotPanel>,
}

#[derive(Default)]
struct Panel {
    picture: Option<Picture>,
    trail: VecDeque<[f64; 3]>,
    arrivals: VecDeque<Instant>,
    frames: u64,
    latency_ms: Option<f64>,
    drops: Option<Drops>,
}

/// A frame as the page draws it: the JPEG and the prediction made on it.
#[derive(Serialize)]
struct Picture {
    /// `data:image/jpeg;base64,…`
    image: String,
    /// The frame's size as predicted (the positions below are normalized to it).
    width: u32,
    height: u32,
    frame: usize,
    target: [f64; 3],
    pixel: Option<[f64; 2]>,
    /// The hand's 21 landmarks, normalized to the image.
    landmarks: Option<Vec<[f32; 2]>>,
    hand: Option<[f64; 2]>,
    truth: Option<[f64; 3]>,
    confidence: f64,
}

#[derive(Clone, Copy, Serialize)]
struct RobotPanel {
    tcp: [f64; 3],
    ball: Option<f64>,
}

/// One stream in `state.json`.
#[derive(Serialize)]
struct StreamState<'a> {
    stream: u64,
    frames: u64,
    fps: f64,
    latency_ms: Option<f64>,
    drops: Option<Drops>,
    trail: &'a VecDeque<[f64; 3]>,
    picture: Option<&'a Picture>,
}

impl Board {
    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Counts a frame and extends its stream's trail (every frame, cheap).
    pub fn note(&self, f: &FrameView) {
        let mut state = self.lock();
        let panel = state.streams.entry(f.stream).or_default();
        let now = Instant::now();
        panel.frames += 1;
        panel.arrivals.push_back(now);
        while panel
            .arrivals
            .front()
            .is_some_and(|t| now.duration_since(*t) > FPS_WINDOW)
        {
            panel.arrivals.pop_front();
        }
        panel.trail.push_back(f.prediction.target);
        if panel.trail.len() > TRAIL {
            panel.trail.pop_front();
        }
        panel.latency_ms = f.latency_ms.or(panel.latency_ms);
        panel.drops = f.drops.or(panel.drops);
    }

    /// Renews a stream's picture with `jpeg`, the frame `f` (of `size`) encoded.
    pub fn picture(&self, f: &FrameView, size: (u32, u32), jpeg: Vec<u8>) {
        let p = &f.prediction;
        let picture = Picture {
            image: format!(
                "data:image/jpeg;base64,{}",
                base64::engine::general_purpose::STANDARD.encode(jpeg)
            ),
            width: size.0,
            height: size.1,
            frame: p.frame,
            target: p.target,
            pixel: p.projection,
            landmarks: p.hand.as_ref().map(|h| h.xy.to_vec()),
            hand: p.hand_position,
            truth: f.truth,
            confidence: p.confidence,
        };
        self.lock().streams.entry(f.stream).or_default().picture = Some(picture);
    }

    /// The robot's latest TCP and ball.
    pub fn robot(&self, r: &RobotView) {
        self.lock().robot = Some(RobotPanel {
            tcp: r.tcp,
            ball: r.ball,
        });
    }

    /// Forgets a stream that has closed.
    pub fn close(&self, stream: u64) {
        self.lock().streams.remove(&stream);
    }

    /// `state.json`: every open stream and the robot.
    pub fn to_json(&self) -> String {
        let state = self.lock();
        let streams: Vec<StreamState> = state
            .streams
            .iter()
            .map(|(id, p)| StreamState {
                stream: *id,
                frames: p.frames,
                fps: fps(&p.arrivals),
                latency_ms: p.latency_ms,
                drops: p.drops,
                trail: &p.trail,
                picture: p.picture.as_ref(),
            })
            .collect();
        serde_json::json!({ "streams": streams, "robot": state.robot }).to_string()
    }
}

/// Frames a second over the arrivals kept (0 with fewer than two).
fn fps(arrivals: &VecDeque<Instant>) -> f64 {
    match (arrivals.front(), arrivals.back()) {
        (Some(first), Some(last)) if arrivals.len() > 1 => {
            let span = last.duration_since(*first).as_secs_f64();
            if span > 0.0 {
                (arrivals.len() - 1) as f64 / span
            } else {
                0.0
            }
        }
        _ => 0.0,
    }
}
