//! URScript lines: the exact text of each command, the parser's answers, random lines.

use egopat3d_robot::pose::Pose;
use egopat3d_robot::script::{Command, parse_line};
use proptest::prelude::*;

#[test]
fn commands_print_as_urscript() {
    let m = Command::MoveL {
        pose: Pose::from_array([0.1, -0.7, 0.3, 2.5, 0.0, -0.0]),
        a: 1.2,
        v: 0.25,
    };
    assert_eq!(
        m.to_string(),
        "movel(p[0.1,-0.7,0.3,2.5,0.0,0.0], a=1.2, v=0.25)"
    );
    let s = Command::SpeedL {
        xd: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
        a: 1.5,
        t: 0.1,
    };
    assert_eq!(s.to_string(), "speedl([0.0,0.0,0.5,0.0,0.0,0.0], 1.5, 0.1)");
    assert_eq!(Command::StopL { a: 1.5 }.to_string(), "stopl(1.5)");
    // ten decimals, rounded; no negative zero
    assert_eq!(
        Command::StopL { a: 2.0 / 3.0 }.to_string(),
        "stopl(0.6666666667)"
    );
    assert_eq!(egopat3d_robot::script::num(-1e-17), "0.0");
    for c in [m, s, Command::StopL { a: 1.5 }] {
        let back = parse_line(&c.to_string()).unwrap();
        assert_eq!(back.to_string(), c.to_string());
    }
}

#[test]
fn the_parser_takes_urscript_forms_and_rejects_the_rest() {
    let ok = |l: &str| parse_line(l).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        ok("movel(p[0.1, -0.5, 0.3, 0, 3.0, 0], 1.0, 0.2)"),
        Command::MoveL {
            pose: Pose::from_array([0.1, -0.5, 0.3, 0.0, 3.0, 0.0]),
            a: 1.0,
            v: 0.2
        }
    );
    assert_eq!(
        ok("  speedl([0,0,0.1,0,0,0], a=0.5, t=0.1)\r"),
        Command::SpeedL {
            xd: [0.0, 0.0, 0.1, 0.0, 0.0, 0.0],
            a: 0.5,
            t: 0.1
        }
    );
    assert_eq!(ok("stopl(a=2)"), Command::StopL { a: 2.0 });
    // movel's defaults: a = 1.2, v = 0.25
    assert_eq!(
        ok("movel(p[0,0,0,0,0,0])"),
        Command::MoveL {
            pose: Pose::from_array([0.0; 6]),
            a: 1.2,
            v: 0.25
        }
    );
    for (line, why) in [
        ("set_digital_out(1, True)", "not a command"),
        ("movel([0,0,0,0,0,0], a=1, v=1)", "must be a pose"),
        ("movel(p[0,0,0], a=1, v=1)", "needs 6 numbers"),
        ("movel(p[0,0,0,0,0,0], a=1, v=1, r=0.05)", "not supported"),
        ("speedl([0,0,0,0,0,0], 1)", "missing argument 't'"),
        ("speedl([0,0,0,0,0,0], 1, -1)", "must be > 0"),
        ("stopl(nan)", "number"),
        ("stopl(1e999)", "non-finite"),
        ("stopl(1) stopl(1)", "unexpected text"),
        ("stopl(a=1, a=2)", "given twice"),
        ("stopl(b=1)", "unknown argument"),
        ("", "empty"),
        ("def prog():", "not a command"),
        ("movel", "not a call"),
    ] {
        let e = parse_line(line).expect_err(line);
        assert!(e.reason.contains(why), "{line:?}: {}", e.reason);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5000))]

    #[test]
    fn random_lines_never_panic(line in "\\PC{0,80}") {
        let _ = parse_line(&line);
    }

    #[test]
    fn mangled_commands_never_panic(cut in 0usize..60, junk in "[ p\\[\\]\\(\\),=.0-9eE+-]{0,12}") {
        for base in ["movel(p[0.1,-0.7,0.3,2.5,0.0,0.0], a=1.2, v=0.25)", "speedl([0.0,0.0,0.5,0.0,0.0,0.0], 1.5, 0.1)"] {
            let cut = cut.min(base.len());
            let line = format!("{}{}{}", &base[..cut], junk, &base[cut..]);
            let _ = parse_line(&line);
        }
    }
}
