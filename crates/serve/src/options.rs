//! How the server runs: its address and token, the per-client limits, and the checks that hold
//! them (a constant-time token comparison, a token-bucket rate limit).

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use subtle::ConstantTimeEq;

use crate::error::ServeError;

/// The server's settings.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// Address to bind (loopback by default; any other needs a token).
    pub listen: SocketAddr,
    /// The token clients must present (`Authorization: Bearer T` or `?token=T`).
    pub token: Option<String>,
    /// Longest message accepted, bytes (a longer one closes the connection with 1009).
    pub max_message_bytes: usize,
    /// Frames per second a client may send (a one-second burst); more are refused and counted.
    pub max_fps: f64,
    /// A connection without any message for this long is closed.
    pub idle_timeout: Duration,
    /// Most streams at once; a further client is refused at the handshake (503).
    pub max_streams: usize,
    /// Server messages waiting for a client that does not read; more are dropped and counted.
    pub outbox: usize,
    /// Largest image side accepted, pixels (decompression bombs are refused).
    pub max_image_side: u32,
}

impl Default for ServeOptions {
    fn default() -> Self {
        Self {
            listen: SocketAddr::from(([127, 0, 0, 1], 8765)),
            token: None,
            max_message_bytes: 16 << 20,
            max_fps: 60.0,
            idle_timeout: Duration::from_secs(30),
            max_streams: 32,
            outbox: 64,
            max_image_side: 8192,
        }
    }
}

impl ServeOptions {
    /// Refuses settings that cannot work, naming the flag: an address other than loopback
    /// without a token (the server can drive a robot), zero limits, an empty token.
    pub fn validate(&self) -> Result<(), ServeError> {
        let bad = |flag: &str, message: String| {
            Err(ServeError::Options {
                flag: flag.into(),
                message,
            })
        };
        match &self.token {
            Some(t) if t.is_empty() => return bad("--token", "an empty token".into()),
            None if !self.listen.ip().is_loopback() => {
                return bad(
                    "--listen",
                    format!(
                        "{} is not a loopback address: give --token (the server can drive a robot)",
                        self.listen
                    ),
                );
            }
            _ => {}
        }
        if !(self.max_fps.is_finite() && self.max_fps > 0.0) {
            return bad("--max-fps", format!("{}: must be above 0", self.max_fps));
        }
        if self.max_message_bytes < 1024 {
            return bad(
                "--max-message-bytes",
                format!("{}: must be at least 1024", self.max_message_bytes),
            );
        }
        if self.idle_timeout.is_zero() {
            return bad("--idle-timeout", "must be above 0".into());
        }
        if self.max_streams == 0 || self.outbox == 0 {
            return bad("--max-streams", "must be at least 1".into());
        }
        Ok(())
    }

    /// Whether a presented token is this server's (compared in constant time); true when the
    /// server has none.
    pub fn authorized(&self, presented: Option<&str>) -> bool {
        match (&self.token, presented) {
            (None, _) => true,
            (Some(_), None) => false,
            (Some(want), Some(got)) => bool::from(want.as_bytes().ct_eq(got.as_bytes())),
        }
    }
}

/// A token bucket: `rate` a second, a burst of one second's worth.
#[derive(Debug)]
pub struct RateLimit {
    rate: f64,
    tokens: f64,
    last: Instant,
}

impl RateLimit {
    /// A full bucket.
    pub fn new(rate: f64) -> Self {
        Self {
            rate,
            tokens: rate.max(1.0),
            last: Instant::now(),
        }
    }

    /// Takes a token if one is there.
    pub fn allow(&mut self, now: Instant) -> bool {
        let refill = now.saturating_duration_since(self.last).as_secs_f64() * self.rate;
        self.tokens = (self.tokens + refill).min(self.rate.max(1.0));
        self.last = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_public_address_needs_a_token_and_tokens_compare_exactly() {
        let mut o = ServeOptions {
            listen: "0.0.0.0:9000".parse().unwrap(),
            ..ServeOptions::default()
        };
        let e = o.validate().unwrap_err().to_string();
        assert!(e.contains("--listen") && e.contains("--token"), "{e}");
        o.token = Some("s3cret".into());
        o.validate().unwrap();
        assert!(o.authorized(Some("s3cret")));
        assert!(!o.authorized(Some("s3cre")));
        assert!(!o.authorized(Some("s3cret!")));
        assert!(!o.authorized(None));
        o.token = Some(String::new());
        assert!(
            o.validate()
                .unwrap_err()
                .to_string()
                .contains("empty token")
        );
        let open = ServeOptions::default();
        open.validate().unwrap();
        assert!(open.authorized(None) && open.authorized(Some("anything")));
        let slow = ServeOptions {
            max_fps: 0.0,
            ..ServeOptions::default()
        };
        assert!(
            slow.validate()
                .unwrap_err()
                .to_string()
                .contains("--max-fps")
        );
    }

    #[test]
    fn the_rate_limit_allows_a_burst_then_the_rate() {
        let start = Instant::now();
        let mut r = RateLimit::new(10.0);
        let burst = (0..20).filter(|_| r.allow(start)).count();
        assert_eq!(burst, 10);
        // half a second later: five more
        let later = start + Duration::from_millis(500);
        assert_eq!((0..20).filter(|_| r.allow(later)).count(), 5);
    }
}
