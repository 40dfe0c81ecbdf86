//! Depthwise 2D convolution over channels-last (NHWC) buffers.
//!
//! The AVX-512 path first copies the input into 16-channel blocks (`[batch, C / 16, H, W, 16]`,
//! zero-padded), so that one block's taps are contiguous and stay in L1 whatever C is; weights
//! are kept blocked the same way. Each output row is one rayon task, walked one 16-channel block
//! at a time. Along a row, the output pixels whose whole `kw` window lies inside the image (the
//! interior) run eight (or four) at a time, sharing each weight load between their accumulators;
//! border pixels run one at a time over the clipped tap range (four accumulators over its tap
//! rows), so no inner loop tests bounds. Without AVX-512 the same walk runs plain loops over the
//! NHWC input.

use crate::error::{KernelError, check_weights};
use crate::linear::{Epilogue, activate_inplace};
use rayon::prelude::*;
use std::cell::Cell;

/// Output side of a convolution: floor((input + pads - kernel) / stride) + 1.
pub fn output_size(
    input: usize,
    kernel: usize,
    stride: usize,
    pad_before: usize,
    pad_after: usize,
) -> usize {
    (input + pad_before + pad_after).saturating_sub(kernel) / stride + 1
}

/// Output `[height, width]` of a window of `kernel`, `stride` and `padding` (top, left, bottom,
/// right) over an input of `[height, width]`.
pub fn window_output(
    [height, width]: [usize; 2],
    kernel: [usize; 2],
    stride: [usize; 2],
    [top, left, bottom, right]: [usize; 4],
) -> [usize; 2] {
    [
        output_size(height, kernel[0], stride[0], top, bottom),
        output_size(width, kernel[1], stride[1], left, right),
    ]
}

/// Channels per vector and per block.
const LANES: usize = 16;

/// Interior output pixels computed together (one accumulator each, sharing weight loads).
const GROUP: usize = 8;

#[cfg(target_arch = "x86_64")]
thread_local! {
    /// The blocked copy of the input, reused across calls on a thread (taken while in use, so a
    /// nested call on the same thread just allocates its own).
    static BLOCKED: Cell<Vec<f32>> = const { Cell::new(Vec::new()) };
}

/// How [`DepthwiseConv2d::rows`] reads its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Path {
    /// Plain loops over NHWC.
    Portable,
    /// AVX-512 over the 16-channel blocked copy.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Blocked,
    /// AVX-512 straight over NHWC (C a multiple of 16).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Nhwc,
}

/// A depthwise convolution (one kxk filter per channel, zero padding).
#[derive(Debug, Clone)]
pub struct DepthwiseConv2d {
    channels: usize,
    kernel: [usize; 2],
    stride: [usize; 2],
    /// top, left, bottom, right.
    padding: [usize; 4],
    /// [kh, kw, C].
    weight: Vec<f32>,
    /// [ceil(C / 16), kh, kw, 16], zero-padded.
    blocked: Vec<f32>,
    bias: Option<Vec<f32>>,
}

/// The taps of up to [`GROUP`] horizontally adjacent output pixels of one row, as raw pointers into
/// buffers the caller keeps borrowed, for `lanes` contiguous channels.
struct Taps {
    /// Input at the first tap (top-left of the clipped window) of the first pixel.
    x: *const f32,
    /// Weight at the first tap.
    w: *const f32,
    /// The bias of the first lane, or null.
    bias: *const f32,
    /// Output of the first pixel.
    dst: *mut f32,
    /// Tap rows and columns inside the image.
    rows: usize,
    cols: usize,
    /// Input offsets between tap rows and tap columns.
    x_row: usize,
    x_col: usize,
    /// Weight offsets between tap rows and tap columns.
    w_row: usize,
    w_col: usize,
    /// Input and output offsets between adjacent output pixels.
    pixel_step: usize,
    dst_step: usize,
    /// Channels handled (at most 16 on the AVX-512 path).
    lanes: usize,
}

/// Where one image (or one block of it) and its weights lie, for [`DepthwiseConv2d::walk_row`].
struct Source<'a> {
    /// `[H, W, pixel]` (from the first channel handled).
    image: &'a [f32],
    /// H.
    height: usize,
    /// `[kh, kw, pixel]`.
    weight: &'a [f32],
    /// Values per input pixel and per weight tap (C for NHWC, 16 for blocks).
    pixel: usize,
    /// Bias of the first channel handled, or null.
    bias: *const f32,
    /// Channels handled.
    lanes: usize,
    /// Largest pixel group to use (1 on the portable path).
    max_group: usize,
}

