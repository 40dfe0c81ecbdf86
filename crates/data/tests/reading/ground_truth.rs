//! Per-frame ground truth against closed forms computed without matrices.

use egopat3d_data::{Clip, Dataset};

use crate::fixture::{Mat4, identity, recording, rz_t, write_both};

const THETA: f64 = 0.07;
const STEP: [f64; 3] = [0.03, -0.01, 0.02];

/// odometry[k] of the three recordings: a constant screw step, pure translations, pure
/// rotations about z by varying angles.
fn screw(_: usize) -> Mat4 {
    rz_t(THETA, STEP)
}
fn translation(k: usize) -> Mat4 {
    let mut m = identity();
    m[0][3] = 0.01 * k as f64;
    m[1][3] = -0.02;
    m[2][3] = 0.005 * (k * k) as f64;
    m
}
fn angle(k: usize) -> f64 {
    0.05 * k as f64 - 0.3
}
fn rotation(k: usize) -> Mat4 {
    rz_t(angle(k), [0.0; 3])
}

/// Rotates (x, y) by `a` about z.
fn rot(a: f64, p: [f64; 3]) -> [f64; 3] {
    let (s, c) = a.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]
}

/// Step i of a clip starting at s, in closed form for each recording.
fn expected(recording: &str, s: usize, i: usize, p: [f64; 3]) -> [f64; 3] {
    match recording {
        // O_i = T^(i+1), T = [R | t]: O_i = [R^(i+1) | sum_{j<=i} R^j t], so
        // P = R^-(i+1) (p - sum_{j=0}^{i} R^j t); R^j = Rz(j theta).
        "screw_1" => {
            let mut q = p;
            for j in 0..=i {
                let t = rot(j as f64 * THETA, STEP);
                q = [q[0] - t[0], q[1] - t[1], q[2] - t[2]];
            }
            rot(-((i + 1) as f64) * THETA, q)
        }
        // Translations add up: P = p - sum_k t_k.
        "translation_1" => {
            let ks = s..=s + i;
            let tx: f64 = ks.clone().map(|k| 0.01 * k as f64).sum();
            let tz: f64 = ks.map(|k| 0.005 * (k * k) as f64).sum();
            [p[0] - tx, p[1] + 0.02 * (i + 1) as f64, p[2] - tz]
        }
        // Rotations about z add up: P = Rz(-sum_k theta_k) p.
        "rotation_1" => rot(-(s..=s + i).map(angle).sum::<f64>(), p),
        other => panic!("no closed form for {other}"),
    }
}

#[test]
fn chained_odometry_matches_closed_forms_in_both_layouts() {
    let dir = tempfile::tempdir().unwrap();
    let rows = vec![
        [2.0, 9.0, 20.0, 0.3, -0.2, 0.9, -0.4, 0.1, 1.2],
        [0.0, 1.0, 19.0, 0.1, 0.1, 0.5, 0.2, -0.3, 0.7],
    ];
    let recs = [
        recording(
            "screw",
            "screw_1",
            24,
            screw,
            vec![("annotest", rows.clone())],
        ),
        recording(
            "translation",
            "translation_1",
            24,
            translation,
            vec![("annotest", rows.clone())],
        ),
        recording(
            "rotation",
            "rotation_1",
            24,
            rotation,
            vec![("annotest", rows)],
        ),
    ];
    for source in write_both(dir.path(), &recs) {
        let ds = Dataset::open(&source).unwrap();
        let index = ds.clips("annotest").unwrap();
        assert_eq!(index.clips.len(), 12);
        for clip in &index.clips {
            let gt = ds.ground_truth(clip).unwrap();
            assert_eq!(gt.len(), clip.len());
            for (i, got) in gt.iter().enumerate() {
                let want = expected(&clip.recording, clip.start, i, clip.target);
                for d in 0..3 {
                    assert!(
                        (got[d] - want[d]).abs() < 1e-9,
                        "{:?} {} step {i}: {got:?} vs {want:?}",
                        source.layout(),
                        clip.recording
                    );
                }
            }
        }
    }
}

#[test]
fn ground_truth_of_a_clip_beyond_the_odometry_names_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let row = [1.0, 2.0, 4.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0];
    let recs = [recording(
        "screw",
        "screw_1",
        6,
        screw,
        vec![("annotest", vec![row])],
    )];
    for source in write_both(dir.path(), &recs) {
        let ds = Dataset::open(&source).unwrap();
        let clip = Clip {
            split: "annotest".into(),
            scene: "screw".into(),
            recording: "screw_1".into(),
            start: 3,
            end: 9,
            target: [0.0, 0.0, 1.0],
            row: 0,
            part: egopat3d_data::ClipPart::A,
        };
        let err = ds.ground_truth(&clip).unwrap_err().to_string();
        assert!(
            err.contains(&ds.odometry_path("screw", "screw_1", 6)),
            "{err}"
        );
        assert!(
            err.contains("odometry index 6 is beyond the recording"),
            "{err}"
        );
        let backwards = Clip {
            start: 5,
            end: 2,
            ..clip
        };
        let err = ds.ground_truth(&backwards).unwrap_err().to_string();
        assert!(err.contains("annotest/screw/screw_1"), "{err}");
    }
}
