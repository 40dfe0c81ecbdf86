//! The avoid and reach behaviours against the fake controller over loopback: the exact URScript
//! lines they send (from the fake's log), the watchdog, the guards, bad input.

use std::path::Path;

use egopat3d_robot::behaviour::{Behaviour, BehaviourConfig, Prediction, Setting};
use egopat3d_robot::commands::{RobotError, RunOptions, read_predictions, run};
use egopat3d_robot::guards::Guards;
use egopat3d_robot::kinematics::Arm;
use egopat3d_robot::limits::Limits;
use egopat3d_robot::pose::dist;
use egopat3d_robot::script::num;
use egopat3d_robot::sim::Simulator;

use super::fake::{fake, wait_until};

/// Predictions every 1/30 s from `t0` for `secs`, at `target`.
fn stream(t0: f64, secs: f64, target: [f64; 3], confidence: f64) -> Vec<Prediction> {
    (0..(secs * 30.0).round() as usize)
        .map(|k| Prediction {
            t: t0 + k as f64 / 30.0,
            target,
            confidence,
        })
        .collect()
}

fn options(setting: Setting, f: &egopat3d_robot::fake::FakeController) -> RunOptions {
    let mut o = RunOptions::new(setting, "127.0.0.1");
    o.rtde_port = f.rtde_port();
    o.script_port = f.script_port();
    o
}

/// The fake controller's log of URScript lines once the run's closing `stopl` is in it: the fake
/// logs from its own thread, so a line may land just after the client has sent it.
fn log_lines(p: &Path) -> Vec<String> {
    let read = || -> Vec<String> {
        std::fs::read_to_string(p)
            .unwrap_or_default()
            .lines()
            .map(str::to_string)
            .collect()
    };
    wait_until("the closing stopl in the controller's log", 2.0, || {
        read().last().is_some_and(|l| l.starts_with("stopl("))
    });
    read()
}

#[test]
fn avoid_retreats_with_speedl_each_cycle_then_stops() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("avoid.log");
    let f = fake(Some(&log));
    let mut o = options(Setting::Avoid, &f);
    o.radius = Some(0.3);
    // 0.2 m below the TCP: inside r = 0.3, straight up is away
    let target = [0.0, -0.7, 0.2];
    let summary = run(&o, stream(0.0, 1.2, target, 0.9).into_iter()).unwrap();
    let lines = log_lines(&log);
    let (last, speedl) = lines.split_last().unwrap();
    assert!(speedl.len() >= 5, "{lines:?}");
    assert!(
        speedl
            .iter()
            .all(|l| l == "speedl([0.0,0.0,0.5,0.0,0.0,0.0], 1.5, 0.1)"),
        "{lines:?}"
    );
    assert_eq!(last, "stopl(1.5)");
    assert_eq!(summary.commands, lines.len());
    wait_until("rest", 2.0, || f.state().actual_tcp_speed[2].abs() < 1e-9);
    let d = dist(f.state().tcp(), target);
    eprintln!(
        "avoid over loopback: {} speedl then stopl; TCP ends {d:.3} m from the target (r = 0.3, +0.05)",
        speedl.len()
    );
    assert!(d > 0.35, "{d}");
}

#[test]
fn reach_sends_movel_retargets_and_ignores_low_confidence() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("reach.log");
    let f = fake(Some(&log));
    let r = f.state().actual_tcp_pose;
    let rot = format!("{},{},{}", num(r[3]), num(r[4]), num(r[5]));
    let (a, b) = ([0.1, -0.7, 0.3], [0.1, -0.8, 0.3]);
    let mut preds = stream(0.0, 0.6, a, 0.9);
    // a confident-less outlier and a 1 cm wobble change nothing
    preds.insert(
        5,
        Prediction {
            t: preds[5].t,
            target: [0.4, -0.5, 0.3],
            confidence: 0.1,
        },
    );
    preds.insert(
        8,
        Prediction {
            t: preds[8].t,
            target: [0.1, -0.71, 0.3],
            confidence: 0.9,
        },
    );
    preds.extend(stream(0.6, 1.2, b, 0.9));
    run(&options(Setting::Reach, &f), preds.into_iter()).unwrap();
    assert_eq!(
        log_lines(&log),
        [
            format!("movel(p[0.1,-0.7,0.3,{rot}], a=1.5, v=0.5)"),
            format!("movel(p[0.1,-0.8,0.3,{rot}], a=1.5, v=0.5)"),
            "stopl(1.5)".to_string(),
        ]
    );
    assert!(dist(f.state().tcp(), b) < 1e-6, "{:?}", f.state().tcp());
}

#[test]
fn the_watchdog_stops_on_a_stale_stream_and_at_its_end() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("watchdog.log");
    let f = fake(Some(&log));
    let a = [0.2, -0.7, 0.2];
    // 0.3 s of predictions, 0.6 s of silence (over the 200 ms limit), 0.3 s more
    let mut preds = stream(0.0, 0.3, a, 0.9);
    preds.extend(stream(0.9, 0.3, a, 0.9));
    // a NaN prediction is dropped, never sent
    preds.insert(
        3,
        Prediction {
            t: 0.1,
            target: [f64::NAN, 0.0, 0.0],
            confidence: 0.9,
        },
    );
    run(&options(Setting::Reach, &f), preds.into_iter()).unwrap();
    let lines = log_lines(&log);
    assert_eq!(lines.len(), 4, "{lines:?}");
    assert!(
        lines[0].starts_with("movel(p[0.2,-0.7,0.2,") && lines[2] == lines[0],
        "{lines:?}"
    );
    assert_eq!(lines[1], "stopl(1.5)");
    assert_eq!(lines[3], "stopl(1.5)");
}

