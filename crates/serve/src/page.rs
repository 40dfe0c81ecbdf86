//! The browser page on the server's own port: `GET /` (a self-contained page, nothing fetched
//! from elsewhere) and `GET /state.json` (the [`Board`]), plain HTTP/1.1, one request per
//! connection. A request that asks for a WebSocket upgrade is left to the stream handshake.

use std::time::Duration;

use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;

use crate::board::Board;

/// The page.
const PAGE: &str = include_str!("page.html");

/// Longest request head read.
const MAX_HEAD: usize = 8 * 1024;

/// A request's first line and whether it asks for a WebSocket.
pub struct Head {
    /// `GET`, `POST`, …
    pub method: String,
    /// The path without the query.
    pub path: String,
    /// The query (after `?`), or empty.
    pub query: String,
    /// An `Upgrade: websocket` header is present.
    pub upgrade: bool,
    /// Bytes of the head, up to and including the blank line.
    pub len: usize,
}

/// Peeks at the request head without consuming it (None: not HTTP, too long, or too slow).
pub async fn peek_head(tcp: &TcpStream, timeout: Duration) -> Option<Head> {
    let mut buf = vec![0u8; MAX_HEAD];
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        let n = tokio::time::timeout_at(deadline, tcp.peek(&mut buf))
            .await
            .ok()?
            .ok()?;
        if n == 0 {
            return None;
        }
        if let Some(end) = buf[..n].windows(4).position(|w| w == b"\r\n\r\n") {
            return parse_head(&buf[..end + 4]);
        }
        if n == MAX_HEAD {
            return None;
        }
        // the rest of the head is on its way
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

fn parse_head(bytes: &[u8]) -> Option<Head> {
    let text = std::str::from_utf8(bytes).ok()?;
    let mut lines = text.split("\r\n");
    let mut first = lines.next()?.split(' ');
    let method = first.next()?.to_string();
    let target = first.next()?;
    let (path, query) = target.split_once('?').unwrap_or((target, ""));
    let upgrade = lines.any(|l| {
        l.split_once(':').is_some_and(|(k, v)| {
            k.trim().eq_ignore_ascii_case("upgrade") && v.trim().eq_ignore_ascii_case("websocket")
        })
    });
    Some(Head {
        method,
        path: path.to_string(),
        query: query.to_string(),
        upgrade,
        len: bytes.len(),
    })
}

/// Answers one plain HTTP request (`authorized`: the token check passed) and closes.
pub async fn answer(mut tcp: TcpStream, head: Head, board: Option<&Board>, authorized: bool) {
    // consume the head that was only peeked at
    let mut head_bytes = vec![0u8; head.len];
    if tokio::io::AsyncReadExt::read_exact(&mut tcp, &mut head_bytes)
        .await
        .is_err()
    {
        return;
    }
    let (status, kind, body) = match (head.method.as_str(), head.path.as_str(), board) {
        (_, _, None) => (
            "404 Not Found",
            "text/plain",
            "this server has no page (streams open at /stream)".to_string(),
        ),
        ("GET", "/" | "/state.json", Some(_)) if !authorized => (
            "401 Unauthorized",
            "text/plain",
            "a wrong or missing token (add ?token=T)".to_string(),
        ),
        ("GET", "/", Some(_)) => ("200 OK", "text/html; charset=utf-8", PAGE.to_string()),
        ("GET", "/state.json", Some(b)) => ("200 OK", "application/json", b.to_json()),
        ("GET", _, Some(_)) => (
            "404 Not Found",
            "text/plain",
            "the page is at /, its data at /state.json, streams at /stream".to_string(),
        ),
        _ => (
            "405 Method Not Allowed",
            "text/plain",
            "only GET".to_string(),
        ),
    };
    let response = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let _ = tcp.write_all(response.as_bytes()).await;
    let _ = tcp.write_all(body.as_bytes()).await;
    let _ = tcp.shutdown().await;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heads_are_parsed() {
        let h = parse_head(b"GET /state.json?token=a HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
        assert_eq!((h.method.as_str(), h.path.as_str()), ("GET", "/state.json"));
        assert_eq!((h.query.as_str(), h.upgrade), ("token=a", false));
        let h = parse_head(b"GET /stream HTTP/1.1\r\nUPGRADE:  WebSocket\r\n\r\n").unwrap();
        assert!(h.upgrade);
        assert!(parse_head(b"\xff\xfe\r\n\r\n").is_none());
    }
}
