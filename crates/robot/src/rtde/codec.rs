//! RTDE protocol version 2 on the wire, byte for byte as UR's RTDE guide gives it: a
//! big-endian header (uint16 size including the header, uint8 type) and the payload of each
//! package type, in both directions.

use std::io::Read;

/// Size of the header: uint16 size + uint8 type.
pub const HEADER: usize = 3;
/// The protocol version egopat3d speaks.
pub const PROTOCOL_VERSION: u16 = 2;

/// `V`: request protocol version.
pub const REQUEST_PROTOCOL_VERSION: u8 = b'V';
/// `v`: get URControl version.
pub const GET_URCONTROL_VERSION: u8 = b'v';
/// `M`: text message.
pub const TEXT_MESSAGE: u8 = b'M';
/// `U`: data package.
pub const DATA_PACKAGE: u8 = b'U';
/// `O`: control package setup outputs.
pub const SETUP_OUTPUTS: u8 = b'O';
/// `I`: control package setup inputs.
pub const SETUP_INPUTS: u8 = b'I';
/// `S`: control package start.
pub const START: u8 = b'S';
/// `P`: control package pause.
pub const PAUSE: u8 = b'P';

/// A malformed or unexpected package.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    /// The socket failed or closed.
    #[error("RTDE socket: {0}")]
    Io(#[from] std::io::Error),
    /// The header's size is below the header itself.
    #[error("RTDE package size {0} is smaller than its 3-byte header")]
    BadSize(u16),
    /// A type byte RTDE does not define.
    #[error("unknown RTDE package type {0:#04x}")]
    UnknownType(u8),
    /// The payload is shorter or longer than its type needs.
    #[error("RTDE package {kind:?}: {message}")]
    BadPayload {
        /// The package type as a character.
        kind: char,
        /// What is wrong.
        message: String,
    },
    /// A type name RTDE does not define.
    #[error("unknown RTDE variable type {0:?}")]
    UnknownVarType(String),
}

/// The variable types of the RTDE guide.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VarType {
    /// `BOOL`: one byte, 0 or 1.
    Bool,
    /// `UINT8`.
    Uint8,
    /// `UINT32`.
    Uint32,
    /// `UINT64`.
    Uint64,
    /// `INT32`.
    Int32,
    /// `DOUBLE`.
    Double,
    /// `VECTOR3D`.
    Vector3d,
    /// `VECTOR6D`.
    Vector6d,
    /// `VECTOR6INT32`.
    Vector6Int32,
    /// `VECTOR6UINT32`.
    Vector6Uint32,
}

const TYPE_NAMES: [(VarType, &str); 10] = [
    (VarType::Bool, "BOOL"),
    (VarType::Uint8, "UINT8"),
    (VarType::Uint32, "UINT32"),
    (VarType::Uint64, "UINT64"),
    (VarType::Int32, "INT32"),
    (VarType::Double, "DOUBLE"),
    (VarType::Vector3d, "VECTOR3D"),
    (VarType::Vector6d, "VECTOR6D"),
    (VarType::Vector6Int32, "VECTOR6INT32"),
    (VarType::Vector6Uint32, "VECTOR6UINT32"),
];

impl VarType {
    /// The name the setup reply carries.
    pub fn name(self) -> &'static str {
        TYPE_NAMES
            .iter()
            .find(|(t, _)| *t == self)
            .map(|v| v.1)
            .unwrap_or("NOT_FOUND")
    }

    /// The type of a name in a setup reply (`NOT_FOUND` and `IN_USE` are not types).
    pub fn parse(name: &str) -> Option<VarType> {
        TYPE_NAMES.iter().find(|(_, n)| *n == name).map(|v| v.0)
    }

    /// Bytes on the wire.
    pub fn size(self) -> usize {
        match self {
            VarType::Bool | VarType::Uint8 => 1,
            VarType::Uint32 | VarType::Int32 => 4,
            VarType::Uint64 | VarType::Double => 8,
            VarType::Vector3d | VarType::Vector6Int32 | VarType::Vector6Uint32 => 24,
            VarType::Vector6d => 48,
        }
    }
}

/// One value of a data package.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// `BOOL`.
    Bool(bool),
    /// `UINT8`.
    Uint8(u8),
    /// `UINT32`.
    Uint32(u32),
    /// `UINT64`.
    Uint64(u64),
    /// `INT32`.
    Int32(i32),
    /// `DOUBLE`.
    Double(f64),
    /// `VECTOR3D`.
    Vector3d([f64; 3]),
    /// `VECTOR6D`.
    Vector6d([f64; 6]),
    /// `VECTOR6INT32`.
    Vector6Int32([i32; 6]),
    /// `VECTOR6UINT32`.
    Vector6Uint32([u32; 6]),
}

