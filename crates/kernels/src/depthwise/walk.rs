//! The walk over output rows: rows or channel ranges as rayon tasks, each row in pixel groups
//! handed to the AVX-512 kernels or to plain loops.

use super::{CHANNEL_CHUNK, DepthwiseConv2d, GROUP, Simd, Taps};
#[cfg(target_arch = "x86_64")]
use super::{avx2, avx512};
use crate::linear::{Epilogue, activate_inplace};
use crate::window::{tap_range, window_output};
use rayon::prelude::*;

impl DepthwiseConv2d {
    /// Every output row of `out` (already `[batch, oh, ow, C]`) from NHWC `x` of `[height,
    /// width]` under `padding` (the layer's, or none for a padded copy), on the vector kernels
    /// of `simd` (the caller checked the CPU has them) or in plain loops; then `epilogue`. A
    /// `narrow` image runs one task per image and 64 channels instead of one per row.
    pub(super) fn rows(
        &self,
        x: &[f32],
        [height, width]: [usize; 2],
        padding: [usize; 4],
        out: &mut [f32],
        (simd, narrow): (Simd, bool),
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
    /// and clamps on the vector paths); with the part left for a pass over each output row.
    pub(super) fn pass(
        &self,
        simd: Simd,
        epilogue: Epilogue,
        size: [usize; 2],
        padding: [usize; 4],
        first: usize,
    ) -> (Pass<'_>, Epilogue) {
        let vector = simd != Simd::None;
        let (clamp, rest) = match epilogue {
            Epilogue::Relu if vector => (Some((0.0, f32::INFINITY)), Epilogue::None),
            Epilogue::Clamp { min, max } if vector => (Some((min, max)), Epilogue::None),
            other => (None, other),
        };
        let [kh, kw] = self.kernel;
        let weight: &[f32] = if vector { &self.padded } else { &self.weight };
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
    /// alone; `image` must hold every row the output row reads; the CPU must have the kernels
    /// of `pass.simd`.
    pub(super) unsafe fn row(
        &self,
        pass: &Pass,
        image: &[f32],
        oy: usize,
        lanes: [usize; 2],
        dst: *mut f32,
    ) {
        let bias = self
            .bias
            .as_deref()
            .map_or(std::ptr::null(), <[f32]>::as_ptr);
        let clamp = pass.clamp;
        // SAFETY: the caller's guarantees.
        unsafe {
            self.walk_row(image, pass, oy, lanes, dst, |t, group| {
                let t = Taps { bias, clamp, ..t };
                // SAFETY (both): the CPU has the kernels (`simd`); they read and write only
                // what `Taps` describes (see `walk_row`): the padded weights hold whole 16-lane
                // taps, and the input and output are read and written masked.
                #[cfg(target_arch = "x86_64")]
                match pass.simd {
                    Simd::Avx512 => return avx512::dispatch(&t, group, self.stride[1]),
                    Simd::Avx2 => return dispatch::<avx2::Avx2>(&t, group, self.stride[1]),
                    Simd::None => {}
                }
                // SAFETY: as above, for the plain loops over `weight` `[kh, kw, C]`.
                portable_pixel(&t)
            })
        }
    }

    /// Walks output row `oy` of one image (`[H, W, C]`, its slice starting at row
    /// `pass.first`) in pixel groups (of up to eight on the vector paths), calling `kernel` with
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
        let max_group = if pass.simd == Simd::None { 1 } else { GROUP };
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
pub(super) struct Pass<'a> {
    /// The vector kernels (or plain loops).
    simd: Simd,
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

/// One instruction set's pixel kernels (see `avx2` and `avx512`), for [`dispatch`].
#[cfg(target_arch = "x86_64")]
pub(super) trait PixelKernels {
    /// `N` adjacent pixels over `KW` tap columns at stride `S`, `B` channel blocks at a time
    /// (whole windows when `N > 1`).
    ///
    /// # Safety
    /// The CPU has the instruction set; as the module's `interior`.
    unsafe fn interior<const N: usize, const B: usize, const KW: usize, const S: usize>(t: &Taps);

    /// `N` adjacent pixels, `R` accumulators per pixel and block, any window.
    ///
    /// # Safety
    /// The CPU has the instruction set; as the module's `pixels`.
    unsafe fn pixels<const N: usize, const R: usize>(t: &Taps);
}

/// Runs `K`'s kernel for a group of `group` pixels at horizontal stride `stride`: the interior
/// kernels for 3 / 5 / 7 tap columns (7 at stride 1 only), else the general pixel kernel.
///
/// # Safety
/// The CPU has `K`'s instruction set; `t` describes the group's taps as `walk_row` hands them
/// over (a group of more than one pixel has whole windows).
#[cfg(target_arch = "x86_64")]
pub(super) unsafe fn dispatch<K: PixelKernels>(t: &Taps, group: usize, stride: usize) {
    // SAFETY: the caller's guarantees; `interior` needs `t.cols == KW` and the pixel step of
    // `S` pixels, which the match checks.
    unsafe {
        match (group, t.cols, stride) {
            (8, 3, 1) => K::interior::<8, 1, 3, 1>(t),
            (8, 3, 2) => K::interior::<8, 1, 3, 2>(t),
            (8, 5, 1) => K::interior::<8, 1, 5, 1>(t),
            (8, 5, 2) => K::interior::<8, 1, 5, 2>(t),
            (8, 7, 1) => K::interior::<8, 1, 7, 1>(t),
            (4, 3, 1) => K::interior::<4, 2, 3, 1>(t),
            (4, 3, 2) => K::interior::<4, 2, 3, 2>(t),
            (4, 5, 1) => K::interior::<4, 2, 5, 1>(t),
            (4, 5, 2) => K::interior::<4, 2, 5, 2>(t),
            (4, 7, 1) => K::interior::<4, 2, 7, 1>(t),
            (2, 3, 1) => K::interior::<2, 4, 3, 1>(t),
            (2, 3, 2) => K::interior::<2, 4, 3, 2>(t),
            (2, 5, 1) => K::interior::<2, 4, 5, 1>(t),
            (2, 5, 2) => K::interior::<2, 4, 5, 2>(t),
            (2, 7, 1) => K::interior::<2, 4, 7, 1>(t),
            (1, 3, _) => K::interior::<1, 4, 3, 1>(t),
            (1, 5, _) => K::interior::<1, 4, 5, 1>(t),
            (1, 7, _) => K::interior::<1, 4, 7, 1>(t),
            (8, _, _) => K::pixels::<8, 1>(t),
            (4, _, _) => K::pixels::<4, 2>(t),
            (2, _, _) => K::pixels::<2, 2>(t),
            _ => K::pixels::<1, 4>(t),
        }
    }
}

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
