//! Pinhole intrinsics of the dataset's Azure Kinect colour camera, scaled to any frame size; also
//! the config section `post.intrinsics` (same field names; `width = 3840.0` is read as 3840).

use serde::{Deserialize, Deserializer, Serialize};

/// Pinhole camera intrinsics in pixels (x right, y down, z forward; pixel i covers [i, i+1)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
    #[serde(deserialize_with = "whole_pixels")]
    pub width: u32,
    /// Image height, pixels.
    #[serde(deserialize_with = "whole_pixels")]
    pub height: u32,
}

/// A field of [`Intrinsics`] that cannot be used, named as in the config section.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("intrinsics.{field} = {value}: expected {expected}")]
pub struct InvalidIntrinsics {
    /// The field: fx, fy, cx, cy, width or height.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub expected: &'static str,
}

impl Default for Intrinsics {
    /// The released frames' camera, [`Intrinsics::KINECT_4K`].
    fn default() -> Self {
        Intrinsics::KINECT_4K
    }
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

    /// Intrinsics from their six values (not validated: see [`Intrinsics::validate`]).
    pub const fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32) -> Intrinsics {
        Intrinsics {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        }
    }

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

    /// Checks that every value is finite and the focal lengths and image size positive.
    pub fn validate(&self) -> Result<(), InvalidIntrinsics> {
        for (field, value, positive) in [
            ("fx", self.fx, true),
            ("fy", self.fy, true),
            ("cx", self.cx, false),
            ("cy", self.cy, false),
            ("width", f64::from(self.width), true),
            ("height", f64::from(self.height), true),
        ] {
            if !value.is_finite() || (positive && value <= 0.0) {
                return Err(InvalidIntrinsics {
                    field,
                    value,
                    expected: if positive {
                        "a finite number > 0"
                    } else {
                        "a finite number"
                    },
                });
            }
        }
        Ok(())
    }

    /// The image size (width, height) in pixels, as floats.
    pub fn size(&self) -> [f64; 2] {
        [f64::from(self.width), f64::from(self.height)]
    }

    /// Pixel coordinates (fx x/z + cx, fy y/z + cy) of a camera-frame point at any depth (the
    /// post-processing's projection; z = 0 gives infinities).
    pub fn pinhole(&self, p: [f64; 3]) -> [f64; 2] {
        [
            self.fx * p[0] / p[2] + self.cx,
            self.fy * p[1] / p[2] + self.cy,
        ]
    }

    /// Pixel coordinates (u, v) of a camera-frame point, or None when it is not in front of the camera.
    pub fn project_pixels(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        (p[2] > 0.0).then(|| self.pinhole(p))
    }

    /// Normalized image coordinates ((fx x/z + cx)/W, (fy y/z + cy)/H), or None behind the camera.
    pub fn project_normalized(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        self.project_pixels(p)
            .map(|[u, v]| [u / f64::from(self.width), v / f64::from(self.height)])
    }

    /// The camera-frame point at depth `z` that projects to pixel coordinates `uv`.
    pub fn back_project_pixels(&self, uv: [f64; 2], z: f64) -> [f64; 3] {
        [
            (uv[0] - self.cx) / self.fx * z,
            (uv[1] - self.cy) / self.fy * z,
            z,
        ]
    }

    /// The camera-frame point at depth `z` that projects to normalized coordinates `uv`.
    pub fn back_project_normalized(&self, uv: [f64; 2], z: f64) -> [f64; 3] {
        let [w, h] = self.size();
        self.back_project_pixels([uv[0] * w, uv[1] * h], z)
    }
}

/// An image dimension given as a whole number, integer or float (`3840` or `3840.0`).
fn whole_pixels<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    let value = f64::deserialize(d)?;
    if value.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&value) {
        Ok(value as u32)
    } else {
        Err(serde::de::Error::custom(format!(
            "{value} is not a whole number of pixels"
        )))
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

    #[test]
    fn reads_the_config_section_and_names_a_bad_field() {
        let k: Intrinsics = serde_json::from_str(
            r#"{"fx": 1.0, "fy": 2.0, "cx": 3.0, "cy": 4.0, "width": 5.0, "height": 6}"#,
        )
        .unwrap();
        assert_eq!((k.fx, k.cy, k.width, k.height), (1.0, 4.0, 5, 6));
        assert_eq!(k.validate(), Ok(()));
        let json = |extra: &str| {
            format!(r#"{{"fx": 1.0, "fy": 2.0, "cx": 3.0, "cy": 4.0, "width": 5.0{extra}}}"#)
        };
        let err = serde_json::from_str::<Intrinsics>(&json(r#", "height": 6.5"#)).unwrap_err();
        assert!(
            err.to_string().contains("6.5 is not a whole number"),
            "{err}"
        );
        let err = serde_json::from_str::<Intrinsics>(&json(r#", "height": 6, "k1": 0"#));
        assert!(err.unwrap_err().to_string().contains("k1"));
        let bad = Intrinsics { fy: 0.0, ..k };
        let err = bad.validate().unwrap_err();
        assert_eq!(err.field, "fy");
        assert_eq!(
            err.to_string(),
            "intrinsics.fy = 0: expected a finite number > 0"
        );
        assert_eq!(
            Intrinsics { cx: f64::NAN, ..k }
                .validate()
                .unwrap_err()
                .field,
            "cx"
        );
        assert_eq!(
            Intrinsics { height: 0, ..k }.validate().unwrap_err().field,
            "height"
        );
        assert_eq!(Intrinsics { cx: -3.0, ..k }.validate(), Ok(()));
        let p = [0.3, -0.2, -0.5];
        let back = k.back_project_pixels(k.pinhole(p), p[2]);
        assert!((0..3).all(|i| (back[i] - p[i]).abs() < 1e-12), "{back:?}");
    }
}
