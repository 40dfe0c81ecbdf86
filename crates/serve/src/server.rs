//! The WebSocket server: the accept loop, the handshake (path, token, capacity, the robot
//! request) and one task per connection that parses, checks and decodes its frames and leaves
//! them in the mailbox.

use std::io::Cursor;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use egopat3d_online::{Frame, LandmarkInput, Predictor, StreamId};
use futures_util::{SinkExt, StreamExt};
use image::DynamicImage;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::oneshot;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::StatusCode;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::protocol::{CloseFrame, WebSocketConfig};
use tokio_tungstenite::tungstenite::{Bytes, Message};

use crate::error::ServeError;
use crate::mailbox::{Job, Mailbox};
use crate::options::{RateLimit, ServeOptions};
use crate::page;
use crate::protocol::{
    Control, FrameMessage, HandField, PROTOCOL_VERSION, ServerMessage, parse_control, parse_frame,
};
use crate::stats::{Report, StreamReport, StreamStats};
use crate::view::ViewSender;
use crate::worker::{self, Link, Published};

/// The WebSocket path of a stream.
pub const STREAM_PATH: &str = "/stream";

/// Most time a client has to finish the WebSocket handshake.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// What every connection shares.
struct Shared {
    options: ServeOptions,
    mailbox: Arc<Mailbox>,
    streams: AtomicUsize,
    next_id: AtomicU64,
    /// The stream that drives the robot (None: no robot, or nobody asked).
    driver: Mutex<Option<StreamId>>,
    has_robot: bool,
    /// Every stream so far, for the report.
    seen: Mutex<Vec<StreamReportSource>>,
    /// The live view, whose board the page shows.
    view: Option<ViewSender>,
}

struct StreamReportSource {
    id: u64,
    peer: SocketAddr,
    stats: Arc<StreamStats>,
}

/// A running server.
pub struct Running {
    addr: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
    server: Option<std::thread::JoinHandle<()>>,
    worker: Option<std::thread::JoinHandle<()>>,
    shared: Arc<Shared>,
}

/// Binds `options.listen`, builds the predictor with `make` on its own thread (it need not be
/// `Send`), and serves until stopped. With `drive`, the stream that asks for it
/// (`?robot=1`) has its predictions sent there; with `view`, every prediction is shown there
/// and, when the view has a board, `GET /` is the page that shows it.
pub fn start<F>(
    options: ServeOptions,
    make: F,
    drive: Option<Sender<Published>>,
    view: Option<ViewSender>,
) -> Result<Running, ServeError>
where
    F: FnOnce() -> Result<Predictor, String> + Send + 'static,
{
    options.validate()?;
    let bind = |source| ServeError::Bind {
        addr: options.listen,
        source,
    };
    let listener = std::net::TcpListener::bind(options.listen).map_err(bind)?;
    listener.set_nonblocking(true).map_err(bind)?;
    let addr = listener.local_addr().map_err(bind)?;
    let mailbox = Arc::new(Mailbox::default());
    let (ready, built) = std::sync::mpsc::channel();
    let has_robot = drive.is_some();
    let worker = {
        let mailbox = mailbox.clone();
        let view = view.clone();
        std::thread::Builder::new()
            .name("serve-predictor".into())
            .spawn(move || match make() {
                Ok(predictor) => {
                    let _ = ready.send(Ok(()));
                    worker::run(predictor, mailbox, drive, view);
                }
                Err(e) => {
                    let _ = ready.send(Err(e));
                }
            })
            .map_err(|e| ServeError::Runtime(e.to_string()))?
    };
    built
        .recv()
        .map_err(|_| ServeError::Predictor("its thread ended before it was built".into()))?
        .map_err(ServeError::Predictor)?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("serve-io")
        .enable_all()
        .build()
        .map_err(|e| ServeError::Runtime(e.to_string()))?;
    let shared = Arc::new(Shared {
        options,
        mailbox,
        streams: AtomicUsize::new(0),
        next_id: AtomicU64::new(0),
        driver: Mutex::new(None),
        has_robot,
        seen: Mutex::new(Vec::new()),
        view,
    });
    let (stop, stopped) = oneshot::channel();
    let server = {
        let shared = shared.clone();
        std::thread::Builder::new()
            .name("serve-accept".into())
            .spawn(move || {
                runtime.block_on(async move {
                    match TcpListener::from_std(listener) {
                        Ok(listener) => accept(listener, shared, stopped).await,
                        Err(e) => tracing::error!("serve: {e}"),
                    }
                });
                runtime.shutdown_timeout(Duration::from_secs(1));
            })
            .map_err(|e| ServeError::Runtime(e.to_string()))?
    };
    tracing::info!("serving on ws://{addr}{STREAM_PATH}");
    Ok(Running {
        addr,
        stop: Some(stop),
        server: Some(server),
        worker: Some(worker),
        shared,
    })
}