impl Value {
    /// The zero of a type.
    pub fn zero(t: VarType) -> Value {
        match t {
            VarType::Bool => Value::Bool(false),
            VarType::Uint8 => Value::Uint8(0),
            VarType::Uint32 => Value::Uint32(0),
            VarType::Uint64 => Value::Uint64(0),
            VarType::Int32 => Value::Int32(0),
            VarType::Double => Value::Double(0.0),
            VarType::Vector3d => Value::Vector3d([0.0; 3]),
            VarType::Vector6d => Value::Vector6d([0.0; 6]),
            VarType::Vector6Int32 => Value::Vector6Int32([0; 6]),
            VarType::Vector6Uint32 => Value::Vector6Uint32([0; 6]),
        }
    }

    /// Its type.
    pub fn var_type(&self) -> VarType {
        match self {
            Value::Bool(_) => VarType::Bool,
            Value::Uint8(_) => VarType::Uint8,
            Value::Uint32(_) => VarType::Uint32,
            Value::Uint64(_) => VarType::Uint64,
            Value::Int32(_) => VarType::Int32,
            Value::Double(_) => VarType::Double,
            Value::Vector3d(_) => VarType::Vector3d,
            Value::Vector6d(_) => VarType::Vector6d,
            Value::Vector6Int32(_) => VarType::Vector6Int32,
            Value::Vector6Uint32(_) => VarType::Vector6Uint32,
        }
    }

    /// Appends the big-endian bytes.
    pub fn write(&self, out: &mut Vec<u8>) {
        match self {
            Value::Bool(b) => out.push(*b as u8),
            Value::Uint8(v) => out.push(*v),
            Value::Uint32(v) => out.extend(v.to_be_bytes()),
            Value::Uint64(v) => out.extend(v.to_be_bytes()),
            Value::Int32(v) => out.extend(v.to_be_bytes()),
            Value::Double(v) => out.extend(v.to_be_bytes()),
            Value::Vector3d(v) => v.iter().for_each(|x| out.extend(x.to_be_bytes())),
            Value::Vector6d(v) => v.iter().for_each(|x| out.extend(x.to_be_bytes())),
            Value::Vector6Int32(v) => v.iter().for_each(|x| out.extend(x.to_be_bytes())),
            Value::Vector6Uint32(v) => v.iter().for_each(|x| out.extend(x.to_be_bytes())),
        }
    }

    /// Reads a value of type `t` from the front of `bytes` (which must hold `t.size()` bytes).
    fn read(t: VarType, b: &[u8]) -> Value {
        let u32_at = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let u64_at = |i: usize| u64::from_be_bytes(std::array::from_fn(|k| b[i + k]));
        let f64_at = |i: usize| f64::from_bits(u64_at(i));
        match t {
            VarType::Bool => Value::Bool(b[0] != 0),
            VarType::Uint8 => Value::Uint8(b[0]),
            VarType::Uint32 => Value::Uint32(u32_at(0)),
            VarType::Uint64 => Value::Uint64(u64_at(0)),
            VarType::Int32 => Value::Int32(u32_at(0) as i32),
            VarType::Double => Value::Double(f64_at(0)),
            VarType::Vector3d => Value::Vector3d(std::array::from_fn(|k| f64_at(8 * k))),
            VarType::Vector6d => Value::Vector6d(std::array::from_fn(|k| f64_at(8 * k))),
            VarType::Vector6Int32 => {
                Value::Vector6Int32(std::array::from_fn(|k| u32_at(4 * k) as i32))
            }
            VarType::Vector6Uint32 => Value::Vector6Uint32(std::array::from_fn(|k| u32_at(4 * k))),
        }
    }
}

/// Packs values in recipe order.
pub fn pack(values: &[Value]) -> Vec<u8> {
    let mut out = Vec::new();
    values.iter().for_each(|v| v.write(&mut out));
    out
}

/// Unpacks a data package's values (after its recipe id) by the recipe's types.
pub fn unpack(types: &[VarType], bytes: &[u8]) -> Result<Vec<Value>, CodecError> {
    let need: usize = types.iter().map(|t| t.size()).sum();
    if bytes.len() != need {
        return Err(CodecError::BadPayload {
            kind: 'U',
            message: format!("{} bytes of data for a recipe of {need}", bytes.len()),
        });
    }
    let mut at = 0;
    Ok(types
        .iter()
        .map(|t| {
            let v = Value::read(*t, &bytes[at..]);
            at += t.size();
            v
        })
        .collect())
}

