//! Calibration files (4x4 text and JSON, MoveIt / easy_handeye YAML) and head poses.

use egopat3d_robot::calibration::{CameraToBase, HeadPoses, load};
use egopat3d_robot::pose::Transform;

fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn close(a: [f64; 3], b: [f64; 3]) -> bool {
    (0..3).all(|i| (a[i] - b[i]).abs() < 1e-12)
}

#[test]
fn the_three_formats_give_the_same_transform() {
    let dir = tempfile::tempdir().unwrap();
    // 90 degrees about z, then (0.5, -0.2, 0.1)
    let text = write(
        &dir,
        "cam.txt",
        "0 -1 0 0.5\n1 0 0 -0.2\n0 0 1 0.1\n0 0 0 1\n",
    );
    let json = write(
        &dir,
        "cam.json",
        r#"{"matrix": [[0,-1,0,0.5],[1,0,0,-0.2],[0,0,1,0.1],[0,0,0,1]]}"#,
    );
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let yaml = write(
        &dir,
        "cam.yaml",
        &format!(
            "eye_on_hand: false\nrobot_base_frame: base_link\ntracking_base_frame: camera\ntransformation:\n  qw: {s}\n  qx: 0.0\n  qy: 0.0\n  qz: {s}\n  x: 0.5\n  y: -0.2\n  z: 0.1\n"
        ),
    );
    let ros = write(
        &dir,
        "pose.yml",
        &format!(
            "translation:\n  x: 0.5\n  y: -0.2\n  z: 0.1\nrotation:\n  x: 0.0\n  y: 0.0\n  z: {s}\n  w: {s}  # a comment\n"
        ),
    );
    for p in [text, json, yaml, ros] {
        let t = load(&p).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            close(t.apply([1.0, 0.0, 0.0]), [0.5, 0.8, 0.1]),
            "{}: {:?}",
            p.display(),
            t.apply([1.0, 0.0, 0.0])
        );
    }
}

#[test]
fn malformed_calibrations_are_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    for (name, text, why) in [
        ("a.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n", "12 numbers"),
        (
            "b.txt",
            "2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
            "not a rotation",
        ),
        ("c.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n", "last row"),
        (
            "d.txt",
            "1 0 0 x\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
            "not a number",
        ),
        ("e.json", "[[1,0,0,0],[0,1,0,0]]", "not a 4x4"),
        (
            "f.yaml",
            "transformation:\n  x: 0\n  y: 0\n  z: 0\n  qx: 0\n  qy: 0\n  qz: 0\n  qw: 2\n",
            "norm",
        ),
        (
            "g.yaml",
            "transformation:\n  x: 0\n  y: 0\n",
            "no 'translation.z'",
        ),
        ("h.yaml", "just text\n", "key: value"),
    ] {
        let p = write(&dir, name, text);
        let e = load(&p).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains(why), "{name}: {e}");
    }
    let e = load(&dir.path().join("missing.yaml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("missing.yaml") && e.contains("cannot read"),
        "{e}"
    );
}

#[test]
fn head_poses_move_the_camera() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        &dir,
        "head.jsonl",
        "{\"t\": 0.0, \"matrix\": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}\n{\"t\": 1.0, \"matrix\": [[1,0,0,1],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}\n",
    );
    let m = CameraToBase {
        calibration: Transform::IDENTITY,
        head: Some(HeadPoses::load(&p).unwrap()),
    };
    assert_eq!(m.map(-0.1, [0.0; 3]), None);
    assert_eq!(m.map(0.5, [0.0; 3]), Some([0.0; 3]));
    assert_eq!(m.map(1.5, [0.0; 3]), Some([1.0, 0.0, 0.0]));
    let bad = write(
        &dir,
        "bad.jsonl",
        "{\"t\": 1.0, \"matrix\": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}\n{\"t\": 0.5, \"matrix\": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}\n",
    );
    let e = HeadPoses::load(&bad).unwrap_err().to_string();
    assert!(e.contains("line 2") && e.contains("out of order"), "{e}");
}
