//! Depthwise 2D convolution over channels-last (NHWC) buffers.
//!
//! Each output row is one rayon task. Along a row, the output pixels whose whole `kw` window lies
//! inside the image (the interior) run in groups of eight, four or two, border pixels one at a
//! time over their clipped tap range, so no inner loop tests bounds. The AVX-512 kernels walk
//! every 16-channel block of a pixel group in turn (the last one masked), reading each pixel's
//! channels in memory order; for 3-, 5- and 7-tap rows an input column is loaded once and used by
//! every pixel of the group whose window holds it, with the row's weights (`[kh, kw, C]` padded
//! to whole blocks) in registers, and ReLU / clamps are applied before the store. Inputs at most
//! 16 wide (mostly border) run on a zero-padded copy, one task per 64 channels walking every row;
//! [`DepthwiseConv2d::forward_band`] computes output rows from a band of input rows (an input
//! produced band by band). Without AVX-512 the same walk runs plain loops.

use crate::buffer::AlignedBuf;
use crate::error::{KernelError, check_weights};
use crate::linear::{Epilogue, activate_inplace};
use rayon::prelude::*;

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

/// Inputs at most this wide (mostly border) run on a zero-padded copy (where the layer pads), so
/// that every pixel takes the interior kernels, one task per 64 channels walking every row.
const NARROW_MAX_WIDTH: usize = 16;

/// Channels per task on a narrow image.
const CHANNEL_CHUNK: usize = 64;

#[cfg(target_arch = "x86_64")]
thread_local! {
    /// The zero-padded copy of a narrow input, reused across calls on a thread (taken while in
    /// use, so a nested call on the same thread just allocates its own).
    static PADDED: std::cell::Cell<AlignedBuf> = std::cell::Cell::new(AlignedBuf::default());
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
    /// [kh, kw, C rounded up to 16], zero-padded.
    padded: AlignedBuf,
    bias: Option<Vec<f32>>,
}

