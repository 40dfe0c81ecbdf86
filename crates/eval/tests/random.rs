//! The Random baseline: its box, its sampling, its result folder (in memory and on synthetic HDF5).

use std::path::Path;

use egopat3d_data::synth::{SynthConfig, SynthPreset, generate};
use egopat3d_data::{Clip, ClipPart, Dataset, Layout};
use egopat3d_eval::{
    ClipSource, EvalError, LabelBox, RandomBaseline, evaluate_dir, list_clips, read_clip,
    run_random_baseline,
};

/// A dataset held in memory: (clip, per-frame ground truth).
struct Memory(Vec<(Clip, Vec<[f64; 3]>)>);

impl ClipSource for Memory {
    fn split_clips(&self, split: &str) -> egopat3d_eval::Result<Vec<Clip>> {
        Ok(self.0.iter().filter(|(c, _)| c.split == split).map(|(c, _)| c.clone()).collect())
    }
    fn clip_ground_truth(&self, clip: &Clip) -> egopat3d_eval::Result<Vec<[f64; 3]>> {
        Ok(self.0.iter().find(|(c, _)| c == clip).map(|(_, g)| g.clone()).unwrap_or_default())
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
        clip("annotrain", "room_1", 0, vec![[-1.0, 0.5, 2.0], [0.0, 0.25, 1.0]]),
        clip("annotrain", "room_1", 2, vec![[0.5, -0.5, 3.0]]),
        // test labels far outside the training box must not widen it
        clip("annotest", "room_2", 4, (0..12).map(|i| [9.0, 9.0, 9.0 + i as f64]).collect()),
        clip("annotest", "room_3", 0, vec![[0.0, 0.0, 1.0]; 20]),
    ])
}

#[test]
fn box_is_min_max_of_training_labels() {
    let b = LabelBox::of_split(&memory(), "annotrain").unwrap();
    assert_eq!(b.min, [-1.0, -0.5, 1.0]);
    assert_eq!(b.max, [0.5, 0.5, 3.0]);
    let empty = Memory(vec![]);
    assert!(matches!(LabelBox::of_split(&empty, "annotrain"), Err(EvalError::NoLabels { .. })));
}

#[test]
fn points_are_uniform_in_the_box_and_seeded() {
    let b = LabelBox { min: [-1.0, -0.5, 1.0], max: [0.5, 0.5, 3.0] };
    let draw = |seed| RandomBaseline::new(b, seed).unwrap().predict(4000);
    let a = draw(7);
    assert_eq!(a, draw(7), "same seed, same points");
    assert_ne!(a, draw(8));
    for k in 0..3 {
        let (lo, hi) = (b.min[k], b.max[k]);
        assert!(a.iter().all(|p| lo <= p[k] && p[k] <= hi), "axis {k} inside");
        // uniform: mean near the centre (sd of the mean = width / sqrt(12 * 4000) ~ 0.0046 width)
        let mean = a.iter().map(|p| p[k]).sum::<f64>() / a.len() as f64;
        assert!((mean - (lo + hi) / 2.0).abs() < 0.03 * (hi - lo), "axis {k} mean {mean}");
        // and each tenth of the axis gets about a tenth of the points
        for t in 0..10 {
            let (a0, a1) = (lo + (hi - lo) * t as f64 / 10.0, lo + (hi - lo) * (t + 1) as f64 / 10.0);
            let share = a.iter().filter(|p| a0 <= p[k] && p[k] < a1).count() as f64 / 4000.0;
            assert!((share - 0.1).abs() < 0.025, "axis {k} tenth {t}: {share}");
        }
    }
    // a flat axis is allowed and always gives its one value
    let flat = LabelBox { min: [1.0, 2.0, 3.0], max: [1.0, 2.0, 4.0] };
    let p = RandomBaseline::new(flat, 1).unwrap().predict(10);
    assert!(p.iter().all(|p| p[0] == 1.0 && p[1] == 2.0 && (3.0..=4.0).contains(&p[2])));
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
        let want = &data.0.iter().find(|(k, _)| k.recording == c.recording).unwrap().1;
        assert_eq!(&gt, want, "ground truth written as given");
        assert!(pred.iter().all(|p| (0..3).all(|k| run.bbox.min[k] <= p[k] && p[k] <= run.bbox.max[k])));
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
    assert_ne!(std::fs::read_to_string(&clips[0].pred).unwrap(), first, "new seed, new points");
}

#[test]
fn random_baseline_on_synthetic_hdf5() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = SynthConfig {
        preset: SynthPreset::Tiny,
        seed: 5,
        layout: Layout::V2,
        out_dir: dir.path().join("synth"),
    };
    let t = std::time::Instant::now();
    let synth = generate(&cfg).unwrap();
    eprintln!("synth {:?}", t.elapsed());
    let data = Dataset::open(&synth.source).unwrap();
    let out = dir.path().join("random_annotest");
    let run = run_random_baseline(&data, "annotest", 0, &out, false).unwrap();
    let test_clips = data.clips("annotest").unwrap().clips;
    assert_eq!(run.clips, test_clips.len());
    assert!(run.clips > 0);
    let written = list_clips(&out).unwrap();
    assert_eq!(written.len(), test_clips.len());
    for c in &test_clips {
        let files = written
            .iter()
            .find(|w| (&w.scene, &w.recording, w.start, w.end) == (&c.scene, &c.recording, c.start, c.end))
            .unwrap_or_else(|| panic!("clip {c:?} not written"));
        let (pred, gt) = read_clip(files).unwrap();
        assert_eq!(gt, data.ground_truth(c).unwrap(), "gt round-trips bit for bit");
        assert_eq!(pred.len(), c.len());
    }
    eprintln!("run {:?}", t.elapsed());
    let r = evaluate_dir(&out).unwrap();
    eprintln!("eval {:?}", t.elapsed());
    assert!(r.stages.iter().all(|s| s.is_finite() && *s > 0.0), "{r:?}");
    assert!(out_is(&out, "random_annotest") && r.name == "random_annotest");
}

fn out_is(p: &Path, name: &str) -> bool {
    p.file_name().is_some_and(|n| n == name)
}
