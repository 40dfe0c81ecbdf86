//! Result folders: the numpy.savetxt / test_DDP.py formats, reading, pairing, scoring, bad input.

use std::path::Path;

use egopat3d_eval::result_folder::{read_ground_truth, read_predictions};
use egopat3d_eval::{EvalError, evaluate_dir, list_clips, read_clip, write_clip_result};

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

#[test]
fn writer_uses_savetxt_and_python_float_formats() {
    let dir = tempfile::tempdir().unwrap();
    let gt = [[0.1, -2.5, 1e-7], [123456.789, 0.0, 1.0 / 3.0]];
    let pred = [[1e-5, 123.0, -0.25], [0.30000000000000004, 1e16, 2.0]];
    write_clip_result(dir.path(), "kitchen", "kitchen_1", 10, 12, &pred, &gt).unwrap();
    let folder = dir.path().join("kitchen/kitchen_1");
    // np.savetxt(f, gt) and str(float(v)) as printed by numpy 2.4 / CPython 3
    assert_eq!(
        std::fs::read_to_string(folder.join("10-12_gt.txt")).unwrap(),
        "1.000000000000000056e-01 -2.500000000000000000e+00 9.999999999999999547e-08\n\
         1.234567890000000043e+05 0.000000000000000000e+00 3.333333333333333148e-01\n"
    );
    assert_eq!(
        std::fs::read_to_string(folder.join("10-12.txt")).unwrap(),
        "1e-05,123.0,-0.25\n0.30000000000000004,1e+16,2.0\n"
    );
    // the round trip is exact: 19 significant digits and shortest repr both round-trip
    let clips = list_clips(dir.path()).unwrap();
    assert_eq!(clips.len(), 1);
    assert_eq!((clips[0].start, clips[0].end), (10, 12));
    let (p, g) = read_clip(&clips[0]).unwrap();
    assert_eq!(p, pred.to_vec());
    assert_eq!(g, gt.to_vec());
    // no temp files left behind
    let names: Vec<_> = std::fs::read_dir(&folder)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn reads_what_the_authors_code_writes() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("bathroomCabinet/bathroomCabinet_1");
    // test_DDP.py: str(float(x)) joined by ',' ; a trailing stray number as eval.py tolerates
    write(
        &rec.join("5-8.txt"),
        "0.1,0.2,0.3\n-1e-05,2.5,3.0\n0.0,0.0,1.0\n0.5\n",
    );
    // np.savetxt default, plus a comment and blank line np.loadtxt would skip
    write(
        &rec.join("5-8_gt.txt"),
        "# gt\n1.000000000000000056e-01 2.000000000000000111e-01 2.999999999999999889e-01\n\n\
         0.000000000000000000e+00 2.500000000000000000e+00 3.000000000000000000e+00\n\
         0.000000000000000000e+00 0.000000000000000000e+00 2.000000000000000000e+00\n",
    );
    // eval.py writes figures into newfigure/{scene}/{recording}/ inside the result folder
    write(
        &dir.path()
            .join("newfigure/bathroomCabinet/bathroomCabinet_1/test5-8.jpg"),
        "x",
    );
    write(&dir.path().join("eval.csv"), "x");
    let clips = list_clips(dir.path()).unwrap();
    assert_eq!(clips.len(), 1);
    let (p, g) = read_clip(&clips[0]).unwrap();
    assert_eq!(p, vec![[0.1, 0.2, 0.3], [-1e-5, 2.5, 3.0], [0.0, 0.0, 1.0]]);
    assert_eq!(g[2], [0.0, 0.0, 2.0]);
    // errors 0, 1e-5, 1 at x = 0, 0.5, 1 -> stages (cm): 0, nothing in 1..=3, 1e-3 at 4 and 5 ...
    // but stages 1..=3 are empty in the only clip, so the folder cannot be scored
    match evaluate_dir(dir.path()) {
        Err(EvalError::EmptyStage { stage: 1, .. }) => {}
        other => panic!("expected EmptyStage 1, got {other:?}"),
    }
}

/// Writes a clip with per-frame errors `errors` (pred = gt + (0, e, 0)).
fn clip(dir: &Path, scene: &str, rec: &str, start: usize, errors: &[f64]) {
    let gt: Vec<[f64; 3]> = (0..errors.len())
        .map(|i| [0.1 * i as f64, 0.2, 1.5])
        .collect();
    let pred: Vec<[f64; 3]> = gt
        .iter()
        .zip(errors)
        .map(|(g, e)| [g[0], g[1] + e, g[2]])
        .collect();
    write_clip_result(dir, scene, rec, start, start + errors.len(), &pred, &gt).unwrap();
}

#[test]
fn recordings_are_averaged_over_their_clips_then_over_recordings() {
    let dir = tempfile::tempdir().unwrap();
    let ramp: Vec<f64> = (0..11).map(|i| i as f64).collect(); // stage b: frames b, b+1 -> b + 0.5
    clip(dir.path(), "desk", "desk_1", 0, &ramp);
    clip(dir.path(), "desk", "desk_1", 11, &[3.0; 11]);
    clip(dir.path(), "sink", "sink_2", 100, &[6.0; 11]);
    let r = evaluate_dir(dir.path()).unwrap();
    assert_eq!((r.recordings, r.clips), (2, 3));
    // desk_1: ((b + 0.5) + 3) / 2 m, sink_2: 6 m; table: mean of the two, x100
    // = ((b + 3.5) / 2 + 6) / 2 * 100 = 387.5 + 25 b cm (the clip mean would give 333.3 + 33.3 b)
    for b in 0..10 {
        let by_hand = 387.5 + 25.0 * b as f64;
        assert!(
            (r.stages[b] - by_hand).abs() < 1e-9,
            "stage {b}: {}",
            r.stages[b]
        );
    }
    // Overall = sum (387.5 + 25 b)(18 - b) / 135 = (387.5 * 135 + 25 * (18 * 45 - 285)) / 135
    let overall = (387.5 * 135.0 + 25.0 * (810.0 - 285.0)) / 135.0;
    assert!(
        (r.overall - overall).abs() < 1e-9,
        "{} vs {overall}",
        r.overall
    );
    assert_eq!(r.name, dir.path().file_name().unwrap().to_string_lossy());
}