/// The taps of up to [`GROUP`] horizontally adjacent output pixels of one row, as raw pointers into
/// buffers the caller keeps borrowed, for a range of channels.
#[derive(Clone, Copy)]
struct Taps {
    /// Input at the first tap (top-left of the clipped window) of the first pixel.
    x: *const f32,
    /// Weight at the first tap.
    w: *const f32,
    /// The bias, or null.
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
    /// Input offset between adjacent output pixels (the output's is C).
    pixel_step: usize,
    /// Channels (the values per input and output pixel).
    channels: usize,
    /// The channels computed: `[first, end)`.
    lanes: [usize; 2],
    /// Clamp applied in registers by the AVX-512 kernel: (min, max), or None.
    clamp: Option<(f32, f32)>,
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
        let stride_c = channels.div_ceil(LANES) * LANES;
        let mut padded = AlignedBuf::zeroed(kh * kw * stride_c);
        for (tap, values) in weight.chunks_exact(channels.max(1)).enumerate() {
            padded[tap * stride_c..tap * stride_c + values.len()].copy_from_slice(values);
        }
        Ok(Self {
            channels,
            kernel,
            stride,
            padding,
            weight: weight.to_vec(),
            padded,
            bias: bias.map(<[f32]>::to_vec),
        })
    }

    /// Kernel height and width.
    pub fn kernel(&self) -> [usize; 2] {
        self.kernel
    }

    /// Stride along height and width.
    pub fn stride(&self) -> [usize; 2] {
        self.stride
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
    /// while it is in registers or cache. Panics on [`Epilogue::Accumulate`] (the output is
    /// overwritten; a caller bug) and on a wrong `x` length.
    pub fn forward_with(
        &self,
        x: &[f32],
        batch: usize,
        height: usize,
        width: usize,
        out: &mut Vec<f32>,
        epilogue: Epilogue,
    ) -> [usize; 2] {
        let [oh, ow] = self.output_shape(height, width);
        // Every value is overwritten: no need to clear.
        out.resize(batch * oh * ow * self.channels, 0.0);
        self.forward_into(x, batch, height, width, out, epilogue)
    }

    /// [`DepthwiseConv2d::forward_with`] into `out` of exactly `[batch, oh, ow, C]`. Panics on
    /// wrong lengths and on [`Epilogue::Accumulate`] (caller bugs).
    pub fn forward_into(
        &self,
        x: &[f32],
        batch: usize,
        height: usize,
        width: usize,
        out: &mut [f32],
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
        assert_eq!(
            out.len(),
            batch * oh * ow * c,
            "DepthwiseConv2d output length"
        );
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
        if crate::linear::has_avx512() {
            let narrow = width <= NARROW_MAX_WIDTH;
            if narrow && self.padding != [0; 4] {
                // Narrow rows are mostly border: in a zero-padded copy every pixel is interior.
                let [kh, kw] = self.kernel;
                let [sh, sw] = self.stride;
                let (ph, pw) = ((oh - 1) * sh + kh, (ow - 1) * sw + kw);
                let mut buf = PADDED.take();
                let padded = buf.slice_mut(batch * ph * pw * c);
                let [top, left, _, _] = self.padding;
                crate::conv::pad_image(x, [batch, height, width, c], [ph, pw], [top, left], padded);
                self.rows(padded, [ph, pw], [0; 4], out, (true, narrow), epilogue);
                PADDED.set(buf);
            } else {
                self.rows(
                    x,
                    [height, width],
                    self.padding,
                    out,
                    (true, narrow),
                    epilogue,
                );
            }
            return [oh, ow];
        }
        self.rows(
            x,
            [height, width],
            self.padding,
            out,
            (false, false),
            epilogue,
        );
        [oh, ow]
    }

    /// The input rows `[first, end)` output row `oy` reads, for an input `height` rows high.
    pub fn input_rows(&self, height: usize, oy: usize) -> [usize; 2] {
        let [sh, _] = self.stride;
        let [top, ..] = self.padding;
        let [lo, hi] = tap_range(oy * sh, top, self.kernel[0], height);
        // `oy sh + lo >= top` whenever the window reaches into the image (`tap_range`).
        [
            (oy * sh + lo).saturating_sub(top),
            (oy * sh + hi).saturating_sub(top),
        ]
    }

    /// Output rows `oy0..` of one image of `[height, width]` (C channels) into `out` (whole
    /// output rows), from `band`: the image's rows `first..` (every row those outputs read,
    /// and no more than the image has). For an input produced band by band, never whole.
    /// Then `epilogue`, as [`DepthwiseConv2d::forward_into`]. Panics when `band` or `out` is
    /// not whole rows, or `band` misses a row the outputs read (caller bugs).
    pub fn forward_band(
        &self,
        band: &[f32],
        first: usize,
        [height, width]: [usize; 2],
        oy0: usize,
        out: &mut [f32],
        epilogue: Epilogue,
    ) {
        assert!(
            epilogue != Epilogue::Accumulate,
            "DepthwiseConv2d cannot accumulate"
        );
        let c = self.channels;
        let [oh, ow] = self.output_shape(height, width);
        let (row_in, row_out) = (width * c, ow * c);
        assert!(
            row_in > 0 && row_out > 0 && band.len() % row_in == 0 && out.len() % row_out == 0,
            "DepthwiseConv2d band of whole rows"
        );
        let rows = out.len() / row_out;
        let end = first + band.len() / row_in;
        assert!(
            oy0 + rows <= oh
                && (rows == 0
                    || (self.input_rows(height, oy0)[0] >= first
                        && self.input_rows(height, oy0 + rows - 1)[1] <= end))
                && end <= height,
            "DepthwiseConv2d band rows {first}..{end} for output rows {oy0}..{}",
            oy0 + rows
        );
        let simd = crate::linear::has_avx512();
        let (pass, rest) = self.pass(simd, epilogue, [height, width], self.padding, first);
        for (i, dst) in out.chunks_exact_mut(row_out).enumerate() {
            // SAFETY: `dst` is this output row, written by this call alone; `band` holds every
            // row it reads (asserted); AVX-512F is present when `simd`.
            unsafe { self.row(&pass, band, oy0 + i, [0, c], dst.as_mut_ptr()) };
            activate_inplace(dst, rest);
        }
    }

    /// Every output row of `out` (already `[batch, oh, ow, C]`) from NHWC `x` of `[height,
    /// width]` under `padding` (the layer's, or none for a padded copy), on the AVX-512 kernels
    /// when `simd` (the caller checked for AVX-512F) or in plain loops; then `epilogue`. A
    /// `narrow` image runs one task per image and 64 channels instead of one per row.
    fn rows(
        &self,
        x: &[f32],
        [height, width]: [usize; 2],
        padding: [usize; 4],
        out: &mut [f32],
        (simd, narrow): (bool, bool),
        epilogue: Epilogue,
    ) {
        let c = self.channels;
        let [oh, ow] = window_output([height, width], self.kernel, self.stride, padding);
        let plane = height * width * c;
        let (pass, rest) = self.pass(simd, epilogue, [height, width], padding, 0);
        let dst = OutPtr(out.as_mut_ptr());
        // Output row `oy` of image `b`, channels `lanes`.
        let row = |b: usize, oy: usize, lanes: [usize; 2]| {
            // SAFETY: `dst` is output row `oy` of image `b` (`ow * C` values of `out`), whose
            // channels `lanes` no other task writes.
            unsafe {
                self.row(
                    &pass,
                    &x[b * plane..(b + 1) * plane],
                    oy,
                    lanes,
                    dst.at((b * oh + oy) * ow * c),
                )
            };
        };
        let batch = out.len() / (oh * ow * c);
        if narrow {
            // One task per image and 64 channels, walking every row, so that a task's weights
            // and input stay in L1.
            let chunks = c.div_ceil(CHANNEL_CHUNK);
            (0..batch * chunks).into_par_iter().for_each(|task| {
                let (b, chunk) = (task / chunks, task % chunks);
                let lanes = [chunk * CHANNEL_CHUNK, ((chunk + 1) * CHANNEL_CHUNK).min(c)];
                (0..oh).for_each(|oy| row(b, oy, lanes));
            });
            activate_inplace(out, rest);
            return;
        }
        (0..batch * oh).into_par_iter().for_each(|r| {
            row(r / oh, r % oh, [0, c]);
            // SAFETY: this task's row, written above and by no other task.
            let written = unsafe { std::slice::from_raw_parts_mut(dst.at(r * ow * c), ow * c) };
            activate_inplace(written, rest);
        });
    }

    /// What every output row of one call shares, for [`DepthwiseConv2d::row`]: the path, the
    /// weights for it, the input's size and padding, the image row the input slice starts at (a
    /// band of rows; 0 for whole images), and the part of `epilogue` applied in registers (ReLU
    /// and clamps on the AVX-512 path); with the part left for a pass over each output row.
    fn pass(
        &self,
        simd: bool,
        epilogue: Epilogue,
        size: [usize; 2],
        padding: [usize; 4],
        first: usize,
    ) -> (Pass<'_>, Epilogue) {
        let (clamp, rest) = match epilogue {
            Epilogue::Relu if simd => (Some((0.0, f32::INFINITY)), Epilogue::None),
            Epilogue::Clamp { min, max } if simd => (Some((min, max)), Epilogue::None),
            other => (None, other),
        };
        let [kh, kw] = self.kernel;
        let weight: &[f32] = if simd { &self.padded } else { &self.weight };
        let pass = Pass {
            simd,
            clamp,
            weight,
            w_col: weight.len() / (kh * kw),
            size,
            padding,
            ow: window_output(size, self.kernel, self.stride, padding)[1],
            first,
        };
        (pass, rest)
    }

    /// Output row `oy`, channels `lanes`, into `dst` from `image` (rows from `pass.first`).
    ///
    /// # Safety
    /// `dst` must be writable for the row's `ow * C` values, its channels `lanes` by this call
    /// alone; `image` must hold every row the output row reads; AVX-512F must be present when
    /// `pass.simd`.
    unsafe fn row(&self, pass: &Pass, image: &[f32], oy: usize, lanes: [usize; 2], dst: *mut f32) {
        let bias = self
            .bias
            .as_deref()
            .map_or(std::ptr::null(), <[f32]>::as_ptr);
        let clamp = pass.clamp;
        // SAFETY: the caller's guarantees.
        unsafe {
            self.walk_row(image, pass, oy, lanes, dst, |t, group| {
                let t = Taps { bias, clamp, ..t };
                #[cfg(target_arch = "x86_64")]
                if pass.simd {
                    // SAFETY: AVX-512F is present (`simd`); the kernel reads and writes only
                    // what `Taps` describes (see `walk_row`): the padded weights hold whole
                    // 16-lane taps, and the input and output are read and written masked.
                    avx512::dispatch(&t, group, self.stride[1]);
                    return;
                }
                // SAFETY: as above, for the plain loops over `weight` `[kh, kw, C]`.
                portable_pixel(&t)
            })
        }
    }

    /// Walks output row `oy` of one image (`[H, W, C]`, its slice starting at row
    /// `pass.first`) in pixel groups (of up to eight on the AVX-512 path), calling `kernel` with
    /// each group's taps (bias and clamp unset) and size. The taps handed over are clipped to
    /// the image (`tap_range`), a group of more than one pixel has all its windows inside the
    /// image, and each group's outputs lie inside the row.
    ///
    /// # Safety
    /// `dst` must be writable for the row's `ow * C` values, its channels `lanes` by this call
    /// alone; `image` must hold every row the output row reads.
    unsafe fn walk_row(
        &self,
        image: &[f32],
        pass: &Pass,
        oy: usize,
        lanes: [usize; 2],
        dst: *mut f32,
        mut kernel: impl FnMut(Taps, usize),
    ) {
        let c = self.channels;
        let [height, width] = pass.size;
        let [top, left, _, _] = pass.padding;
        let [kh, kw] = self.kernel;
        let [sh, sw] = self.stride;
        let max_group = if pass.simd { GROUP } else { 1 };
        let [ky_lo, ky_hi] = tap_range(oy * sh, top, kh, height);
        let full = |ox: usize| tap_range(ox * sw, left, kw, width) == [0, kw];
        let mut ox = 0;
        while ox < pass.ow {
            let group = [max_group, max_group / 2, max_group / 4]
                .into_iter()
                .find(|&n| n > 1 && ox + n <= pass.ow && full(ox) && full(ox + n - 1))
                .unwrap_or(1);
            let [kx_lo, kx_hi] = tap_range(ox * sw, left, kw, width);
            let inside = ky_lo < ky_hi && kx_lo < kx_hi;
            let x_offset = if inside {
                ((oy * sh + ky_lo - top - pass.first) * width + ox * sw + kx_lo - left) * c
            } else {
                0
            };
            kernel(
                Taps {
                    // In bounds: the first tap is inside the image when `inside` (else never read).
                    x: image[x_offset..].as_ptr(),
                    w: pass.weight[(ky_lo * kw + kx_lo).min(kh * kw - 1) * pass.w_col..].as_ptr(),
                    bias: std::ptr::null(),
                    // Inside the row: `ox + group <= ow`.
                    dst: dst.wrapping_add(ox * c),
                    rows: if inside { ky_hi - ky_lo } else { 0 },
                    cols: kx_hi - kx_lo,
                    x_row: width * c,
                    x_col: c,
                    w_row: kw * pass.w_col,
                    w_col: pass.w_col,
                    pixel_step: sw * c,
                    channels: c,
                    lanes,
                    clamp: None,
                },
                group,
            );
            ox += group;
        }
    }
}

