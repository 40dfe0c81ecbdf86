//! Clients against the fake controller over real loopback sockets: RTDE, URScript, Dashboard,
//! and the failures a controller can show (refused, dropped, unknown types, NOT_FOUND,
//! protective stop).

use std::io::{Read, Write};
use std::net::TcpListener;
use std::path::Path;
use std::time::{Duration, Instant};

use egopat3d_robot::fake::{FakeController, FakeOptions};
use egopat3d_robot::pose::{Pose, dist};
use egopat3d_robot::rtde::client::{RtdeClient, RtdeError, STATE_VARIABLES};
use egopat3d_robot::rtde::codec::{CodecError, Package, Value, VarType};
use egopat3d_robot::script::Command;
use egopat3d_robot::sim::{SAFETY_MODE_NORMAL, SAFETY_MODE_PROTECTIVE_STOP};
use egopat3d_robot::wire::{DashboardClient, ScriptSender};

pub const T: Duration = Duration::from_secs(2);

/// A fake on free loopback ports, logging URScript to `log`.
pub fn fake(log: Option<&Path>) -> FakeController {
    FakeController::start(FakeOptions {
        rtde_port: 0,
        script_port: 0,
        dashboard_port: 0,
        log: log.map(Path::to_path_buf),
        ..FakeOptions::default()
    })
    .unwrap()
}

