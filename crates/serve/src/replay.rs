//! `egopat3d replay`: reads an MCAP recording (the view's, or any) and, with a Foxglove server,
//! plays its messages back on their own channels and schemas at their recorded pace. A
//! recording cut off (a killed run: no summary, a torn last chunk) plays up to the cut, which
//! is reported.

use std::collections::hash_map::Entry;
use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use serde::Serialize;

use crate::error::ServeError;
use crate::view::foxglove_server;

/// How to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// A Foxglove WebSocket server on this address (None: only read and summarize).
    pub foxglove: Option<SocketAddr>,
    /// Times the recorded pace (2: twice as fast).
    pub speed: f64,
    /// Play the recording this many times (with a server; 0: until the process is stopped).
    pub times: u64,
}

/// One channel of a recording.
#[derive(Debug, Clone, Serialize)]
pub struct TopicSummary {
    /// Its topic.
    pub topic: String,
    /// Its schema's name (None: schemaless).
    pub schema: Option<String>,
    /// Its message encoding.
    pub encoding: String,
    /// Messages read.
    pub messages: u64,
    /// The first and last log times (ns).
    pub first_ns: u64,
    /// See `first_ns`.
    pub last_ns: u64,
}

/// What a replay read.
#[derive(Debug, Clone, Serialize)]
pub struct ReplaySummary {
    /// The channels, by topic.
    pub topics: Vec<TopicSummary>,
    /// Messages read (each pass counted once).
    pub messages: u64,
    /// Why the file ended early, when it did (a cut-off recording).
    pub cut_off: Option<String>,
}

/// Replays `path`; `started` gets the Foxglove server's port once it listens.
pub fn replay(
    path: &Path,
    options: &ReplayOptions,
    started: impl FnOnce(Option<u16>),
) -> Result<ReplaySummary, ServeError> {
    let bad = |message: String| ServeError::Options {
        flag: "replay".into(),
        message: format!("{}: {message}", path.display()),
    };
    if !(options.speed.is_finite() && options.speed > 0.0) {
        return Err(ServeError::Options {
            flag: "--speed".into(),
            message: format!("{} is not a positive factor", options.speed),
        });
    }
    let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let ctx = Context::new();
    let server = options
        .foxglove
        .map(|addr| foxglove_server(&ctx, addr, "egopat3d replay"))
        .transpose()?;
    started(server.as_ref().map(|s| s.port()));
    let passes = match (&server, options.times) {
        (None, _) => 1,
        (Some(_), 0) => u64::MAX,
        (Some(_), n) => n,
    };
    let mut channels: HashMap<u16, Arc<RawChannel>> = HashMap::new();
    let mut summary = None;
    for _ in 0..passes {
        let pass =
            play(&bytes, &ctx, &mut channels, server.is_some(), options.speed).map_err(&bad)?;
        if let Some(cut) = &pass.cut_off {
            tracing::warn!(
                "{}: cut off after {} messages: {cut}",
                path.display(),
                pass.messages
            );
        }
        summary = Some(pass);
    }
    if let Some(server) = server {
        server.stop().wait_blocking();
    }
    summary.ok_or_else(|| bad("nothing was played".into()))
}

/// One pass over the file.
fn play(
    bytes: &[u8],
    ctx: &Arc<Context>,
    channels: &mut HashMap<u16, Arc<RawChannel>>,
    publish: bool,
    speed: f64,
) -> Result<ReplaySummary, String> {
    let stream =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|e| format!("not an MCAP recording: {e}"))?;
    let mut topics: BTreeMap<String, TopicSummary> = BTreeMap::new();
    let (mut messages, mut cut_off) = (0u64, None);
    let (started, mut first) = (Instant::now(), None);
    for message in stream {
        let message = match message {
            Ok(m) => m,
            Err(e) if messages == 0 => return Err(format!("no message could be read: {e}")),
            Err(e) => {
                cut_off = Some(e.to_string());
                break;
            }
        };
        messages += 1;
        let c = &message.channel;
        let topic = topics
            .entry(c.topic.clone())
            .or_insert_with(|| TopicSummary {
                topic: c.topic.clone(),
                schema: c.schema.as_ref().map(|s| s.name.clone()),
                encoding: c.message_encoding.clone(),
                messages: 0,
                first_ns: message.log_time,
                last_ns: message.log_time,
            });
        topic.messages += 1;
        topic.first_ns = topic.first_ns.min(message.log_time);
        topic.last_ns = topic.last_ns.max(message.log_time);
        if !publish {
            continue;
        }
        let t0 = *first.get_or_insert(message.log_time);
        let due = started
            + Duration::from_secs_f64(message.log_time.saturating_sub(t0) as f64 / 1e9 / speed);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let channel = match channels.entry(c.id) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(e) => {
                let mut builder = ChannelBuilder::new(&c.topic)
                    .message_encoding(&c.message_encoding)
                    .context(ctx);
                if let Some(s) = &c.schema {
                    builder = builder.schema(Schema::new(&s.name, &s.encoding, s.data.to_vec()));
                }
                e.insert(
                    builder
                        .build_raw()
                        .map_err(|e| format!("channel {}: {e}", c.topic))?,
                )
            }
        };
        channel.log_with_meta(
            &message.data,
            PartialMetadata {
                log_time: Some(message.log_time),
            },
        );
    }
    Ok(ReplaySummary {
        topics: topics.into_values().collect(),
        messages,
        cut_off,
    })
}
