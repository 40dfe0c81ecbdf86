//! The backward pass of a stride-1 depthwise 2D convolution over NCHW buffers (ConvNeXt's 7x7,
//! padding 3), for training: the input gradient one rayon task per (image, channel) plane, the
//! weight and bias gradients one task per channel over every image. Burn's generic backward runs
//! a grouped transposed convolution for the first and one im2col convolution per channel for the
//! second; here each is a walk over the planes with contiguous inner loops.

use rayon::prelude::*;

use crate::error::KernelError;

/// The shapes of a stride-1 depthwise convolution: `[batch, channels, height, width]` input,
/// a square `kernel`, `padding` on every side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DepthwiseShape {
    /// Images.
    pub batch: usize,
    /// Channels (one filter each).
    pub channels: usize,
    /// Input height.
    pub height: usize,
    /// Input width.
    pub width: usize,
    /// Kernel side.
    pub kernel: usize,
    /// Zero padding on each side.
    pub padding: usize,
}

/// The three gradients of a depthwise convolution.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthwiseGrads {
    /// `[batch, channels, height, width]`.
    pub input: Vec<f32>,
    /// `[channels, 1, kernel, kernel]`.
    pub weight: Vec<f32>,
    /// `[channels]`.
    pub bias: Vec<f32>,
}

impl DepthwiseShape {
    /// Output height and width.
    pub fn output(&self) -> [usize; 2] {
        let grow = |n: usize| (n + 2 * self.padding + 1).saturating_sub(self.kernel);
        [grow(self.height), grow(self.width)]
    }

    fn check(&self, x: &[f32], weight: &[f32], grad: &[f32]) -> Result<(), KernelError> {
        let [ho, wo] = self.output();
        let planes = self.batch * self.channels;
        for (what, got, want) in [
            ("input", x.len(), planes * self.height * self.width),
            (
                "weight",
                weight.len(),
                self.channels * self.kernel * self.kernel,
            ),
            ("output gradient", grad.len(), planes * ho * wo),
        ] {
            if got != want {
                return Err(KernelError::InputShape {
                    what: format!("depthwise backward {what}"),
                    detail: format!("holds {got} values, expected {want} for {self:?}"),
                });
            }
        }
        if self.kernel == 0 || ho == 0 || wo == 0 {
            return Err(KernelError::Geometry {
                what: "depthwise backward".into(),
                detail: format!("empty kernel or output for {self:?}"),
            });
        }
        Ok(())
    }

    /// The output positions `o` in `0..n_out` whose tap `k` reads an input inside `0..n_in`
    /// (input `o + k - padding`); `0..0` when there are none.
    fn taps(&self, k: usize, n_in: usize, n_out: usize) -> std::ops::Range<usize> {
        let start = self.padding.saturating_sub(k);
        let end = (n_in + self.padding).saturating_sub(k).min(n_out);
        if start < end { start..end } else { 0..0 }
    }
}