/// First and one-past-last kernel tap whose input coordinate `start + tap - pad` is inside
/// `[0, size)`.
pub(crate) fn tap_range(start: usize, pad: usize, kernel: usize, size: usize) -> [usize; 2] {
    let lo = pad.saturating_sub(start).min(kernel);
    let hi = (size + pad).saturating_sub(start).min(kernel);
    [lo, hi.max(lo)]
}

impl DepthwiseConv2d {
    /// From `weight` laid out `[kh, kw, C]` (TFLite's `[1, kh, kw, C]`; torch's `[C, 1, kh, kw]`
    /// transposed), `bias` `[C]`, and padding `[top, left, bottom, right]`.
    pub fn new(
        what: &str,
        weight: &[f32],
        bias: Option<&[f32]>,
        channels: usize,
        kernel: [usize; 2],
        stride: [usize; 2],
        padding: [usize; 4],
    ) -> Result<Self, KernelError> {
        let [kh, kw] = kernel;
        check_weights(
            &format!("{what}.weight"),
            weight,
            kh * kw * channels,
            &format!("[{kh}, {kw}, {channels}]"),
        )?;
        if let Some(b) = bias {
            check_weights(
                &format!("{what}.bias"),
                b,
                channels,
                &format!("[{channels}]"),
            )?;
        }
        if kh == 0 || kw == 0 || stride.contains(&0) {
            return Err(KernelError::Geometry {
                what: what.to_string(),
                detail: format!("kernel {kernel:?} and stride {stride:?} must be positive"),
            });
        }
        let blocks = channels.div_ceil(LANES);
        let mut blocked = vec![0.0; blocks * kh * kw * LANES];
        for (tap, values) in weight.chunks_exact(channels.max(1)).enumerate() {
            for (ch, &v) in values.iter().enumerate() {
                blocked[((ch / LANES) * kh * kw + tap) * LANES + ch % LANES] = v;
            }
        }
        Ok(Self {
            channels,
            kernel,
            stride,
            padding,
            weight: weight.to_vec(),
            blocked,
            bias: bias.map(<[f32]>::to_vec),
        })
    }

    /// Output height and width for an input of `height` x `width`.
    pub fn output_shape(&self, height: usize, width: usize) -> [usize; 2] {
        window_output([height, width], self.kernel, self.stride, self.padding)
    }

    /// `x` NHWC `[batch, height, width, C]` -> `out` NHWC `[batch, oh, ow, C]` (resized to fit);
    /// returns `[oh, ow]`. Panics if `x` is not `batch * height * width * C` long (a caller bug).
    pub fn forward(
        &self,
        x: &[f32],
        batch: usize,
        height: usize,
        width: usize,
        out: &mut Vec<f32>,
    ) -> [usize; 2] {
        self.forward_with(x, batch, height, width, out, Epilogue::None)
    }

