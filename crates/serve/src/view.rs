//! The live view and the recording: per stream, the camera image with the hand and the target
//! drawn (`foxglove.CompressedImage`), a 3D scene (`foxglove.SceneUpdate`: predicted and true
//! targets, the hand's ray), the camera's frame (`foxglove.FrameTransform`) and the prediction as
//! JSON; the robot's TCP, its ball and its state. They go to a Foxglove WebSocket server
//! (`--foxglove ADDR`, which Foxglove's app connects to) and/or an MCAP file (`--record`), through
//! the `foxglove` crate, and to the browser page's [`Board`]. Frames are drawn and encoded on the
//! view's own thread, never the predictor's. When a live view falls behind, its frames go on
//! without their images (counted; the scene, transform and prediction of every frame are kept),
//! and only when even those back up are frames skipped (counted), never queued without bound; a
//! recording of a file (`lossless`) waits instead.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufWriter, Cursor};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, Instant};

use egopat3d_data::Intrinsics;
use egopat3d_online::Prediction;
use egopat3d_online::draw::draw_prediction;
use foxglove::messages::{
    Color, CompressedImage, FrameTransform, LinePrimitive, Point3, Pose, Quaternion, SceneEntity,
    SceneUpdate, SpherePrimitive, Timestamp, Vector3, line_primitive,
};
use foxglove::{
    Channel, ChannelBuilder, Context, McapWriteOptions, McapWriter, McapWriterHandle,
    PartialMetadata, RawChannel, WebSocketServer, WebSocketServerHandle,
};
use image::RgbImage;

use crate::board::Board;
use crate::error::ServeError;
use crate::protocol::Drops;

/// Widest image the view publishes (larger frames are scaled down).
const MAX_VIEW_WIDTH: u32 = 640;

/// MCAP chunk size: a recording cut off by a kill loses at most about this much.
const CHUNK_BYTES: u64 = 256 * 1024;

/// Frames waiting for the view beyond which a live view's frames go without their images.
const IMAGE_BACKLOG: usize = 4;

/// Items waiting for the view beyond which a live view skips frames altogether.
const QUEUE: usize = 64;

/// How often the browser page's picture of a stream is renewed.
const PAGE_PERIOD: Duration = Duration::from_millis(100);

/// Where the view goes.
#[derive(Debug, Clone, Default)]
pub struct ViewOptions {
    /// A Foxglove WebSocket server on this address.
    pub foxglove: Option<SocketAddr>,
    /// An MCAP recording at this path (overwritten).
    pub record: Option<PathBuf>,
    /// The browser page's board (`serve`'s `GET /`).
    pub page: bool,
    /// Wait for the view instead of skipping frames (recording a file, not a live stream).
    pub lossless: bool,
}

/// One frame to show.
pub struct FrameView {
    /// Its stream.
    pub stream: u64,
    /// Its time, ns since the Unix epoch (the recording's log time).
    pub time_ns: u64,
    /// The frame as it came.
    pub image: RgbImage,
    /// What the predictor said.
    pub prediction: Prediction,
    /// The true target, when known (camera frame, m).
    pub truth: Option<[f64; 3]>,
    /// The server's latency for the frame (ms), when served.
    pub latency_ms: Option<f64>,
    /// The stream's drops so far, when served.
    pub drops: Option<Drops>,
}

/// The robot at one moment.
pub struct RobotView {
    /// Time, ns since the Unix epoch.
    pub time_ns: u64,
    /// The frame of the points below (`world`: the cameras' frame, where the view puts the
    /// streams; `base`: the robot's base).
    pub frame_id: String,
    /// The TCP position (m), in the cameras' frame when a calibration is known.
    pub tcp: [f64; 3],
    /// The hand, when known (a simulation's).
    pub hand: Option<[f64; 3]>,
    /// The true target, when known (a simulation's).
    pub target: Option<[f64; 3]>,
    /// The ball of setting 1 around the TCP (m), when avoiding.
    pub ball: Option<f64>,
    /// The state as JSON (joints, TCP pose, modes).
    pub state_json: String,
}

