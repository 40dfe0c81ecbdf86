//! Per-stream counters, shared by a connection's task and the predictor's worker, and the report
//! the server gives when it stops.

use std::sync::atomic::{AtomicU64, Ordering};

use serde::Serialize;

use crate::protocol::Drops;

/// What happened to one stream's frames so far.
#[derive(Debug, Default)]
pub struct StreamStats {
    /// Frame messages received.
    pub received: AtomicU64,
    /// Frames predicted.
    pub predicted: AtomicU64,
    /// Frames replaced by a newer one while the stream was busy.
    pub replaced: AtomicU64,
    /// Frames refused by the rate limit.
    pub rate_limited: AtomicU64,
    /// Frames refused as malformed, undecodable or out of order.
    pub rejected: AtomicU64,
    /// Server messages dropped because the client did not read them.
    pub unsent: AtomicU64,
}

impl StreamStats {
    /// Adds one to a counter.
    pub fn bump(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// The drops as the protocol reports them.
    pub fn drops(&self) -> Drops {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        Drops {
            replaced: get(&self.replaced),
            rate_limited: get(&self.rate_limited),
            rejected: get(&self.rejected),
            unsent: get(&self.unsent),
        }
    }
}

/// One stream's figures when the server stopped.
#[derive(Debug, Clone, Serialize)]
pub struct StreamReport {
    /// The stream's number.
    pub stream: u64,
    /// The client's address.
    pub peer: String,
    /// Frame messages received.
    pub received: u64,
    /// Frames predicted.
    pub predicted: u64,
    /// Its drops.
    pub drops: Drops,
}

impl StreamReport {
    /// The report of `stats`.
    pub fn new(stream: u64, peer: String, stats: &StreamStats) -> Self {
        Self {
            stream,
            peer,
            received: stats.received.load(Ordering::Relaxed),
            predicted: stats.predicted.load(Ordering::Relaxed),
            drops: stats.drops(),
        }
    }
}

/// Every stream the server has had, in the order they opened.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Report {
    /// The streams.
    pub streams: Vec<StreamReport>,
}