/// Sum of products, in eight lanes (so that it vectorizes).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            lanes[l] += x[l] * y[l];
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// The gradients of `y = depthwise_conv(x, weight) + bias` given `grad` = dL/dy, all NCHW
/// (`weight` `[C, 1, k, k]`), stride 1.
pub fn depthwise_backward(
    shape: DepthwiseShape,
    x: &[f32],
    weight: &[f32],
    grad: &[f32],
) -> Result<DepthwiseGrads, KernelError> {
    shape.check(x, weight, grad)?;
    let DepthwiseShape {
        channels: c,
        height: h,
        width: w,
        kernel: k,
        padding: p,
        ..
    } = shape;
    let [ho, wo] = shape.output();
    let (plane_in, plane_out) = (h * w, ho * wo);
    let mut input = vec![0f32; x.len()];
    input
        .par_chunks_mut(plane_in)
        .zip(grad.par_chunks(plane_out))
        .enumerate()
        .for_each(|(plane, (dx, g))| {
            let filter = &weight[(plane % c) * k * k..][..k * k];
            for ky in 0..k {
                for oy in shape.taps(ky, h, ho) {
                    let row = &mut dx[(oy + ky - p) * w..][..w];
                    let g_row = &g[oy * wo..][..wo];
                    for kx in 0..k {
                        let cols = shape.taps(kx, w, wo);
                        if cols.is_empty() {
                            continue;
                        }
                        let wv = filter[ky * k + kx];
                        let dst = &mut row[cols.start + kx - p..cols.end + kx - p];
                        for (d, gv) in dst.iter_mut().zip(&g_row[cols]) {
                            *d += wv * gv;
                        }
                    }
                }
            }
        });
    let per_channel: Vec<(Vec<f32>, f32)> = (0..c)
        .into_par_iter()
        .map(|ch| {
            let mut dw = vec![0f32; k * k];
            let mut db = 0f32;
            for b in 0..shape.batch {
                let plane = b * c + ch;
                let xs = &x[plane * plane_in..][..plane_in];
                let g = &grad[plane * plane_out..][..plane_out];
                db += g.iter().sum::<f32>();
                for ky in 0..k {
                    for kx in 0..k {
                        let cols = shape.taps(kx, w, wo);
                        if cols.is_empty() {
                            continue;
                        }
                        let mut acc = 0f32;
                        for oy in shape.taps(ky, h, ho) {
                            let x_row = &xs[(oy + ky - p) * w..][..w];
                            acc += dot(
                                &x_row[cols.start + kx - p..cols.end + kx - p],
                                &g[oy * wo..][cols.clone()],
                            );
                        }
                        dw[ky * k + kx] += acc;
                    }
                }
            }
            (dw, db)
        })
        .collect();
    let (weight_grad, bias): (Vec<Vec<f32>>, Vec<f32>) = per_channel.into_iter().unzip();
    Ok(DepthwiseGrads {
        input,
        weight: weight_grad.concat(),
        bias,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_values::uniform as values;

    /// The forward convolution written as its definition, in f64.
    fn forward(s: DepthwiseShape, x: &[f64], weight: &[f64]) -> Vec<f64> {
        let [ho, wo] = s.output();
        let mut y = vec![0.0; s.batch * s.channels * ho * wo];
        for plane in 0..s.batch * s.channels {
            let ch = plane % s.channels;
            for oy in 0..ho {
                for ox in 0..wo {
                    let mut acc = 0.0;
                    for ky in 0..s.kernel {
                        for kx in 0..s.kernel {
                            let (iy, ix) = (oy + ky, ox + kx);
                            if iy < s.padding || ix < s.padding {
                                continue;
                            }
                            let (iy, ix) = (iy - s.padding, ix - s.padding);
                            if iy < s.height && ix < s.width {
                                acc += x[(plane * s.height + iy) * s.width + ix]
                                    * weight[(ch * s.kernel + ky) * s.kernel + kx];
                            }
                        }
                    }
                    y[(plane * ho + oy) * wo + ox] = acc;
                }
            }
        }
        y
    }

    /// Each gradient entry against the central difference of L = sum(y * grad) (linear in each
    /// input, so the difference is exact up to rounding).
    #[test]
    fn gradients_match_central_differences() {
        for s in [
            DepthwiseShape {
                batch: 2,
                channels: 3,
                height: 9,
                width: 11,
                kernel: 7,
                padding: 3,
            },
            DepthwiseShape {
                batch: 1,
                channels: 2,
                height: 2,
                width: 3,
                kernel: 7,
                padding: 3,
            },
            DepthwiseShape {
                batch: 2,
                channels: 2,
                height: 6,
                width: 5,
                kernel: 3,
                padding: 0,
            },
        ] {
            let [ho, wo] = s.output();
            let x = values(s.batch * s.channels * s.height * s.width, 1);
            let weight = values(s.channels * s.kernel * s.kernel, 2);
            let grad = values(s.batch * s.channels * ho * wo, 3);
            let got = depthwise_backward(s, &x, &weight, &grad).unwrap();
            let f64s = |v: &[f32]| v.iter().map(|&a| a as f64).collect::<Vec<_>>();
            let (xd, wd, gd) = (f64s(&x), f64s(&weight), f64s(&grad));
            let loss = |x: &[f64], w: &[f64]| -> f64 {
                forward(s, x, w).iter().zip(&gd).map(|(y, g)| y * g).sum()
            };
            for i in 0..xd.len() {
                let (mut up, mut down) = (xd.clone(), xd.clone());
                up[i] += 0.5;
                down[i] -= 0.5;
                let want = loss(&up, &wd) - loss(&down, &wd);
                assert!((got.input[i] as f64 - want).abs() < 1e-5, "{s:?} dx[{i}]");
            }
            for i in 0..wd.len() {
                let (mut up, mut down) = (wd.clone(), wd.clone());
                up[i] += 0.5;
                down[i] -= 0.5;
                let want = loss(&xd, &up) - loss(&xd, &down);
                assert!((got.weight[i] as f64 - want).abs() < 1e-4, "{s:?} dw[{i}]");
            }
            for ch in 0..s.channels {
                let want: f64 = (0..s.batch)
                    .flat_map(|b| {
                        let plane = b * s.channels + ch;
                        gd[plane * ho * wo..][..ho * wo].to_vec()
                    })
                    .sum();
                assert!((got.bias[ch] as f64 - want).abs() < 1e-4, "{s:?} db[{ch}]");
            }
        }
    }

    #[test]
    fn wrong_lengths_are_named() {
        let s = DepthwiseShape {
            batch: 1,
            channels: 2,
            height: 4,
            width: 4,
            kernel: 3,
            padding: 1,
        };
        let e = depthwise_backward(s, &[0.0; 32], &[0.0; 17], &[0.0; 32]).unwrap_err();
        assert!(
            e.to_string()
                .contains("weight: holds 17 values, expected 18"),
            "{e}"
        );
    }
}
