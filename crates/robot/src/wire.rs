//! The line-based interfaces of a UR controller: the URScript sender (secondary port 30002 /
//! real-time port 30003) and the Dashboard client (29999), each with timeouts and a reconnect.

use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::Duration;

use crate::script::Command;

/// A socket failure on a line interface.
#[derive(Debug, thiserror::Error)]
#[error("{what} at {addr}: {source}")]
pub struct WireError {
    /// Which interface.
    pub what: &'static str,
    /// Where.
    pub addr: String,
    /// Why.
    pub source: std::io::Error,
}

fn resolve(host: &str, port: u16, what: &'static str) -> Result<SocketAddr, WireError> {
    let addr = format!("{host}:{port}");
    let err = |source| WireError {
        what,
        addr: addr.clone(),
        source,
    };
    addr.to_socket_addrs()
        .map_err(err)?
        .next()
        .ok_or_else(|| err(std::io::Error::other("no address")))
}

fn open(addr: SocketAddr, timeout: Duration) -> std::io::Result<TcpStream> {
    let s = TcpStream::connect_timeout(&addr, timeout)?;
    s.set_read_timeout(Some(timeout))?;
    s.set_write_timeout(Some(timeout))?;
    s.set_nodelay(true)?;
    Ok(s)
}

/// Sends URScript lines to the secondary or real-time interface.
pub struct ScriptSender {
    addr: SocketAddr,
    timeout: Duration,
    stream: Option<TcpStream>,
}

impl ScriptSender {
    /// Connects to `host:port` (30002 secondary, 30003 real-time).
    pub fn connect(host: &str, port: u16, timeout: Duration) -> Result<ScriptSender, WireError> {
        let addr = resolve(host, port, "URScript interface")?;
        let stream = open(addr, timeout).map_err(|source| WireError {
            what: "URScript interface",
            addr: addr.to_string(),
            source,
        })?;
        Ok(ScriptSender {
            addr,
            timeout,
            stream: Some(stream),
        })
    }

    /// Sends one command as one line; on a broken link it reconnects once and sends again.
    pub fn send(&mut self, cmd: &Command) -> Result<(), WireError> {
        let line = format!("{cmd}\n");
        tracing::debug!("URScript: {}", line.trim_end());
        if let Some(s) = self.stream.as_mut()
            && drain_and_write(s, line.as_bytes()).is_ok()
        {
            return Ok(());
        }
        tracing::warn!("URScript: link to {} lost, reconnecting", self.addr);
        self.stream = None;
        let err = |source| WireError {
            what: "URScript interface",
            addr: self.addr.to_string(),
            source,
        };
        let mut s = open(self.addr, self.timeout).map_err(err)?;
        drain_and_write(&mut s, line.as_bytes()).map_err(err)?;
        self.stream = Some(s);
        Ok(())
    }
}

/// Discards what the controller sent (the secondary port streams its state) and writes `bytes`.
fn drain_and_write(s: &mut TcpStream, bytes: &[u8]) -> std::io::Result<()> {
    s.set_nonblocking(true)?;
    let mut sink = [0u8; 4096];
    let drained = loop {
        match s.read(&mut sink) {
            Ok(0) => {
                break Err(std::io::Error::new(
                    ErrorKind::UnexpectedEof,
                    "closed by the controller",
                ));
            }
            Ok(_) => continue,
            Err(e) if e.kind() == ErrorKind::WouldBlock => break Ok(()),
            Err(e) => break Err(e),
        }
    };
    s.set_nonblocking(false)?;
    drained?;
    s.write_all(bytes)
}

/// The Dashboard server client: one line out, one line back.
pub struct DashboardClient {
    addr: SocketAddr,
    timeout: Duration,
    reader: BufReader<TcpStream>,
}

impl DashboardClient {
    /// Connects to `host:port` (29999) and reads the greeting.
    pub fn connect(host: &str, port: u16, timeout: Duration) -> Result<DashboardClient, WireError> {
        let addr = resolve(host, port, "Dashboard server")?;
        let mut c = DashboardClient {
            addr,
            timeout,
            reader: BufReader::new(Self::open(addr, timeout)?),
        };
        c.read_line()?;
        Ok(c)
    }

    fn open(addr: SocketAddr, timeout: Duration) -> Result<TcpStream, WireError> {
        open(addr, timeout).map_err(|source| WireError {
            what: "Dashboard server",
            addr: addr.to_string(),
            source,
        })
    }

    fn read_line(&mut self) -> Result<String, WireError> {
        let mut line = String::new();
        let n = self
            .reader
            .read_line(&mut line)
            .map_err(|source| self.err(source))?;
        if n == 0 {
            return Err(self.err(std::io::Error::new(
                ErrorKind::UnexpectedEof,
                "closed by the controller",
            )));
        }
        Ok(line.trim_end().to_string())
    }

    fn err(&self, source: std::io::Error) -> WireError {
        WireError {
            what: "Dashboard server",
            addr: self.addr.to_string(),
            source,
        }
    }

    /// Sends `command` and returns the reply line; reconnects once on a broken link.
    pub fn command(&mut self, command: &str) -> Result<String, WireError> {
        let line = format!("{command}\n");
        let first = self
            .reader
            .get_mut()
            .write_all(line.as_bytes())
            .map_err(|e| self.err(e))
            .and_then(|_| self.read_line());
        match first {
            Ok(r) => Ok(r),
            Err(e) => {
                tracing::warn!("{e}; reconnecting");
                self.reader = BufReader::new(Self::open(self.addr, self.timeout)?);
                self.read_line()?;
                self.reader
                    .get_mut()
                    .write_all(line.as_bytes())
                    .map_err(|e| self.err(e))?;
                self.read_line()
            }
        }
    }

    /// `robotmode`: e.g. `Robotmode: RUNNING`.
    pub fn robot_mode(&mut self) -> Result<String, WireError> {
        self.command("robotmode")
    }

    /// `safetystatus`: e.g. `Safetystatus: NORMAL`.
    pub fn safety_status(&mut self) -> Result<String, WireError> {
        self.command("safetystatus")
    }

    /// `play`.
    pub fn play(&mut self) -> Result<String, WireError> {
        self.command("play")
    }

    /// `stop`.
    pub fn stop(&mut self) -> Result<String, WireError> {
        self.command("stop")
    }
}
