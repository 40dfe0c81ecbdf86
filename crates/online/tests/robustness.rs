//! Robustness of the online predictor: any image size, grey/RGBA frames, dropped frames, NaN
//! landmarks, silent streams, a bad stream beside good ones, batching equal to one-by-one.

mod common;

use std::time::Duration;

use burn::prelude::*;
use egopat3d_data::HandLandmarks;
use egopat3d_online::{Frame, OnlineError, Predictor, PredictorOptions, StreamId};
use image::{DynamicImage, GrayImage, RgbImage, RgbaImage};

/// A tiny predictor (the shared random-init checkpoint, the default preset at width 8)
/// without MediaPipe.
fn predictor(options: PredictorOptions) -> Predictor {
    let fx = common::shared_fixture();
    Predictor::from_checkpoint(&fx.config, &fx.run, options, &Device::flex()).unwrap()
}

fn image(w: u32, h: u32, seed: u8) -> DynamicImage {
    DynamicImage::ImageRgb8(RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([
            (x as u8).wrapping_mul(seed),
            (y as u8).wrapping_add(seed),
            seed,
        ])
    }))
}

fn hand(shift: f32) -> HandLandmarks {
    let mut xy = [[0.0; 2]; 21];
    for (i, p) in xy.iter_mut().enumerate() {
        *p = [0.3 + shift + i as f32 / 100.0, 0.4 + i as f32 / 200.0];
    }
    HandLandmarks {
        xy,
        world: [[0.0; 3]; 21],
        right: true,
        score: 0.9,
    }
}

fn frame(t: usize) -> Frame {
    Frame::new(image(40, 30, t as u8 + 1)).with_landmarks(Some(hand(t as f32 * 0.01)))
}

#[test]
fn any_size_grey_and_rgba_frames_are_converted() {
    let mut p = predictor(PredictorOptions::default());
    let rgb = RgbImage::from_fn(57, 13, |x, y| image::Rgb([x as u8 * 4, y as u8 * 9, 77]));
    let grey = DynamicImage::ImageLuma8(GrayImage::from_fn(57, 13, |x, _| image::Luma([x as u8])));
    let rgba = DynamicImage::ImageRgba8(RgbaImage::from_fn(57, 13, |x, y| {
        let px = rgb.get_pixel(x, y).0;
        image::Rgba([px[0], px[1], px[2], 0])
    }));
    let a = p
        .predict(
            StreamId(1),
            Frame::new(DynamicImage::ImageRgb8(rgb.clone())).with_landmarks(None),
        )
        .unwrap();
    let b = p
        .predict(StreamId(2), Frame::new(rgba).with_landmarks(None))
        .unwrap();
    assert_eq!(a, b, "RGBA with alpha 0 is its RGB");
    p.predict(StreamId(3), Frame::new(grey).with_landmarks(None))
        .unwrap();
    p.predict(
        StreamId(4),
        Frame::new(image(1000, 3, 9)).with_landmarks(None),
    )
    .unwrap();
    let empty = p.predict(
        StreamId(5),
        Frame::new(DynamicImage::new_rgb8(0, 4)).with_landmarks(None),
    );
    assert!(
        matches!(
            empty,
            Err(OnlineError::EmptyImage {
                width: 0,
                height: 4,
                ..
            })
        ),
        "{empty:?}"
    );
}

#[test]
fn nan_landmarks_are_no_hand() {
    let mut p = predictor(PredictorOptions::default());
    let mut bad = hand(0.0);
    bad.xy[3][1] = f32::NAN;
    let nan = p
        .predict(
            StreamId(1),
            Frame::new(image(40, 30, 3)).with_landmarks(Some(bad)),
        )
        .unwrap();
    let none = p
        .predict(
            StreamId(2),
            Frame::new(image(40, 30, 3)).with_landmarks(None),
        )
        .unwrap();
    assert_eq!(nan.hand, None);
    assert_eq!(nan.raw, none.raw);
    assert!(nan.target.iter().all(|v| v.is_finite()));
}

#[test]
fn frames_without_landmarks_need_mediapipe() {
    let mut p = predictor(PredictorOptions::default());
    let e = p
        .predict(StreamId(1), Frame::new(image(40, 30, 3)))
        .unwrap_err();
    assert!(matches!(e, OnlineError::NoLandmarkSource { .. }), "{e}");
    assert!(e.to_string().contains("MediaPipe"), "{e}");
}