/// A package, in the direction it travels.
#[derive(Clone, Debug, PartialEq)]
pub enum Package {
    /// Client: `V` with the protocol version wanted.
    RequestProtocolVersion(u16),
    /// Controller: `V` accepted or not.
    ProtocolVersionReply(bool),
    /// Client: `v`.
    GetUrcontrolVersion,
    /// Controller: `v` major, minor, bugfix, build.
    UrcontrolVersion([u32; 4]),
    /// Client: `O` with the output frequency (Hz) and variable names.
    SetupOutputs {
        /// Hz.
        frequency: f64,
        /// The variables, in recipe order.
        names: Vec<String>,
    },
    /// Client: `I` with variable names.
    SetupInputs(Vec<String>),
    /// Controller: `O` or `I` answered with a recipe id and one type (or `NOT_FOUND`,
    /// `IN_USE`) per name.
    SetupReply {
        /// `O` or `I`.
        kind: u8,
        /// The recipe id (0 when it failed).
        recipe_id: u8,
        /// One per name.
        types: Vec<String>,
    },
    /// Client: `S`.
    Start,
    /// Client: `P`.
    Pause,
    /// Controller: `S` or `P` accepted or not.
    Accepted {
        /// `S` or `P`.
        kind: u8,
        /// Accepted.
        ok: bool,
    },
    /// `U` either way: a recipe id and the packed values.
    Data {
        /// The recipe.
        recipe_id: u8,
        /// Its values, packed.
        payload: Vec<u8>,
    },
    /// `M` either way: message, source, warning level (0 exception, 1 error, 2 warning, 3 info).
    Text {
        /// The message.
        message: String,
        /// Who sent it.
        source: String,
        /// Its level.
        level: u8,
    },
}

/// Which side sent the bytes (the same type byte means a request one way, a reply the other).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// Bytes a client sends.
    Client,
    /// Bytes the controller sends.
    Controller,
}

fn short_str(out: &mut Vec<u8>, s: &str) {
    let b = &s.as_bytes()[..s.len().min(255)];
    out.push(b.len() as u8);
    out.extend(b);
}

impl Package {
    /// The type byte.
    pub fn kind(&self) -> u8 {
        match self {
            Package::RequestProtocolVersion(_) | Package::ProtocolVersionReply(_) => {
                REQUEST_PROTOCOL_VERSION
            }
            Package::GetUrcontrolVersion | Package::UrcontrolVersion(_) => GET_URCONTROL_VERSION,
            Package::SetupOutputs { .. } => SETUP_OUTPUTS,
            Package::SetupInputs(_) => SETUP_INPUTS,
            Package::SetupReply { kind, .. } | Package::Accepted { kind, .. } => *kind,
            Package::Start => START,
            Package::Pause => PAUSE,
            Package::Data { .. } => DATA_PACKAGE,
            Package::Text { .. } => TEXT_MESSAGE,
        }
    }

    /// The whole package: header and payload.
    pub fn encode(&self) -> Vec<u8> {
        let mut p = Vec::new();
        match self {
            Package::RequestProtocolVersion(v) => p.extend(v.to_be_bytes()),
            Package::ProtocolVersionReply(ok) | Package::Accepted { ok, .. } => p.push(*ok as u8),
            Package::GetUrcontrolVersion | Package::Start | Package::Pause => {}
            Package::UrcontrolVersion(v) => v.iter().for_each(|x| p.extend(x.to_be_bytes())),
            Package::SetupOutputs { frequency, names } => {
                p.extend(frequency.to_be_bytes());
                p.extend(names.join(",").as_bytes());
            }
            Package::SetupInputs(names) => p.extend(names.join(",").as_bytes()),
            Package::SetupReply {
                recipe_id, types, ..
            } => {
                p.push(*recipe_id);
                p.extend(types.join(",").as_bytes());
            }
            Package::Data { recipe_id, payload } => {
                p.push(*recipe_id);
                p.extend(payload);
            }
            Package::Text {
                message,
                source,
                level,
            } => {
                short_str(&mut p, message);
                short_str(&mut p, source);
                p.push(*level);
            }
        }
        let size = (HEADER + p.len()).min(u16::MAX as usize) as u16;
        let mut out = Vec::with_capacity(size as usize);
        out.extend(size.to_be_bytes());
        out.push(self.kind());
        out.extend(p);
        out
    }

