//! A fake UR controller on loopback, driven by the simulator in real time at 500 Hz: RTDE on
//! its port, URScript lines on the script port (executed, or rejected with the reason, which is
//! logged and reported to RTDE clients as a text message), and the Dashboard server's replies.

use std::fs::File;
use std::io::{BufRead, BufReader, ErrorKind, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::kinematics::Arm;
use crate::limits::Limits;
use crate::pose::Vec3;
use crate::script::parse_line;
use crate::sim::{DT, RobotState, SAFETY_MODE_PROTECTIVE_STOP, Simulator};

/// Where the fake listens and what it simulates.
#[derive(Clone, Debug)]
pub struct FakeOptions {
    /// The address to bind (loopback by default).
    pub host: String,
    /// RTDE (30004; 0 picks a free port).
    pub rtde_port: u16,
    /// URScript lines (30002; 0 picks a free port).
    pub script_port: u16,
    /// Dashboard (29999; 0 picks a free port).
    pub dashboard_port: u16,
    /// Appends every URScript line received, one a line.
    pub log: Option<PathBuf>,
    /// The arm.
    pub arm: Arm,
    /// Its limits.
    pub limits: Limits,
    /// Where the TCP starts, tool pointing down.
    pub start_tcp: Vec3,
}

impl Default for FakeOptions {
    /// A UR10e on 127.0.0.1 at the controller's own ports, its TCP 0.4 m above the table.
    fn default() -> FakeOptions {
        FakeOptions {
            host: "127.0.0.1".into(),
            rtde_port: 30004,
            script_port: 30002,
            dashboard_port: 29999,
            log: None,
            arm: Arm::ur10e(),
            limits: Limits::default(),
            start_tcp: [0.0, -0.7, 0.4],
        }
    }
}

/// What the server threads share.
pub struct Shared {
    sim: Mutex<Simulator>,
    reports: Mutex<Vec<String>>,
    log: Option<Mutex<File>>,
    /// Set to end every thread.
    pub(crate) stop: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Shared {
    /// The simulator's state now.
    pub fn state(&self) -> RobotState {
        lock(&self.sim).state()
    }

    /// Adds a report (a rejected line, a protective stop) for RTDE clients and the log.
    fn report(&self, message: String) {
        tracing::warn!("fake controller: {message}");
        lock(&self.reports).push(message);
    }

    pub(crate) fn reports_len(&self) -> usize {
        lock(&self.reports).len()
    }

    /// The reports after `*seen`, advancing it.
    pub(crate) fn reports_since(&self, seen: &mut usize) -> Vec<String> {
        let r = lock(&self.reports);
        let new = r[(*seen).min(r.len())..].to_vec();
        *seen = r.len();
        new
    }
}

/// A running fake controller; dropping it stops every thread.
pub struct FakeController {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    rtde: SocketAddr,
    script: SocketAddr,
    dashboard: SocketAddr,
}

/// The fake could not start.
#[derive(Debug, thiserror::Error)]
pub enum FakeError {
    /// A port could not be bound.
    #[error("fake controller: cannot listen on {addr}: {source}")]
    Bind {
        /// Where.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// The log file could not be opened.
    #[error("fake controller: cannot open the log {path}: {source}")]
    Log {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The start pose is not one the simulator accepts.
    #[error("fake controller: {0}")]
    Start(String),
}

fn listen(host: &str, port: u16) -> Result<TcpListener, FakeError> {
    let addr = format!("{host}:{port}");
    let l = TcpListener::bind(&addr).map_err(|source| FakeError::Bind {
        addr: addr.clone(),
        source,
    })?;
    l.set_nonblocking(true)
        .map_err(|source| FakeError::Bind { addr, source })?;
    Ok(l)
}

impl FakeController {
    /// Binds the three ports and starts the simulator and the servers.
    pub fn start(opts: FakeOptions) -> Result<FakeController, FakeError> {
        let sim = Simulator::at_tcp(opts.arm, opts.limits, opts.start_tcp)
            .map_err(|e| FakeError::Start(e.to_string()))?;
        let log = match &opts.log {
            Some(path) => Some(Mutex::new(
                File::options()
                    .create(true)
                    .append(true)
                    .open(path)
                    .map_err(|source| FakeError::Log {
                        path: path.clone(),
                        source,
                    })?,
            )),
            None => None,
        };
        let rtde = listen(&opts.host, opts.rtde_port)?;
        let script = listen(&opts.host, opts.script_port)?;
        let dashboard = listen(&opts.host, opts.dashboard_port)?;
        let addr = |l: &TcpListener| l.local_addr().map_err(|e| FakeError::Start(e.to_string()));
        let (ra, sa, da) = (addr(&rtde)?, addr(&script)?, addr(&dashboard)?);
        let shared = Arc::new(Shared {
            sim: Mutex::new(sim),
            reports: Mutex::new(Vec::new()),
            log,
            stop: AtomicBool::new(false),
        });
        let mut threads = Vec::new();
        let s = shared.clone();
        threads.push(std::thread::spawn(move || run_simulator(&s)));
        for (listener, serve) in [
            (
                rtde,
                crate::rtde::server::serve as fn(TcpStream, Arc<Shared>),
            ),
            (script, serve_script),
            (dashboard, serve_dashboard),
        ] {
            let s = shared.clone();
            threads.push(std::thread::spawn(move || accept(listener, s, serve)));
        }
        tracing::info!("fake controller: RTDE on {ra}, URScript on {sa}, Dashboard on {da}");
        Ok(FakeController {
            shared,
            threads,
            rtde: ra,
            script: sa,
            dashboard: da,
        })
    }

    /// The RTDE port bound.
    pub fn rtde_port(&self) -> u16 {
        self.rtde.port()
    }

    /// The URScript port bound.
    pub fn script_port(&self) -> u16 {
        self.script.port()
    }

    /// The Dashboard port bound.
    pub fn dashboard_port(&self) -> u16 {
        self.dashboard.port()
    }

    /// The simulator's state now.
    pub fn state(&self) -> RobotState {
        self.shared.state()
    }

    /// Every report so far: rejected lines and protective stops, with their reasons.
    pub fn reports(&self) -> Vec<String> {
        lock(&self.shared.reports).clone()
    }

    /// Runs until `stop` is set (the CLI's Ctrl-C handler or a test).
    pub fn wait(self, stop: &AtomicBool) {
        while !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for FakeController {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

fn accept(listener: TcpListener, shared: Arc<Shared>, serve: fn(TcpStream, Arc<Shared>)) {
    let mut conns = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let _ = stream.set_nonblocking(false);
                let s = shared.clone();
                conns.push(std::thread::spawn(move || serve(stream, s)));
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(2))
            }
            Err(e) => {
                tracing::warn!("fake controller: accept: {e}");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
    for c in conns {
        let _ = c.join();
    }
}

/// Steps the simulator every 2 ms of wall time (catching up after a late wake-up).
fn run_simulator(shared: &Shared) {
    let start = Instant::now();
    let mut cycles: u64 = 0;
    while !shared.stop.load(Ordering::Relaxed) {
        let due = start + Duration::from_secs_f64(DT * (cycles + 1) as f64);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let err = lock(&shared.sim).step().err();
        if let Some(e) = err {
            shared.report(e.to_string());
        }
        cycles += 1;
    }
}

/// Reads lines with a short timeout so the thread sees `stop`.
fn lines(stream: TcpStream, shared: &Shared, mut each: impl FnMut(&str, &mut TcpStream) -> bool) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(20)));
    let Ok(mut out) = stream.try_clone() else {
        return;
    };
    let mut reader = BufReader::new(stream);
    let mut line = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match reader.read_until(b'\n', &mut line) {
            Ok(0) => return,
            Ok(_) if line.ends_with(b"\n") => {
                let text = String::from_utf8_lossy(&line).into_owned();
                line.clear();
                if !each(text.trim_end_matches(['\r', '\n']), &mut out) {
                    return;
                }
            }
            Ok(_) => {}
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => return,
        }
    }
}

fn serve_script(stream: TcpStream, shared: Arc<Shared>) {
    lines(stream, &shared, |line, _| {
        if let Some(log) = &shared.log {
            let mut f = lock(log);
            let _ = writeln!(f, "{line}");
            let _ = f.flush();
        }
        match parse_line(line) {
            Ok(cmd) => {
                let r = lock(&shared.sim).command(&cmd);
                if let Err(e) = r {
                    shared.report(format!("{cmd}: {e}"));
                }
            }
            Err(e) => shared.report(e.to_string()),
        }
        true
    });
}

/// The Dashboard server's reply to one command line (None: close the connection).
pub fn dashboard_reply(command: &str, sim: &mut Simulator) -> Option<String> {
    let c = command.trim();
    let stopped = sim.state().safety_mode == SAFETY_MODE_PROTECTIVE_STOP;
    Some(match c.to_ascii_lowercase().as_str() {
        "quit" => return None,
        "play" => {
            if stopped {
                "Failed to execute: play".into()
            } else {
                "Starting program".into()
            }
        }
        "stop" => {
            sim.halt();
            "Stopped".into()
        }
        "pause" => "Pausing program".into(),
        "robotmode" => "Robotmode: RUNNING".into(),
        "safetystatus" => format!(
            "Safetystatus: {}",
            if stopped { "PROTECTIVE_STOP" } else { "NORMAL" }
        ),
        "safetymode" => format!(
            "Safetymode: {}",
            if stopped { "PROTECTIVE_STOP" } else { "NORMAL" }
        ),
        "unlock protective stop" => {
            sim.unlock();
            "Protective stop releasing".into()
        }
        "close safety popup" => "closing safety popup".into(),
        "power on" => "Powering on".into(),
        "power off" => "Powering off".into(),
        "brake release" => "Brake releasing".into(),
        "is in remote control" => "true".into(),
        "polyscopeversion" => "URSoftware 5.11.0 (egopat3d fake controller)".into(),
        "programstate" => format!(
            "{} <unnamed>",
            if sim.state().runtime_state == crate::sim::RUNTIME_PLAYING {
                "PLAYING"
            } else {
                "STOPPED"
            }
        ),
        _ => format!("could not understand: '{c}'"),
    })
}

fn serve_dashboard(mut stream: TcpStream, shared: Arc<Shared>) {
    if stream
        .write_all(b"Connected: Universal Robots Dashboard Server\n")
        .is_err()
    {
        return;
    }
    lines(stream, &shared, |line, out| {
        let reply = dashboard_reply(line, &mut lock(&shared.sim));
        let text = reply.clone().unwrap_or_else(|| "Disconnected".into());
        out.write_all(format!("{text}\n").as_bytes()).is_ok() && reply.is_some()
    });
}
