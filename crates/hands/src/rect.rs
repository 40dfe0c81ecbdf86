//! Hand ROIs: palm detection -> rect, landmarks -> rect, RectTransformation and ROI association.

use crate::detection::{Bounds, Detection};
use crate::warp::RotatedRect;

/// MediaPipe's NormalizedRect: centre and size normalized to the image, rotation in radians.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NormRect {
    pub x_center: f32,
    pub y_center: f32,
    pub width: f32,
    pub height: f32,
    pub rotation: f32,
}

/// Image size in pixels (width, height).
pub type ImageSize = (u32, u32);

/// NormalizeRadians: into [-pi, pi) (computed in double, as the C++ promotes M_PI).
pub fn normalize_radians(angle: f32) -> f32 {
    let a = angle as f64;
    let pi = std::f64::consts::PI;
    (a - 2.0 * pi * ((a + pi) / (2.0 * pi)).floor()) as f32
}

/// Rotation that brings the vector p0 -> p1 (normalized points) upright (target angle 90 degrees).
fn rotation_between(p0: [f32; 2], p1: [f32; 2], (w, h): ImageSize) -> f32 {
    let target = std::f32::consts::FRAC_PI_2;
    let (x0, y0, x1, y1) = (
        p0[0] * w as f32,
        p0[1] * h as f32,
        p1[0] * w as f32,
        p1[1] * h as f32,
    );
    normalize_radians(target - (-(y1 - y0)).atan2(x1 - x0))
}

/// RectTransformationCalculator options.
struct Transform {
    scale: f32,
    shift_y: f32,
}

/// Palm ROI: scale 2.6, shift_y -0.5.
const PALM_TO_HAND: Transform = Transform {
    scale: 2.6,
    shift_y: -0.5,
};
/// Tracking ROI: scale 2.0, shift_y -0.1.
const LANDMARKS_TO_HAND: Transform = Transform {
    scale: 2.0,
    shift_y: -0.1,
};

impl NormRect {
    /// The rect in pixels, as ImageToTensorCalculator's GetRoi.
    pub fn to_pixels(&self, (w, h): ImageSize) -> RotatedRect {
        RotatedRect {
            center_x: self.x_center * w as f32,
            center_y: self.y_center * h as f32,
            width: self.width * w as f32,
            height: self.height * h as f32,
            rotation: self.rotation,
        }
    }

    /// Axis-aligned bounds ignoring rotation (AssociationNormRectCalculator's rectangle).
    pub fn bounds(&self) -> Bounds {
        Bounds::from_size(
            self.x_center - self.width / 2.0,
            self.y_center - self.height / 2.0,
            self.width,
            self.height,
        )
    }

    /// RectTransformationCalculator with shift_x 0 and square_long.
    fn transformed(mut self, t: &Transform, (iw, ih): ImageSize) -> NormRect {
        let (iw, ih) = (iw as f32, ih as f32);
        let (width, height, r) = (self.width, self.height, self.rotation);
        let shift_x = 0.0f32;
        if r == 0.0 {
            self.x_center += width * shift_x;
            self.y_center += height * t.shift_y;
        } else {
            let x_shift = (iw * width * shift_x * r.cos() - ih * height * t.shift_y * r.sin()) / iw;
            let y_shift = (iw * width * shift_x * r.sin() + ih * height * t.shift_y * r.cos()) / ih;
            self.x_center += x_shift;
            self.y_center += y_shift;
        }
        let long = (width * iw).max(height * ih);
        self.width = long / iw * t.scale;
        self.height = long / ih * t.scale;
        self
    }

    /// PalmDetectionDetectionToRoi: box centre and size, rotation wrist -> middle MCP, then x2.6 / shift -0.5.
    pub fn from_palm(d: &Detection, size: ImageSize) -> NormRect {
        let rect = NormRect {
            x_center: d.xmin + d.width / 2.0,
            y_center: d.ymin + d.height / 2.0,
            width: d.width,
            height: d.height,
            rotation: rotation_between(d.keypoints[0], d.keypoints[2], size),
        };
        rect.transformed(&PALM_TO_HAND, size)
    }

