//! The dataset pass over a small EgoPAT3D v1 HDF5 file written here (frames: shifted crops of the
//! zidane photo as PNG bytes): every frame the loader uses gets a cache entry, hands are found,
//! and a second or interrupted pass resumes from the cache.

use crate::common;

use std::path::Path;

use egopat3d_data::{Cache, Dataset, DatasetSource};
use egopat3d_hands::pass::{fill_landmarks, loader_frames};
use egopat3d_hands::{Complexity, Hands, HandsOptions, load_rgb, model_files};

/// Frames per recording; one annotation row s=0, m=2, e=FRAMES gives clips 1..=2 and 3..=FRAMES.
const FRAMES: usize = 4;

fn write_f64(group: &hdf5::Group, name: &str, shape: [usize; 2], data: &[f64]) {
    group
        .new_dataset::<f64>()
        .shape(shape)
        .create(name)
        .unwrap()
        .write_raw(data)
        .unwrap();
}

fn write_v1(path: &Path, recordings: &[&str]) {
    let photo = load_rgb(&common::setup().1).unwrap();
    let file = hdf5::File::create(path).unwrap();
    let annotations = file
        .create_group("annotest")
        .unwrap()
        .create_group("scene")
        .unwrap();
    let scene = file
        .create_group("sequences")
        .unwrap()
        .create_group("scene")
        .unwrap();
    let eye: Vec<f64> = (0..16)
        .map(|i| if i % 5 == 0 { 1.0 } else { 0.0 })
        .collect();
    for (r, name) in recordings.iter().enumerate() {
        write_f64(
            &annotations,
            name,
            [1, 9],
            &[0.0, 2.0, FRAMES as f64, 0.1, 0.1, 0.5, 0.2, 0.1, 0.6],
        );
        let rec = scene.create_group(name).unwrap();
        let color = rec.create_group("color").unwrap();
        for f in 1..=FRAMES as u32 {
            let crop = image::imageops::crop_imm(
                &photo,
                700 + 6 * f + 30 * r as u32,
                200 + 3 * f,
                480,
                480,
            )
            .to_image();
            let mut png = Vec::new();
            crop.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                .unwrap();
            let ds = color
                .new_dataset::<u8>()
                .shape([png.len()])
                .create(f.to_string().as_str())
                .unwrap();
            ds.write_raw(&png).unwrap();
        }
        let odometry = rec
            .create_group("transformation")
            .unwrap()
            .create_group("odometry")
            .unwrap();
        for k in 0..FRAMES {
            write_f64(&odometry, &format!("odometry{k}"), [4, 4], &eye);
        }
    }
}

#[test]
fn pass_fills_every_loader_frame_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("dataset.hdf5");
    write_v1(&data, &["scene_1", "scene_2"]);
    let source = DatasetSource::V1 { data };
    let ds = Dataset::open(&source).unwrap();
    let recordings = loader_frames(&ds, &["annotest".to_string()]).unwrap();
    assert_eq!(recordings.len(), 2);
    assert_eq!(
        recordings[0].frames.iter().copied().collect::<Vec<_>>(),
        (1..=FRAMES).collect::<Vec<_>>()
    );

    let cache = Cache::new(dir.path().join("cache"));
    let options = HandsOptions {
        model_complexity: Complexity::Lite,
        ..HandsOptions::single_hand()
    };
    let two = HandsOptions {
        max_num_hands: 2,
        ..options
    };
    assert_eq!(two.params(), "mediapipe:lite:track:0.5:0.5:hands2");
    let mut hands = Hands::new(
        &model_files(&common::setup().0, Complexity::Lite).unwrap(),
        options,
    )
    .unwrap();
    let params = hands.options().params();
    assert_eq!(params, "mediapipe:lite:track:0.5:0.5");

    // An interrupted pass: only the first recording got done.
    let first = fill_landmarks(&ds, &cache, &recordings[..1], &mut hands, || {}).unwrap();
    assert_eq!((first.recordings_computed, first.recordings_cached), (1, 0));

    let mut ticks = 0;
    let report = fill_landmarks(&ds, &cache, &recordings, &mut hands, || ticks += 1).unwrap();
    assert_eq!(
        (report.recordings_computed, report.recordings_cached),
        (1, 1)
    );
    assert_eq!((report.frames, ticks), (2 * FRAMES, 2 * FRAMES));
    let mut with_hand = 0;
    for r in &recordings {
        let entry = cache
            .landmarks(&source, &r.scene, &r.recording, &params)
            .unwrap()
            .expect("entry");
        assert_eq!(
            entry.frames.keys().copied().collect::<Vec<_>>(),
            r.frames.iter().copied().collect::<Vec<_>>()
        );
        for hand in entry.frames.values().flatten() {
            assert!(
                hand.right,
                "the pointing hand is 'Right' in MediaPipe's convention"
            );
            // The hand lies right of centre in every crop (x ~ 0.6-0.9 of the frame).
            assert!(
                hand.xy[0][0] > 0.5 && hand.xy[0][0] < 0.95,
                "{:?}",
                hand.xy[0]
            );
        }
        with_hand += entry.frames.values().filter(|h| h.is_some()).count();
    }
    assert_eq!(report.frames_with_hand, with_hand);
    assert!(
        with_hand >= FRAMES,
        "the hand is found in at most {with_hand} of {} frames",
        2 * FRAMES
    );

    let again = fill_landmarks(&ds, &cache, &recordings, &mut hands, || {}).unwrap();
    assert_eq!((again.recordings_computed, again.recordings_cached), (0, 2));
    assert_eq!(again.frames_with_hand, with_hand);
}
