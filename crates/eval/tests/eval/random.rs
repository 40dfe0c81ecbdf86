//! The Random baseline: its box, its sampling, its result folder (in memory and on synthetic HDF5).

use std::path::Path;

use egopat3d_data::{Clip, ClipPart, Dataset, DatasetSource};
use egopat3d_eval::{
    ClipSource, EvalError, LabelBox, RandomBaseline, evaluate_dir, list_clips, read_clip,
    run_random_baseline,
};

/// A dataset held in memory: (clip, per-frame ground truth).
struct Memory(Vec<(Clip, Vec<[f64; 3]>)>);

impl ClipSource for Memory {
    fn split_clips(&self, split: &str) -> egopat3d_eval::Result<Vec<Clip>> {
        Ok(self
            .0
            .iter()
            .filter(|(c, _)| c.split == split)
            .map(|(c, _)| c.clone())
            .collect())
    }
    fn clip_ground_truth(&self, clip: &Clip) -> egopat3d_eval::Result<Vec<[f64; 3]>> {
        Ok(self
            .0
            .iter()
            .find(|(c, _)| c == clip)
            .map(|(_, g)| g.clone())
            .unwrap_or_default())
    }
}

fn clip(split: &str, rec: &str, start: usize, gt: Vec<[f64; 3]>) -> (Clip, Vec<[f64; 3]>) {
    let c = Clip {
        split: split.into(),
        scene: "room".into(),
        recording: rec.into(),
        start,
        end: start + gt.len(),
        target: gt[0],
        row: 0,
        part: ClipPart::A,
    };
    (c, gt)
}

fn memory() -> Memory {
    Memory(vec![
        clip(
            "annotrain",
            "room_1",
            0,
            vec![[-1.0, 0.5, 2.0], [0.0, 0.25, 1.0]],
        ),
        clip("annotrain", "room_1", 2, vec![[0.5, -0.5, 3.0]]),
        // test labels far outside the training box must not widen it
        clip(
            "annotest",
            "room_2",
            4,
            (0..12).map(|i| [9.0, 9.0, 9.0 + i as f64]).collect(),
        ),
        clip("annotest", "room_3", 0, vec![[0.0, 0.0, 1.0]; 20]),
    ])
}

#[test]
fn box_is_min_max_of_training_labels() {
    let b = LabelBox::of_split(&memory(), "annotrain").unwrap();
    assert_eq!(b.min, [-1.0, -0.5, 1.0]);
    assert_eq!(b.max, [0.5, 0.5, 3.0]);
    let empty = Memory(vec![]);
    assert!(matches!(
        LabelBox::of_split(&empty, "annotrain"),
        Err(EvalError::NoLabels { .. })
    ));
}

#[test]
fn points_are_uniform_in_the_box_and_seeded() {
    let b = LabelBox {
        min: [-1.0, -0.5, 1.0],
        max: [0.5, 0.5, 3.0],
    };
    let draw = |seed| RandomBaseline::new(b, seed).unwrap().predict(4000);
    let a = draw(7);
    assert_eq!(a, draw(7), "same seed, same points");
    assert_ne!(a, draw(8));
    for k in 0..3 {
        let (lo, hi) = (b.min[k], b.max[k]);
        assert!(
            a.iter().all(|p| lo <= p[k] && p[k] <= hi),
            "axis {k} inside"
        );
        // uniform: mean near the centre (sd of the mean = width / sqrt(12 * 4000) ~ 0.0046 width)
        let mean = a.iter().map(|p| p[k]).sum::<f64>() / a.len() as f64;
        assert!(
            (mean - (lo + hi) / 2.0).abs() < 0.03 * (hi - lo),
            "axis {k} mean {mean}"
        );
        // and each tenth of the axis gets about a tenth of the points
        for t in 0..10 {
            let (a0, a1) = (
                lo + (hi - lo) * t as f64 / 10.0,
                lo + (hi - lo) * (t + 1) as f64 / 10.0,
            );
            let share = a.iter().filter(|p| a0 <= p[k] && p[k] < a1).count() as f64 / 4000.0;
            assert!((share - 0.1).abs() < 0.025, "axis {k} tenth {t}: {share}");
        }
    }
    // a flat axis is allowed and always gives its one value
    let flat = LabelBox {
        min: [1.0, 2.0, 3.0],
        max: [1.0, 2.0, 4.0],
    };
    let p = RandomBaseline::new(flat, 1).unwrap().predict(10);
    assert!(
        p.iter()
            .all(|p| p[0] == 1.0 && p[1] == 2.0 && (3.0..=4.0).contains(&p[2]))
    );
}