    /// Decodes a payload of type `kind` sent by `from`.
    pub fn decode(kind: u8, payload: &[u8], from: Side) -> Result<Package, CodecError> {
        let bad = |message: String| CodecError::BadPayload {
            kind: kind as char,
            message,
        };
        let exact = |n: usize| {
            if payload.len() == n {
                Ok(())
            } else {
                Err(bad(format!(
                    "{} payload bytes, {n} expected",
                    payload.len()
                )))
            }
        };
        let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
        let names = |b: &[u8]| -> Vec<String> {
            if b.is_empty() {
                Vec::new()
            } else {
                text(b).split(',').map(str::to_string).collect()
            }
        };
        Ok(match (kind, from) {
            (REQUEST_PROTOCOL_VERSION, Side::Client) => {
                exact(2)?;
                Package::RequestProtocolVersion(u16::from_be_bytes([payload[0], payload[1]]))
            }
            (REQUEST_PROTOCOL_VERSION, Side::Controller) => {
                exact(1)?;
                Package::ProtocolVersionReply(payload[0] != 0)
            }
            (GET_URCONTROL_VERSION, Side::Client) => {
                exact(0)?;
                Package::GetUrcontrolVersion
            }
            (GET_URCONTROL_VERSION, Side::Controller) => {
                exact(16)?;
                Package::UrcontrolVersion(std::array::from_fn(|k| {
                    u32::from_be_bytes(std::array::from_fn(|j| payload[4 * k + j]))
                }))
            }
            (SETUP_OUTPUTS, Side::Client) => {
                if payload.len() < 8 {
                    return Err(bad("no frequency".into()));
                }
                let frequency = f64::from_be_bytes(std::array::from_fn(|k| payload[k]));
                let mut n = names(&payload[8..]);
                // clients may end the list with a comma
                if n.last().is_some_and(|s| s.is_empty()) {
                    n.pop();
                }
                Package::SetupOutputs {
                    frequency,
                    names: n,
                }
            }
            (SETUP_INPUTS, Side::Client) => {
                let mut n = names(payload);
                if n.last().is_some_and(|s| s.is_empty()) {
                    n.pop();
                }
                Package::SetupInputs(n)
            }
            (SETUP_OUTPUTS | SETUP_INPUTS, Side::Controller) => {
                if payload.is_empty() {
                    return Err(bad("no recipe id".into()));
                }
                Package::SetupReply {
                    kind,
                    recipe_id: payload[0],
                    types: names(&payload[1..]),
                }
            }
            (START, Side::Client) => {
                exact(0)?;
                Package::Start
            }
            (PAUSE, Side::Client) => {
                exact(0)?;
                Package::Pause
            }
            (START | PAUSE, Side::Controller) => {
                exact(1)?;
                Package::Accepted {
                    kind,
                    ok: payload[0] != 0,
                }
            }
            (DATA_PACKAGE, _) => {
                if payload.is_empty() {
                    return Err(bad("no recipe id".into()));
                }
                Package::Data {
                    recipe_id: payload[0],
                    payload: payload[1..].to_vec(),
                }
            }
            (TEXT_MESSAGE, _) => {
                let mut at = 0;
                let mut field = |what: &str| -> Result<String, CodecError> {
                    let n = *payload.get(at).ok_or(bad(format!("no {what} length")))? as usize;
                    let s = payload
                        .get(at + 1..at + 1 + n)
                        .ok_or(bad(format!("{what} cut short")))?;
                    at += 1 + n;
                    Ok(text(s))
                };
                let message = field("message")?;
                let source = field("source")?;
                let level = *payload.get(at).ok_or(bad("no warning level".into()))?;
                if at + 1 != payload.len() {
                    return Err(bad("bytes after the warning level".into()));
                }
                Package::Text {
                    message,
                    source,
                    level,
                }
            }
            (other, _) => return Err(CodecError::UnknownType(other)),
        })
    }
}

/// Splits the first whole package off `buf`: Ok(None) while it is incomplete.
pub fn split(buf: &[u8], from: Side) -> Result<Option<(Package, usize)>, CodecError> {
    if buf.len() < HEADER {
        return Ok(None);
    }
    let size = u16::from_be_bytes([buf[0], buf[1]]);
    if (size as usize) < HEADER {
        return Err(CodecError::BadSize(size));
    }
    if buf.len() < size as usize {
        return Ok(None);
    }
    let p = Package::decode(buf[2], &buf[HEADER..size as usize], from)?;
    Ok(Some((p, size as usize)))
}

/// Reads one whole package from a blocking reader.
pub fn read(r: &mut impl Read, from: Side) -> Result<Package, CodecError> {
    let mut head = [0u8; HEADER];
    r.read_exact(&mut head)?;
    let size = u16::from_be_bytes([head[0], head[1]]);
    if (size as usize) < HEADER {
        return Err(CodecError::BadSize(size));
    }
    let mut body = vec![0u8; size as usize - HEADER];
    r.read_exact(&mut body)?;
    Package::decode(head[2], &body, from)
}
