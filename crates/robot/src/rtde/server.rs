//! The controller's side of RTDE for the fake controller: the handshake, output setups answered
//! with every documented type (`NOT_FOUND` for other names), input setups, start and pause, and
//! data packages of the simulator's state at the requested frequency.

use std::io::{ErrorKind, Read, Write};
use std::net::TcpStream;
use std::sync::atomic::Ordering;
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use super::codec::{self, Package, Side, Value, VarType};
use super::vars::{input_type, output_type};
use crate::fake::Shared;
use crate::sim::{RUNTIME_PLAYING, RobotState, SAFETY_MODE_NORMAL, SAFETY_MODE_PROTECTIVE_STOP};

/// The version the fake reports: an e-Series controller (PolyScope 5.11).
pub const URCONTROL_VERSION: [u32; 4] = [5, 11, 0, 0];

/// The value of output `name` (of type `t`) in `s`.
pub fn output_value(name: &str, t: VarType, s: &RobotState) -> Value {
    let playing = s.runtime_state == RUNTIME_PLAYING;
    match name {
        "timestamp" => Value::Double(s.timestamp),
        "actual_q" | "target_q" => Value::Vector6d(if name == "actual_q" {
            s.actual_q
        } else {
            s.target_q
        }),
        "actual_qd" | "target_qd" => Value::Vector6d(s.actual_qd),
        "actual_TCP_pose" | "target_TCP_pose" => Value::Vector6d(s.actual_tcp_pose),
        "actual_TCP_speed" | "target_TCP_speed" => Value::Vector6d(s.actual_tcp_speed),
        "robot_mode" => Value::Int32(s.robot_mode),
        "safety_mode" | "safety_status" => Value::Int32(s.safety_mode),
        "runtime_state" => Value::Uint32(s.runtime_state),
        "speed_scaling" | "target_speed_fraction" => Value::Double(s.speed_scaling),
        "joint_mode" => Value::Vector6Int32([253; 6]),
        "joint_temperatures" => Value::Vector6d([30.0; 6]),
        "actual_main_voltage" | "actual_robot_voltage" => Value::Double(48.0),
        "actual_joint_voltage" => Value::Vector6d([48.0; 6]),
        "actual_tool_accelerometer" => Value::Vector3d([0.0, 0.0, -9.81]),
        // power on, program running
        "robot_status_bits" => Value::Uint32(1 | (playing as u32) << 1),
        // normal mode, protective stop
        "safety_status_bits" => Value::Uint32(
            (s.safety_mode == SAFETY_MODE_NORMAL) as u32
                | ((s.safety_mode == SAFETY_MODE_PROTECTIVE_STOP) as u32) << 2,
        ),
        _ => Value::zero(t),
    }
}

struct Session {
    outputs: Option<(Vec<(String, VarType)>, Duration)>,
    started: bool,
    next: Instant,
    reported: usize,
}

/// Serves one RTDE connection until the client leaves, a framing error, or the fake stops.
pub fn serve(mut stream: TcpStream, shared: Arc<Shared>) {
    let peer = stream
        .peer_addr()
        .map(|a| a.to_string())
        .unwrap_or_default();
    if let Err(e) = session(&mut stream, &shared) {
        tracing::info!("RTDE server: connection {peer} ended: {e}");
    }
}

