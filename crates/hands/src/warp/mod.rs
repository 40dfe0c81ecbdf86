//! OpenCV's rotated-rectangle crop as MediaPipe's ImageToTensorCalculator does it on the CPU:
//! `boxPoints` -> `getPerspectiveTransform` -> `warpPerspective(INTER_LINEAR)` on uint8, then `/255`.
//! The fixed-point arithmetic (1/32-pixel map, 15-bit weights) follows OpenCV's imgwarp.cpp.

use image::RgbImage;

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;

/// A rotated rectangle in pixels, as `cv::RotatedRect` (rotation in radians, counter-clockwise in image axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotatedRect {
    pub center_x: f32,
    pub center_y: f32,
    pub width: f32,
    pub height: f32,
    pub rotation: f32,
}

/// What pixels outside the image read as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Border {
    /// `BORDER_CONSTANT` with value 0.
    Zero,
    /// `BORDER_REPLICATE`.
    Replicate,
}

const INTER_BITS: i32 = 5;
const INTER_TAB_SIZE: i32 = 1 << INTER_BITS;
const COEF_BITS: i32 = 15;
/// OpenCV's block width for the map computation (BLOCK_SZ*BLOCK_SZ/16).
const BLOCK_W: usize = 64;

impl RotatedRect {
    /// `cv::RotatedRect::points` (float arithmetic): bottom-left, top-left, top-right, bottom-right.
    pub fn box_points(&self) -> [[f32; 2]; 4] {
        let angle =
            (self.rotation * 180.0 / std::f32::consts::PI) as f64 * std::f64::consts::PI / 180.0;
        let b = angle.cos() as f32 * 0.5;
        let a = angle.sin() as f32 * 0.5;
        let (cx, cy, w, h) = (self.center_x, self.center_y, self.width, self.height);
        let p0 = [cx - a * h - b * w, cy + b * h - a * w];
        let p1 = [cx + a * h - b * w, cy - b * h - a * w];
        [
            p0,
            p1,
            [2.0 * cx - p0[0], 2.0 * cy - p0[1]],
            [2.0 * cx - p1[0], 2.0 * cy - p1[1]],
        ]
    }
}

/// PadRoi with keep_aspect_ratio for a square tensor: grows `roi` to a square and returns the
/// letterbox padding [left, top, right, bottom] (normalized to the tensor).
pub fn pad_to_square(roi: &mut RotatedRect) -> [f32; 4] {
    let tensor_ar = 1.0f32;
    let roi_ar = roi.height / roi.width;
    if tensor_ar > roi_ar {
        roi.height = roi.width * tensor_ar;
        let v = (1.0 - roi_ar / tensor_ar) / 2.0;
        [0.0, v, 0.0, v]
    } else {
        roi.width = roi.height / tensor_ar;
        let h = (1.0 - tensor_ar / roi_ar) / 2.0;
        [h, 0.0, h, 0.0]
    }
}

/// Solves `a x = b` in place as OpenCV's LU (partial pivoting); None when singular.
fn solve_lu<const N: usize>(a: &mut [[f64; N]; N], b: &mut [f64; N]) -> Option<()> {
    for i in 0..N {
        let k = (i..N).fold(i, |k, j| if a[j][i].abs() > a[k][i].abs() { j } else { k });
        if a[k][i].abs() < f64::EPSILON * 100.0 {
            return None;
        }
        if k != i {
            a.swap(i, k);
            b.swap(i, k);
        }
        let d = -1.0 / a[i][i];
        for j in i + 1..N {
            let alpha = a[j][i] * d;
            let pivot_row = a[i];
            for (x, p) in a[j][i + 1..].iter_mut().zip(&pivot_row[i + 1..]) {
                *x += alpha * p;
            }
            b[j] += alpha * b[i];
        }
        a[i][i] = -d;
    }
    for i in (0..N).rev() {
        let s = (i + 1..N).fold(b[i], |s, c| s - a[i][c] * b[c]);
        b[i] = s * a[i][i];
    }
    Some(())
}

