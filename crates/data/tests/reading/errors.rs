//! Bad input: each error names the file, the HDF5 path and what was expected; no panics.

use std::path::Path;

use egopat3d_data::{Clip, ClipPart, Dataset, DatasetSource, Layout};

use crate::fixture::{frame, identity, put_1d, put_f64, recording, write_both};

/// The frames file and the annotation file of a source.
fn files(source: &DatasetSource) -> (&Path, &Path) {
    match source {
        DatasetSource::V1 { data } => (data, data),
        DatasetSource::V2 { rgb, annotations } => (rgb, annotations),
    }
}

fn assert_names(err: &egopat3d_data::DataError, file: &Path, parts: &[&str]) {
    let msg = err.to_string();
    assert!(msg.contains(&file.display().to_string()), "{msg}");
    for p in parts {
        assert!(msg.contains(p), "`{p}` not in: {msg}");
    }
}

#[test]
fn missing_and_unreadable_files() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.hdf5");
    let err = Dataset::open(&DatasetSource::V1 {
        data: missing.clone(),
    })
    .unwrap_err();
    assert_names(&err, &missing, &["file not found", "v1"]);

    let text = dir.path().join("notes.hdf5");
    std::fs::write(&text, "not hdf5").unwrap();
    let err = Dataset::open(&DatasetSource::V1 { data: text.clone() }).unwrap_err();
    assert_names(&err, &text, &["cannot open as HDF5"]);

    let [v1, v2] = write_both(
        dir.path(),
        &[recording("a", "a_1", 2, |_| identity(), vec![])],
    );
    let (_, annotations) = files(&v2);
    let err = Dataset::open(&DatasetSource::V2 {
        rgb: files(&v1).0.to_path_buf(),
        annotations: annotations.to_path_buf(),
    })
    .unwrap_err();
    assert_names(&err, files(&v1).0, &["missing group `color`"]);

    let empty = dir.path().join("empty.hdf5");
    hdf5::File::create(&empty).unwrap();
    let err = Dataset::open(&DatasetSource::V1 {
        data: empty.clone(),
    })
    .unwrap_err();
    assert_names(&err, &empty, &["missing group `sequences`"]);
}

#[test]
fn bad_datasets_and_frames() {
    let dir = tempfile::tempdir().unwrap();
    let good = [1.0, 2.0, 3.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0];
    let recs = [
        recording(
            "s",
            "s_1",
            3,
            |_| identity(),
            vec![("annotrain", vec![good])],
        ),
        recording("s", "s_2", 0, |_| identity(), vec![]),
    ];
    for source in write_both(dir.path(), &recs) {
        let layout = source.layout();
        let (frames_file, meta_file) = files(&source);
        {
            let frames = hdf5::File::open_rw(frames_file).unwrap();
            let meta_rw;
            let meta = if frames_file == meta_file {
                &frames
            } else {
                meta_rw = hdf5::File::open_rw(meta_file).unwrap();
                &meta_rw
            };
            put_1d(
                &frames,
                &layout.color_path("s", "s_2", 1),
                b"this is not an image".as_slice(),
            );
            let jpeg = frame(1);
            put_1d(
                &frames,
                &layout.color_path("s", "s_2", 2),
                &jpeg[..jpeg.len() / 2],
            );
            let png = frame(2);
            put_1d(
                &frames,
                &layout.color_path("s", "s_2", 3),
                &png[..png.len() / 2],
            );
            put_f64(
                &frames,
                &layout.color_path("s", "s_2", 4),
                &[3],
                &[1.0, 2.0, 3.0],
            );
            let ints = vec![1i32; 9];
            put_1d(
                meta,
                &Layout::annotation_path("annovalidate", "s", "s_2"),
                &ints,
            );
            put_f64(
                meta,
                &Layout::annotation_path("annotest", "s", "s_2"),
                &[2, 8],
                &[1.0; 16],
            );
            put_f64(
                meta,
                &layout.odometry_path("s", "s_2", 3),
                &[3, 4],
                &[0.0; 12],
            );
            let mut nan = [0.0; 16];
            nan[5] = f64::NAN;
            put_f64(meta, &layout.odometry_path("s", "s_2", 4), &[4, 4], &nan);
        }
        let ds = Dataset::open(&source).unwrap();
        let color = |f| layout.color_path("s", "s_2", f);
        let err = ds.frame_rgb("s", "s_2", 1, 224).unwrap_err();
        assert_names(&err, frames_file, &[&color(1), "not a decodable JPEG/PNG"]);
        let err = ds.frame_rgb("s", "s_2", 2, 224).unwrap_err();
        assert_names(&err, frames_file, &[&color(2), "truncated JPEG"]);
        let err = ds.frame_rgb("s", "s_2", 3, 224).unwrap_err();
        assert_names(&err, frames_file, &[&color(3), "not a decodable JPEG/PNG"]);
        let err = ds.frame_rgb("s", "s_2", 4, 224).unwrap_err();
        assert_names(
            &err,
            frames_file,
            &[&color(4), "dtype float64", "expected uint8"],
        );
        let err = ds.frame_rgb("s", "s_2", 9, 224).unwrap_err();
        assert_names(
            &err,
            frames_file,
            &[&color(9), "colour frame 9 is beyond the recording"],
        );
        let err = ds.frame_rgb("s", "s_1", 1, 0).unwrap_err();
        assert!(err.to_string().contains("invalid frame size 0"), "{err}");
        let err = ds.frame_bytes("t", "t_1", 1).unwrap_err();
        assert_names(
            &err,
            frames_file,
            &[&layout.color_group("t", "t_1"), "missing group"],
        );

        let err = ds.annotations("annovalidate", "s", "s_2").unwrap_err();
        assert_names(
            &err,
            meta_file,
            &["annovalidate/s/s_2", "int32", "expected float64"],
        );
        let err = ds.clips("annotest").unwrap_err();
        assert_names(&err, meta_file, &["annotest/s/s_2", "[2, 8]", "(N, 9)"]);
        let err = ds.odometry("s", "s_2", 3).unwrap_err();
        assert_names(
            &err,
            meta_file,
            &[&layout.odometry_path("s", "s_2", 3), "[3, 4]", "[4, 4]"],
        );
        let err = ds.odometry("s", "s_2", 4).unwrap_err();
        assert_names(
            &err,
            meta_file,
            &[&layout.odometry_path("s", "s_2", 4), "non-finite"],
        );
        let clip = Clip {
            split: "annotrain".into(),
            scene: "s".into(),
            recording: "s_2".into(),
            start: 3,
            end: 5,
            target: [0.0, 0.0, 1.0],
            row: 0,
            part: ClipPart::A,
        };
        let err = ds.ground_truth(&clip).unwrap_err();
        assert_names(&err, meta_file, &[&layout.odometry_path("s", "s_2", 3)]);
        // The good split still reads.
        assert_eq!(ds.clips("annotrain").unwrap().clips.len(), 2);
    }
}