enum Item {
    /// A frame, and its image unless the view was behind.
    Frame(Box<FrameView>, Option<RgbImage>),
    Robot(RobotView),
    Stop,
}

/// A running view (see the module docs); [`View::sender`] hands frames to it from any thread.
pub struct View {
    sender: ViewSender,
    thread: Option<std::thread::JoinHandle<Publisher>>,
    server: Option<WebSocketServerHandle>,
    port: Option<u16>,
    record: Option<PathBuf>,
}

/// Hands frames and robot states to a [`View`] (cheap to clone).
#[derive(Clone)]
pub struct ViewSender {
    queue: SyncSender<Item>,
    /// Frames queued and not yet taken by the view's thread.
    waiting: Arc<AtomicUsize>,
    skipped: Arc<AtomicU64>,
    imageless: Arc<AtomicU64>,
    lossless: bool,
    board: Option<Arc<Board>>,
}

/// The channels and sinks, owned by the view's thread.
struct Publisher {
    ctx: Arc<Context>,
    intrinsics: Intrinsics,
    streams: HashMap<u64, StreamChannels>,
    robot_scene: Channel<SceneUpdate>,
    robot_state: Arc<RawChannel>,
    mcap: Option<McapWriterHandle<BufWriter<File>>>,
    /// Whether anything but the board listens (a Foxglove server or a recording).
    logs: bool,
    board: Option<Arc<Board>>,
    /// When each stream's picture on the board was last renewed.
    pictured: HashMap<u64, Instant>,
}

struct StreamChannels {
    image: Channel<CompressedImage>,
    scene: Channel<SceneUpdate>,
    tf: Channel<FrameTransform>,
    prediction: Arc<RawChannel>,
}

impl View {
    /// Starts what `options` names (None when it names nothing); `intrinsics` project the true
    /// target into the drawn image.
    pub fn start(
        options: &ViewOptions,
        intrinsics: Intrinsics,
    ) -> Result<Option<View>, ServeError> {
        if options.foxglove.is_none() && options.record.is_none() && !options.page {
            return Ok(None);
        }
        let ctx = Context::new();
        let mcap = match &options.record {
            Some(path) => Some(recording(&ctx, path)?),
            None => None,
        };
        let (server, port) = match options.foxglove {
            Some(addr) => {
                let handle = foxglove_server(&ctx, addr, "egopat3d")?;
                let port = handle.port();
                tracing::info!("Foxglove live view on ws://{}:{port}", addr.ip());
                (Some(handle), Some(port))
            }
            None => (None, None),
        };
        let json = |topic: &str| {
            ChannelBuilder::new(topic)
                .message_encoding("json")
                .context(&ctx)
                .build_raw()
                .map_err(|e| ServeError::Runtime(format!("channel {topic}: {e}")))
        };
        let board = options.page.then(|| Arc::new(Board::default()));
        let publisher = Publisher {
            robot_scene: ChannelBuilder::new("/robot/scene").context(&ctx).build(),
            robot_state: json("/robot/state")?,
            ctx,
            intrinsics,
            streams: HashMap::new(),
            logs: mcap.is_some() || server.is_some(),
            mcap,
            board: board.clone(),
            pictured: HashMap::new(),
        };
        let (queue, items) = sync_channel(QUEUE);
        let waiting = Arc::new(AtomicUsize::new(0));
        let taken = waiting.clone();
        let thread = std::thread::Builder::new()
            .name("serve-view".into())
            .spawn(move || publish(publisher, items, &taken))
            .map_err(|e| ServeError::Runtime(e.to_string()))?;
        Ok(Some(View {
            sender: ViewSender {
                queue,
                waiting,
                skipped: Arc::new(AtomicU64::new(0)),
                imageless: Arc::new(AtomicU64::new(0)),
                lossless: options.lossless,
                board,
            },
            thread: Some(thread),
            server,
            port,
            record: options.record.clone(),
        }))
    }