    /// [`DepthwiseConv2d::forward`] with `epilogue` (ReLU, GELU or clamp) applied to each output
    /// row while it is in cache. Panics on [`Epilogue::Accumulate`] (the output is overwritten;
    /// a caller bug) and on a wrong `x` length.
    pub fn forward_with(
        &self,
        x: &[f32],
        batch: usize,
        height: usize,
        width: usize,
        out: &mut Vec<f32>,
        epilogue: Epilogue,
    ) -> [usize; 2] {
        assert!(
            epilogue != Epilogue::Accumulate,
            "DepthwiseConv2d cannot accumulate"
        );
        let c = self.channels;
        assert_eq!(
            x.len(),
            batch * height * width * c,
            "DepthwiseConv2d input length"
        );
        let [oh, ow] = self.output_shape(height, width);
        // Every value is overwritten below: no need to clear.
        out.resize(batch * oh * ow * c, 0.0);
        if out.is_empty() {
            return [oh, ow];
        }
        if x.is_empty() {
            // An empty image under padding: every output sees only zeros.
            for pixel in out.chunks_exact_mut(c) {
                match &self.bias {
                    Some(b) => pixel.copy_from_slice(b),
                    None => pixel.fill(0.0),
                }
            }
            activate_inplace(out, epilogue);
            return [oh, ow];
        }
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx512f") {
            if c.is_multiple_of(LANES) {
                self.rows(x, height, width, out, Path::Nhwc, epilogue);
                return [oh, ow];
            }
            let mut blocked = BLOCKED.take();
            self.block_input(x, height * width, &mut blocked);
            self.rows(&blocked, height, width, out, Path::Blocked, epilogue);
            BLOCKED.set(blocked);
            return [oh, ow];
        }
        self.rows(x, height, width, out, Path::Portable, epilogue);
        [oh, ow]
    }

    #[cfg(target_arch = "x86_64")]
    /// `x` `[batch, plane, C]` -> `blocked` `[batch, ceil(C / 16), plane, 16]`, zero-padded.
    fn block_input(&self, x: &[f32], plane: usize, blocked: &mut Vec<f32>) {
        let c = self.channels;
        let blocks = c.div_ceil(LANES);
        blocked.resize(x.len() / c * blocks * LANES, 0.0);
        blocked
            .par_chunks_mut(plane * LANES)
            .enumerate()
            .for_each(|(i, dst)| {
                let (b, block) = (i / blocks, i % blocks);
                let lanes = (c - block * LANES).min(LANES);
                let image = &x[b * plane * c + block * LANES..(b + 1) * plane * c];
                // SAFETY: AVX-512F is present (the caller's check); `dst` holds `plane` pixels of
                // 16 and `image` `plane` pixels of `c` from channel `block * 16`, of which the
                // first `lanes` are read.
                unsafe { avx512::block_plane(image, c, lanes, dst) };
            });
    }

    /// Every output row of `out` (already `[batch, oh, ow, C]`) from `x` (blocked for
    /// [`Path::Blocked`], NHWC otherwise) along `path`; then `epilogue` on each row.
    fn rows(
        &self,
        x: &[f32],
        height: usize,
        width: usize,
        out: &mut [f32],
        path: Path,
        epilogue: Epilogue,
    ) {
        let c = self.channels;
        let [oh, ow] = self.output_shape(height, width);
        let plane = height * width;
        let bias = |ch: usize| {
            self.bias
                .as_deref()
                .map_or(std::ptr::null(), |b| b[ch..].as_ptr())
        };
        out.par_chunks_mut(ow * c)
            .enumerate()
            .for_each(|(row, dst)| {
                let (b, oy) = (row / oh, row % oh);
                if path == Path::Portable {
                    let source = Source {
                        image: &x[b * plane * c..(b + 1) * plane * c],
                        height,
                        weight: &self.weight,
                        pixel: c,
                        bias: bias(0),
                        lanes: c,
                        max_group: 1,
                    };
                    // SAFETY: the portable pixel kernel reads and writes only what `Taps`
                    // describes (see `walk_row`).
                    self.walk_row(&source, width, oy, dst, |t, _| unsafe {
                        portable_pixels(t)
                    });
                    activate_inplace(dst, epilogue);
                    return;
                }
                #[cfg(target_arch = "x86_64")]
                for block in 0..c.div_ceil(LANES) {
                    let [kh, kw] = self.kernel;
                    let taps = kh * kw;
                    let source = if path == Path::Nhwc {
                        // Channels `block * 16 ..` of each NHWC pixel and tap (C is a multiple
                        // of 16, so every 16-lane load stays inside the pixel).
                        Source {
                            image: &x[b * plane * c + block * LANES..(b + 1) * plane * c],
                            height,
                            weight: &self.weight[block * LANES..],
                            pixel: c,
                            bias: bias(block * LANES),
                            lanes: LANES,
                            max_group: GROUP,
                        }
                    } else {
                        let image_block = (b * c.div_ceil(LANES) + block) * plane * LANES;
                        Source {
                            image: &x[image_block..image_block + plane * LANES],
                            height,
                            weight: &self.blocked[block * taps * LANES..(block + 1) * taps * LANES],
                            pixel: LANES,
                            bias: bias(block * LANES),
                            lanes: (c - block * LANES).min(LANES),
                            max_group: GROUP,
                        }
                    };
                    // SAFETY: AVX-512F is present (not `Path::Portable`); the kernel reads and
                    // writes only what `Taps` describes (see `walk_row`); the blocked image and
                    // weights hold whole 16-lane pixels and taps, and on `Path::Nhwc` the 16
                    // lanes from `block * 16` lie inside each pixel and tap.
                    self.walk_row(
                        &source,
                        width,
                        oy,
                        &mut dst[block * LANES..],
                        |t, group| unsafe {
                            match group {
                                GROUP => avx512::pixels::<GROUP, 1>(t),
                                4 => avx512::pixels::<4, 2>(t),
                                _ => avx512::pixels::<1, 4>(t),
                            }
                        },
                    );
                }
                activate_inplace(dst, epilogue);
            });
    }

    /// Walks output row `oy` in pixel groups, calling `kernel` with each group's taps and size.
    /// `dst` starts at the row's first output value handled (`ow` pixels of C values, the last
    /// one possibly cut to `source.lanes`). The taps handed over are clipped to the image
    /// (`tap_range`), a group of more than one pixel has all its windows inside the image, and
    /// each group's outputs lie inside `dst`.
    fn walk_row(
        &self,
        source: &Source,
        width: usize,
        oy: usize,
        dst: &mut [f32],
        mut kernel: impl FnMut(&Taps, usize),
    ) {
        let c = self.channels;
        let p = source.pixel;
        let height = source.height;
        let ow = (dst.len() + c - source.lanes) / c;
        let [kh, kw] = self.kernel;
        let [sh, sw] = self.stride;
        let [top, left, _, _] = self.padding;
        let [ky_lo, ky_hi] = tap_range(oy * sh, top, kh, height);
        let full = |ox: usize| tap_range(ox * sw, left, kw, width) == [0, kw];
        let mut ox = 0;
        while ox < ow {
            let group = [source.max_group, source.max_group / 2]
                .into_iter()
                .find(|&n| n > 1 && ox + n <= ow && full(ox) && full(ox + n - 1))
                .unwrap_or(1);
            let [kx_lo, kx_hi] = tap_range(ox * sw, left, kw, width);
            let inside = ky_lo < ky_hi && kx_lo < kx_hi;
            let x_offset = if inside {
                ((oy * sh + ky_lo - top) * width + ox * sw + kx_lo - left) * p
            } else {
                0
            };
            let taps = Taps {
                // In bounds: the first tap is inside the image when `inside` (else never read).
                x: source.image[x_offset..].as_ptr(),
                w: source.weight[(ky_lo * kw + kx_lo).min(kh * kw - 1) * p..].as_ptr(),
                bias: source.bias,
                dst: dst[ox * c..(ox + group - 1) * c + source.lanes].as_mut_ptr(),
                rows: if inside { ky_hi - ky_lo } else { 0 },
                cols: kx_hi - kx_lo,
                x_row: width * p,
                x_col: p,
                w_row: kw * p,
                w_col: p,
                pixel_step: sw * p,
                dst_step: c,
                lanes: source.lanes,
            };
            kernel(&taps, group);
            ox += group;
        }
    }
}

