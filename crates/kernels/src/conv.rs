//! Dense 2D convolution over channels-last (NHWC) buffers: im2col rows times a packed [`Linear`].
//!
//! The im2col copy moves whole in-image runs of `kw * Cin` values at once (one output row per
//! rayon task); a 1x1, stride-1, unpadded convolution skips it and multiplies the input directly.

use crate::error::{KernelError, check_weights};
use crate::linear::{Epilogue, Fused, Linear, Rows};
#[cfg(target_arch = "x86_64")]
use crate::linear::{GatherPanels, direct::InputRows};
use crate::precision::Precision;
use crate::window::{check_window, tap_range, window_output};
#[cfg(target_arch = "x86_64")]
use crate::window::{pad_image, padded_size};
use rayon::prelude::*;

/// The largest window (kh kw Cin) gathered straight into the direct kernel (AVX-512) or the AVX2
/// tiles; larger ones (ConvNeXt's downsampling layers) go through im2col rows.
const GATHER_MAX_K: usize = 128;

/// A convolution with zero padding, weights `[kh, kw, Cin, Cout]` (HWIO).
#[derive(Debug, Clone)]
pub struct Conv2d {
    inputs: usize,
    kernel: [usize; 2],
    stride: [usize; 2],
    /// top, left, bottom, right.
    padding: [usize; 4],
    /// The im2col product, K = kh * kw * Cin.
    linear: Linear,
}

