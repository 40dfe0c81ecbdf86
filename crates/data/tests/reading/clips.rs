//! The clip index rules on both layouts.

use egopat3d_data::{ClipPart, Dataset, DatasetSource, SkipReason};

use crate::fixture::{identity, recording, write_both};

const NAN: f64 = f64::NAN;

/// Rows of `kitchen_1` in annotrain, one per rule (see the comments).
fn train_rows() -> Vec<[f64; 9]> {
    vec![
        // 0: A kept; B z = 0.05 (kept in v2, not in v1)
        [1.0, 5.0, 12.0, 0.1, 0.2, 0.5, -0.1, 0.0, 0.05],
        // 1: A has 30 frames (> 25, training cap); B z = 0.1 (v1 needs > 0.1)
        [2.0, 32.0, 35.0, 0.0, 0.0, 0.8, 0.0, 0.0, 0.1],
        // 2: A starts with NaN; B kept
        [NAN, 5.0, 9.0, 0.0, 0.0, 0.5, 0.3, 0.1, 0.5],
        // 3: A ends before it starts; B kept
        [10.0, 8.0, 20.0, 0.0, 0.0, 0.5, 0.0, 0.2, 0.6],
        // 4: A kept; B needs frames 36..=45 of a 40-frame recording
        [30.0, 35.0, 45.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.5],
        // 5: A empty (3..3); B kept
        [3.0, 3.0, 4.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.5],
        // 6: both targets behind or on the camera plane
        [4.0, 6.0, 8.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.2],
        // 7: A starts at a fraction; B kept
        [1.5, 4.0, 6.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.5],
    ]
}

fn sources(dir: &std::path::Path) -> [DatasetSource; 2] {
    let long_row = [2.0, 32.0, 35.0, 0.0, 0.0, 0.8, 0.0, 0.0, 0.8];
    let one = [1.0, 3.0, 6.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.5];
    write_both(
        dir,
        &[
            recording(
                "kitchen",
                "kitchen_1",
                40,
                |_| identity(),
                vec![("annotrain", train_rows()), ("annotest", vec![long_row])],
            ),
            recording(
                "kitchen",
                "kitchen_2",
                8,
                |_| identity(),
                vec![("annotest", vec![one])],
            ),
            recording(
                "kitchen",
                "kitchen_10",
                8,
                |_| identity(),
                vec![("annotest", vec![one])],
            ),
            recording(
                "bathroomCabinet",
                "bathroomCabinet_1",
                8,
                |_| identity(),
                vec![("annotest_unseen_v1", vec![one])],
            ),
        ],
    )
}

type Yielded = Vec<(usize, ClipPart, usize, usize)>;

fn yielded(ds: &Dataset, split: &str) -> Yielded {
    let index = ds.clips(split).unwrap();
    index
        .clips
        .iter()
        .map(|c| (c.row, c.part, c.start, c.end))
        .collect()
}

#[test]
fn train_rules_per_layout() {
    use ClipPart::{A, B};
    let dir = tempfile::tempdir().unwrap();
    let [v1, v2] = sources(dir.path());
    let v1 = Dataset::open(&v1).unwrap();
    let v2 = Dataset::open(&v2).unwrap();
    let common: Yielded = vec![
        (0, A, 1, 5),
        (2, B, 5, 9),
        (3, B, 8, 20),
        (4, A, 30, 35),
        (5, B, 3, 4),
        (7, B, 4, 6),
    ];
    let mut v2_expected = common.clone();
    v2_expected.insert(1, (0, B, 5, 12));
    v2_expected.insert(2, (1, B, 32, 35));
    assert_eq!(yielded(&v1, "annotrain"), common);
    assert_eq!(yielded(&v2, "annotrain"), v2_expected);

    let index = v1.clips("annotrain").unwrap();
    let reasons: Vec<(usize, ClipPart, SkipReason)> = index
        .skipped
        .iter()
        .map(|s| (s.row, s.part, s.reason.clone()))
        .collect();
    let behind = |z| SkipReason::TargetNotInFront { z, threshold: 0.1 };
    assert_eq!(
        reasons,
        vec![
            (0, B, behind(0.05)),
            (1, A, SkipReason::TooLongForTraining { frames: 30 }),
            (1, B, behind(0.1)),
            (2, A, SkipReason::NonFinite { column: 0 }),
            (3, A, SkipReason::EndBeforeStart { start: 10, end: 8 }),
            (
                4,
                B,
                SkipReason::BeyondRecording {
                    what: "odometry index",
                    index: 40,
                    path: "sequences/kitchen/kitchen_1/transformation/odometry/odometry40"
                        .to_string()
                }
            ),
            (5, A, SkipReason::Empty),
            (6, A, behind(0.0)),
            (6, B, behind(-0.2)),
            (
                7,
                A,
                SkipReason::NotFrameIndex {
                    column: 0,
                    value: 1.5
                }
            ),
        ]
    );
    // Every half of every row is either yielded or listed, never dropped silently.
    assert_eq!(
        index.clips.len() + index.skipped.len(),
        2 * train_rows().len()
    );
    let clip = &index.clips[0];
    assert_eq!((clip.target, clip.len()), ([0.1, 0.2, 0.5], 4));
    assert_eq!(clip.frames().collect::<Vec<_>>(), vec![2, 3, 4, 5]);
}

#[test]
fn test_splits_are_uncapped_and_in_key_order() {
    use ClipPart::{A, B};
    let dir = tempfile::tempdir().unwrap();
    for source in sources(dir.path()) {
        let ds = Dataset::open(&source).unwrap();
        let index = ds.clips("annotest").unwrap();
        let got: Vec<(&str, ClipPart, usize)> = index
            .clips
            .iter()
            .map(|c| (c.recording.as_str(), c.part, c.len()))
            .collect();
        assert_eq!(
            got,
            vec![
                ("kitchen_1", A, 30),
                ("kitchen_1", B, 3),
                ("kitchen_10", A, 2),
                ("kitchen_10", B, 3),
                ("kitchen_2", A, 2),
                ("kitchen_2", B, 3),
            ]
        );
        assert!(index.skipped.is_empty());
        assert_eq!(
            ds.splits(),
            vec!["annotrain", "annotest", "annotest_unseen_v1"]
        );
        let unseen = ds.clips("annotest_unseen_v1").unwrap();
        assert_eq!(unseen.clips.len(), 2);
        assert_eq!(unseen.clips[0].scene, "bathroomCabinet");
    }
}

#[test]
fn missing_split_is_an_error_naming_file_and_path() {
    let dir = tempfile::tempdir().unwrap();
    for source in sources(dir.path()) {
        let ds = Dataset::open(&source).unwrap();
        let err = ds.clips("annovalidate").unwrap_err().to_string();
        assert!(err.contains("missing group `annovalidate`"), "{err}");
        assert!(
            err.contains(&ds.annotations_file().display().to_string()),
            "{err}"
        );
    }
}