#[test]
fn a_recording_missing_a_stage_is_left_out_of_that_stage() {
    let dir = tempfile::tempdir().unwrap();
    clip(dir.path(), "a", "a_1", 0, &[1.0; 11]);
    clip(dir.path(), "b", "b_1", 0, &[2.0, 4.0]); // stages 0 and 9 only
    let r = evaluate_dir(dir.path()).unwrap();
    assert!((r.stages[0] - 150.0).abs() < 1e-9);
    assert!((r.stages[5] - 100.0).abs() < 1e-9);
    assert!((r.stages[9] - 250.0).abs() < 1e-9);
}

#[test]
fn missing_folder_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope");
    let e = evaluate_dir(&missing).unwrap_err();
    assert!(
        matches!(e, EvalError::Io { ref path, .. } if path == &missing),
        "{e}"
    );
    assert!(e.to_string().contains("nope"));
    let e = evaluate_dir(dir.path()).unwrap_err();
    assert!(matches!(e, EvalError::NoResults { .. }), "{e}");
}

#[test]
fn unparsable_line_names_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("s/s_1");
    write(&rec.join("0-3.txt"), "1,2,3\n1,oops,3\n1,2,3\n");
    write(&rec.join("0-3_gt.txt"), "1 2 3\n1 2 3\n1 2 3\n");
    let e = evaluate_dir(dir.path()).unwrap_err();
    match &e {
        EvalError::Parse { path, line, .. } => {
            assert_eq!(path, &rec.join("0-3.txt"));
            assert_eq!(*line, 2);
        }
        other => panic!("{other:?}"),
    }
    assert!(
        e.to_string().contains("0-3.txt:2:") && e.to_string().contains("oops"),
        "{e}"
    );
    // a gt row with 2 columns
    write(&rec.join("0-3.txt"), "1,2,3\n1,2,3\n1,2,3\n");
    write(&rec.join("0-3_gt.txt"), "1 2 3\n1 2\n1 2 3\n");
    let e = evaluate_dir(dir.path()).unwrap_err();
    assert!(
        e.to_string()
            .contains("0-3_gt.txt:2: 2 columns, expected 3"),
        "{e}"
    );
    // a short line followed by data would misalign eval.py's rows: refused
    write(&rec.join("0-3_gt.txt"), "1 2 3\n1 2 3\n1 2 3\n");
    write(&rec.join("0-3.txt"), "1,2,3\n\n1,2,3\n1,2,3\n");
    let e = evaluate_dir(dir.path()).unwrap_err();
    assert!(e.to_string().contains("0-3.txt:2: fewer than 3"), "{e}");
}

#[test]
fn nan_and_length_mismatch_and_missing_gt_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("s/s_1");
    write(&rec.join("0-2.txt"), "1,2,3\nnan,2,3\n");
    write(&rec.join("0-2_gt.txt"), "1 2 3\n1 2 3\n");
    let e = evaluate_dir(dir.path()).unwrap_err();
    assert!(
        e.to_string().contains("0-2.txt:2: \"nan\" is not finite"),
        "{e}"
    );
    write(&rec.join("0-2.txt"), "1,2,3\n1,2,3\n1,2,3\n");
    let e = evaluate_dir(dir.path()).unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::LengthMismatch {
                pred_rows: 3,
                gt_rows: 2,
                ..
            }
        ),
        "{e}"
    );
    std::fs::remove_file(rec.join("0-2_gt.txt")).unwrap();
    let e = evaluate_dir(dir.path()).unwrap_err();
    assert!(matches!(e, EvalError::MissingGroundTruth { .. }), "{e}");
    write(&rec.join("0-2.txt"), "");
    write(&rec.join("0-2_gt.txt"), "");
    assert!(matches!(
        read_predictions(&rec.join("0-2.txt")),
        Err(EvalError::Empty { .. })
    ));
    assert!(matches!(
        read_ground_truth(&rec.join("0-2_gt.txt")),
        Err(EvalError::Empty { .. })
    ));
}

#[test]
fn writer_refuses_bad_clips() {
    let dir = tempfile::tempdir().unwrap();
    let p = [[1.0, 2.0, 3.0]];
    let bad = [
        write_clip_result(dir.path(), "s", "r", 0, 1, &p, &[]),
        write_clip_result(dir.path(), "s", "r", 0, 1, &[[f64::NAN, 0.0, 0.0]], &p),
        write_clip_result(dir.path(), "s", "r", 0, 1, &p, &[[0.0, f64::INFINITY, 0.0]]),
        write_clip_result(dir.path(), "../x", "r", 0, 1, &p, &p),
        write_clip_result(dir.path(), "s", "", 0, 1, &p, &p),
    ];
    for r in bad {
        assert!(matches!(r, Err(EvalError::BadClip { .. })), "{r:?}");
    }
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "nothing written"
    );
}
