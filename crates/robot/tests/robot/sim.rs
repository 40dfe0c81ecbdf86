//! The simulator's semantics against closed forms: movel's trapezoid, speedl's t, stopl's
//! deceleration, protective stops; and the separation distance at default settings.

use egopat3d_robot::kinematics::Arm;
use egopat3d_robot::limits::Limits;
use egopat3d_robot::pose::{Pose, dist, norm};
use egopat3d_robot::script::Command;
use egopat3d_robot::separation::Separation;
use egopat3d_robot::sim::{
    DT, SAFETY_MODE_NORMAL, SAFETY_MODE_PROTECTIVE_STOP, SimError, Simulator,
};

fn sim() -> Simulator {
    Simulator::at_tcp(Arm::ur10e(), Limits::default(), [0.0, -0.7, 0.4]).unwrap()
}

/// Cycles until at rest, in seconds.
fn time_to_rest(s: &mut Simulator) -> f64 {
    let t0 = s.time();
    s.run_until_rest(30.0).unwrap();
    s.time() - t0
}

#[test]
fn movel_follows_the_trapezoid_and_the_triangle() {
    for (length, a, v) in [(0.3, 1.2, 0.25), (0.02, 1.2, 0.25), (0.4, 1.5, 0.5)] {
        let mut s = sim();
        let start = s.tcp();
        let mut goal = Pose::from_transform(&start);
        goal.pos[0] += length;
        s.command(&Command::MoveL { pose: goal, a, v }).unwrap();
        // the closed form, written out: cruise reached when L >= v^2/a
        let want = if length >= v * v / a {
            length / v + v / a
        } else {
            2.0 * (length / a).sqrt()
        };
        let mut peak: f64 = 0.0;
        let t0 = s.time();
        while !s.at_rest() {
            s.step().unwrap();
            peak = peak.max(norm([s.state().actual_tcp_speed[0], 0.0, 0.0]));
            // a straight line: y and z never move
            let p = s.tcp().trans;
            assert!((p[1] - start.trans[1]).abs() < 1e-9 && (p[2] - start.trans[2]).abs() < 1e-9);
        }
        let got = s.time() - t0;
        eprintln!(
            "movel L={length} a={a} v={v}: {got:.4} s simulated, {want:.4} s closed form, peak {peak:.4} m/s"
        );
        assert!((got - want).abs() <= DT + 1e-9, "duration {got} vs {want}");
        assert!(
            peak <= v + 1e-6 && peak >= v.min((length * a).sqrt()) - a * DT - 1e-6,
            "peak speed {peak}"
        );
        assert!(dist(s.tcp().trans, goal.pos) < 1e-9);
    }
}