/// `cv::getPerspectiveTransform(src, dst)` (DECOMP_LU), row-major 3x3.
pub fn perspective_transform(src: &[[f32; 2]; 4], dst: &[[f32; 2]; 4]) -> Option<[f64; 9]> {
    let mut a = [[0.0f64; 8]; 8];
    let mut b = [0.0f64; 8];
    for i in 0..4 {
        let ([sx, sy], [dx, dy]) = (src[i], dst[i]);
        a[i][0] = sx as f64;
        a[i][1] = sy as f64;
        a[i][2] = 1.0;
        a[i + 4][3] = sx as f64;
        a[i + 4][4] = sy as f64;
        a[i + 4][5] = 1.0;
        a[i][6] = (-sx * dx) as f64;
        a[i][7] = (-sy * dx) as f64;
        a[i + 4][6] = (-sx * dy) as f64;
        a[i + 4][7] = (-sy * dy) as f64;
        b[i] = dx as f64;
        b[i + 4] = dy as f64;
    }
    solve_lu(&mut a, &mut b)?;
    Some([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], 1.0])
}

/// `cv::invert` of a 3x3 matrix (OpenCV's closed form); None when singular.
pub fn invert3(m: &[f64; 9]) -> Option<[f64; 9]> {
    let s = |r: usize, c: usize| m[r * 3 + c];
    let det = s(0, 0) * (s(1, 1) * s(2, 2) - s(1, 2) * s(2, 1))
        - s(0, 1) * (s(1, 0) * s(2, 2) - s(1, 2) * s(2, 0))
        + s(0, 2) * (s(1, 0) * s(2, 1) - s(1, 1) * s(2, 0));
    if det == 0.0 {
        return None;
    }
    let d = 1.0 / det;
    Some([
        (s(1, 1) * s(2, 2) - s(1, 2) * s(2, 1)) * d,
        (s(0, 2) * s(2, 1) - s(0, 1) * s(2, 2)) * d,
        (s(0, 1) * s(1, 2) - s(0, 2) * s(1, 1)) * d,
        (s(1, 2) * s(2, 0) - s(1, 0) * s(2, 2)) * d,
        (s(0, 0) * s(2, 2) - s(0, 2) * s(2, 0)) * d,
        (s(0, 2) * s(1, 0) - s(0, 0) * s(1, 2)) * d,
        (s(1, 0) * s(2, 1) - s(1, 1) * s(2, 0)) * d,
        (s(0, 1) * s(2, 0) - s(0, 0) * s(2, 1)) * d,
        (s(0, 0) * s(1, 1) - s(0, 1) * s(1, 0)) * d,
    ])
}

/// `cv::saturate_cast<int>(double)`: round half to even (the FPU's default mode), clamped.
fn round_int(v: f64) -> i32 {
    // Adding and taking away 1.5 * 2^52 leaves the nearest integer, ties to even, for any
    // |v| < 2^51 (which the clamp ensures): what `round_ties_even` gives, without the libm call
    // it compiles to on baseline x86-64 (two per output pixel).
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let v = v.clamp(i32::MIN as f64, i32::MAX as f64);
    ((v + MAGIC) - MAGIC) as i32
}

