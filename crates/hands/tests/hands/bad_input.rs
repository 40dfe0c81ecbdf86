//! Bad input: odd image formats and sizes are converted or refused with a clear error, and broken or
//! wrong model files give an error naming the file; nothing panics.

use crate::common;

use std::path::Path;

use egopat3d_hands::{
    Complexity, Hands, HandsError, HandsOptions, ModelFiles, Network, model_files, to_rgb,
};
use image::{DynamicImage, ImageBuffer, Luma, Rgb, RgbImage};

fn files(c: Complexity) -> ModelFiles {
    model_files(&common::setup().0, c).unwrap()
}

fn static_hands() -> Hands {
    let options = HandsOptions {
        static_image_mode: true,
        ..Default::default()
    };
    Hands::new(&files(Complexity::Full), options).unwrap()
}

fn hand_crop() -> RgbImage {
    let photo = egopat3d_hands::load_rgb(&common::setup().1).unwrap();
    image::imageops::crop_imm(&photo, 720, 200, 480, 480).to_image()
}

#[test]
fn rgba_and_16_bit_give_the_rgb_result_grey_runs() {
    let rgb = hand_crop();
    let mut hands = static_hands();
    let expected = hands.process(&rgb).unwrap();
    assert_eq!(expected.len(), 1);
    let rgba = DynamicImage::ImageRgb8(rgb.clone()).to_rgba8();
    assert_eq!(
        hands
            .process(&to_rgb(&DynamicImage::ImageRgba8(rgba)).unwrap())
            .unwrap(),
        expected
    );
    let deep = DynamicImage::ImageRgb8(rgb.clone()).to_rgb16();
    assert_eq!(
        hands
            .process(&to_rgb(&DynamicImage::ImageRgb16(deep)).unwrap())
            .unwrap(),
        expected
    );
    let grey = DynamicImage::ImageRgb8(rgb).to_luma8();
    let grey_hands = hands
        .process(&to_rgb(&DynamicImage::ImageLuma8(grey)).unwrap())
        .unwrap();
    assert!(grey_hands.len() <= 2);
}

#[test]
fn tiny_and_small_images_run_empty_ones_are_refused() {
    let mut hands = static_hands();
    for (w, h) in [(1, 1), (2, 3), (7, 1), (100, 60), (60, 100)] {
        let img = RgbImage::from_fn(w, h, |x, y| Rgb([(x * 40) as u8, (y * 40) as u8, 128]));
        let found = hands.process(&img).unwrap();
        assert!(
            found.is_empty(),
            "{w}x{h}: {} hands in a gradient",
            found.len()
        );
    }
    let empty = RgbImage::new(0, 4);
    assert!(matches!(
        hands.process(&empty),
        Err(HandsError::EmptyImage {
            width: 0,
            height: 4
        })
    ));
    let grey16 = DynamicImage::ImageLuma16(ImageBuffer::from_pixel(0, 0, Luma([3u16])));
    assert!(matches!(
        to_rgb(&grey16),
        Err(HandsError::EmptyImage { .. })
    ));
}

fn load_palm(path: &Path) -> Result<Network, HandsError> {
    Network::load(path, "palm detection", [1, 192, 192, 3], &[2016 * 18, 2016])
}

/// The palm model with the float16 weights of its largest buffer replaced by NaN.
fn nan_weights(original: &Path, out: &Path) {
    let mut bytes = std::fs::read(original).unwrap();
    let (start, len) = {
        let model = tract_tflite::tflite::root_as_model(&bytes).unwrap();
        let biggest = model
            .buffers()
            .unwrap()
            .iter()
            .filter_map(|b| b.data())
            .max_by_key(|d| d.len())
            .unwrap();
        (
            biggest.bytes().as_ptr() as usize - bytes.as_ptr() as usize,
            biggest.len(),
        )
    };
    for pair in bytes[start..start + len].chunks_exact_mut(2) {
        pair.copy_from_slice(&0x7e00u16.to_le_bytes());
    }
    std::fs::write(out, bytes).unwrap();
}

#[test]
fn corrupt_and_foreign_model_files_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let palm = files(Complexity::Lite).palm;

    let nan = dir.path().join("nan.tflite");
    nan_weights(&palm, &nan);
    let err = load_palm(&nan).err().expect("NaN weights must be refused");
    assert!(
        matches!(err, HandsError::BadModel { .. }) && err.to_string().contains("not finite"),
        "{err}"
    );

    let truncated = dir.path().join("truncated.tflite");
    std::fs::write(&truncated, &std::fs::read(&palm).unwrap()[..4096]).unwrap();
    let png = dir.path().join("image.tflite");
    RgbImage::new(4, 4)
        .save_with_format(&png, image::ImageFormat::Png)
        .unwrap();
    let empty = dir.path().join("empty.tflite");
    std::fs::write(&empty, b"").unwrap();
    for bad in [&truncated, &png, &empty] {
        let err = load_palm(bad).err().expect("must be refused");
        assert!(
            matches!(err, HandsError::BadModel { .. }),
            "{}: {err}",
            bad.display()
        );
        assert!(
            err.to_string().contains(&bad.display().to_string()),
            "{err}"
        );
    }

    let missing = dir.path().join("missing.tflite");
    assert!(matches!(load_palm(&missing), Err(HandsError::Io { .. })));

    // A landmark model where the palm model belongs, and the other way round.
    let lm = files(Complexity::Lite).landmark;
    assert!(matches!(load_palm(&lm), Err(HandsError::WrongModel { .. })));
    let as_landmark = Network::load(&palm, "hand landmark", [1, 224, 224, 3], &[63, 1, 1, 63]);
    assert!(matches!(as_landmark, Err(HandsError::WrongModel { .. })));
}

#[test]
fn missing_models_name_the_fetch_command() {
    let dir = tempfile::tempdir().unwrap();
    let err = model_files(dir.path(), Complexity::Full)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("scripts/fetch-mediapipe-models.sh")
            && err.contains("palm_detection_full.tflite"),
        "{err}"
    );
}
