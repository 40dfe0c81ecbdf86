//! An RTDE client: protocol version 2, the controller's version, a typed output recipe at up to
//! 500 Hz, start and pause, data packages decoded by the recipe; timeouts on the socket and a
//! reconnect that repeats the whole handshake.

use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::Duration;

use super::codec::{self, CodecError, Package, Side, Value, VarType};
use crate::sim::RobotState;

/// The variables of [`RobotState`], the recipe of [`RtdeClient::receive_state`].
pub const STATE_VARIABLES: [&str; 10] = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "target_q",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "speed_scaling",
];

/// What went wrong talking RTDE.
#[derive(Debug, thiserror::Error)]
pub enum RtdeError {
    /// No connection could be made.
    #[error("RTDE: cannot connect to {addr}: {source}")]
    Connect {
        /// Where.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// A malformed package or a socket failure (a dropped link, a timeout).
    #[error(transparent)]
    Codec(#[from] CodecError),
    /// The controller refused the protocol version, the setup, start or pause.
    #[error("RTDE: the controller refused {0}")]
    Refused(String),
    /// The controller does not know these output variables.
    #[error("RTDE: the controller answered NOT_FOUND for {0:?}")]
    NotFound(Vec<String>),
    /// A reply that does not fit the request.
    #[error("RTDE: {0}")]
    Protocol(String),
}

/// A connected RTDE client.
pub struct RtdeClient {
    stream: TcpStream,
    addr: SocketAddr,
    timeout: Duration,
    version: [u32; 4],
    /// The output recipe: (id, frequency, names, types).
    outputs: Option<(u8, f64, Vec<String>, Vec<VarType>)>,
    started: bool,
    /// Text messages received, not yet taken.
    messages: Vec<String>,
}

impl RtdeClient {
    /// Connects to `host:port`, negotiates protocol version 2 and reads the controller version;
    /// every read and write then times out after `timeout`.
    pub fn connect(host: &str, port: u16, timeout: Duration) -> Result<RtdeClient, RtdeError> {
        let name = format!("{host}:{port}");
        let connect_err = |source| RtdeError::Connect {
            addr: name.clone(),
            source,
        };
        let addr = name
            .to_socket_addrs()
            .map_err(connect_err)?
            .next()
            .ok_or_else(|| connect_err(std::io::Error::other("no address")))?;
        let stream = open(addr, timeout).map_err(connect_err)?;
        let mut c = RtdeClient {
            stream,
            addr,
            timeout,
            version: [0; 4],
            outputs: None,
            started: false,
            messages: Vec::new(),
        };
        c.handshake()?;
        Ok(c)
    }

    fn handshake(&mut self) -> Result<(), RtdeError> {
        match self.request(Package::RequestProtocolVersion(codec::PROTOCOL_VERSION))? {
            Package::ProtocolVersionReply(true) => {}
            Package::ProtocolVersionReply(false) => {
                return Err(RtdeError::Refused("protocol version 2".into()));
            }
            other => return Err(unexpected("V", &other)),
        }
        match self.request(Package::GetUrcontrolVersion)? {
            Package::UrcontrolVersion(v) => self.version = v,
            other => return Err(unexpected("v", &other)),
        }
        Ok(())
    }

    /// The controller's version: major, minor, bugfix, build.
    pub fn controller_version(&self) -> [u32; 4] {
        self.version
    }

    /// Sends `p` and returns the controller's next package other than a text message (those
    /// are logged).
    fn request(&mut self, p: Package) -> Result<Package, RtdeError> {
        use std::io::Write;
        self.stream.write_all(&p.encode()).map_err(CodecError::Io)?;
        self.next_reply()
    }

    fn next_reply(&mut self) -> Result<Package, RtdeError> {
        loop {
            match codec::read(&mut self.stream, Side::Controller)? {
                Package::Text {
                    message,
                    source,
                    level,
                } => {
                    tracing::info!("RTDE text from {source} (level {level}): {message}");
                    self.messages.push(message);
                }
                p => return Ok(p),
            }
        }
    }

    /// The controller's text messages received so far (logged as they came), emptied.
    pub fn take_messages(&mut self) -> Vec<String> {
        std::mem::take(&mut self.messages)
    }

    /// Sets up the output recipe: `names` at `frequency` Hz. Names the controller does not know
    /// are an error naming them.
    pub fn setup_outputs(&mut self, names: &[&str], frequency: f64) -> Result<(), RtdeError> {
        if !(frequency > 0.0 && frequency <= 500.0) {
            return Err(RtdeError::Protocol(format!(
                "output frequency {frequency} Hz outside (0, 500]"
            )));
        }
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        let reply = self.request(Package::SetupOutputs {
            frequency,
            names: names.clone(),
        })?;
        let Package::SetupReply {
            kind: codec::SETUP_OUTPUTS,
            recipe_id,
            types,
        } = reply
        else {
            return Err(unexpected("O", &reply));
        };
        if types.len() != names.len() {
            return Err(RtdeError::Protocol(format!(
                "{} types for {} outputs",
                types.len(),
                names.len()
            )));
        }
        let missing: Vec<String> = names
            .iter()
            .zip(&types)
            .filter(|(_, t)| t.as_str() == "NOT_FOUND")
            .map(|(n, _)| n.clone())
            .collect();
        if !missing.is_empty() {
            return Err(RtdeError::NotFound(missing));
        }
        let types = types
            .iter()
            .map(|t| VarType::parse(t).ok_or_else(|| CodecError::UnknownVarType(t.clone())))
            .collect::<Result<Vec<_>, _>>()?;
        self.outputs = Some((recipe_id, frequency, names, types));
        Ok(())
    }

    /// Sets up an input recipe of `names`; returns its id for [`RtdeClient::send_inputs`].
    /// Names the controller does not know, or another client holds, are an error naming them.
    pub fn setup_inputs(&mut self, names: &[&str]) -> Result<(u8, Vec<VarType>), RtdeError> {
        let reply = self.request(Package::SetupInputs(
            names.iter().map(|s| s.to_string()).collect(),
        ))?;
        let Package::SetupReply {
            kind: codec::SETUP_INPUTS,
            recipe_id,
            types,
        } = reply
        else {
            return Err(unexpected("I", &reply));
        };
        let refused: Vec<String> = names
            .iter()
            .zip(&types)
            .filter(|(_, t)| VarType::parse(t).is_none())
            .map(|(n, t)| format!("{n} ({t})"))
            .collect();
        if !refused.is_empty() || types.len() != names.len() || recipe_id == 0 {
            return Err(RtdeError::NotFound(refused));
        }
        Ok((
            recipe_id,
            types.iter().filter_map(|t| VarType::parse(t)).collect(),
        ))
    }

    /// Sends one data package of input recipe `recipe_id` (values in its order).
    pub fn send_inputs(&mut self, recipe_id: u8, values: &[Value]) -> Result<(), RtdeError> {
        use std::io::Write;
        let p = Package::Data {
            recipe_id,
            payload: codec::pack(values),
        };
        self.stream.write_all(&p.encode()).map_err(CodecError::Io)?;
        Ok(())
    }

    /// Starts the data stream.
    pub fn start(&mut self) -> Result<(), RtdeError> {
        match self.request(Package::Start)? {
            Package::Accepted {
                kind: codec::START,
                ok: true,
            } => {
                self.started = true;
                Ok(())
            }
            Package::Accepted {
                kind: codec::START,
                ok: false,
            } => Err(RtdeError::Refused("start".into())),
            other => Err(unexpected("S", &other)),
        }
    }

    /// Pauses the data stream (data packages already on their way are skipped).
    pub fn pause(&mut self) -> Result<(), RtdeError> {
        use std::io::Write;
        self.stream
            .write_all(&Package::Pause.encode())
            .map_err(CodecError::Io)?;
        loop {
            match self.next_reply()? {
                Package::Data { .. } => continue,
                Package::Accepted {
                    kind: codec::PAUSE,
                    ok,
                } => {
                    self.started = !ok;
                    return if ok {
                        Ok(())
                    } else {
                        Err(RtdeError::Refused("pause".into()))
                    };
                }
                other => return Err(unexpected("P", &other)),
            }
        }
    }

    /// The next data package of the output recipe, as values in recipe order.
    pub fn receive(&mut self) -> Result<Vec<Value>, RtdeError> {
        let Some((id, _, _, types)) = &self.outputs else {
            return Err(RtdeError::Protocol("receive before setup_outputs".into()));
        };
        let (id, types) = (*id, types.clone());
        match self.next_reply()? {
            Package::Data { recipe_id, payload } if recipe_id == id => {
                Ok(codec::unpack(&types, &payload)?)
            }
            other => Err(unexpected("U", &other)),
        }
    }

    /// The next state, with the recipe [`STATE_VARIABLES`].
    pub fn receive_state(&mut self) -> Result<RobotState, RtdeError> {
        let names_ok = self
            .outputs
            .as_ref()
            .is_some_and(|(_, _, n, _)| n.iter().map(String::as_str).eq(STATE_VARIABLES));
        if !names_ok {
            return Err(RtdeError::Protocol(
                "receive_state needs the STATE_VARIABLES recipe".into(),
            ));
        }
        state_of(&self.receive()?)
    }

    /// Drops the connection and repeats the handshake, the output setup and start.
    pub fn reconnect(&mut self) -> Result<(), RtdeError> {
        tracing::warn!("RTDE: reconnecting to {}", self.addr);
        self.stream = open(self.addr, self.timeout).map_err(|source| RtdeError::Connect {
            addr: self.addr.to_string(),
            source,
        })?;
        self.handshake()?;
        if let Some((_, f, names, _)) = self.outputs.take() {
            let names: Vec<&str> = names.iter().map(String::as_str).collect();
            self.setup_outputs(&names, f)?;
        }
        if self.started {
            self.start()?;
        }
        Ok(())
    }
}

fn open(addr: SocketAddr, timeout: Duration) -> std::io::Result<TcpStream> {
    let s = TcpStream::connect_timeout(&addr, timeout)?;
    s.set_read_timeout(Some(timeout))?;
    s.set_write_timeout(Some(timeout))?;
    s.set_nodelay(true)?;
    Ok(s)
}

fn unexpected(wanted: &str, got: &Package) -> RtdeError {
    RtdeError::Protocol(format!(
        "expected a {wanted:?} reply, got {:?} package",
        got.kind() as char
    ))
}

/// The [`RobotState`] of values in the order of [`STATE_VARIABLES`].
pub fn state_of(v: &[Value]) -> Result<RobotState, RtdeError> {
    let wrong =
        |i: usize| RtdeError::Protocol(format!("{} has the wrong type", STATE_VARIABLES[i]));
    let f = |i: usize| match v.get(i) {
        Some(Value::Double(x)) => Ok(*x),
        _ => Err(wrong(i)),
    };
    let v6 = |i: usize| match v.get(i) {
        Some(Value::Vector6d(x)) => Ok(*x),
        _ => Err(wrong(i)),
    };
    let i32_ = |i: usize| match v.get(i) {
        Some(Value::Int32(x)) => Ok(*x),
        _ => Err(wrong(i)),
    };
    Ok(RobotState {
        timestamp: f(0)?,
        actual_q: v6(1)?,
        actual_qd: v6(2)?,
        actual_tcp_pose: v6(3)?,
        actual_tcp_speed: v6(4)?,
        target_q: v6(5)?,
        robot_mode: i32_(6)?,
        safety_mode: i32_(7)?,
        runtime_state: match v.get(8) {
            Some(Value::Uint32(x)) => *x,
            _ => return Err(wrong(8)),
        },
        speed_scaling: f(9)?,
    })
}