/// Bilinear sample of one output pixel at integer source (sx, sy) with 1/32 fractions (fx, fy).
fn sample(src: &RgbImage, sx: i32, sy: i32, fx: i32, fy: i32, border: Border) -> [u8; 3] {
    let (w, h) = (src.width() as i32, src.height() as i32);
    let weights = [
        (32 - fy) * (32 - fx),
        (32 - fy) * fx,
        fy * (32 - fx),
        fy * fx,
    ]
    .map(|v| v * 32);
    let inside = sx >= 0 && sx < w - 1 && sy >= 0 && sy < h - 1;
    let round = |sum: i32| ((sum + (1 << (COEF_BITS - 1))) >> COEF_BITS).clamp(0, 255) as u8;
    if inside {
        // All four taps in the image: read the two rows of two pixels directly.
        let (raw, stride) = (src.as_raw(), w as usize * 3);
        let i = sy as usize * stride + sx as usize * 3;
        let (top, bottom) = (&raw[i..i + 6], &raw[i + stride..i + stride + 6]);
        return std::array::from_fn(|k| {
            round(
                top[k] as i32 * weights[0]
                    + top[k + 3] as i32 * weights[1]
                    + bottom[k] as i32 * weights[2]
                    + bottom[k + 3] as i32 * weights[3],
            )
        });
    }
    if border == Border::Zero && (sx >= w || sx + 1 < 0 || sy >= h || sy + 1 < 0) {
        return [0; 3];
    }
    let tap = |x: i32, y: i32| -> Option<[u8; 3]> {
        let (x, y) = match border {
            Border::Replicate => (x.clamp(0, w - 1), y.clamp(0, h - 1)),
            Border::Zero if x < 0 || x >= w || y < 0 || y >= h => return None,
            Border::Zero => (x, y),
        };
        Some(src.get_pixel(x as u32, y as u32).0)
    };
    let taps = [
        tap(sx, sy),
        tap(sx + 1, sy),
        tap(sx, sy + 1),
        tap(sx + 1, sy + 1),
    ];
    std::array::from_fn(|k| {
        round(
            taps.iter()
                .zip(weights)
                .map(|(t, wt)| t.map_or(0, |p| p[k] as i32) * wt)
                .sum(),
        )
    })
}

/// The vector sampler of a group of output pixels whose taps all lie inside the image.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Sampler {
    /// 16 pixels at a time.
    Avx512,
    /// 8 pixels at a time.
    Avx2,
}

#[cfg(target_arch = "x86_64")]
impl Sampler {
    /// Every sampler this CPU runs, fastest first.
    fn available() -> Vec<Sampler> {
        [
            (Sampler::Avx512, avx512::available()),
            (Sampler::Avx2, avx2::available()),
        ]
        .into_iter()
        .filter_map(|(s, ok)| ok.then_some(s))
        .collect()
    }

    /// Pixels per group.
    fn lanes(self) -> usize {
        match self {
            Sampler::Avx512 => avx512::LANES,
            Sampler::Avx2 => avx2::LANES,
        }
    }

    /// Samples one group (`lanes` coordinates, `3 * lanes` bytes) as [`avx512::sample16`] and
    /// [`avx2::sample8`] do; false, with nothing written, unless every tap lies inside.
    ///
    /// # Safety
    /// The CPU has the sampler's instruction set ([`Sampler::available`]); `raw` holds the
    /// `size[0] * size[1] * 3` bytes, fewer than 2^31.
    unsafe fn group(
        self,
        raw: &[u8],
        size: [i32; 2],
        fx: &[i32],
        fy: &[i32],
        dst: &mut [u8],
    ) -> bool {
        // SAFETY: the caller's guarantees; the lengths are checked by the conversions.
        unsafe {
            match self {
                Sampler::Avx512 => {
                    avx512::sample16(raw, size, as_lanes(fx), as_lanes(fy), as_lanes_mut(dst))
                }
                Sampler::Avx2 => {
                    avx2::sample8(raw, size, as_lanes(fx), as_lanes(fy), as_lanes_mut(dst))
                }
            }
        }
    }
}

/// `v` as an array of the sampler's length (a caller bug otherwise).
#[cfg(target_arch = "x86_64")]
fn as_lanes<const N: usize>(v: &[i32]) -> &[i32; N] {
    v.try_into().expect("one group of coordinates")
}

/// `v` as an array of the sampler's length in bytes (a caller bug otherwise).
#[cfg(target_arch = "x86_64")]
fn as_lanes_mut<const N: usize>(v: &mut [u8]) -> &mut [u8; N] {
    v.try_into().expect("one group of pixels")
}

