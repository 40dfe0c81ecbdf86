//! Pinhole intrinsics of the dataset's Azure Kinect colour camera, scaled to any frame size.

use serde::{Deserialize, Serialize};

/// Pinhole camera intrinsics in pixels (x right, y down, z forward; pixel i covers [i, i+1)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl Intrinsics {
    /// The released frames' colour intrinsics at 3840x2160 (METHOD.md, post-processing).
    pub const KINECT_4K: Intrinsics = Intrinsics {
        fx: 1808.20276,
        fy: 1807.94556,
        cx: 1942.28662,
        cy: 1123.82178,
        width: 3840,
        height: 2160,
    };

    /// These intrinsics for the same camera resampled to `width` x `height` (each axis scaled linearly).
    pub fn scaled_to(&self, width: u32, height: u32) -> Intrinsics {
        let sx = f64::from(width) / f64::from(self.width);
        let sy = f64::from(height) / f64::from(self.height);
        Intrinsics {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
            width,
            height,
        }
    }

    /// Pixel coordinates (u, v) of a camera-frame point, or None when it is not in front of the camera.
    pub fn project_pixels(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        (p[2] > 0.0).then(|| {
            [
                self.fx * p[0] / p[2] + self.cx,
                self.fy * p[1] / p[2] + self.cy,
            ]
        })
    }

    /// Normalized image coordinates ((fx x/z + cx)/W, (fy y/z + cy)/H), or None behind the camera.
    pub fn project_normalized(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        self.project_pixels(p)
            .map(|[u, v]| [u / f64::from(self.width), v / f64::from(self.height)])
    }

    /// The camera-frame point at depth `z` that projects to normalized coordinates `uv`.
    pub fn back_project_normalized(&self, uv: [f64; 2], z: f64) -> [f64; 3] {
        let u = uv[0] * f64::from(self.width);
        let v = uv[1] * f64::from(self.height);
        [(u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaling_keeps_normalized_projection() {
        let small = Intrinsics::KINECT_4K.scaled_to(320, 180);
        assert!((small.fx - 1808.20276 / 12.0).abs() < 1e-9);
        assert!((small.cy - 1123.82178 / 12.0).abs() < 1e-9);
        let p = [0.12, -0.05, 0.7];
        let a = Intrinsics::KINECT_4K.project_normalized(p).unwrap();
        let b = small.project_normalized(p).unwrap();
        assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
        // Hand-computed: (1808.20276 * 0.12 / 0.7 + 1942.28662) / 3840.
        assert!((a[0] - (1808.20276 * 0.12 / 0.7 + 1942.28662) / 3840.0).abs() < 1e-12);
        let back = small.back_project_normalized(b, 0.7);
        for i in 0..3 {
            assert!((back[i] - p[i]).abs() < 1e-12);
        }
        assert!(small.project_normalized([0.0, 0.0, -1.0]).is_none());
    }
}