#[test]
fn a_dropped_frame_is_counted_and_order_is_checked() {
    let mut p = predictor(PredictorOptions::default());
    let s = StreamId(1);
    assert_eq!(p.predict(s, frame(0).with_index(10)).unwrap().dropped, 0);
    let after_gap = p.predict(s, frame(1).with_index(13)).unwrap();
    assert_eq!((after_gap.dropped, after_gap.frame), (2, 1));
    let e = p.predict(s, frame(2).with_index(13)).unwrap_err();
    assert!(
        matches!(
            e,
            OnlineError::OutOfOrder {
                previous: 13,
                got: 13,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(p.predict(s, frame(2).with_index(14)).unwrap().frame, 2);
}

#[test]
fn batched_streams_equal_streams_run_alone_and_reset_starts_over() {
    let mut alone = predictor(PredictorOptions::default());
    let (a, b) = (StreamId(1), StreamId(2));
    let mut solo_a = Vec::new();
    let mut solo_b = Vec::new();
    for t in 0..4 {
        solo_a.push(alone.predict(a, frame(t)).unwrap());
    }
    for t in 0..3 {
        solo_b.push(alone.predict(b, frame(t + 5)).unwrap());
    }
    // Together: b starts one frame after a (so a batch mixes a first frame with a later one).
    let mut together = predictor(PredictorOptions::default());
    let first = together.predict(a, frame(0)).unwrap();
    assert_eq!(first, solo_a[0]);
    for t in 1..4 {
        let mut frames = vec![(a, frame(t))];
        if t <= 3 {
            frames.push((b, frame(t - 1 + 5)));
        }
        let out = together.step(frames);
        assert_eq!(out.len(), 2);
        let pa = out[0].1.as_ref().unwrap();
        let pb = out[1].1.as_ref().unwrap();
        for c in 0..3 {
            assert!(
                (pa.target[c] - solo_a[t].target[c]).abs() < 1e-5,
                "a frame {t}"
            );
            assert!(
                (pb.target[c] - solo_b[t - 1].target[c]).abs() < 1e-5,
                "b frame {}",
                t - 1
            );
        }
        assert_eq!((pa.frame, pb.frame), (t, t - 1));
    }
    assert_eq!(together.profile().frames, 7);
    together.reset(a);
    let again = together.predict(a, frame(0)).unwrap();
    assert_eq!(again.frame, 0);
    assert_eq!(again.raw, solo_a[0].raw);
}

#[test]
fn a_bad_stream_does_not_stop_the_others() {
    let mut p = predictor(PredictorOptions::default());
    let out = p.step(vec![
        (StreamId(1), frame(0)),
        (
            StreamId(2),
            Frame::new(DynamicImage::new_rgb8(0, 0)).with_landmarks(None),
        ),
        (StreamId(3), frame(1)),
        (StreamId(1), frame(2)),
        (StreamId(4), Frame::new(image(40, 30, 1))),
    ]);
    assert!(out[0].1.is_ok() && out[2].1.is_ok());
    assert!(matches!(out[1].1, Err(OnlineError::EmptyImage { .. })));
    assert!(
        matches!(out[3].1, Err(OnlineError::DuplicateFrame { .. })),
        "same stream twice in a step"
    );
    assert!(matches!(
        out[4].1,
        Err(OnlineError::NoLandmarkSource { .. })
    ));
    assert_eq!(p.predict(StreamId(3), frame(2)).unwrap().frame, 1);
}

#[test]
fn silent_streams_are_evicted() {
    let mut p = predictor(PredictorOptions {
        idle_timeout: Duration::from_millis(150),
        ..Default::default()
    });
    p.predict(StreamId(1), frame(0)).unwrap();
    p.predict(StreamId(2), frame(0)).unwrap();
    assert_eq!(p.streams(), 2);
    std::thread::sleep(Duration::from_millis(200));
    p.predict(StreamId(2), frame(1)).unwrap();
    assert_eq!(p.streams(), 1, "stream 1 went silent");
    assert_eq!(
        p.predict(StreamId(1), frame(1)).unwrap().frame,
        0,
        "it starts a new action"
    );
    std::thread::sleep(Duration::from_millis(200));
    let mut evicted = p.evict_idle();
    evicted.sort();
    assert_eq!(evicted, vec![StreamId(1), StreamId(2)]);
}