/// `cv::warpPerspective(src, dst, M, (out_w, out_h), INTER_LINEAR, border)` with the forward map M
/// (OpenCV inverts it); None when M is singular.
pub fn warp_perspective(
    src: &RgbImage,
    m: &[f64; 9],
    out_w: usize,
    out_h: usize,
    border: Border,
) -> Option<Vec<u8>> {
    // The fastest this CPU runs (std caches the feature checks).
    #[cfg(target_arch = "x86_64")]
    let sampler = Sampler::available().first().copied();
    #[cfg(not(target_arch = "x86_64"))]
    let sampler = None;
    warp(src, m, [out_w, out_h], border, sampler)
}

/// [`warp_perspective`], sampling groups of pixels with `sampler` (when the image is under 2^31
/// bytes), the others one by one.
fn warp(
    src: &RgbImage,
    m: &[f64; 9],
    [out_w, out_h]: [usize; 2],
    border: Border,
    #[cfg(target_arch = "x86_64")] sampler: Option<Sampler>,
    #[cfg(not(target_arch = "x86_64"))] _sampler: Option<()>,
) -> Option<Vec<u8>> {
    let inv = invert3(m)?;
    let mut out = vec![0u8; out_w * out_h * 3];
    #[cfg(target_arch = "x86_64")]
    let sampler = sampler.filter(|_| src.as_raw().len() < i32::MAX as usize);
    // Fixed-point source coordinates of a block's pixels.
    let (mut fxs, mut fys) = ([0i32; BLOCK_W], [0i32; BLOCK_W]);
    for y in 0..out_h {
        for xb in (0..out_w).step_by(BLOCK_W) {
            let yf = y as f64;
            let x0 = inv[0] * xb as f64 + inv[1] * yf + inv[2];
            let y0 = inv[3] * xb as f64 + inv[4] * yf + inv[5];
            let w0 = inv[6] * xb as f64 + inv[7] * yf + inv[8];
            let scale = |w: f64| {
                if w != 0.0 {
                    INTER_TAB_SIZE as f64 / w
                } else {
                    0.0
                }
            };
            // An affine map (the usual crop) has the same divisor for the whole block: the
            // division is done once, with the same operands, so the result is the same.
            let affine = (inv[6] == 0.0).then(|| scale(w0 + 0.0));
            let n = BLOCK_W.min(out_w - xb);
            for x1 in 0..n {
                let w = affine.unwrap_or_else(|| scale(w0 + inv[6] * x1 as f64));
                fxs[x1] = round_int((x0 + inv[0] * x1 as f64) * w);
                fys[x1] = round_int((y0 + inv[3] * x1 as f64) * w);
            }
            let row = &mut out[(y * out_w + xb) * 3..(y * out_w + xb + n) * 3];
            let scalar = |first: usize, pixels: &mut [u8]| {
                for (i, px) in pixels.chunks_exact_mut(3).enumerate() {
                    let (fx, fy) = (fxs[first + i], fys[first + i]);
                    let sx = (fx >> INTER_BITS).clamp(i16::MIN as i32, i16::MAX as i32);
                    let sy = (fy >> INTER_BITS).clamp(i16::MIN as i32, i16::MAX as i32);
                    px.copy_from_slice(&sample(
                        src,
                        sx,
                        sy,
                        fx & (INTER_TAB_SIZE - 1),
                        fy & (INTER_TAB_SIZE - 1),
                        border,
                    ));
                }
            };
            #[cfg(target_arch = "x86_64")]
            if let Some(sampler) = sampler {
                // Whole groups inside the image on the vector sampler, the others one by one.
                let lanes = sampler.lanes();
                let size = [src.width() as i32, src.height() as i32];
                let whole = n / lanes * lanes;
                let (groups, tail) = row.split_at_mut(whole * 3);
                for (g, dst) in groups.chunks_exact_mut(3 * lanes).enumerate() {
                    let at = g * lanes..(g + 1) * lanes;
                    // SAFETY: the sampler's CPU is present (`available`) and the image under
                    // 2^31 bytes (checked above).
                    let sampled = unsafe {
                        sampler.group(src.as_raw(), size, &fxs[at.clone()], &fys[at.clone()], dst)
                    };
                    if !sampled {
                        scalar(at.start, dst);
                    }
                }
                scalar(whole, tail);
                continue;
            }
            scalar(0, row);
        }
    }
    Some(out)
}

