//! MediaPipe Hands inside the predictor: run on its own thread beside the backbone, per stream,
//! it finds exactly what one `Hands` tracker finds on the same frames run alone.

mod common;
#[path = "../../hands/tests/hands/common/mod.rs"]
mod hands_setup;

use burn::prelude::*;
use egopat3d_data::HandLandmarks;
use egopat3d_hands::{Hands, model_files};
use egopat3d_online::frame::resize_square;
use egopat3d_online::{Frame, HandsSetup, Predictor, PredictorOptions, StreamId};
use image::{DynamicImage, RgbImage};

/// Crops of the real zidane photo moving 2 px right and 1 px down per frame (the hands crate's
/// tracked parity frames), with the hand masked out in the middle frame.
fn frames() -> Vec<RgbImage> {
    let (_, photo) = hands_setup::setup();
    let photo = image::open(photo).unwrap().to_rgb8();
    (0..6u32)
        .map(|t| {
            let mut c =
                image::imageops::crop_imm(&photo, 720 + 2 * t, 200 + t, 480, 480).to_image();
            if t == 3 {
                for y in 120..360 {
                    for x in 180..480 {
                        c.put_pixel(x, y, image::Rgb([0, 0, 0]));
                    }
                }
            }
            c
        })
        .collect()
}

#[test]
fn hands_beside_the_backbone_equal_one_tracker_run_alone() {
    let (models, _) = hands_setup::setup();
    let frames = frames();
    let setup = HandsSetup::find(Some(models)).expect("MediaPipe models");
    let fx = common::shared_fixture();
    let options = PredictorOptions {
        hands: Some(setup.clone()),
        ..Default::default()
    };
    let mut predictor =
        Predictor::from_checkpoint(&fx.config, &fx.run, options, &Device::flex()).unwrap();

    let mut alone = Hands::new(
        &model_files(models, setup.options.model_complexity).unwrap(),
        setup.options,
    )
    .unwrap();
    let mut found = 0;
    for (t, img) in frames.iter().enumerate() {
        let expected: Option<HandLandmarks> = alone
            .process(&resize_square(img, 224))
            .unwrap()
            .first()
            .map(HandLandmarks::from);
        found += usize::from(expected.is_some());
        // Two streams with the same frames in one batched step: each has its own tracker.
        let frame = || Frame::new(DynamicImage::ImageRgb8(img.clone()));
        let results = predictor.step(vec![(StreamId(1), frame()), (StreamId(2), frame())]);
        for (id, result) in results {
            let p = result.unwrap();
            assert_eq!(p.frame, t, "stream {id}");
            assert_eq!(p.hand, expected, "stream {id}, frame {t}");
        }
    }
    assert!(found >= 4, "a hand in {found} of 6 frames");
    assert!(predictor.profile().hands > std::time::Duration::ZERO);
}
