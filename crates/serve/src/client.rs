//! A blocking client of `egopat3d serve` (tungstenite over a std TCP socket): what the example
//! client, the load bench and the tests stream with.

use std::net::TcpStream;
use std::time::Duration;

use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::{self, Message, WebSocket};

use crate::protocol::ServerMessage;

/// Why the client failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The URL is not `ws://HOST:PORT/PATH`.
    #[error("{url}: not a ws://HOST:PORT/... URL")]
    Url {
        /// The URL.
        url: String,
    },
    /// The TCP connection.
    #[error("{url}: {source}")]
    Connect {
        /// The URL.
        url: String,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// The WebSocket (handshake refusals carry the server's status and reason).
    #[error("{0}")]
    WebSocket(String),
    /// The server closed the stream.
    #[error("the server closed the stream: {0}")]
    Closed(String),
    /// The socket (a read timeout among them).
    #[error("socket: {0}")]
    Io(std::io::Error),
    /// A message that is not the protocol's.
    #[error("a server message that is not the protocol's: {0}")]
    Protocol(String),
}

/// One stream to the server.
pub struct Client {
    ws: WebSocket<TcpStream>,
}

impl Client {
    /// Opens `url` (e.g. `ws://127.0.0.1:8765/stream?robot=1`) with `token` as a bearer token;
    /// returns the client and the server's `hello`.
    pub fn connect(url: &str, token: Option<&str>) -> Result<(Client, ServerMessage), ClientError> {
        let bad_url = || ClientError::Url { url: url.into() };
        let rest = url.strip_prefix("ws://").ok_or_else(bad_url)?;
        let host = rest
            .split('/')
            .next()
            .filter(|h| !h.is_empty())
            .ok_or_else(bad_url)?;
        let tcp = TcpStream::connect(host).map_err(|source| ClientError::Connect {
            url: url.into(),
            source,
        })?;
        let _ = tcp.set_nodelay(true);
        let mut request = url.into_client_request().map_err(|_| bad_url())?;
        if let Some(token) = token {
            let value = HeaderValue::from_str(&format!("Bearer {token}"))
                .map_err(|e| ClientError::WebSocket(format!("token: {e}")))?;
            request.headers_mut().insert("authorization", value);
        }
        let (ws, _) = tungstenite::client(request, tcp).map_err(|e| match e {
            tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r)) => {
                let body = r
                    .body()
                    .as_ref()
                    .map(|b| String::from_utf8_lossy(b).into_owned());
                ClientError::WebSocket(format!(
                    "refused: HTTP {}: {}",
                    r.status(),
                    body.unwrap_or_default()
                ))
            }
            e => ClientError::WebSocket(e.to_string()),
        })?;
        let mut client = Client { ws };
        let hello = client.receive()?;
        Ok((client, hello))
    }

    /// Waits at most `timeout` in [`Client::receive`] (None: forever).
    pub fn set_timeout(&mut self, timeout: Option<Duration>) -> Result<(), ClientError> {
        self.ws
            .get_ref()
            .set_read_timeout(timeout)
            .map_err(|e| ClientError::WebSocket(e.to_string()))
    }

    /// Sends a frame message (see [`crate::protocol::encode_frame`]).
    pub fn send_frame(&mut self, message: Vec<u8>) -> Result<(), ClientError> {
        self.send(Message::binary(message))
    }

    /// Sends a control message.
    pub fn send_text(&mut self, text: &str) -> Result<(), ClientError> {
        self.send(Message::text(text))
    }

    /// Sends any message.
    pub fn send(&mut self, message: Message) -> Result<(), ClientError> {
        self.ws
            .send(message)
            .map_err(|e| ClientError::WebSocket(e.to_string()))
    }

    /// The next server message.
    pub fn receive(&mut self) -> Result<ServerMessage, ClientError> {
        loop {
            match self.ws.read() {
                Ok(Message::Text(text)) => {
                    return serde_json::from_str(text.as_str())
                        .map_err(|e| ClientError::Protocol(format!("{e}: {text}")));
                }
                Ok(Message::Close(frame)) => return Err(ClientError::Closed(describe(frame))),
                Ok(_) => continue,
                Err(tungstenite::Error::ConnectionClosed) => {
                    return Err(ClientError::Closed("connection closed".into()));
                }
                Err(tungstenite::Error::Io(e)) => return Err(ClientError::Io(e)),
                Err(e) => return Err(ClientError::WebSocket(e.to_string())),
            }
        }
    }

    /// The next server message if one comes within `timeout`, else None (a message cut by the
    /// timeout is kept and finished by the next call).
    pub fn try_receive(&mut self, timeout: Duration) -> Result<Option<ServerMessage>, ClientError> {
        self.set_timeout(Some(timeout.max(Duration::from_micros(100))))?;
        match self.receive() {
            Ok(m) => Ok(Some(m)),
            Err(ClientError::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    /// Closes the stream.
    pub fn close(mut self) {
        let _ = self.ws.close(None);
        let _ = self.ws.flush();
    }

    /// The socket, to drop it without a close (tests of vanishing clients).
    pub fn into_socket(self) -> TcpStream {
        self.ws.into_inner()
    }
}

/// A close frame as text: its code and reason.
fn describe(frame: Option<CloseFrame>) -> String {
    match frame {
        Some(f) => format!("{} ({})", u16::from(f.code), f.reason),
        None => "no reason".into(),
    }
}