#[test]
fn writes_every_test_clip_and_refuses_a_used_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("random");
    let data = memory();
    let run = run_random_baseline(&data, "annotest", 3, &out, false).unwrap();
    assert_eq!(run.clips, 2);
    let clips = list_clips(&out).unwrap();
    assert_eq!(clips.len(), 2);
    for c in &clips {
        let (pred, gt) = read_clip(c).unwrap();
        let want = &data
            .0
            .iter()
            .find(|(k, _)| k.recording == c.recording)
            .unwrap()
            .1;
        assert_eq!(&gt, want, "ground truth written as given");
        assert!(
            pred.iter()
                .all(|p| (0..3).all(|k| run.bbox.min[k] <= p[k] && p[k] <= run.bbox.max[k]))
        );
    }
    let r = evaluate_dir(&out).unwrap();
    assert_eq!((r.recordings, r.clips), (2, 2));
    match run_random_baseline(&data, "annotest", 3, &out, false) {
        Err(EvalError::NotEmpty { .. }) => {}
        other => panic!("{other:?}"),
    }
    let first = std::fs::read_to_string(&clips[0].pred).unwrap();
    run_random_baseline(&data, "annotest", 4, &out, true).unwrap();
    assert_eq!(list_clips(&out).unwrap().len(), 2);
    assert_ne!(
        std::fs::read_to_string(&clips[0].pred).unwrap(),
        first,
        "new seed, new points"
    );
}

/// Writes a v2 dataset (RGB file + annotation file) whose odometry steps are pure translations
/// by (0, 0, 0.01), so that P_i^gt = target - (0, 0, 0.01 (i + 1)).
fn write_v2(dir: &Path) -> DatasetSource {
    let rgb = dir.join("RGB_dataset.hdf5");
    let ann = dir.join("annotation_transformation.hdf5");
    let (scene, rec_train, rec_test) = ("desk", "desk_1", "desk_2");
    let f = hdf5::File::create(&rgb).unwrap();
    for rec in [rec_train, rec_test] {
        for frame in 1..=22 {
            f.new_dataset::<u8>()
                .shape([4])
                .create(format!("color/{scene}/{rec}/{frame}").as_str())
                .and_then(|d| d.write_raw(&[0xff, 0xd8, 0xff, 0xd9]))
                .unwrap();
        }
    }
    let f = hdf5::File::create(&ann).unwrap();
    let step = [
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.01, 0.0, 0.0, 0.0, 1.0,
    ];
    for rec in [rec_train, rec_test] {
        for k in 0..22 {
            f.new_dataset::<f64>()
                .shape([4, 4])
                .create(format!("transformation/{scene}/{rec}/{k}").as_str())
                .and_then(|d| d.write_raw(&step))
                .unwrap();
        }
    }
    let lines = [
        (
            "annotrain",
            rec_train,
            [0.0, 4.0, 6.0, 0.2, -0.1, 1.0, -0.3, 0.4, 2.0],
        ),
        (
            "annotest",
            rec_test,
            [0.0, 10.0, 22.0, 5.0, 5.0, 5.0, -5.0, -5.0, 3.0],
        ),
    ];
    for (split, rec, row) in lines {
        f.new_dataset::<f64>()
            .shape([1, 9])
            .create(format!("{split}/{scene}/{rec}").as_str())
            .and_then(|d| d.write_raw(&row))
            .unwrap();
    }
    DatasetSource::V2 {
        rgb,
        annotations: ann,
    }
}

#[test]
fn random_baseline_on_a_v2_hdf5_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let data = Dataset::open(&write_v2(dir.path())).unwrap();
    let out = dir.path().join("random_annotest");
    let run = run_random_baseline(&data, "annotest", 0, &out, false).unwrap();
    // train clips: s=0..4 target (0.2, -0.1, 1.0) -> z 0.99 .. 0.96; m=4..6 target
    // (-0.3, 0.4, 2.0) -> z 1.99, 1.98. Box by hand:
    let (min, max) = ([-0.3, -0.1, 0.96], [0.2, 0.4, 1.99]);
    for k in 0..3 {
        assert!((run.bbox.min[k] - min[k]).abs() < 1e-12, "{:?}", run.bbox);
        assert!((run.bbox.max[k] - max[k]).abs() < 1e-12, "{:?}", run.bbox);
    }
    assert_eq!(run.clips, 2);
    let written = list_clips(&out).unwrap();
    let names: Vec<_> = written
        .iter()
        .map(|c| (c.recording.as_str(), c.start, c.end))
        .collect();
    assert_eq!(names, vec![("desk_2", 0, 10), ("desk_2", 10, 22)]);
    let (pred, gt) = read_clip(&written[1]).unwrap();
    assert_eq!(pred.len(), 12);
    for (i, g) in gt.iter().enumerate() {
        let want = [-5.0, -5.0, 3.0 - 0.01 * (i + 1) as f64];
        assert!(
            (0..3).all(|k| (g[k] - want[k]).abs() < 1e-12),
            "row {i}: {g:?}"
        );
    }
    assert!(
        pred.iter()
            .all(|p| (0..3).all(|k| min[k] - 1e-12 <= p[k] && p[k] <= max[k] + 1e-12))
    );
    // ground truth on disk is the reader's, bit for bit
    assert_eq!(
        gt,
        data.ground_truth(&data.clips("annotest").unwrap().clips[1])
            .unwrap()
    );
    let r = evaluate_dir(&out).unwrap();
    assert_eq!(
        (r.recordings, r.clips, r.name.as_str()),
        (1, 2, "random_annotest")
    );
    assert!(
        r.stages.iter().all(|s| s.is_finite() && *s > 100.0),
        "{r:?}"
    );
}
