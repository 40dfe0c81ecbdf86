//! `egopat3d predict --draw`: the frame with the hand, the predicted target and the ground truth.

use std::path::Path;

use egopat3d_data::Intrinsics;
use egopat3d_hands::draw::draw_hands;
use egopat3d_hands::{Hand, Handedness};
use image::{Rgb, RgbImage};

use crate::error::{OnlineError, Result, io};
use crate::prediction::{Prediction, project};

/// Colour of the predicted target's marker.
pub const PREDICTED: Rgb<u8> = Rgb([0, 230, 0]);
/// Colour of the ground truth's marker.
pub const GROUND_TRUTH: Rgb<u8> = Rgb([30, 120, 255]);

/// Draws the hand (MediaPipe's skeleton), the predicted target (green cross in a ring) and the
/// ground truth (blue cross in a ring), projected with `intrinsics`, onto `image`.
pub fn draw_prediction(
    image: &mut RgbImage,
    prediction: &Prediction,
    ground_truth: Option<[f64; 3]>,
    intrinsics: &Intrinsics,
) {
    if let Some(hand) = &prediction.hand {
        let hand = Hand {
            landmarks: hand.xy.map(|[x, y]| [x, y, 0.0]),
            world_landmarks: hand.world,
            handedness: if hand.right {
                Handedness::Right
            } else {
                Handedness::Left
            },
            score: hand.score,
            presence: 1.0,
            roi: None,
        };
        draw_hands(image, &[hand]);
    }
    let radius = (image.width().min(image.height()) / 30).max(4) as i64;
    if let Some(uv) = ground_truth.and_then(|g| project(intrinsics, g)) {
        marker(image, uv, radius, GROUND_TRUTH);
    }
    if let Some(uv) = prediction.projection {
        marker(image, uv, radius, PREDICTED);
    }
}

/// A cross inside a ring centred on normalized (u, v); parts off the image are clipped.
fn marker(image: &mut RgbImage, uv: [f64; 2], radius: i64, colour: Rgb<u8>) {
    let cx = (uv[0] * f64::from(image.width())).round() as i64;
    let cy = (uv[1] * f64::from(image.height())).round() as i64;
    let mut put = |x: i64, y: i64| {
        if let (Ok(x), Ok(y)) = (u32::try_from(x), u32::try_from(y))
            && x < image.width()
            && y < image.height()
        {
            image.put_pixel(x, y, colour);
        }
    };
    for d in -radius..=radius {
        put(cx + d, cy);
        put(cx, cy + d);
    }
    let steps = (8 * radius).max(16);
    for s in 0..steps {
        let a = std::f64::consts::TAU * s as f64 / steps as f64;
        put(
            cx + (radius as f64 * a.cos()).round() as i64,
            cy + (radius as f64 * a.sin()).round() as i64,
        );
    }
}

/// Writes `image` as a PNG at `path`, through a temp file in the same folder and a rename.
pub fn save_png(image: &RgbImage, path: &Path) -> Result<()> {
    use egopat3d_data::atomic::{WriteError, write_at};
    write_at(path, |tmp| {
        image.save_with_format(tmp, image::ImageFormat::Png)
    })
    .map_err(|e| match e {
        WriteError::Io(e) => io(path, "writing a drawing (temp file + rename)")(e),
        WriteError::Write(e) => OnlineError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markers_land_on_the_projection() {
        let mut image = RgbImage::new(100, 80);
        let p = Prediction {
            frame: 0,
            target: [0.0; 3],
            raw: [0.0; 3],
            projection: Some([0.25, 0.5]),
            hand: None,
            hand_position: None,
            confidence: 1.0,
            dropped: 0,
        };
        let k = Intrinsics::new(100.0, 100.0, 50.0, 40.0, 100, 80);
        // Ground truth on the optical axis projects to the principal point (50, 40).
        draw_prediction(&mut image, &p, Some([0.0, 0.0, 2.0]), &k);
        assert_eq!(*image.get_pixel(25, 40), PREDICTED);
        assert_eq!(*image.get_pixel(50, 40), GROUND_TRUTH);
        assert_eq!(*image.get_pixel(90, 10), Rgb([0, 0, 0]));
    }
}