/// Reads whole packages on its own thread (socket timeouts are too coarse to pace 500 Hz).
fn reader(mut stream: TcpStream, tx: mpsc::Sender<Result<Package, String>>, shared: Arc<Shared>) {
    let mut buf: Vec<u8> = Vec::new();
    let mut chunk = [0u8; 4096];
    while !shared.stop.load(Ordering::Relaxed) {
        match stream.read(&mut chunk) {
            Ok(0) => return,
            Ok(n) => buf.extend(&chunk[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => continue,
            Err(_) => return,
        }
        while buf.len() >= codec::HEADER {
            let size = u16::from_be_bytes([buf[0], buf[1]]) as usize;
            if size < codec::HEADER {
                let _ = tx.send(Err(format!("package size {size} below the header")));
                return;
            }
            if buf.len() < size {
                break;
            }
            let p = Package::decode(buf[2], &buf[codec::HEADER..size], Side::Client)
                .map_err(|e| e.to_string());
            buf.drain(..size);
            if tx.send(p).is_err() {
                return;
            }
        }
    }
}

fn session(stream: &mut TcpStream, shared: &Arc<Shared>) -> std::io::Result<()> {
    stream.set_nodelay(true)?;
    stream.set_read_timeout(Some(Duration::from_millis(50)))?;
    stream.set_write_timeout(Some(Duration::from_secs(2)))?;
    let (tx, rx) = mpsc::channel();
    let (read_half, s2) = (stream.try_clone()?, shared.clone());
    let reader = std::thread::spawn(move || reader(read_half, tx, s2));
    let mut s = Session {
        outputs: None,
        started: false,
        next: Instant::now(),
        reported: shared.reports_len(),
    };
    let result = loop {
        if shared.stop.load(Ordering::Relaxed) {
            break Ok(());
        }
        let incoming = if s.started {
            let wait = s.next.saturating_duration_since(Instant::now());
            rx.recv_timeout(wait.min(Duration::from_millis(20)))
        } else {
            rx.recv_timeout(Duration::from_millis(20))
        };
        let reply = match incoming {
            Ok(Ok(p)) => answer(p, &mut s),
            // a malformed package is answered with a text message; a broken frame also ends
            // the reader, and with it the session
            Ok(Err(e)) => {
                tracing::warn!("RTDE server: {e}");
                Some(text(&e, 1))
            }
            Err(mpsc::RecvTimeoutError::Timeout) => None,
            Err(mpsc::RecvTimeoutError::Disconnected) => break Ok(()),
        };
        if let Some(r) = reply {
            stream.write_all(&r.encode())?;
        }
        if s.started {
            for m in shared.reports_since(&mut s.reported) {
                stream.write_all(&text(&m, 2).encode())?;
            }
            if let Some((recipe, period)) = &s.outputs {
                let now = Instant::now();
                if now >= s.next {
                    let state = shared.state();
                    let values: Vec<Value> = recipe
                        .iter()
                        .map(|(n, t)| output_value(n, *t, &state))
                        .collect();
                    stream.write_all(
                        &Package::Data {
                            recipe_id: 1,
                            payload: codec::pack(&values),
                        }
                        .encode(),
                    )?;
                    s.next += *period;
                    if s.next < now {
                        s.next = now + *period;
                    }
                }
            }
        }
    };
    let _ = stream.shutdown(std::net::Shutdown::Both);
    let _ = reader.join();
    result
}

fn text(message: &str, level: u8) -> Package {
    Package::Text {
        message: message.into(),
        source: "egopat3d fake controller".into(),
        level,
    }
}

fn answer(p: Package, s: &mut Session) -> Option<Package> {
    Some(match p {
        Package::RequestProtocolVersion(v) => {
            Package::ProtocolVersionReply(v == codec::PROTOCOL_VERSION || v == 1)
        }
        Package::GetUrcontrolVersion => Package::UrcontrolVersion(URCONTROL_VERSION),
        Package::SetupOutputs { frequency, names } => {
            let types: Vec<Option<VarType>> = names.iter().map(|n| output_type(n)).collect();
            let ok = !names.is_empty()
                && types.iter().all(Option::is_some)
                && frequency > 0.0
                && frequency <= 500.0;
            if ok && !s.started {
                let recipe = names
                    .iter()
                    .cloned()
                    .zip(types.iter().flatten().copied())
                    .collect();
                s.outputs = Some((recipe, Duration::from_secs_f64(1.0 / frequency)));
            }
            Package::SetupReply {
                kind: codec::SETUP_OUTPUTS,
                recipe_id: if ok { 1 } else { 0 },
                types: types
                    .iter()
                    .map(|t| t.map_or("NOT_FOUND", |t| t.name()).to_string())
                    .collect(),
            }
        }
        Package::SetupInputs(names) => {
            let types: Vec<Option<VarType>> = names.iter().map(|n| input_type(n)).collect();
            let ok = !names.is_empty() && types.iter().all(Option::is_some);
            Package::SetupReply {
                kind: codec::SETUP_INPUTS,
                recipe_id: if ok { 1 } else { 0 },
                types: types
                    .iter()
                    .map(|t| t.map_or("NOT_FOUND", |t| t.name()).to_string())
                    .collect(),
            }
        }
        Package::Start => {
            s.started = s.outputs.is_some();
            s.next = Instant::now();
            Package::Accepted {
                kind: codec::START,
                ok: s.started,
            }
        }
        Package::Pause => {
            s.started = false;
            Package::Accepted {
                kind: codec::PAUSE,
                ok: true,
            }
        }
        // input data packages and text messages are taken without a reply
        Package::Data { .. } | Package::Text { .. } => return None,
        other => text(
            &format!(
                "unexpected package {:?} from a client",
                other.kind() as char
            ),
            1,
        ),
    })
}