/// One output pixel in plain loops.
///
/// # Safety
/// `t` must describe `t.rows` x `t.cols` readable taps of `t.lanes` contiguous values, a writable
/// `dst` of `t.lanes` values and `t.lanes` bias values unless null.
unsafe fn portable_pixels(t: &Taps) {
    let n = t.lanes;
    // SAFETY: the caller guarantees `dst` holds `n` values and the bias (if any) `n` values.
    let dst = unsafe { std::slice::from_raw_parts_mut(t.dst, n) };
    match t.bias.is_null() {
        // SAFETY: as above.
        false => dst.copy_from_slice(unsafe { std::slice::from_raw_parts(t.bias, n) }),
        true => dst.fill(0.0),
    }
    for r in 0..t.rows {
        for q in 0..t.cols {
            // SAFETY: tap (r, q) is one of the caller's readable taps.
            let (x, w) = unsafe {
                (
                    std::slice::from_raw_parts(t.x.add(r * t.x_row + q * t.x_col), n),
                    std::slice::from_raw_parts(t.w.add(r * t.w_row + q * t.w_col), n),
                )
            };
            for ((d, xv), wv) in dst.iter_mut().zip(x).zip(w) {
                *d += xv * wv;
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! The AVX-512 pixel kernel over blocked inputs and weights.

    use super::{LANES, Taps};
    use core::arch::x86_64::*;

    /// Copies `lanes` (<= 16) values from each pixel of `image` (pixel `i` at `i * c`) into the
    /// 16-value pixels of `dst`, zero-filling the rest (a masked load and a store per pixel: a
    /// `memcpy` call per pixel costs more than the copy).
    ///
    /// # Safety
    /// AVX-512F must be available; `image` must hold `dst.len() / 16` pixels of `lanes` values
    /// at stride `c`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn block_plane(image: &[f32], c: usize, lanes: usize, dst: &mut [f32]) {
        let mask: __mmask16 = if lanes >= LANES {
            u16::MAX
        } else {
            (1 << lanes) - 1
        };
        for (i, pixel) in dst.chunks_exact_mut(LANES).enumerate() {
            // SAFETY: pixel `i`'s `lanes` values lie in `image` (the caller's guarantee); `pixel`
            // holds 16.
            unsafe {
                let v = _mm512_maskz_loadu_ps(mask, image.as_ptr().add(i * c));
                _mm512_storeu_ps(pixel.as_mut_ptr(), v);
            }
        }
    }

    /// `N` adjacent output pixels of one 16-channel block, `N x R` accumulators (pixel `j` sums
    /// tap row `r` into its accumulator `r % R`; the `N` pixels share each weight load).
    ///
    /// # Safety
    /// AVX-512F must be available; `t` must describe `t.rows` x `t.cols` readable taps of 16
    /// values for each of the `N` pixels (pixel `j` at `j * t.pixel_step`), `t.lanes` (<= 16)
    /// writable outputs per pixel (pixel `j` at `j * t.dst_step`) and `t.lanes` bias values
    /// unless null.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn pixels<const N: usize, const R: usize>(t: &Taps) {
        let mask: __mmask16 = if t.lanes >= 16 {
            u16::MAX
        } else {
            (1 << t.lanes) - 1
        };
        // SAFETY (all loads and stores below): within the taps, bias lanes and outputs the
        // caller guarantees.
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); R]; N];
            if !t.bias.is_null() {
                let bias = _mm512_maskz_loadu_ps(mask, t.bias);
                acc.iter_mut().for_each(|a| a[0] = bias);
            }
            // Tap row `r` into accumulator `part` of every pixel.
            let mut tap_row = |r: usize, part: usize| {
                let x_row = t.x.add(r * t.x_row);
                let w_row = t.w.add(r * t.w_row);
                for q in 0..t.cols {
                    let w = _mm512_loadu_ps(w_row.add(q * t.w_col));
                    for (j, a) in acc.iter_mut().enumerate() {
                        let x = _mm512_loadu_ps(x_row.add(q * t.x_col + j * t.pixel_step));
                        a[part] = _mm512_fmadd_ps(x, w, a[part]);
                    }
                }
            };
            // Whole rounds of R rows (a constant `part`, so the accumulators stay in
            // registers), then the leftover rows.
            let whole = t.rows / R * R;
            for r in (0..whole).step_by(R) {
                for part in 0..R {
                    tap_row(r + part, part);
                }
            }
            for r in whole..t.rows {
                tap_row(r, 0);
            }
            for (j, a) in acc.iter().enumerate() {
                let sum = a[1..].iter().fold(a[0], |s, v| _mm512_add_ps(s, *v));
                _mm512_mask_storeu_ps(t.dst.add(j * t.dst_step), mask, sum);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A naive f64 NHWC depthwise convolution.
    #[allow(clippy::too_many_arguments)]
    fn reference(
        x: &[f32],
        weight: &[f32],
        bias: Option<&[f32]>,
        [batch, h, w, c]: [usize; 4],
        [kh, kw]: [usize; 2],
        [sh, sw]: [usize; 2],
        [top, left, bottom, right]: [usize; 4],
    ) -> (Vec<f64>, [usize; 2]) {
        let oh = (h + top + bottom - kh) / sh + 1;
        let ow = (w + left + right - kw) / sw + 1;
        let mut out = vec![0.0; batch * oh * ow * c];
        for b in 0..batch {
            for oy in 0..oh {
                for ox in 0..ow {
                    for ch in 0..c {
                        let mut acc = bias.map_or(0.0, |b| f64::from(b[ch]));
                        for ky in 0..kh {
                            for kx in 0..kw {
                                let iy = (oy * sh + ky) as isize - top as isize;
                                let ix = (ox * sw + kx) as isize - left as isize;
                                if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                    continue;
                                }
                                let (iy, ix) = (iy as usize, ix as usize);
                                acc += f64::from(x[((b * h + iy) * w + ix) * c + ch])
                                    * f64::from(weight[(ky * kw + kx) * c + ch]);
                            }
                        }
                        out[((b * oh + oy) * ow + ox) * c + ch] = acc;
                    }
                }
            }
        }
        (out, [oh, ow])
    }

    #[test]
    fn matches_naive_loops() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        /// batch, h, w, c, kernel, stride, padding, bias.
        type Case = (usize, usize, usize, usize, usize, usize, [usize; 4], bool);
        let cases: [Case; 14] = [
            (2, 14, 13, 96, 7, 1, [3, 3, 3, 3], true),
            (1, 8, 29, 40, 7, 1, [3, 3, 3, 3], false),
            (1, 7, 40, 24, 3, 2, [1, 1, 1, 1], true),
            (1, 9, 11, 20, 7, 1, [3, 3, 3, 3], true),
            (1, 12, 12, 24, 3, 1, [1, 1, 1, 1], true),
            (1, 12, 12, 24, 3, 2, [0, 0, 1, 1], false),
            (1, 13, 10, 33, 5, 1, [2, 2, 2, 2], true),
            (2, 16, 16, 40, 5, 2, [1, 1, 2, 2], true),
            (1, 5, 6, 7, 3, 1, [0, 0, 0, 0], false),
            (1, 4, 4, 17, 5, 1, [4, 4, 4, 4], true),
            (1, 3, 20, 16, 3, 3, [1, 2, 0, 1], true),
            (1, 0, 3, 5, 3, 1, [2, 1, 2, 1], true),
            // C a multiple of 16: the AVX-512 path reads NHWC directly.
            (2, 12, 11, 32, 5, 2, [1, 2, 2, 1], true),
            (1, 10, 19, 64, 3, 1, [1, 1, 1, 1], false),
        ];
        for (batch, h, w, c, k, s, pad, with_bias) in cases {
            let x: Vec<f32> = (0..batch * h * w * c)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let weight: Vec<f32> = (0..k * k * c)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let bias: Vec<f32> = (0..c).map(|_| rng.random_range(-1.0..1.0)).collect();
            let bias = with_bias.then_some(&bias[..]);
            let conv = DepthwiseConv2d::new("dw", &weight, bias, c, [k, k], [s, s], pad)
                .expect("valid weights");
            let mut out = vec![f32::NAN; 3];
            let shape = conv.forward(&x, batch, h, w, &mut out);
            let mut portable = vec![f32::NAN; out.len()];
            conv.rows(&x, h, w, &mut portable, Path::Portable, Epilogue::None);
            // The clamp epilogue, on both paths, against the clamped reference.
            let clamp = Epilogue::Clamp {
                min: -0.5,
                max: 0.75,
            };
            let mut clamped = Vec::new();
            conv.forward_with(&x, batch, h, w, &mut clamped, clamp);
            let mut clamped_portable = vec![f32::NAN; out.len()];
            conv.rows(&x, h, w, &mut clamped_portable, Path::Portable, clamp);
            let (want, want_shape) =
                reference(&x, &weight, bias, [batch, h, w, c], [k, k], [s, s], pad);
            assert_eq!(shape, want_shape, "case {h}x{w}x{c} k{k} s{s} {pad:?}");
            assert_eq!(out.len(), want.len());
            let want_clamped: Vec<f64> = want.iter().map(|v| v.clamp(-0.5, 0.75)).collect();
            for (got, want) in [
                (&out, &want),
                (&portable, &want),
                (&clamped, &want_clamped),
                (&clamped_portable, &want_clamped),
            ] {
                assert_eq!(got.len(), want.len());
                for (i, (got, want)) in got.iter().zip(want).enumerate() {
                    assert!(
                        (f64::from(*got) - want).abs() <= 1e-5 * (1.0 + want.abs()),
                        "case {h}x{w}x{c} k{k} s{s} {pad:?} at {i}: {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn rejects_bad_weights() {
        let err = DepthwiseConv2d::new("dw", &[0.0; 8], None, 1, [3, 3], [1, 1], [1; 4]);
        assert!(matches!(err, Err(KernelError::WeightSize { .. })));
        let err = DepthwiseConv2d::new(
            "dw",
            &[0.0; 9],
            Some(&[1.0, 2.0]),
            1,
            [3, 3],
            [1, 1],
            [1; 4],
        );
        assert!(matches!(err, Err(KernelError::WeightSize { .. })));
        let err = DepthwiseConv2d::new("dw", &[0.0; 9], None, 1, [3, 3], [0, 1], [1; 4]);
        assert!(matches!(err, Err(KernelError::Geometry { .. })));
    }
}