    /// A sender of frames and robot states to this view.
    pub fn sender(&self) -> ViewSender {
        self.sender.clone()
    }

    /// The Foxglove server's port, when there is one.
    pub fn port(&self) -> Option<u16> {
        self.port
    }

    /// Frames skipped altogether because the view was behind.
    pub fn skipped(&self) -> u64 {
        self.sender.skipped.load(Ordering::Relaxed)
    }

    /// Frames shown and recorded without their image because the view was behind.
    pub fn imageless(&self) -> u64 {
        self.sender.imageless.load(Ordering::Relaxed)
    }

    /// Publishes what is queued, finishes the recording (its summary and index) and stops the
    /// Foxglove server.
    pub fn close(mut self) -> Result<(), ServeError> {
        self.finish()
    }

    fn finish(&mut self) -> Result<(), ServeError> {
        let Some(thread) = self.thread.take() else {
            return Ok(());
        };
        let _ = self.sender.queue.send(Item::Stop);
        let publisher = Some(thread.join());
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
        match publisher {
            Some(Ok(p)) => match (p.mcap, &self.record) {
                (Some(mcap), Some(path)) => {
                    let failed = |e: String| {
                        ServeError::Runtime(format!(
                            "finishing the recording {}: {e}",
                            path.display()
                        ))
                    };
                    mcap.close().map_err(|e| failed(e.to_string()))?;
                    std::fs::rename(part(path), path).map_err(|e| failed(e.to_string()))
                }
                _ => Ok(()),
            },
            Some(Err(_)) => Err(ServeError::Runtime("the view's thread panicked".into())),
            None => Ok(()),
        }
    }
}

impl Drop for View {
    fn drop(&mut self) {
        if let Err(e) = self.finish() {
            tracing::error!("{e}");
        }
    }
}

impl ViewSender {
    /// Shows a frame; a live view that is behind takes it without its image, or skips it
    /// (both counted).
    pub fn frame(&self, mut frame: FrameView) {
        if let Some(board) = &self.board {
            board.note(&frame);
        }
        let image = std::mem::take(&mut frame.image);
        let image = if self.lossless || self.waiting.load(Ordering::Relaxed) < IMAGE_BACKLOG {
            Some(image)
        } else {
            self.imageless.fetch_add(1, Ordering::Relaxed);
            None
        };
        self.waiting.fetch_add(1, Ordering::Relaxed);
        if !self.push(Item::Frame(Box::new(frame), image)) {
            self.waiting.fetch_sub(1, Ordering::Relaxed);
        }
    }

    /// Shows the robot.
    pub fn robot(&self, robot: RobotView) {
        if let Some(board) = &self.board {
            board.robot(&robot);
        }
        self.push(Item::Robot(robot));
    }

    /// The browser page's board, when the view has one.
    pub fn board(&self) -> Option<&Arc<Board>> {
        self.board.as_ref()
    }

    /// Queues `item` (false: skipped, or the view has stopped).
    fn push(&self, item: Item) -> bool {
        if self.lossless {
            return self.queue.send(item).is_ok();
        }
        match self.queue.try_send(item) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                self.skipped.fetch_add(1, Ordering::Relaxed);
                false
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }
}

/// A Foxglove WebSocket server named `name` on `addr` for the channels of `ctx`.
pub fn foxglove_server(
    ctx: &Arc<Context>,
    addr: SocketAddr,
    name: &str,
) -> Result<WebSocketServerHandle, ServeError> {
    WebSocketServer::new()
        .name(name)
        .context(ctx)
        .bind(addr.ip().to_string(), addr.port())
        .start_blocking()
        .map_err(|e| ServeError::Options {
            flag: "--foxglove".into(),
            message: format!("cannot serve Foxglove on {addr}: {e}"),
        })
}

/// Where a recording is written until it is finished (then renamed to its path): a run killed
/// while recording leaves `FILE.mcap.part`, which replays up to where it was cut.
pub fn part(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".part");
    PathBuf::from(name)
}