impl Conv2d {
    /// From `weight` laid out `[kh, kw, Cin, Cout]` (torch's `[Cout, Cin, kh, kw]` and TFLite's
    /// `[Cout, kh, kw, Cin]` transposed; kept without a copy in f32), `bias` `[Cout]`, padding
    /// `[top, left, bottom, right]`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        what: &str,
        weight: Vec<f32>,
        bias: Option<&[f32]>,
        inputs: usize,
        outputs: usize,
        kernel: [usize; 2],
        stride: [usize; 2],
        padding: [usize; 4],
        precision: Precision,
    ) -> Result<Self, KernelError> {
        let [kh, kw] = kernel;
        check_window(what, kernel, stride)?;
        check_weights(
            &format!("{what}.weight"),
            &weight,
            kh * kw * inputs * outputs,
            &format!("[{kh}, {kw}, {inputs}, {outputs}]"),
        )?;
        // One row per output pixel.
        let k = kh * kw * inputs;
        let linear = Linear::new(what, weight, bias, [k, outputs], precision, Rows::Many)?;
        Ok(Self {
            inputs,
            kernel,
            stride,
            padding,
            linear,
        })
    }

    /// Output channels.
    pub fn outputs(&self) -> usize {
        self.linear.outputs()
    }

    /// Output height and width for an input of `height` x `width`.
    pub fn output_shape(&self, height: usize, width: usize) -> [usize; 2] {
        window_output([height, width], self.kernel, self.stride, self.padding)
    }

    /// `x` NHWC `[batch, height, width, Cin]` -> `out` NHWC `[batch, oh, ow, Cout]` (resized to
    /// fit), then `epilogue`; returns `[oh, ow]`. Panics on a wrong input length (a caller bug).
    pub fn forward(
        &self,
        x: &[f32],
        batch: usize,
        height: usize,
        width: usize,
        out: &mut Vec<f32>,
        epilogue: Epilogue,
    ) -> [usize; 2] {
        self.forward_with(x, batch, height, width, out, epilogue, &mut Vec::new())
    }

    /// [`Conv2d::forward`] with the im2col rows kept in `cols` (reused across calls).
    #[allow(clippy::too_many_arguments)]
    pub fn forward_with(
        &self,
        x: &[f32],
        batch: usize,
        height: usize,
        width: usize,
        out: &mut Vec<f32>,
        epilogue: Epilogue,
        cols: &mut Vec<f32>,
    ) -> [usize; 2] {
        let [oh, ow] = self.output_shape(height, width);
        // The product overwrites `out` (or adds to it, which then must already be this long).
        out.resize(batch * oh * ow * self.outputs(), 0.0);
        self.forward_fused(
            x,
            batch,
            height,
            width,
            out,
            epilogue,
            Fused::default(),
            cols,
        )
    }

    /// [`Conv2d::forward_with`] into `out` of exactly `[batch, oh, ow, Cout]`, then `fused` (a
    /// residual like `out`, PReLU slopes `[Cout]`) in the product's output pass
    /// ([`Linear::forward_fused`]). Panics on wrong lengths (caller bugs).
    #[allow(clippy::too_many_arguments)]
    pub fn forward_fused(
        &self,
        x: &[f32],
        batch: usize,
        height: usize,
        width: usize,
        out: &mut [f32],
        epilogue: Epilogue,
        fused: Fused,
        cols: &mut Vec<f32>,
    ) -> [usize; 2] {
        let c = self.inputs;
        assert_eq!(x.len(), batch * height * width * c, "Conv2d input length");
        let [oh, ow] = self.output_shape(height, width);
        let m = batch * oh * ow;
        assert_eq!(out.len(), m * self.outputs(), "Conv2d output length");
        if self.kernel == [1, 1] && self.stride == [1, 1] && self.padding == [0; 4] {
            self.linear.forward_fused(x, m, out, epilogue, fused);
            return [oh, ow];
        }
        let k = self.kernel[0] * self.kernel[1] * c;
        #[cfg(target_arch = "x86_64")]
        if let Some(panels) = self
            .linear
            .gather_panels()
            .filter(|_| k <= GATHER_MAX_K && m > 0)
        {
            self.gathered(
                panels,
                x,
                [batch, height, width],
                out,
                epilogue,
                fused,
                cols,
            );
            return [oh, ow];
        }
        // Every value is overwritten by `im2col_row`: no need to clear.
        cols.resize(m * k, 0.0);
        if m > 0 && k > 0 {
            let image_len = height * width * c;
            cols.par_chunks_mut(ow * k)
                .enumerate()
                .for_each(|(row, dst)| {
                    let (b, oy) = (row / oh, row % oh);
                    let image = &x[b * image_len..(b + 1) * image_len];
                    self.im2col_row(image, height, width, oy, dst);
                });
        }
        self.linear.forward_fused(cols, m, out, epilogue, fused);
        [oh, ow]
    }

    /// The product on the direct kernel's or the AVX2 tiles' panels with each window gathered
    /// from a zero-padded copy of the input (kept in `padded`) through a table of offsets: no
    /// im2col rows.
    #[cfg(target_arch = "x86_64")]
    #[allow(clippy::too_many_arguments)]
    fn gathered(
        &self,
        panels: GatherPanels,
        x: &[f32],
        [batch, height, width]: [usize; 3],
        out: &mut [f32],
        epilogue: Epilogue,
        fused: Fused,
        padded: &mut Vec<f32>,
    ) {
        let c = self.inputs;
        let n = self.outputs();
        let [kh, kw] = self.kernel;
        let [sh, sw] = self.stride;
        let [top, left, _, _] = self.padding;
        let [oh, ow] = self.output_shape(height, width);
        // Every window lies inside the padded image.
        let [ph, pw] = padded_size([oh, ow], self.kernel, self.stride);
        padded.resize(batch * ph * pw * c, 0.0);
        pad_image(x, [batch, height, width, c], [ph, pw], [top, left], padded);
        let offsets: Vec<usize> = (0..kh * kw * c)
            .map(|kk| {
                let (tap, ci) = (kk / c, kk % c);
                ((tap / kw) * pw + tap % kw) * c + ci
            })
            .collect();
        let padded = &padded[..];
        out.par_chunks_mut(ow * n)
            .enumerate()
            .for_each(|(row, dst)| {
                let (b, oy) = (row / oh, row % oh);
                let input = InputRows {
                    base: padded[(b * ph + oy * sh) * pw * c..].as_ptr(),
                    step: sw * c,
                    offsets: Some(&offsets),
                };
                let fused = Fused {
                    residual: fused.residual.map(|r| &r[row * ow * n..(row + 1) * ow * n]),
                    prelu: fused.prelu,
                };
                // SAFETY: the panels' CPU is present (`gather_panels`); pixel `ox < ow`, value
                // `kk` reads padded row `oy sh + kk / (kw c)` < ph and column `ox sw + tap % kw`
                // < pw of image `b`, inside `padded` `[batch, ph, pw, c]`.
                unsafe { panels.rows(self.linear.inputs(), n, input, dst, epilogue, fused) };
            });
    }

    /// The im2col rows `dst` `[ow, kh * kw * Cin]` of output row `oy` (zero where padded).
    fn im2col_row(&self, image: &[f32], height: usize, width: usize, oy: usize, dst: &mut [f32]) {
        let c = self.inputs;
        let [kh, kw] = self.kernel;
        let [sh, sw] = self.stride;
        let [top, left, _, _] = self.padding;
        let [ky_lo, ky_hi] = tap_range(oy * sh, top, kh, height);
        for (ox, row) in dst.chunks_exact_mut(kh * kw * c).enumerate() {
            let [kx_lo, kx_hi] = tap_range(ox * sw, left, kw, width);
            for (ky, taps) in row.chunks_exact_mut(kw * c).enumerate() {
                if !(ky_lo..ky_hi).contains(&ky) || kx_lo == kx_hi {
                    taps.fill(0.0);
                    continue;
                }
                let start = ((oy * sh + ky - top) * width + ox * sw + kx_lo - left) * c;
                let run = (kx_hi - kx_lo) * c;
                taps[..kx_lo * c].fill(0.0);
                taps[kx_lo * c..kx_hi * c].copy_from_slice(&image[start..start + run]);
                taps[kx_hi * c..].fill(0.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A naive f64 NHWC convolution with HWIO weights.
    #[allow(clippy::too_many_arguments)]
    fn reference(
        x: &[f32],
        weight: &[f32],
        bias: &[f32],
        [batch, h, w, cin, cout]: [usize; 5],
        [kh, kw]: [usize; 2],
        [sh, sw]: [usize; 2],
        [top, left, bottom, right]: [usize; 4],
    ) -> Vec<f64> {
        let oh = (h + top + bottom - kh) / sh + 1;
        let ow = (w + left + right - kw) / sw + 1;
        let mut out = Vec::new();
        for b in 0..batch {
            for oy in 0..oh {
                for ox in 0..ow {
                    for (co, &b0) in bias.iter().enumerate() {
                        let mut acc = f64::from(b0);
                        for ky in 0..kh {
                            for kx in 0..kw {
                                let iy = (oy * sh + ky) as isize - top as isize;
                                let ix = (ox * sw + kx) as isize - left as isize;
                                if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                    continue;
                                }
                                for ci in 0..cin {
                                    let xi = ((b * h + iy as usize) * w + ix as usize) * cin + ci;
                                    let wi = ((ky * kw + kx) * cin + ci) * cout + co;
                                    acc += f64::from(x[xi]) * f64::from(weight[wi]);
                                }
                            }
                        }
                        out.push(acc);
                    }
                }
            }
        }
        out
    }

    #[test]
    fn matches_naive_loops() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        /// batch, h, w, cin, cout, kernel, stride, padding.
        type Case = (usize, usize, usize, usize, usize, usize, usize, [usize; 4]);
        let cases: [Case; 10] = [
            (2, 16, 12, 3, 8, 4, 4, [0; 4]),
            (1, 8, 8, 6, 10, 2, 2, [0; 4]),
            (1, 9, 7, 5, 4, 3, 2, [1, 1, 1, 1]),
            (1, 6, 5, 7, 3, 1, 1, [0; 4]),
            (2, 7, 9, 4, 6, 3, 1, [0, 1, 2, 1]),
            // MediaPipe's first layers (TFLite SAME: the odd pixel after), two panels.
            (1, 20, 22, 3, 33, 5, 2, [1, 1, 2, 2]),
            (1, 17, 15, 3, 24, 3, 2, [0, 0, 1, 1]),
            // Image rows and columns no window reaches (the padded copy crops them).
            (1, 11, 9, 3, 5, 2, 2, [0; 4]),
            (1, 10, 10, 2, 7, 3, 2, [1, 1, 1, 1]),
            // A window of more than GATHER_MAX_K values: im2col rows.
            (1, 9, 10, 16, 40, 3, 1, [1, 1, 1, 1]),
        ];
        for (batch, h, w, cin, cout, k, s, pad) in cases {
            let x: Vec<f32> = (0..batch * h * w * cin)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let weight: Vec<f32> = (0..k * k * cin * cout)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let bias: Vec<f32> = (0..cout).map(|_| rng.random_range(-1.0..1.0)).collect();
            let conv = Conv2d::new(
                "conv",
                weight.clone(),
                Some(&bias),
                cin,
                cout,
                [k, k],
                [s, s],
                pad,
                Precision::F32,
            )
            .expect("valid weights");
            let want = reference(
                &x,
                &weight,
                &bias,
                [batch, h, w, cin, cout],
                [k, k],
                [s, s],
                pad,
            );
            let mut out = Vec::new();
            conv.forward(&x, batch, h, w, &mut out, Epilogue::None);
            let mut accumulated = vec![1.0; want.len()];
            conv.forward(&x, batch, h, w, &mut accumulated, Epilogue::Accumulate);
            // A residual and PReLU slopes fused after the product.
            let residual: Vec<f32> = (0..want.len())
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let slopes: Vec<f32> = (0..cout).map(|_| rng.random_range(-1.0..1.0)).collect();
            let fused = Fused {
                residual: Some(&residual),
                prelu: Some(&slopes),
            };
            let mut with_fused = vec![f32::NAN; want.len()];
            conv.forward_fused(
                &x,
                batch,
                h,
                w,
                &mut with_fused,
                Epilogue::None,
                fused,
                &mut Vec::new(),
            );
            assert_eq!(out.len(), want.len(), "case k{k} s{s} {pad:?}");
            for (i, want) in want.iter().enumerate() {
                let tolerance = 1e-4 * (1.0 + want.abs());
                let (got, acc) = (f64::from(out[i]), f64::from(accumulated[i]));
                assert!(
                    (got - want).abs() <= tolerance,
                    "k{k} s{s}: {got} vs {want}"
                );
                assert!(
                    (acc - want - 1.0).abs() <= tolerance,
                    "accumulate k{k} s{s}"
                );
                let v = want + f64::from(residual[i]);
                let v = if v >= 0.0 {
                    v
                } else {
                    v * f64::from(slopes[i % cout])
                };
                let got = f64::from(with_fused[i]);
                assert!(
                    (got - v).abs() <= tolerance,
                    "fused k{k} s{s}: {got} vs {v}"
                );
            }
        }
    }

    #[test]
    fn rejects_bad_weights() {
        let err = Conv2d::new(
            "c",
            vec![0.0; 7],
            None,
            1,
            2,
            [2, 2],
            [1, 1],
            [0; 4],
            Precision::F32,
        );
        assert!(matches!(err, Err(KernelError::WeightSize { .. })));
        let err = Conv2d::new(
            "c",
            vec![0.0; 8],
            None,
            1,
            2,
            [2, 2],
            [0, 1],
            [0; 4],
            Precision::F32,
        );
        assert!(matches!(err, Err(KernelError::Geometry { .. })));
    }
}
