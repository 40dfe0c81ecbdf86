//! Parity with Python mediapipe 0.10.21 (mp.solutions.hands) on crops of a real photo; the expected
//! landmarks come from scripts/mediapipe-hands-fixtures.py.

use crate::common;

use egopat3d_hands::{Complexity, Handedness, Hands, HandsOptions, model_files};
use image::RgbImage;
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    static_image_mode: bool,
    model_complexity: u8,
    frames: Vec<Frame>,
}

#[derive(Deserialize)]
struct Frame {
    crop: [u32; 4],
    mask: Option<[u32; 4]>,
    hands: Vec<ExpectedHand>,
}

#[derive(Deserialize)]
struct ExpectedHand {
    landmarks: Vec<[f32; 3]>,
    world_landmarks: Vec<[f32; 3]>,
    handedness: Handedness,
    score: f32,
}

fn fixture() -> Fixture {
    serde_json::from_str(include_str!("../fixtures/zidane_mediapipe.json")).expect("fixture JSON")
}

fn crop(photo: &RgbImage, [x, y, w, h]: [u32; 4], mask: Option<[u32; 4]>) -> RgbImage {
    let mut c = image::imageops::crop_imm(photo, x, y, w, h).to_image();
    if let Some([mx, my, mw, mh]) = mask {
        for yy in my..my + mh {
            for xx in mx..mx + mw {
                c.put_pixel(xx, yy, image::Rgb([0, 0, 0]));
            }
        }
    }
    c
}

/// Runs one fixture case (hand count and handedness must match on every frame, the handedness
/// score and world landmarks within `loose`); returns the max landmark difference in px per frame.
fn run_case(case: &Case, photo: &RgbImage, loose: f32) -> Vec<f32> {
    let (models, _) = common::setup();
    let complexity = Complexity::from_model_complexity(case.model_complexity).unwrap();
    let options = HandsOptions {
        static_image_mode: case.static_image_mode,
        model_complexity: complexity,
        ..Default::default()
    };
    let mut hands = Hands::new(&model_files(models, complexity).unwrap(), options).unwrap();
    let mut diffs = Vec::new();
    for (i, frame) in case.frames.iter().enumerate() {
        let image = crop(photo, frame.crop, frame.mask);
        let got = hands.process(&image).unwrap();
        assert_eq!(
            got.len(),
            frame.hands.len(),
            "{} frame {i}: hand count",
            case.name
        );
        let (w, h) = (image.width() as f32, image.height() as f32);
        let mut worst = 0.0f32;
        for (g, e) in got.iter().zip(&frame.hands) {
            assert_eq!(g.handedness, e.handedness, "{} frame {i}", case.name);
            assert!(
                (g.score - e.score).abs() < loose,
                "{} frame {i}: score {} vs {}",
                case.name,
                g.score,
                e.score
            );
            for (a, b) in g.landmarks.iter().zip(&e.landmarks) {
                worst = worst
                    .max(((a[0] - b[0]) * w).abs())
                    .max(((a[1] - b[1]) * h).abs());
            }
            for (a, b) in g.world_landmarks.iter().zip(&e.world_landmarks) {
                let d = (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f32::max);
                assert!(
                    d < loose,
                    "{} frame {i}: world landmark off by {d} m",
                    case.name
                );
            }
        }
        diffs.push(worst);
    }
    eprintln!(
        "{}: max landmark difference per frame (px): {diffs:?}",
        case.name
    );
    diffs
}

fn diffs_of(name: &str, loose: f32) -> Vec<f32> {
    let (_, photo) = common::setup();
    let photo = egopat3d_hands::load_rgb(photo).unwrap();
    let fixture = fixture();
    let case = fixture
        .cases
        .iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no case {name}"));
    run_case(case, &photo, loose)
}

/// The palm-path frame within 0.5 px, the tracked frames within 1 px, scores within 2e-3.
fn check(name: &str) {
    let diffs = diffs_of(name, 2e-3);
    assert!(diffs[0] <= 0.5, "{name}: palm path {} px > 0.5", diffs[0]);
    for (i, d) in diffs.iter().enumerate().skip(1) {
        assert!(*d <= 1.0, "{name}: tracked frame {i} {d} px > 1");
    }
}

#[test]
fn full_static_matches_mediapipe() {
    check("static_full");
}

#[test]
fn full_tracked_matches_mediapipe() {
    check("tracked_full");
}

#[test]
fn lite_static_matches_mediapipe() {
    check("static_lite");
}

#[test]
fn lite_tracked_matches_mediapipe() {
    check("tracked_lite");
}

/// Ten tracked frames where palm detection adds a duplicate ROI every other frame and the
/// association removes it: the hand count must match on every frame. Tracking feeds each frame's
/// landmarks into the next crop, so the uint8 rounding of slightly different crops compounds:
/// the first tracked frames stay within 1 px, the later ones drift, by an amount that depends on
/// the order in which every product sums (on the AVX2 machine: frames 8-10 at 1.9, 0.5, 1.0 px
/// with `gemm` and a plain-loop depthwise convolution; 1.3, 3.8, 5.5 px with the AVX2 GEMM tiles;
/// 1.2, 2.6, 0.3 px with the AVX2 depthwise kernels too, whose FMAs brought the static frame from
/// 0.010 to 0.002 px).
#[test]
fn full_drift_with_duplicate_rois_matches_mediapipe() {
    let diffs = diffs_of("drift_full", 5e-2);
    assert!(
        diffs[0] <= 0.5 && diffs[1] <= 1.0 && diffs[2] <= 1.0,
        "{diffs:?}"
    );
    assert!(diffs.iter().all(|d| *d <= 5.0), "{diffs:?}");
}

#[test]
fn masked_hand_gives_no_hand() {
    check("masked_full");
    check("masked_lite");
}