#[test]
fn a_protective_stop_ends_the_run_with_an_error() {
    let f = fake(None);
    let mut raw = std::net::TcpStream::connect(("127.0.0.1", f.script_port())).unwrap();
    std::io::Write::write_all(
        &mut raw,
        b"movel(p[0.0,-0.7,-0.5,3.141593,0.0,0.0], a=1.2, v=0.25)\n",
    )
    .unwrap();
    wait_until("the protective stop", 2.0, || f.state().safety_mode == 3);
    let e = run(
        &options(Setting::Reach, &f),
        stream(0.0, 0.3, [0.1, -0.7, 0.3], 0.9).into_iter(),
    )
    .unwrap_err();
    assert!(matches!(e, RobotError::ProtectiveStop), "{e}");
}

#[test]
fn guards_hold_back_unreachable_targets() {
    let (arm, limits) = (Arm::ur10e(), Limits::default());
    let sim = Simulator::at_tcp(arm, limits, [0.0, -0.7, 0.4]).unwrap();
    let state = sim.state();
    for target in [
        [0.0, -0.7, -0.3], // below the table
        [2.0, -0.7, 0.3],  // outside the box
        [0.8, -1.1, 1.2],  // in the box, beyond the arm's reach
    ] {
        let mut b = Behaviour::new(
            Setting::Reach,
            BehaviourConfig::default(),
            Guards { arm, limits },
        );
        b.on_prediction(
            0.0,
            Prediction {
                t: 0.0,
                target,
                confidence: 0.9,
            },
        );
        assert_eq!(b.tick(0.01, &state), None, "{target:?}");
    }
    // a reachable one passes
    let mut b = Behaviour::new(
        Setting::Reach,
        BehaviourConfig::default(),
        Guards { arm, limits },
    );
    b.on_prediction(
        0.0,
        Prediction {
            t: 0.0,
            target: [0.2, -0.8, 0.3],
            confidence: 0.9,
        },
    );
    assert!(b.tick(0.01, &state).is_some());
}

#[test]
fn a_malformed_predictions_file_names_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("p.jsonl");
    std::fs::write(&p, "{\"t\": 0.0, \"target\": [0, 0, 0], \"confidence\": 1}\n{\"t\": 0.1, \"target\": [0, 0]}\n").unwrap();
    let e = read_predictions(&p).unwrap_err().to_string();
    assert!(e.contains("p.jsonl") && e.contains("line 2"), "{e}");
    let ok = dir.path().join("ok.jsonl");
    std::fs::write(
        &ok,
        "{\"t\": 0.5, \"target\": [0.1, -0.7, 0.3], \"confidence\": 0.8}\n",
    )
    .unwrap();
    assert_eq!(
        read_predictions(&ok).unwrap(),
        [Prediction {
            t: 0.5,
            target: [0.1, -0.7, 0.3],
            confidence: 0.8
        }]
    );
}

#[test]
fn avoid_grows_the_ball_by_the_predictions_uncertainty() {
    let (arm, limits) = (Arm::ur10e(), Limits::default());
    let mut sim = Simulator::at_tcp(arm, limits, [0.0, -0.7, 0.5]).unwrap();
    // 0.35 m below the TCP: outside r = 0.3, inside r plus a 0.1 m uncertainty
    let target = [0.0, -0.7, 0.15];
    let prediction = |t: f64| Prediction {
        t,
        target,
        confidence: 0.9,
    };
    let config = |uncertainty: f64| BehaviourConfig {
        radius: 0.3,
        uncertainty,
        ..BehaviourConfig::default()
    };
    let mut plain = Behaviour::new(Setting::Avoid, config(0.0), Guards { arm, limits });
    plain.on_prediction(0.0, prediction(0.0));
    assert_eq!(plain.tick(0.01, &sim.state()), None);
    let mut grown = Behaviour::new(Setting::Avoid, config(0.1), Guards { arm, limits });
    // Run until it stops: the retreat ends beyond r + uncertainty + hysteresis (0.45 m).
    let (mut t, mut commands) = (0.0, 0usize);
    while t < 3.0 {
        grown.on_prediction(t, prediction(t));
        if let Some(cmd) = grown.tick(t, &sim.state()) {
            commands += 1;
            sim.command(&cmd).unwrap();
        }
        for _ in 0..4 {
            sim.step().unwrap();
        }
        t += 4.0 * egopat3d_robot::sim::DT;
    }
    let d = dist(sim.tcp().trans, target);
    assert!(commands > 5, "{commands}");
    assert!(
        (0.45..0.55).contains(&d),
        "the TCP rests {d} m from the target"
    );
    assert!(!grown.retreating());
}
