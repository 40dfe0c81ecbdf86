//! SINTEF's ur_rtde (PyPI `ur-rtde`, from the tests' venv) as a peer RTDE client of the fake:
//! it must read `actual_q` and `actual_TCP_pose` equal to the simulator's.

use std::path::PathBuf;
use std::process::Command;

use egopat3d_robot::fake::{FakeController, FakeOptions};

/// The venv's python: `EGOPAT3D_TEST_VENV` or `<workspace>/.cache/test-venv`.
fn venv_python() -> PathBuf {
    let venv = std::env::var_os("EGOPAT3D_TEST_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../.cache/test-venv")
        });
    let py = venv.join("bin/python");
    assert!(
        py.exists(),
        "{} is missing: run scripts/test-setup.sh (it makes the venv with the ur-rtde package)",
        py.display()
    );
    py
}

fn read_with_ur_rtde(variables: &str) -> serde_json::Value {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/ur_rtde_peer.py");
    let out = Command::new(venv_python())
        .arg(&script)
        .args(["127.0.0.1", "500", variables])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "ur_rtde failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap_or("");
    serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {stdout}"))
}

/// Doubles sent as the hex of their bits (exact, unlike decimal JSON).
fn doubles(v: &serde_json::Value) -> Vec<f64> {
    let hex: Vec<String> = serde_json::from_value(v.clone()).unwrap();
    hex.iter()
        .map(|h| f64::from_bits(u64::from_str_radix(h, 16).unwrap()))
        .collect()
}

#[test]
fn ur_rtde_receive_interface_reads_the_fake() {
    // ur_rtde's receive interface always uses port 30004
    let f = FakeController::start(FakeOptions {
        script_port: 0,
        dashboard_port: 0,
        ..FakeOptions::default()
    })
    .unwrap();
    let want = f.state();
    for variables in ["timestamp,actual_q,actual_TCP_pose", ""] {
        let got = read_with_ur_rtde(variables);
        assert_eq!(got["connected"], true, "{got}");
        let q = doubles(&got["actual_q"]);
        let pose = doubles(&got["actual_TCP_pose"]);
        assert_eq!(q, want.actual_q, "variables {variables:?}");
        assert_eq!(pose, want.actual_tcp_pose, "variables {variables:?}");
        assert!(got["timestamp"].as_f64().unwrap() > 0.0);
        if variables.is_empty() {
            assert_eq!(got["robot_mode"], 7);
            assert_eq!(got["safety_mode"], 1);
        }
    }
}
