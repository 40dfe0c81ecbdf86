//! Depthwise 2D convolution over channels-last (NHWC) buffers.
//!
//! PLACEHOLDER implementation (plain loops); the vectorized one replaces the insides, never the API.

use crate::error::{KernelError, check_weights};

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
    bias: Option<Vec<f32>>,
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
        Ok(Self {
            channels,
            kernel,
            stride,
            padding,
            weight: weight.to_vec(),
            bias: bias.map(<[f32]>::to_vec),
        })
    }

    /// Output height and width for an input of `height` x `width`.
    pub fn output_shape(&self, height: usize, width: usize) -> [usize; 2] {
        let [top, left, bottom, right] = self.padding;
        [
            output_size(height, self.kernel[0], self.stride[0], top, bottom),
            output_size(width, self.kernel[1], self.stride[1], left, right),
        ]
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
        let c = self.channels;
        assert_eq!(
            x.len(),
            batch * height * width * c,
            "DepthwiseConv2d input length"
        );
        let [oh, ow] = self.output_shape(height, width);
        let [kh, kw] = self.kernel;
        let [sh, sw] = self.stride;
        let [top, left, _, _] = self.padding;
        out.clear();
        out.resize(batch * oh * ow * c, 0.0);
        for b in 0..batch {
            for oy in 0..oh {
                for ox in 0..ow {
                    let o = ((b * oh + oy) * ow + ox) * c;
                    let dst = &mut out[o..o + c];
                    if let Some(bias) = &self.bias {
                        dst.copy_from_slice(bias);
                    }
                    for ky in 0..kh {
                        let Some(iy) = (oy * sh + ky).checked_sub(top).filter(|&y| y < height)
                        else {
                            continue;
                        };
                        for kx in 0..kw {
                            let Some(ix) = (ox * sw + kx).checked_sub(left).filter(|&x| x < width)
                            else {
                                continue;
                            };
                            let i = ((b * height + iy) * width + ix) * c;
                            let w = &self.weight[(ky * kw + kx) * c..(ky * kw + kx + 1) * c];
                            for ((d, xv), wv) in dst.iter_mut().zip(&x[i..i + c]).zip(w) {
                                *d += xv * wv;
                            }
                        }
                    }
                }
            }
        }
        [oh, ow]
    }
}