/// MediaPipe's ImageToTensor (OpenCV path): the rotated `roi` (pixels) cut out to `size` x `size`,
/// as NHWC floats in [0, 1] (uint8 warp, then `convertTo(scale 1/255)`). None for a degenerate ROI.
pub fn crop_to_tensor(
    src: &RgbImage,
    roi: &RotatedRect,
    size: usize,
    border: Border,
) -> Option<Vec<f32>> {
    let s = size as f32;
    let dst = [[0.0, s], [0.0, 0.0], [s, 0.0], [s, s]];
    let m = perspective_transform(&roi.box_points(), &dst)?;
    let pixels = warp_perspective(src, &m, size, size, border)?;
    let scale = (1.0f64 / 255.0) as f32;
    Some(pixels.into_iter().map(|v| v as f32 * scale).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: u32, h: u32) -> RgbImage {
        RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([
                (x * 7 % 256) as u8,
                (y * 5 % 256) as u8,
                ((x + y) % 256) as u8,
            ])
        })
    }

    #[test]
    fn identity_crop_copies_pixels() {
        let img = gradient(16, 16);
        let roi = RotatedRect {
            center_x: 8.0,
            center_y: 8.0,
            width: 16.0,
            height: 16.0,
            rotation: 0.0,
        };
        let t = crop_to_tensor(&img, &roi, 16, Border::Zero).unwrap();
        for (i, p) in img.pixels().enumerate() {
            for k in 0..3 {
                assert_eq!((t[i * 3 + k] * 255.0).round() as u8, p.0[k]);
            }
        }
    }

    #[test]
    fn half_pixel_shift_averages_with_opencv_rounding() {
        // Sampling at x + 0.5: weights 16384/16384, (a + b + 1) >> 1 with OpenCV's rounding.
        let img = RgbImage::from_fn(4, 1, |x, _| {
            image::Rgb([[10, 11, 200, 255][x as usize], 0, 0])
        });
        let m = [1.0, 0.0, -0.5, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let out = warp_perspective(&img, &m, 4, 1, Border::Replicate).unwrap();
        let reds: Vec<u8> = out.chunks(3).map(|p| p[0]).collect();
        assert_eq!(reds, vec![11, 106, 228, 255]);
        let out = warp_perspective(&img, &m, 4, 1, Border::Zero).unwrap();
        assert_eq!(
            out.chunks(3).map(|p| p[0]).collect::<Vec<_>>(),
            vec![11, 106, 228, 128]
        );
    }

    #[test]
    fn rotated_box_points_and_quarter_turn() {
        let roi = RotatedRect {
            center_x: 2.0,
            center_y: 2.0,
            width: 4.0,
            height: 4.0,
            rotation: std::f32::consts::FRAC_PI_2,
        };
        let p = roi.box_points();
        // 90°: the "bottom-left" corner moves to the top-left of the image.
        assert!(
            (p[0][0] - 0.0).abs() < 1e-5 && (p[0][1] - 0.0).abs() < 1e-5,
            "{p:?}"
        );
        let img = gradient(4, 4);
        let t = crop_to_tensor(&img, &roi, 4, Border::Replicate).unwrap();
        // Corners map as src (0,0) -> dst (0,4), src (4,0) -> dst (0,0): dst (x, y) reads src (4 - y, x),
        // column 4 being replicated column 3.
        let at = |x: usize, y: usize, k: usize| (t[(y * 4 + x) * 3 + k] * 255.0).round() as u8;
        for y in 0..4u32 {
            for x in 0..4u32 {
                let src = img.get_pixel((4 - y).min(3), x).0;
                assert_eq!(at(x as usize, y as usize, 0), src[0], "({x},{y})");
                assert_eq!(at(x as usize, y as usize, 1), src[1], "({x},{y})");
            }
        }
    }

    #[test]
    fn round_int_rounds_half_to_even_and_saturates() {
        let cases = [
            0.5,
            1.5,
            2.5,
            -0.5,
            -1.5,
            -2.5,
            0.49999999999999994,
            1e9 + 0.5,
            -7.25,
            31.75,
            3e9,
            -3e9,
            2147483647.5,
            f64::NAN,
            0.0,
            -0.0,
        ];
        for v in cases {
            let want = v.clamp(i32::MIN as f64, i32::MAX as f64).round_ties_even() as i32;
            assert_eq!(round_int(v), want, "{v}");
        }
        for i in -20_000..20_000 {
            let v = i as f64 / 64.0 + 1e-3 * (i % 7) as f64;
            assert_eq!(round_int(v), v.round_ties_even() as i32, "{v}");
        }
    }

    #[test]
    fn vector_sampling_gives_the_scalar_bytes() {
        // A noisy image, crops rotated, scaled, partly outside, both borders, a perspective map.
        let img = RgbImage::from_fn(97, 83, |x, y| {
            let v = x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503) ^ (x * y);
            image::Rgb([v as u8, (v >> 8) as u8, (v >> 16) as u8])
        });
        let mut maps: Vec<[f64; 9]> = (0..12)
            .map(|i| {
                let roi = RotatedRect {
                    center_x: 20.0 + 6.0 * i as f32,
                    center_y: 45.0 - 2.0 * i as f32,
                    width: 30.0 + 5.0 * i as f32,
                    height: 30.0 + 5.0 * i as f32,
                    rotation: 0.37 * i as f32 - 1.0,
                };
                let dst = [[0.0, 64.0], [0.0, 0.0], [64.0, 0.0], [64.0, 64.0]];
                perspective_transform(&roi.box_points(), &dst).expect("regular")
            })
            .collect();
        maps.push([1.1, 0.05, -3.0, -0.02, 0.9, 2.0, 0.0007, -0.0004, 1.0]);
        #[cfg(target_arch = "x86_64")]
        let samplers = Sampler::available();
        #[cfg(not(target_arch = "x86_64"))]
        let samplers: Vec<()> = Vec::new();
        for m in &maps {
            for border in [Border::Zero, Border::Replicate] {
                let scalar = warp(&img, m, [64, 64], border, None).expect("regular");
                for &sampler in &samplers {
                    let vector = warp(&img, m, [64, 64], border, Some(sampler)).expect("regular");
                    assert_eq!(vector, scalar, "{sampler:?} {m:?} {border:?}");
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn a_group_inside_the_image_is_sampled_by_every_vector_sampler() {
        let img = gradient(40, 30);
        for sampler in Sampler::available() {
            let lanes = sampler.lanes();
            // Pixel i at (3 + i + 5/32, 7 + 17/32): all four taps inside.
            let fx: Vec<i32> = (0..lanes as i32).map(|i| (3 + i) * 32 + 5).collect();
            let fy = vec![7 * 32 + 17; lanes];
            let mut got = vec![0u8; 3 * lanes];
            // SAFETY: `available` checked the CPU; the image is 3600 bytes.
            assert!(unsafe { sampler.group(img.as_raw(), [40, 30], &fx, &fy, &mut got) });
            for (i, px) in got.chunks_exact(3).enumerate() {
                let want = sample(&img, 3 + i as i32, 7, 5, 17, Border::Zero);
                assert_eq!(px, want, "{sampler:?} pixel {i}");
            }
            // A pixel whose right taps leave the image: the group is left to the scalar path.
            let mut fx = fx;
            fx[lanes - 1] = 39 * 32;
            // SAFETY: as above.
            assert!(!unsafe { sampler.group(img.as_raw(), [40, 30], &fx, &fy, &mut got) });
        }
    }

    #[test]
    fn singular_transform_is_none() {
        let roi = RotatedRect {
            center_x: 2.0,
            center_y: 2.0,
            width: 0.0,
            height: 0.0,
            rotation: 0.0,
        };
        assert!(crop_to_tensor(&gradient(4, 4), &roi, 4, Border::Zero).is_none());
    }
}
