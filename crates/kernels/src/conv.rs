//! Dense 2D convolution over channels-last (NHWC) buffers: im2col rows times a packed [`Linear`].
//!
//! PLACEHOLDER implementation; faster insides may replace it, never the API.

use crate::depthwise::output_size;
use crate::error::{KernelError, check_weights};
use crate::linear::{Epilogue, Linear};
use crate::precision::Precision;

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
    /// `[Cout, kh, kw, Cin]` transposed), `bias` `[Cout]`, padding `[top, left, bottom, right]`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        what: &str,
        weight: &[f32],
        bias: Option<&[f32]>,
        inputs: usize,
        outputs: usize,
        kernel: [usize; 2],
        stride: [usize; 2],
        padding: [usize; 4],
        precision: Precision,
    ) -> Result<Self, KernelError> {
        let [kh, kw] = kernel;
        check_weights(
            &format!("{what}.weight"),
            weight,
            kh * kw * inputs * outputs,
            &format!("[{kh}, {kw}, {inputs}, {outputs}]"),
        )?;
        let linear = Linear::new(what, weight, bias, kh * kw * inputs, outputs, precision)?;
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
        let [top, left, bottom, right] = self.padding;
        [
            output_size(height, self.kernel[0], self.stride[0], top, bottom),
            output_size(width, self.kernel[1], self.stride[1], left, right),
        ]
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
        let c = self.inputs;
        assert_eq!(x.len(), batch * height * width * c, "Conv2d input length");
        let [oh, ow] = self.output_shape(height, width);
        let [kh, kw] = self.kernel;
        let [sh, sw] = self.stride;
        let [top, left, _, _] = self.padding;
        let k = kh * kw * c;
        let mut cols = vec![0.0f32; batch * oh * ow * k];
        for b in 0..batch {
            for oy in 0..oh {
                for ox in 0..ow {
                    let row = &mut cols[((b * oh + oy) * ow + ox) * k..][..k];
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
                            row[(ky * kw + kx) * c..][..c].copy_from_slice(&x[i..i + c]);
                        }
                    }
                }
            }
        }
        out.clear();
        out.resize(batch * oh * ow * self.outputs(), 0.0);
        self.linear.forward(&cols, batch * oh * ow, out, epilogue);
        [oh, ow]
    }
}