    /// HandLandmarkLandmarksToRoi: the rotated bounding box of 12 palm landmarks, then x2.0 / shift -0.1.
    pub fn from_landmarks(lm: &[[f32; 3]; 21], size: ImageSize) -> NormRect {
        const PARTIAL: [usize; 12] = [0, 1, 2, 3, 5, 6, 9, 10, 13, 14, 17, 18];
        let (iw, ih) = (size.0 as f32, size.1 as f32);
        let xy = |i: usize| [lm[i][0], lm[i][1]];
        let (x1, y1) = ((lm[5][0] + lm[13][0]) / 2.0, (lm[5][1] + lm[13][1]) / 2.0);
        let p1 = [(x1 + lm[9][0]) / 2.0, (y1 + lm[9][1]) / 2.0];
        let rotation = rotation_between(xy(0), p1, size);
        let reverse = normalize_radians(-rotation);
        // The C++ starts its maxima at FLT_MIN (the smallest positive float), not -FLT_MAX.
        let extent = |points: &mut dyn Iterator<Item = [f32; 2]>| {
            points.fold(
                [f32::MAX, f32::MAX, f32::MIN_POSITIVE, f32::MIN_POSITIVE],
                |[a, b, c, d], [x, y]| [a.min(x), b.min(y), c.max(x), d.max(y)],
            )
        };
        let [min_x, min_y, max_x, max_y] = extent(&mut PARTIAL.iter().map(|&i| xy(i)));
        let (cx, cy) = ((max_x + min_x) / 2.0, (max_y + min_y) / 2.0);
        let (cos_r, sin_r) = (reverse.cos(), reverse.sin());
        let [min_x, min_y, max_x, max_y] = extent(&mut PARTIAL.iter().map(|&i| {
            let (ox, oy) = ((lm[i][0] - cx) * iw, (lm[i][1] - cy) * ih);
            [ox * cos_r - oy * sin_r, ox * sin_r + oy * cos_r]
        }));
        let (pcx, pcy) = ((max_x + min_x) / 2.0, (max_y + min_y) / 2.0);
        let center_x = pcx * rotation.cos() - pcy * rotation.sin() + iw * cx;
        let center_y = pcx * rotation.sin() + pcy * rotation.cos() + ih * cy;
        let rect = NormRect {
            x_center: center_x / iw,
            y_center: center_y / ih,
            width: (max_x - min_x) / iw,
            height: (max_y - min_y) / ih,
            rotation,
        };
        rect.transformed(&LANDMARKS_TO_HAND, size)
    }
}

/// AssociationNormRectCalculator (min_similarity_threshold 0.5): rects in priority order, later ones
/// win; each new rect removes earlier ones it overlaps with IoU > 0.5.
pub fn associate(rects: impl IntoIterator<Item = NormRect>) -> Vec<NormRect> {
    let mut out: Vec<NormRect> = Vec::new();
    for r in rects {
        let b = r.bounds();
        out.retain(|prev| b.iou(&prev.bounds()) <= 0.5);
        out.push(r);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalize_radians_wraps_into_minus_pi_pi() {
        let pi = std::f32::consts::PI;
        assert!((normalize_radians(3.0 * pi / 2.0) + pi / 2.0).abs() < 1e-6);
        assert!((normalize_radians(-3.0 * pi / 2.0) - pi / 2.0).abs() < 1e-6);
        assert!((normalize_radians(0.25) - 0.25).abs() < 1e-7);
    }

    #[test]
    fn upright_palm_gives_zero_rotation_and_spec_shift() {
        // Wrist below the middle MCP: the hand points up, rotation 0.
        let mut d = Detection {
            xmin: 0.4,
            ymin: 0.4,
            width: 0.2,
            height: 0.1,
            score: 0.9,
            keypoints: [[0.5, 0.5]; 7],
        };
        d.keypoints[0] = [0.5, 0.6];
        d.keypoints[2] = [0.5, 0.4];
        let r = NormRect::from_palm(&d, (100, 200));
        assert!(r.rotation.abs() < 1e-6);
        // shift_y -0.5 of the unscaled height, then square on the long pixel side (0.1*200 = 20 px > 0.2*100).
        assert!((r.y_center - (0.45 - 0.05)).abs() < 1e-6);
        assert!(
            (r.width - 20.0 / 100.0 * 2.6).abs() < 1e-6
                && (r.height - 20.0 / 200.0 * 2.6).abs() < 1e-6
        );
    }

    #[test]
    fn palm_pointing_right_rotates_90() {
        let mut d = Detection {
            xmin: 0.4,
            ymin: 0.4,
            width: 0.2,
            height: 0.2,
            score: 0.9,
            keypoints: [[0.5, 0.5]; 7],
        };
        d.keypoints[0] = [0.4, 0.5];
        d.keypoints[2] = [0.6, 0.5];
        let r = NormRect::from_palm(&d, (100, 100));
        assert!(
            (r.rotation - std::f32::consts::FRAC_PI_2).abs() < 1e-6,
            "{}",
            r.rotation
        );
        // The shift of -0.5 height moves along the hand's up direction, here +x.
        assert!((r.x_center - 0.6).abs() < 1e-6 && (r.y_center - 0.5).abs() < 1e-6);
    }

    #[test]
    fn association_keeps_later_rects_and_drops_overlapping_earlier() {
        let a = NormRect {
            x_center: 0.5,
            y_center: 0.5,
            width: 0.2,
            height: 0.2,
            rotation: 0.0,
        };
        let b = NormRect {
            x_center: 0.51,
            ..a
        };
        let c = NormRect { x_center: 0.9, ..a };
        assert_eq!(associate([a, c, b]), vec![c, b]);
    }
}