impl Running {
    /// The bound address (the real port when 0 was asked).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The figures of every stream so far.
    pub fn report(&self) -> Report {
        let seen = self.shared.seen.lock().unwrap_or_else(|p| p.into_inner());
        Report {
            streams: seen
                .iter()
                .map(|s| StreamReport::new(s.id, s.peer.to_string(), &s.stats))
                .collect(),
        }
    }

    /// Stops accepting, closes every connection, stops the predictor; the final report.
    pub fn stop(mut self) -> Report {
        self.shutdown();
        self.report()
    }

    /// Serves until Ctrl-C (or `limit` when given), then stops.
    pub fn run_until_interrupted(self, limit: Option<Duration>) -> Result<Report, ServeError> {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| ServeError::Runtime(e.to_string()))?;
        runtime.block_on(async {
            match limit {
                Some(limit) => {
                    let _ = tokio::time::timeout(limit, tokio::signal::ctrl_c()).await;
                }
                None => {
                    let _ = tokio::signal::ctrl_c().await;
                }
            }
        });
        Ok(self.stop())
    }

    fn shutdown(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(server) = self.server.take() {
            let _ = server.join();
        }
        self.shared.mailbox.stop();
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.shutdown();
    }
}

async fn accept(listener: TcpListener, shared: Arc<Shared>, mut stopped: oneshot::Receiver<()>) {
    loop {
        tokio::select! {
            _ = &mut stopped => break,
            accepted = listener.accept() => match accepted {
                Ok((tcp, peer)) => {
                    let _ = tcp.set_nodelay(true);
                    tokio::spawn(connection(tcp, peer, shared.clone()));
                }
                Err(e) => {
                    tracing::warn!("serve: accept: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            },
        }
    }
}

/// Holds a stream's place among `max_streams` (and the robot, when it drives) until dropped.
struct Place {
    shared: Arc<Shared>,
    id: StreamId,
}

impl Drop for Place {
    fn drop(&mut self) {
        self.shared.streams.fetch_sub(1, Ordering::SeqCst);
        let mut driver = self.shared.driver.lock().unwrap_or_else(|p| p.into_inner());
        if *driver == Some(self.id) {
            *driver = None;
        }
    }
}

/// What the handshake found in the request.
#[derive(Default)]
struct Asked {
    robot: bool,
}

/// The handshake's checks: the path, the token, a free place.
fn check(shared: &Shared, req: &Request, asked: &mut Asked) -> Result<(), ErrorResponse> {
    let refuse = |status: StatusCode, why: &str| {
        let mut r = ErrorResponse::new(Some(why.to_string()));
        *r.status_mut() = status;
        Err(r)
    };
    if req.uri().path() != STREAM_PATH {
        return refuse(StatusCode::NOT_FOUND, "streams open at /stream");
    }
    let query = query_pairs(req.uri().query().unwrap_or(""));
    let bearer = req
        .headers()
        .get("authorization")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    let token = bearer.or_else(|| query_token(&query));
    if !shared.options.authorized(token) {
        return refuse(StatusCode::UNAUTHORIZED, "a wrong or missing token");
    }
    asked.robot = query
        .iter()
        .any(|(k, v)| *k == "robot" && matches!(*v, "1" | "true" | ""));
    let max = shared.options.max_streams;
    let taken = shared
        .streams
        .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| {
            (n < max).then_some(n + 1)
        });
    if taken.is_err() {
        return refuse(
            StatusCode::SERVICE_UNAVAILABLE,
            "the server has no free stream",
        );
    }
    Ok(())
}

/// A query string's `key=value` pairs (a bare key has an empty value).
fn query_pairs(query: &str) -> Vec<(&str, &str)> {
    query
        .split('&')
        .filter_map(|kv| kv.split_once('=').or(Some((kv, ""))))
        .collect()
}

/// The `token` of a query.
fn query_token<'a>(query: &[(&'a str, &'a str)]) -> Option<&'a str> {
    query.iter().find(|(k, _)| *k == "token").map(|(_, v)| *v)
}

async fn connection(tcp: TcpStream, peer: SocketAddr, shared: Arc<Shared>) {
    // a plain HTTP request is the page's; a WebSocket upgrade (or anything else) goes on to the
    // stream handshake, which refuses what is not one
    if let Some(head) = page::peek_head(&tcp, HANDSHAKE_TIMEOUT).await
        && !head.upgrade
    {
        let authorized = shared
            .options
            .authorized(query_token(&query_pairs(&head.query)));
        let board = shared.view.as_ref().and_then(|v| v.board());
        page::answer(tcp, head, board.map(|b| b.as_ref()), authorized).await;
        return;
    }
    let max = shared.options.max_message_bytes;
    let config = WebSocketConfig::default()
        .max_message_size(Some(max))
        .max_frame_size(Some(max));
    let mut asked = Asked::default();
    let mut placed = false;
    let callback = |req: &Request, resp: Response| {
        check(&shared, req, &mut asked)?;
        placed = true;
        Ok(resp)
    };
    let handshake = tokio_tungstenite::accept_hdr_async_with_config(tcp, callback, Some(config));
    let ws = match tokio::time::timeout(HANDSHAKE_TIMEOUT, handshake).await {
        Ok(Ok(ws)) => ws,
        Ok(Err(e)) => {
            if placed {
                shared.streams.fetch_sub(1, Ordering::SeqCst);
            }
            tracing::info!("serve: {peer}: handshake refused or failed: {e}");
            return;
        }
        Err(_) => {
            if placed {
                shared.streams.fetch_sub(1, Ordering::SeqCst);
            }
            tracing::info!("serve: {peer}: no handshake within {HANDSHAKE_TIMEOUT:?}");
            return;
        }
    };
    let id = StreamId(shared.next_id.fetch_add(1, Ordering::SeqCst));
    let place = Place {
        shared: shared.clone(),
        id,
    };
    let (mut sink, mut source) = ws.split();
    let (outbox, mut outgoing) = tokio::sync::mpsc::channel::<Message>(shared.options.outbox);
    let writer = tokio::spawn(async move {
        while let Some(m) = outgoing.recv().await {
            let closing = matches!(m, Message::Close(_));
            if sink.send(m).await.is_err() || closing {
                break;
            }
        }
        let _ = sink.close().await;
    });
    let stats = Arc::new(StreamStats::default());
    shared
        .seen
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .push(StreamReportSource {
            id: id.0,
            peer,
            stats: stats.clone(),
        });
    let drives = asked.robot && claim_robot(&shared, id);
    let link = Link {
        outbox: outbox.clone(),
        stats: stats.clone(),
        drives,
    };
    link.send(&ServerMessage::Hello {
        protocol: PROTOCOL_VERSION,
        stream: id.0,
        max_message_bytes: max,
        max_fps: shared.options.max_fps,
        idle_timeout_s: shared.options.idle_timeout.as_secs_f64(),
        drives_robot: drives,
    });
    if asked.robot && !drives {
        let why = if shared.has_robot {
            "another stream drives the robot"
        } else {
            "the server has no robot (serve --robot HOST or --robot-fake)"
        };
        link.send(&ServerMessage::error("robot", why, None));
    }
    tracing::info!(
        "serve: stream {id} opened by {peer}{}",
        if drives { ", driving the robot" } else { "" }
    );
    shared.mailbox.open(id, link.clone_sender());
    let mut reader = Reader::new(id, &shared.options, link);
    let close = loop {
        let next = tokio::time::timeout(shared.options.idle_timeout, source.next()).await;
        let message = match next {
            Err(_) => {
                break Some(CloseFrame {
                    code: CloseCode::Policy,
                    reason: "idle timeout".into(),
                });
            }
            Ok(None) | Ok(Some(Ok(Message::Close(_)))) => break None,
            Ok(Some(Err(e))) => {
                tracing::info!("serve: stream {id} ({peer}): {e}");
                break Some(CloseFrame {
                    code: match e {
                        tokio_tungstenite::tungstenite::Error::Capacity(_) => CloseCode::Size,
                        _ => CloseCode::Protocol,
                    },
                    reason: e.to_string().chars().take(120).collect::<String>().into(),
                });
            }
            Ok(Some(Ok(m))) => m,
        };
        match message {
            Message::Binary(bytes) => {
                if let Some(job) = reader.frame(bytes).await
                    && shared.mailbox.submit(job)
                {
                    StreamStats::bump(&stats.replaced);
                }
            }
            Message::Text(text) => reader.control(text.as_str()),
            _ => {}
        }
    };
    shared.mailbox.close(id);
    if let Some(frame) = close {
        let _ = outbox.send(Message::Close(Some(frame))).await;
    }
    drop(outbox);
    drop(reader);
    let _ = tokio::time::timeout(Duration::from_secs(2), writer).await;
    drop(place);
    tracing::info!("serve: stream {id} ({peer}) closed");
}

/// Takes the robot for `id` if nobody has it.
fn claim_robot(shared: &Shared, id: StreamId) -> bool {
    if !shared.has_robot {
        return false;
    }
    let mut driver = shared.driver.lock().unwrap_or_else(|p| p.into_inner());
    if driver.is_some() {
        return false;
    }
    *driver = Some(id);
    true
}

impl Link {
    /// Another link to the same outbox and counters.
    fn clone_sender(&self) -> Link {
        Link {
            outbox: self.outbox.clone(),
            stats: self.stats.clone(),
            drives: self.drives,
        }
    }
}

/// One connection's incoming side: the rate limit, the order checks, the decoding.
struct Reader {
    id: StreamId,
    link: Link,
    limit: RateLimit,
    max_side: u32,
    last: Option<(f64, u64)>,
    accepted: u64,
    reset_next: bool,
    last_rate_error: Option<Instant>,
}

impl Reader {
    fn new(id: StreamId, options: &ServeOptions, link: Link) -> Self {
        Self {
            id,
            link,
            limit: RateLimit::new(options.max_fps),
            max_side: options.max_image_side,
            last: None,
            accepted: 0,
            reset_next: false,
            last_rate_error: None,
        }
    }

    fn reject(&self, code: &str, message: String, t: Option<f64>) -> Option<Job> {
        StreamStats::bump(&self.link.stats.rejected);
        tracing::debug!("serve: stream {}: {code}: {message}", self.id);
        self.link.send(&ServerMessage::error(code, message, t));
        None
    }

    fn control(&mut self, text: &str) {
        match parse_control(text) {
            Ok(Control::Reset) => self.reset_next = true,
            Err(e) => {
                self.reject("bad_message", e.0, None);
            }
        }
    }

    /// The job of a frame message, or None (refused: the client is told why).
    async fn frame(&mut self, bytes: Bytes) -> Option<Job> {
        let received = Instant::now();
        StreamStats::bump(&self.link.stats.received);
        if !self.limit.allow(received) {
            StreamStats::bump(&self.link.stats.rate_limited);
            if self
                .last_rate_error
                .is_none_or(|at| received.duration_since(at) >= Duration::from_secs(1))
            {
                self.last_rate_error = Some(received);
                self.link.send(&ServerMessage::error(
                    "rate_limited",
                    "more frames a second than the server's --max-fps: frames refused",
                    None,
                ));
            }
            return None;
        }
        let m = match parse_frame(&bytes) {
            Ok(m) => m,
            Err(e) => return self.reject("bad_message", e.0, None),
        };
        if let Some((t, index)) = self.last {
            if m.t <= t {
                let why = format!("t = {} is not after the previous frame's t = {t}", m.t);
                return self.reject("out_of_order", why, Some(m.t));
            }
            if let Some(i) = m.index.filter(|&i| i <= index) {
                let why = format!("index {i} is not after the previous frame's {index}");
                return self.reject("out_of_order", why, Some(m.t));
            }
        }
        let FrameMessage {
            t,
            index,
            reset,
            hand,
            image,
        } = m;
        let max_side = self.max_side;
        let decoded = tokio::task::spawn_blocking(move || decode(&image, max_side)).await;
        let image = match decoded {
            Ok(Ok(image)) => image,
            Ok(Err(e)) => return self.reject("bad_image", e, Some(t)),
            Err(e) => return self.reject("bad_image", format!("decoding failed: {e}"), Some(t)),
        };
        let index = index.unwrap_or(self.accepted);
        self.accepted += 1;
        self.last = Some((t, index));
        let landmarks = match hand {
            HandField::Detect => LandmarkInput::Detect,
            HandField::NoHand => LandmarkInput::Given(None),
            HandField::Given(h) => LandmarkInput::Given(Some(*h)),
        };
        Some(Job {
            stream: self.id,
            frame: Frame {
                image,
                landmarks,
                index: Some(index),
            },
            t,
            index,
            reset: reset || std::mem::take(&mut self.reset_next),
            received,
        })
    }
}

/// A JPEG or PNG, its sides at most `max_side`.
fn decode(bytes: &[u8], max_side: u32) -> Result<DynamicImage, String> {
    let reader = image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| format!("image: {e}"))?;
    match reader.format() {
        Some(image::ImageFormat::Jpeg | image::ImageFormat::Png) => {}
        _ => return Err("image: not a JPEG or PNG".into()),
    }
    let mut reader = reader;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(max_side);
    limits.max_image_height = Some(max_side);
    reader.limits(limits);
    reader.decode().map_err(|e| format!("image: {e}"))
}