#[test]
fn speedl_stops_by_itself_after_t() {
    let mut s = sim();
    let p0 = s.tcp().trans;
    // 0.1 s up to 0.1 m/s, held to t = 0.5 s, 0.1 s down: 0.05 m in 0.6 s
    s.command(&Command::SpeedL {
        xd: [0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
        a: 1.0,
        t: 0.5,
    })
    .unwrap();
    let took = time_to_rest(&mut s);
    let moved = dist(s.tcp().trans, p0);
    eprintln!("speedl v=0.1 a=1 t=0.5: at rest after {took:.4} s, {moved:.5} m");
    assert!((took - 0.6).abs() <= 2.0 * DT + 1e-9, "{took}");
    assert!((moved - 0.05).abs() < 2e-4, "{moved}");
}

#[test]
fn stopl_decelerates_at_its_a() {
    let mut s = sim();
    s.command(&Command::SpeedL {
        xd: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
        a: 2.5,
        t: 10.0,
    })
    .unwrap();
    while s.state().actual_tcp_speed[2] < 0.5 - 1e-9 {
        s.step().unwrap();
    }
    let p0 = s.tcp().trans;
    s.command(&Command::StopL { a: 1.5 }).unwrap();
    let took = time_to_rest(&mut s);
    let moved = dist(s.tcp().trans, p0);
    eprintln!(
        "stopl(1.5) from 0.5 m/s: {took:.4} s, {moved:.5} m (closed form 0.3333 s, 0.08333 m)"
    );
    assert!((took - 0.5 / 1.5).abs() <= 2.0 * DT, "{took}");
    assert!((moved - 0.25 / 3.0).abs() < 2e-3, "{moved}");
}

#[test]
fn protective_stops_on_the_box_and_the_limits() {
    let mut s = sim();
    let mut out = Pose::from_transform(&s.tcp());
    out.pos[2] = -0.2;
    assert!(matches!(
        s.command(&Command::MoveL {
            pose: out,
            a: 1.0,
            v: 0.2
        }),
        Err(SimError::Limit(_))
    ));
    assert_eq!(s.state().safety_mode, SAFETY_MODE_PROTECTIVE_STOP);
    // refused until unlocked
    let back = Pose::from_transform(&s.tcp());
    assert!(matches!(
        s.command(&Command::MoveL {
            pose: back,
            a: 1.0,
            v: 0.2
        }),
        Err(SimError::Stopped(_))
    ));
    s.unlock();
    assert_eq!(s.state().safety_mode, SAFETY_MODE_NORMAL);
    // too fast, too hard
    assert!(
        s.command(&Command::SpeedL {
            xd: [2.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            a: 1.0,
            t: 0.1
        })
        .is_err()
    );
    s.unlock();
    assert!(s.command(&Command::StopL { a: 50.0 }).is_err());
    s.unlock();
    // a speedl that runs into the table: stopped where it would leave the box
    s.command(&Command::SpeedL {
        xd: [0.0, 0.0, -0.5, 0.0, 0.0, 0.0],
        a: 2.0,
        t: 5.0,
    })
    .unwrap();
    let err = (0..5000).find_map(|_| s.step().err());
    assert!(
        matches!(err, Some(SimError::Limit(ref m)) if m.contains("workspace")),
        "{err:?}"
    );
    assert!(s.tcp().trans[2] >= Limits::default().workspace.min[2]);
    assert!(s.at_rest());
}

#[test]
fn separation_distance_at_default_settings() {
    let s = Separation::measure(sim(), 0.5, 1.5, 0.1).unwrap();
    eprintln!("{s}");
    // stopping from 0.5 m/s at 1.5 m/s^2: v/a and v^2/2a
    assert!(
        (s.stopping_time_s - 1.0 / 3.0).abs() < 2.0 * DT,
        "{}",
        s.stopping_time_s
    );
    assert!(
        (s.stopping_distance_m - 0.25 / 3.0).abs() < 2e-3,
        "{}",
        s.stopping_distance_m
    );
    let by_hand = 1.6 * (0.1 + 0.02 + s.stopping_time_s)
        + 0.5 * 0.02
        + s.stopping_distance_m
        + 0.0
        + 0.05
        + 0.001;
    assert!((s.distance() - by_hand).abs() < 1e-12);
}

#[test]
fn a_movel_issued_while_moving_carries_the_speed_on() {
    let mut s = sim();
    let mut goal = Pose::from_transform(&s.tcp());
    goal.pos[0] += 0.4;
    s.command(&Command::MoveL {
        pose: goal,
        a: 1.5,
        v: 0.25,
    })
    .unwrap();
    for _ in 0..500 {
        s.step().unwrap();
    }
    assert!((s.state().actual_tcp_speed[0] - 0.25).abs() < 1e-9);
    // re-targeted further along the same line: no dip, and the closed form of a profile that
    // starts at cruise speed
    let from = s.tcp().trans[0];
    goal.pos[0] += 0.1;
    let length = goal.pos[0] - from;
    s.command(&Command::MoveL {
        pose: goal,
        a: 1.5,
        v: 0.25,
    })
    .unwrap();
    let t0 = s.time();
    let mut slowest: f64 = 1.0;
    while !s.at_rest() {
        s.step().unwrap();
        if s.tcp().trans[0] < goal.pos[0] - 0.25 * 0.25 / 3.0 - 0.01 {
            slowest = slowest.min(s.state().actual_tcp_speed[0]);
        }
    }
    let want = (length - 0.25 * 0.25 / 3.0) / 0.25 + 0.25 / 1.5;
    assert!((slowest - 0.25).abs() < 1e-6, "{slowest}");
    assert!(
        (s.time() - t0 - want).abs() <= DT + 1e-9,
        "{} vs {want}",
        s.time() - t0
    );
}