/// An MCAP writer on `path` (through [`part`]) with small chunks.
fn recording(
    ctx: &Arc<Context>,
    path: &Path,
) -> Result<McapWriterHandle<BufWriter<File>>, ServeError> {
    let bad = |message: String| ServeError::Options {
        flag: "--record".into(),
        message: format!("{}: {message}", path.display()),
    };
    let file = File::create(part(path)).map_err(|e| bad(e.to_string()))?;
    McapWriter::with_options(McapWriteOptions::new().chunk_size(Some(CHUNK_BYTES)))
        .context(ctx)
        .create(BufWriter::new(file))
        .map_err(|e| bad(e.to_string()))
}

fn publish(mut p: Publisher, items: Receiver<Item>, waiting: &AtomicUsize) -> Publisher {
    for item in items {
        match item {
            Item::Frame(frame, image) => {
                waiting.fetch_sub(1, Ordering::Relaxed);
                p.frame(*frame, image)
            }
            Item::Robot(robot) => p.robot(robot),
            Item::Stop => break,
        }
    }
    p
}

/// The ray from the camera through the hand's pixel (`hand`, normalized) out to depth `z` (m).
fn hand_ray(k: &Intrinsics, hand: [f64; 2], z: f64) -> LinePrimitive {
    let x = (hand[0] * k.width as f64 - k.cx) / k.fx * z;
    let y = (hand[1] * k.height as f64 - k.cy) / k.fy * z;
    LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        thickness: 3.0,
        scale_invariant: true,
        points: vec![Point3::default(), Point3 { x, y, z }],
        color: Some(Color {
            r: 1.0,
            g: 0.84,
            b: 0.0,
            a: 1.0,
        }),
        ..Default::default()
    }
}

/// `image` as a JPEG at most [`MAX_VIEW_WIDTH`] wide (None, logged, if it cannot be encoded).
fn jpeg(image: &RgbImage) -> Option<Vec<u8>> {
    let scaled;
    let image = if image.width() > MAX_VIEW_WIDTH {
        let h = (image.height() as u64 * MAX_VIEW_WIDTH as u64 / image.width() as u64) as u32;
        scaled = image::imageops::resize(
            image,
            MAX_VIEW_WIDTH,
            h.max(1),
            image::imageops::FilterType::Triangle,
        );
        &scaled
    } else {
        image
    };
    let mut out = Cursor::new(Vec::new());
    match image.write_to(&mut out, image::ImageFormat::Jpeg) {
        Ok(()) => Some(out.into_inner()),
        Err(e) => {
            tracing::warn!("view: encoding a frame: {e}");
            None
        }
    }
}

fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn sphere(at: [f64; 3], diameter: f64, color: [f64; 4]) -> SpherePrimitive {
    SpherePrimitive {
        pose: Some(Pose {
            position: Some(Vector3 {
                x: at[0],
                y: at[1],
                z: at[2],
            }),
            orientation: Some(Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            }),
        }),
        size: Some(Vector3 {
            x: diameter,
            y: diameter,
            z: diameter,
        }),
        color: Some(Color {
            r: color[0],
            g: color[1],
            b: color[2],
            a: color[3],
        }),
    }
}

impl Publisher {
    /// The stream's channels, made at its first frame (None, logged, if they cannot be).
    fn channels(&mut self, stream: u64) -> Option<&StreamChannels> {
        if !self.streams.contains_key(&stream) {
            let topic = |name: &str| format!("/stream{stream}/{name}");
            let prediction = ChannelBuilder::new(topic("prediction"))
                .message_encoding("json")
                .context(&self.ctx)
                .build_raw();
            let prediction = match prediction {
                Ok(c) => c,
                Err(e) => {
                    tracing::warn!("view: stream {stream}: {e}");
                    return None;
                }
            };
            let ctx = &self.ctx;
            self.streams.insert(
                stream,
                StreamChannels {
                    image: ChannelBuilder::new(topic("image")).context(ctx).build(),
                    scene: ChannelBuilder::new(topic("scene")).context(ctx).build(),
                    tf: ChannelBuilder::new(topic("tf")).context(ctx).build(),
                    prediction,
                },
            );
        }
        self.streams.get(&stream)
    }