/// What every output row of a call shares (see [`DepthwiseConv2d::pass`]).
struct Pass<'a> {
    /// The AVX-512 kernels (else plain loops).
    simd: bool,
    /// ReLU / clamp applied in registers.
    clamp: Option<(f32, f32)>,
    /// `[kh, kw, w_col]`.
    weight: &'a [f32],
    w_col: usize,
    /// Input height and width, and padding.
    size: [usize; 2],
    padding: [usize; 4],
    /// Output width.
    ow: usize,
    /// The image row the input slice starts at.
    first: usize,
}

/// The output buffer shared by the row or channel tasks, each writing its own part.
#[derive(Clone, Copy)]
struct OutPtr(*mut f32);

impl OutPtr {
    /// The value `offset` places in (through the whole wrapper, so closures capture it `Sync`).
    fn at(self, offset: usize) -> *mut f32 {
        self.0.wrapping_add(offset)
    }
}

// SAFETY: tasks write disjoint parts of the buffer (rows, or channel ranges of rows), which stays
// mutably borrowed for the whole parallel loop.
unsafe impl Send for OutPtr {}
// SAFETY: as above.
unsafe impl Sync for OutPtr {}

/// One output pixel in plain loops.
///
/// # Safety
/// `t` must describe `t.rows` x `t.cols` readable taps of `t.channels` contiguous values, a
/// writable `dst` of `t.channels` values and `t.channels` bias values unless null (of which
/// channels `t.lanes` are used).
unsafe fn portable_pixel(t: &Taps) {
    let [lo, hi] = t.lanes;
    let n = hi - lo;
    // SAFETY: the caller guarantees `dst` holds channels `lanes` and the bias (if any) too.
    let dst = unsafe { std::slice::from_raw_parts_mut(t.dst.add(lo), n) };
    match t.bias.is_null() {
        // SAFETY: as above.
        false => dst.copy_from_slice(unsafe { std::slice::from_raw_parts(t.bias.add(lo), n) }),
        true => dst.fill(0.0),
    }
    for r in 0..t.rows {
        for q in 0..t.cols {
            // SAFETY: tap (r, q) is one of the caller's readable taps.
            let (x, w) = unsafe {
                (
                    std::slice::from_raw_parts(t.x.add(r * t.x_row + q * t.x_col + lo), n),
                    std::slice::from_raw_parts(t.w.add(r * t.w_row + q * t.w_col + lo), n),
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
    //! The AVX-512 pixel kernel over NHWC inputs and block-padded weights.

    use super::{LANES, Taps};
    use crate::lanes::mask;
    use core::arch::x86_64::*;

    /// Runs the kernel for a group of `group` pixels at horizontal stride `stride`: the interior
    /// kernels for 3 / 5 / 7 tap columns (7 at stride 1 only), else [`pixels`].
    ///
    /// # Safety
    /// As [`pixels`] for `N = group`; a group of more than one pixel has whole windows.
    pub(super) unsafe fn dispatch(t: &Taps, group: usize, stride: usize) {
        // SAFETY: the caller's guarantees; `interior` needs `t.cols == KW` and the pixel step of
        // `S` pixels, which the match checks.
        unsafe {
            // At stride 2 with four or more blocks, eight pixels run as two halves of four pixels
            // x four blocks: each pixel's channels are read in runs of 256 bytes (measured 1.3 to
            // 2.4x faster; at stride 1 the eight-pixel kernel is as fast or faster).
            let deep = t.lanes[1] - t.lanes[0] >= 4 * LANES;
            let halves = |f: unsafe fn(&Taps)| {
                f(t);
                let second = Taps {
                    x: t.x.wrapping_add(4 * t.pixel_step),
                    dst: t.dst.wrapping_add(4 * t.channels),
                    ..*t
                };
                f(&second);
            };
            match (group, t.cols, stride) {
                (8, 3, 2) if deep => halves(interior::<4, 4, 3, 2>),
                (8, 5, 2) if deep => halves(interior::<4, 4, 5, 2>),
                (8, 3, 1) => interior::<8, 1, 3, 1>(t),
                (8, 3, 2) => interior::<8, 1, 3, 2>(t),
                (8, 5, 1) => interior::<8, 1, 5, 1>(t),
                (8, 5, 2) => interior::<8, 1, 5, 2>(t),
                (8, 7, 1) => interior::<8, 1, 7, 1>(t),
                (4, 3, 2) if deep => interior::<4, 4, 3, 2>(t),
                (4, 5, 2) if deep => interior::<4, 4, 5, 2>(t),
                (4, 3, 1) => interior::<4, 2, 3, 1>(t),
                (4, 3, 2) => interior::<4, 2, 3, 2>(t),
                (4, 5, 1) => interior::<4, 2, 5, 1>(t),
                (4, 5, 2) => interior::<4, 2, 5, 2>(t),
                (4, 7, 1) => interior::<4, 2, 7, 1>(t),
                (2, 3, 1) => interior::<2, 4, 3, 1>(t),
                (2, 3, 2) => interior::<2, 4, 3, 2>(t),
                (2, 5, 1) => interior::<2, 4, 5, 1>(t),
                (2, 5, 2) => interior::<2, 4, 5, 2>(t),
                (2, 7, 1) => interior::<2, 4, 7, 1>(t),
                (1, 3, _) => interior::<1, 4, 3, 1>(t),
                (1, 5, _) => interior::<1, 4, 5, 1>(t),
                (1, 7, _) => interior::<1, 4, 7, 1>(t),
                (8, _, _) => pixels::<8, 1>(t),
                (4, _, _) => pixels::<4, 2>(t),
                (2, _, _) => pixels::<2, 2>(t),
                _ => pixels::<1, 4>(t),
            }
        }
    }

    /// `N` adjacent output pixels over `KW` tap columns at stride `S` (whole windows when
    /// `N > 1`), `B` 16-channel blocks at a time (`N x B` independent sums): each input column of
    /// a tap row is loaded once and used by every pixel whose window holds it, the row's weights
    /// stay in registers. Channels left over from whole `B`-block steps run one block at a time.
    ///
    /// # Safety
    /// As [`pixels`], with `t.cols == KW` and `t.pixel_step == S * t.channels` (any step when
    /// `N == 1`).
    #[target_feature(enable = "avx512f")]
    unsafe fn interior<const N: usize, const B: usize, const KW: usize, const S: usize>(t: &Taps) {
        let [mut ch, end] = t.lanes;
        // SAFETY: the caller's guarantees, for channel runs inside `t.lanes`.
        unsafe {
            while ch + B * LANES <= end {
                interior_blocks::<N, B, KW, S>(t, ch, u16::MAX);
                ch += B * LANES;
            }
            while ch < end {
                interior_blocks::<N, 1, KW, S>(t, ch, mask(end - ch));
                ch += LANES;
            }
        }
    }

    /// [`interior`] for the `B` blocks from channel `ch`, the last one masked to `last`.
    ///
    /// # Safety
    /// As [`interior`]; the `B` blocks from `ch` lie inside the channels (the last up to `last`).
    #[target_feature(enable = "avx512f")]
    unsafe fn interior_blocks<const N: usize, const B: usize, const KW: usize, const S: usize>(
        t: &Taps,
        ch: usize,
        last: __mmask16,
    ) {
        let c = t.channels;
        let mask = |b: usize| if b + 1 == B { last } else { u16::MAX };
        let (lo, hi) = t.clamp.unwrap_or((f32::NEG_INFINITY, f32::INFINITY));
        let (lo, hi) = (_mm512_set1_ps(lo), _mm512_set1_ps(hi));
        // SAFETY (all loads and stores below): input column `i` of tap row `r` is tap
        // `i - S * j` of pixel `j` for some pixel, inside the taps the caller guarantees; input,
        // bias and output accesses are masked to the channels; weights hold whole blocks.
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); B]; N];
            if !t.bias.is_null() {
                let bias: [__m512; B] = std::array::from_fn(|b| {
                    _mm512_maskz_loadu_ps(mask(b), t.bias.add(ch + b * LANES))
                });
                acc = [bias; N];
            }
            for r in 0..t.rows {
                for b in 0..B {
                    let x_row = t.x.add(r * t.x_row + ch + b * LANES);
                    let w_row = t.w.add(r * t.w_row + ch + b * LANES);
                    let w: [__m512; KW] =
                        std::array::from_fn(|q| _mm512_loadu_ps(w_row.add(q * t.w_col)));
                    for i in 0..(N - 1) * S + KW {
                        let xv = _mm512_maskz_loadu_ps(mask(b), x_row.add(i * t.x_col));
                        for (q, wq) in w.iter().enumerate() {
                            if i >= q && (i - q) % S == 0 && (i - q) / S < N {
                                let j = (i - q) / S;
                                acc[j][b] = _mm512_fmadd_ps(xv, *wq, acc[j][b]);
                            }
                        }
                    }
                }
            }
            for (j, a) in acc.iter().enumerate() {
                for (b, v) in a.iter().enumerate() {
                    let sum = _mm512_min_ps(hi, _mm512_max_ps(lo, *v));
                    _mm512_mask_storeu_ps(t.dst.add(j * c + ch + b * LANES), mask(b), sum);
                }
            }
        }
    }

    /// `N` adjacent output pixels, every 16-channel block in turn, `N x R` accumulators per
    /// block (pixel `j` sums tap row `r` into its accumulator `r % R`; the `N` pixels share each
    /// weight load).
    ///
    /// # Safety
    /// AVX-512F must be available; `t` must describe `t.rows` x `t.cols` taps of `t.channels`
    /// readable values for each of the `N` pixels (pixel `j` at `j * t.pixel_step`), weights
    /// readable for whole 16-lane blocks, `t.channels` writable outputs per pixel (pixel `j` at
    /// `j * t.channels`) and `t.channels` bias values unless null.
    #[target_feature(enable = "avx512f")]
    unsafe fn pixels<const N: usize, const R: usize>(t: &Taps) {
        let c = t.channels;
        let (lo, hi) = t.clamp.unwrap_or((f32::NEG_INFINITY, f32::INFINITY));
        let (lo, hi) = (_mm512_set1_ps(lo), _mm512_set1_ps(hi));
        // SAFETY (all loads and stores below): within the taps, weights, bias and outputs the
        // caller guarantees; input, bias and output accesses are masked to the channels left.
        unsafe {
            for block in (t.lanes[0]..t.lanes[1]).step_by(LANES) {
                let mask = mask(t.lanes[1] - block);
                let (x, w) = (t.x.add(block), t.w.add(block));
                let mut acc = [[_mm512_setzero_ps(); R]; N];
                if !t.bias.is_null() {
                    let bias = _mm512_maskz_loadu_ps(mask, t.bias.add(block));
                    acc.iter_mut().for_each(|a| a[0] = bias);
                }
                // Tap row `r` into accumulator `part` of every pixel.
                let mut tap_row = |r: usize, part: usize| {
                    let x_row = x.add(r * t.x_row);
                    let w_row = w.add(r * t.w_row);
                    for q in 0..t.cols {
                        let wv = _mm512_loadu_ps(w_row.add(q * t.w_col));
                        for (j, a) in acc.iter_mut().enumerate() {
                            let xv = _mm512_maskz_loadu_ps(
                                mask,
                                x_row.add(q * t.x_col + j * t.pixel_step),
                            );
                            a[part] = _mm512_fmadd_ps(xv, wv, a[part]);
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
                    // max/min with the sum second keep a NaN sum NaN.
                    let sum = _mm512_min_ps(hi, _mm512_max_ps(lo, sum));
                    _mm512_mask_storeu_ps(t.dst.add(j * c + block), mask, sum);
                }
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

    /// Input, weights and bias of the given lengths, uniform in [-1, 1).
    fn random_layer(rng: &mut ChaCha8Rng, lens: [usize; 3]) -> [Vec<f32>; 3] {
        lens.map(|n| (0..n).map(|_| rng.random_range(-1.0..1.0)).collect())
    }

    #[test]
    fn matches_naive_loops() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        /// batch, h, w, c, kernel, stride, padding, bias.
        type Case = (usize, usize, usize, usize, usize, usize, [usize; 4], bool);
        let cases: [Case; 26] = [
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
            // Rows wide enough for eight-pixel interior groups of every specialised window, and
            // one that is not specialised (7x7, stride 2).
            (1, 6, 27, 48, 5, 1, [2, 2, 2, 2], true),
            (1, 9, 40, 20, 5, 2, [1, 1, 2, 2], true),
            (1, 5, 30, 8, 3, 1, [1, 1, 1, 1], true),
            (1, 9, 44, 16, 7, 2, [3, 3, 3, 3], true),
            // Inputs wider than NARROW_MAX_WIDTH: border pixels clipped in place.
            (1, 5, 70, 24, 3, 1, [1, 1, 1, 1], true),
            (1, 6, 75, 40, 5, 2, [1, 1, 2, 2], true),
            (1, 4, 40, 16, 5, 1, [2, 2, 2, 2], false),
            (1, 9, 40, 32, 7, 1, [3, 3, 3, 3], true),
            // A padded copy that crops the last image row and column.
            (1, 10, 10, 20, 3, 2, [1, 1, 1, 1], true),
            // Stride 2 over four or more blocks (four pixels x four blocks), wide and narrow.
            (1, 7, 40, 80, 3, 2, [0, 0, 1, 1], true),
            (1, 9, 45, 64, 5, 2, [1, 1, 2, 2], false),
            (1, 14, 14, 96, 5, 2, [1, 1, 2, 2], true),
        ];
        for (batch, h, w, c, k, s, pad, with_bias) in cases {
            let [x, weight, bias] = random_layer(&mut rng, [batch * h * w * c, k * k * c, c]);
            let bias = with_bias.then_some(&bias[..]);
            let conv = DepthwiseConv2d::new("dw", &weight, bias, c, [k, k], [s, s], pad)
                .expect("valid weights");
            let mut out = vec![f32::NAN; 3];
            let shape = conv.forward(&x, batch, h, w, &mut out);
            let mut portable = vec![f32::NAN; out.len()];
            conv.rows(
                &x,
                [h, w],
                pad,
                &mut portable,
                (false, false),
                Epilogue::None,
            );
            // The clamp epilogue, on both paths, against the clamped reference.
            let clamp = Epilogue::Clamp {
                min: -0.5,
                max: 0.75,
            };
            let mut clamped = Vec::new();
            conv.forward_with(&x, batch, h, w, &mut clamped, clamp);
            let mut clamped_portable = vec![f32::NAN; out.len()];
            conv.rows(
                &x,
                [h, w],
                pad,
                &mut clamped_portable,
                (false, false),
                clamp,
            );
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
    fn bands_of_rows_give_the_whole_image_output() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        // (h, w, c, kernel, stride, padding, band of output rows)
        let cases = [
            (13, 40, 24, 3, 1, [1, 1, 1, 1], 4),
            (16, 37, 20, 5, 2, [1, 1, 2, 2], 3),
            (9, 30, 16, 3, 2, [0, 0, 1, 1], 1),
            (11, 24, 8, 5, 1, [2, 2, 2, 2], 5),
        ];
        for (h, w, c, k, s, pad, band) in cases {
            let [x, weight, bias] = random_layer(&mut rng, [h * w * c, k * k * c, c]);
            let conv = DepthwiseConv2d::new("dw", &weight, Some(&bias), c, [k, k], [s, s], pad)
                .expect("valid weights");
            let relu6 = Epilogue::Clamp { min: 0.0, max: 6.0 };
            let mut whole = Vec::new();
            let [oh, ow] = conv.forward_with(&x, 1, h, w, &mut whole, relu6);
            let mut banded = vec![f32::NAN; whole.len()];
            for oy0 in (0..oh).step_by(band) {
                let oy1 = (oy0 + band).min(oh);
                let [first, _] = conv.input_rows(h, oy0);
                let [_, end] = conv.input_rows(h, oy1 - 1);
                conv.forward_band(
                    &x[first * w * c..end * w * c],
                    first,
                    [h, w],
                    oy0,
                    &mut banded[oy0 * ow * c..oy1 * ow * c],
                    relu6,
                );
            }
            assert_eq!(banded, whole, "case {h}x{w}x{c} k{k} s{s} band {band}");
        }
    }

    #[test]
    fn nan_survives_the_fused_clamps() {
        // A corrupt input must stay visible after ReLU / clamp (the hands engine checks outputs).
        let (h, w, c) = (4, 20, 16);
        let mut x = vec![0.5f32; h * w * c];
        x[(2 * w + 10) * c + 3] = f32::NAN;
        let conv = DepthwiseConv2d::new("dw", &vec![1.0; 9 * c], None, c, [3, 3], [1, 1], [1; 4])
            .expect("valid weights");
        for epilogue in [Epilogue::Relu, Epilogue::Clamp { min: 0.0, max: 6.0 }] {
            let mut out = Vec::new();
            conv.forward_with(&x, 1, h, w, &mut out, epilogue);
            assert!(out[(2 * w + 10) * c + 3].is_nan(), "{epilogue:?}");
            assert!(out[(2 * w + 9) * c + 3].is_nan(), "{epilogue:?}");
            assert_eq!(out[(2 * w + 10) * c + 4], 4.5, "{epilogue:?}");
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