pub fn wait_until(what: &str, secs: f64, mut f: impl FnMut() -> bool) {
    let start = Instant::now();
    while !f() {
        assert!(
            start.elapsed().as_secs_f64() < secs,
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn rtde_client_reads_the_simulator_state_at_500_hz() {
    let f = fake(None);
    let mut c = RtdeClient::connect("127.0.0.1", f.rtde_port(), T).unwrap();
    assert_eq!(c.controller_version(), [5, 11, 0, 0]);
    c.setup_outputs(&STATE_VARIABLES, 500.0).unwrap();
    c.start().unwrap();
    let first = c.receive_state().unwrap();
    let start = Instant::now();
    let mut last = first;
    for _ in 0..250 {
        last = c.receive_state().unwrap();
    }
    // the rate is a measurement (printed), not a timed assertion: the stream is paced, never
    // faster than asked
    let rate = 250.0 / start.elapsed().as_secs_f64();
    eprintln!("RTDE from the fake: {rate:.0} packages/s");
    assert!(rate < 600.0, "{rate} Hz");
    assert!(last.timestamp > first.timestamp);
    // at rest: exactly the simulator's joints and pose
    let now = f.state();
    assert_eq!(last.actual_q, now.actual_q);
    assert_eq!(last.actual_tcp_pose, now.actual_tcp_pose);
    assert_eq!(last.safety_mode, SAFETY_MODE_NORMAL);
    assert_eq!(last.robot_mode, 7);
    c.pause().unwrap();
    // `robot state --json`
    let mut o = egopat3d_robot::commands::StateOptions::new("127.0.0.1");
    o.rtde_port = f.rtde_port();
    let s = egopat3d_robot::commands::state(&o).unwrap();
    let json = egopat3d_robot::commands::state_json(&s);
    let keys: Vec<&String> = json.as_object().unwrap().keys().collect();
    assert_eq!(
        keys,
        ["actual_TCP_pose", "actual_q", "robot_mode", "safety_mode"]
    );
    assert_eq!(json["actual_q"], serde_json::json!(f.state().actual_q));
}

#[test]
fn not_found_variables_and_refused_connections_are_errors() {
    let f = fake(None);
    let mut c = RtdeClient::connect("127.0.0.1", f.rtde_port(), T).unwrap();
    // inputs: a documented one takes a recipe, an output name is NOT_FOUND
    let (id, types) = c
        .setup_inputs(&["speed_slider_mask", "speed_slider_fraction"])
        .unwrap();
    assert_eq!(types, [VarType::Uint32, VarType::Double]);
    c.send_inputs(id, &[Value::Uint32(1), Value::Double(0.5)])
        .unwrap();
    assert!(
        matches!(c.setup_inputs(&["actual_q"]), Err(RtdeError::NotFound(n)) if n == ["actual_q (NOT_FOUND)"])
    );
    match c.setup_outputs(&["actual_q", "no_such_variable"], 125.0) {
        Err(RtdeError::NotFound(names)) => assert_eq!(names, ["no_such_variable"]),
        other => panic!("{:?}", other.err()),
    }
    // a port nobody listens on
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let e = RtdeClient::connect("127.0.0.1", port, T)
        .err()
        .expect("refused");
    assert!(matches!(e, RtdeError::Connect { .. }), "{e}");
    assert!(ScriptSender::connect("127.0.0.1", port, T).is_err());
    assert!(DashboardClient::connect("127.0.0.1", port, T).is_err());
}

/// A rogue controller: answers the handshake and a one-DOUBLE setup, then sends `then`.
fn rogue(then: Vec<u8>) -> u16 {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    std::thread::spawn(move || {
        let (mut s, _) = l.accept().unwrap();
        let mut buf = [0u8; 512];
        for reply in [
            Package::ProtocolVersionReply(true),
            Package::UrcontrolVersion([5, 11, 0, 0]),
            Package::SetupReply {
                kind: b'O',
                recipe_id: 1,
                types: vec!["DOUBLE".into()],
            },
            Package::Accepted {
                kind: b'S',
                ok: true,
            },
        ] {
            let _ = s.read(&mut buf);
            s.write_all(&reply.encode()).unwrap();
        }
        s.write_all(&then).unwrap();
        std::thread::sleep(Duration::from_millis(100));
    });
    port
}

#[test]
fn a_dropped_link_and_an_unknown_package_type_are_errors() {
    let connect = |port| {
        let mut c = RtdeClient::connect("127.0.0.1", port, T).unwrap();
        c.setup_outputs(&["timestamp"], 125.0).unwrap();
        c.start().unwrap();
        c
    };
    // one good package, then the link drops
    let good = Package::Data {
        recipe_id: 1,
        payload: 2.5f64.to_be_bytes().to_vec(),
    }
    .encode();
    let mut c = connect(rogue(good));
    assert_eq!(c.receive().unwrap(), [Value::Double(2.5)]);
    let e = c.receive().unwrap_err();
    assert!(matches!(e, RtdeError::Codec(CodecError::Io(_))), "{e}");
    // an unknown type byte
    let mut c = connect(rogue(vec![0x00, 0x03, b'Z']));
    let e = c.receive().unwrap_err();
    assert!(
        matches!(e, RtdeError::Codec(CodecError::UnknownType(b'Z'))),
        "{e}"
    );
}

#[test]
fn urscript_lines_move_the_arm_and_bad_lines_are_rejected_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("script.log");
    let f = fake(Some(&log));
    let mut s = ScriptSender::connect("127.0.0.1", f.script_port(), T).unwrap();
    let mut goal = Pose::from_array(f.state().actual_tcp_pose);
    goal.pos[0] += 0.1;
    let cmd = Command::MoveL {
        pose: goal,
        a: 1.2,
        v: 0.25,
    };
    s.send(&cmd).unwrap();
    wait_until("the movel", 5.0, || dist(f.state().tcp(), goal.pos) < 1e-9);
    // anything else: rejected, reported, logged
    let mut c = RtdeClient::connect("127.0.0.1", f.rtde_port(), T).unwrap();
    c.setup_outputs(&["timestamp"], 125.0).unwrap();
    c.start().unwrap();
    let mut raw = std::net::TcpStream::connect(("127.0.0.1", f.script_port())).unwrap();
    raw.write_all(b"set_digital_out(1, True)\n").unwrap();
    wait_until("the report", 2.0, || !f.reports().is_empty());
    assert!(
        f.reports()[0].contains("'set_digital_out' is not a command"),
        "{:?}",
        f.reports()
    );
    // and reaches RTDE clients as a text message
    let mut texts = Vec::new();
    wait_until("the text message", 2.0, || {
        c.receive().unwrap();
        texts.extend(c.take_messages());
        !texts.is_empty()
    });
    assert!(texts[0].contains("set_digital_out"), "{texts:?}");
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(
        text.lines().collect::<Vec<_>>(),
        [cmd.to_string().as_str(), "set_digital_out(1, True)"]
    );
}

#[test]
fn a_protective_stop_shows_on_rtde_and_the_dashboard() {
    let f = fake(None);
    let mut d = DashboardClient::connect("127.0.0.1", f.dashboard_port(), T).unwrap();
    assert_eq!(d.robot_mode().unwrap(), "Robotmode: RUNNING");
    assert_eq!(d.safety_status().unwrap(), "Safetystatus: NORMAL");
    assert_eq!(d.play().unwrap(), "Starting program");
    assert_eq!(
        d.command("make coffee").unwrap(),
        "could not understand: 'make coffee'"
    );
    // a movel below the table, sent raw (the behaviours' guards would hold it back)
    let mut raw = std::net::TcpStream::connect(("127.0.0.1", f.script_port())).unwrap();
    raw.write_all(b"movel(p[0.0,-0.7,-0.5,3.141593,0.0,0.0], a=1.2, v=0.25)\n")
        .unwrap();
    let mut c = RtdeClient::connect("127.0.0.1", f.rtde_port(), T).unwrap();
    c.setup_outputs(&STATE_VARIABLES, 125.0).unwrap();
    c.start().unwrap();
    wait_until("the protective stop", 2.0, || {
        c.receive_state().unwrap().safety_mode == SAFETY_MODE_PROTECTIVE_STOP
    });
    assert_eq!(d.safety_status().unwrap(), "Safetystatus: PROTECTIVE_STOP");
    assert!(
        f.reports()
            .iter()
            .any(|r| r.contains("outside the workspace")),
        "{:?}",
        f.reports()
    );
    assert_eq!(
        d.command("unlock protective stop").unwrap(),
        "Protective stop releasing"
    );
    assert_eq!(d.safety_status().unwrap(), "Safetystatus: NORMAL");
    assert_eq!(d.stop().unwrap(), "Stopped");
}
