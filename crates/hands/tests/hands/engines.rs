//! The native engine against tract (after the graph edits) on all four MediaPipe models: a crop of
//! the real photo and a pseudo-random input; every output within 1e-4 of tract, relative to the
//! output's scale (max(1, max |tract|)).

use crate::common;

use egopat3d_hands::warp::{Border, RotatedRect, crop_to_tensor};
use egopat3d_hands::{
    Complexity, Engine, EngineOptions, Hands, HandsOptions, Network, load_rgb, model_files,
};

/// The 480x480 hand crop of the photo used by parity.rs.
fn hand_crop() -> image::RgbImage {
    let photo = load_rgb(&common::setup().1).unwrap();
    image::imageops::crop_imm(&photo, 720, 200, 480, 480).to_image()
}

/// Palm (192) or landmark (224) input from the hand crop, slightly rotated.
fn photo_input(size: usize) -> Vec<f32> {
    let crop = hand_crop();
    let roi = RotatedRect {
        center_x: 240.0,
        center_y: 240.0,
        width: 480.0,
        height: 480.0,
        rotation: 0.3,
    };
    crop_to_tensor(&crop, &roi, size, Border::Replicate).unwrap()
}

/// Values in [-0.5, 1.5) from a fixed linear congruential sequence (outside the image range too).
fn random_input(len: usize) -> Vec<f32> {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    (0..len)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 0.5
        })
        .collect()
}

fn load(path: &std::path::Path, engine: Engine, shape: [usize; 4], outs: &[usize]) -> Network {
    let options = EngineOptions { engine, threads: 1 };
    Network::load_with(path, "test", shape, outs, options).unwrap()
}

/// Max over outputs of |native - tract| / max(1, max |tract|).
fn compare(path: &std::path::Path, shape: [usize; 4], outs: &[usize]) -> f32 {
    let mut native = load(path, Engine::Native, shape, outs);
    let mut tract = load(path, Engine::Tract, shape, outs);
    let len = shape.iter().product();
    let mut worst = 0.0f32;
    for input in [photo_input(shape[1]), random_input(len)] {
        let (a, b) = (
            native.run(input.clone()).unwrap(),
            tract.run(input).unwrap(),
        );
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.len(), y.len());
            let scale = y.iter().fold(1.0f32, |m, v| m.max(v.abs()));
            let diff = x
                .iter()
                .zip(y)
                .fold(0.0f32, |m, (p, q)| m.max((p - q).abs()));
            worst = worst.max(diff / scale);
        }
    }
    println!("{}: max relative difference {worst:.2e}", path.display());
    assert!(worst <= 1e-4, "{}: {worst}", path.display());
    worst
}

#[test]
fn native_engine_matches_tract_on_all_four_models() {
    for c in [Complexity::Full, Complexity::Lite] {
        let files = model_files(&common::setup().0, c).unwrap();
        compare(&files.palm, [1, 192, 192, 3], &[2016 * 18, 2016]);
        compare(&files.landmark, [1, 224, 224, 3], &[63, 1, 1, 63]);
    }
}

#[test]
fn hands_on_either_engine_find_the_same_hand() {
    let files = model_files(&common::setup().0, Complexity::Full).unwrap();
    let options = HandsOptions {
        static_image_mode: true,
        ..Default::default()
    };
    let found = |engine| {
        let engine = EngineOptions { engine, threads: 1 };
        let mut hands = Hands::with_engine(&files, options, engine).unwrap();
        hands.process(&hand_crop()).unwrap()
    };
    let (native, tract) = (found(Engine::Native), found(Engine::Tract));
    assert_eq!(native.len(), 1);
    assert_eq!(tract.len(), 1);
    assert_eq!(native[0].handedness, tract[0].handedness);
    let worst = native[0]
        .landmarks
        .iter()
        .zip(&tract[0].landmarks)
        .flat_map(|(a, b)| [(a[0] - b[0]).abs(), (a[1] - b[1]).abs()])
        .fold(0.0f32, f32::max)
        * 480.0;
    println!("native vs tract landmarks: max difference {worst:.2e} px");
    assert!(worst < 0.05, "landmarks differ by {worst} px");
}