    fn frame(&mut self, f: FrameView, image: Option<RgbImage>) {
        if let (Some(board), Some(image)) = (&self.board, &image) {
            let due = self
                .pictured
                .get(&f.stream)
                .is_none_or(|t| t.elapsed() >= PAGE_PERIOD);
            if due && let Some(jpeg) = jpeg(image) {
                self.pictured.insert(f.stream, Instant::now());
                board.picture(&f, (image.width(), image.height()), jpeg);
            }
        }
        if !self.logs {
            return;
        }
        let drawn = image.and_then(|mut image| {
            draw_prediction(&mut image, &f.prediction, f.truth, &self.intrinsics);
            jpeg(&image)
        });
        let (time, ns) = (timestamp(f.time_ns), f.time_ns);
        let frame_id = format!("camera{}", f.stream);
        let p = &f.prediction;
        let mut spheres = vec![sphere(p.target, 0.04, [0.1, 0.8, 0.2, 0.9])];
        if let Some(t) = f.truth {
            spheres.push(sphere(t, 0.04, [0.9, 0.1, 0.1, 0.9]));
        }
        let lines = p
            .hand_position
            .map(|hand| vec![hand_ray(&self.intrinsics, hand, p.target[2].max(0.3))])
            .unwrap_or_default();
        let scene = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![SceneEntity {
                timestamp: Some(time),
                frame_id: frame_id.clone(),
                id: "targets".into(),
                frame_locked: true,
                spheres,
                lines,
                ..Default::default()
            }],
        };
        let json = serde_json::json!({
            "frame": p.frame,
            "target": p.target,
            "raw": p.raw,
            "truth": f.truth,
            "pixel": p.projection,
            "hand": p.hand_position,
            "confidence": p.confidence,
            "gap": p.dropped,
        })
        .to_string();
        let Some(c) = self.channels(f.stream) else {
            return;
        };
        if let Some(jpeg) = drawn {
            c.image.log_with_time(
                &CompressedImage {
                    timestamp: Some(time),
                    frame_id: frame_id.clone(),
                    data: jpeg.into(),
                    format: "jpeg".into(),
                },
                ns,
            );
        }
        c.tf.log_with_time(
            &FrameTransform {
                timestamp: Some(time),
                parent_frame_id: "world".into(),
                child_frame_id: frame_id,
                translation: Some(Vector3::default()),
                rotation: Some(Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                }),
            },
            ns,
        );
        c.scene.log_with_time(&scene, ns);
        c.prediction
            .log_with_meta(json.as_bytes(), PartialMetadata { log_time: Some(ns) });
    }

    fn robot(&mut self, r: RobotView) {
        if !self.logs {
            return;
        }
        let time = timestamp(r.time_ns);
        let mut spheres = vec![sphere(r.tcp, 0.05, [0.2, 0.4, 1.0, 1.0])];
        if let Some(radius) = r.ball {
            spheres.push(sphere(r.tcp, 2.0 * radius, [0.6, 0.6, 0.6, 0.25]));
        }
        if let Some(hand) = r.hand {
            spheres.push(sphere(hand, 0.03, [1.0, 0.84, 0.0, 1.0]));
        }
        if let Some(target) = r.target {
            spheres.push(sphere(target, 0.04, [0.9, 0.1, 0.1, 0.9]));
        }
        self.robot_scene.log_with_time(
            &SceneUpdate {
                deletions: Vec::new(),
                entities: vec![SceneEntity {
                    timestamp: Some(time),
                    frame_id: r.frame_id,
                    id: "tcp".into(),
                    frame_locked: true,
                    spheres,
                    ..Default::default()
                }],
            },
            r.time_ns,
        );
        self.robot_state.log_with_meta(
            r.state_json.as_bytes(),
            PartialMetadata {
                log_time: Some(r.time_ns),
            },
        );
    }
}
