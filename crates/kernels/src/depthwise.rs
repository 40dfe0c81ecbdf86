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
//! produced band by band). Without AVX-512 the same walk runs the AVX2 + FMA kernels (8-channel
//! blocks) where the CPU has them, else plain loops.

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(test)]
mod tests;
mod walk;

use crate::buffer::AlignedBuf;
use crate::error::{KernelError, check_weights};
use crate::linear::{Epilogue, activate_inplace};
use crate::window::{check_window, tap_range, window_output};
#[cfg(target_arch = "x86_64")]
use crate::window::{pad_image, padded_size};

/// Channels per vector and per block (AVX-512; the padding of the weights' taps).
const LANES: usize = 16;

/// The vector kernels a call runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Simd {
    /// Plain loops.
    None,
    /// AVX2 + FMA.
    Avx2,
    /// AVX-512 F.
    Avx512,
}

impl Simd {
    /// The best this CPU has.
    fn detect() -> Self {
        if crate::linear::has_avx512() {
            Simd::Avx512
        } else if crate::linear::has_avx2_fma() {
            Simd::Avx2
        } else {
            Simd::None
        }
    }
}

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
    /// Clamp applied in registers by the vector kernels: (min, max), or None.
    clamp: Option<(f32, f32)>,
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
        check_window(what, kernel, stride)?;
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
        let simd = Simd::detect();
        #[cfg(target_arch = "x86_64")]
        if simd != Simd::None {
            let narrow = width <= NARROW_MAX_WIDTH;
            if narrow && self.padding != [0; 4] {
                // Narrow rows are mostly border: in a zero-padded copy every pixel is interior.
                let [ph, pw] = padded_size([oh, ow], self.kernel, self.stride);
                let mut buf = PADDED.take();
                let padded = buf.slice_mut(batch * ph * pw * c);
                let [top, left, _, _] = self.padding;
                pad_image(x, [batch, height, width, c], [ph, pw], [top, left], padded);
                self.rows(padded, [ph, pw], [0; 4], out, (simd, narrow), epilogue);
                PADDED.set(buf);
            } else {
                self.rows(
                    x,
                    [height, width],
                    self.padding,
                    out,
                    (simd, narrow),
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
            (simd, false),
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
            row_in > 0
                && row_out > 0
                && band.len().is_multiple_of(row_in)
                && out.len().is_multiple_of(row_out),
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
        let (pass, rest) = self.pass(
            Simd::detect(),
            epilogue,
            [height, width],
            self.padding,
            first,
        );
        for (i, dst) in out.chunks_exact_mut(row_out).enumerate() {
            // SAFETY: `dst` is this output row, written by this call alone; `band` holds every
            // row it reads (asserted); the CPU has the kernels `Simd::detect` chose.
            unsafe { self.row(&pass, band, oy0 + i, [0, c], dst.as_mut_ptr()) };
            activate_inplace(dst, rest);
        }
    }
}
