//! A 1x1 expansion (CONV_2D) and the DEPTHWISE_CONV_2D that alone reads it, run band by band of
//! output rows: the wide expanded tensor (the largest of a MobileNet block) never leaves L2, so
//! neither op waits on memory for it.

use egopat3d_kernels::{AlignedBuf, DepthwiseConv2d, Epilogue, Linear};

/// Expanded tensors at least this large (bytes) are computed band by band.
pub const FUSE_MIN_BYTES: usize = 1 << 20;

/// Expanded rows held per band (bytes, about a quarter of L2).
const BAND_BYTES: usize = 1 << 19;

/// The fused pair.
pub struct ExpandDepthwise {
    /// The 1x1 convolution, `[K, C]`.
    pub expand: Linear,
    /// Its fused activation.
    pub expand_epilogue: Epilogue,
    /// The depthwise convolution over the expansion.
    pub depthwise: DepthwiseConv2d,
    /// Its fused activation.
    pub depthwise_epilogue: Epilogue,
    /// Input batch, height, width.
    pub input: [usize; 3],
    /// The expanded rows of the current band.
    pub band: AlignedBuf,
}

impl ExpandDepthwise {
    /// `out` (`[batch, oh, ow, C]`) from `x` (`[batch, h, w, K]`). The expanded rows two bands
    /// share are moved to the front of the band, not computed again.
    pub fn run(&mut self, x: &[f32], out: &mut [f32]) {
        let [n, h, w] = self.input;
        let (k, c) = (self.expand.inputs(), self.expand.outputs());
        let [oh, ow] = self.depthwise.output_shape(h, w);
        let row = w * c;
        let [kh, _] = self.depthwise.kernel();
        let [sh, _] = self.depthwise.stride();
        // Output rows per band: as many as BAND_BYTES of expanded rows hold (at least one).
        let held = (BAND_BYTES / (row * 4).max(1)).max(kh);
        let per_band = ((held - kh) / sh + 1).max(1);
        for b in 0..n {
            let image = &x[b * h * w * k..(b + 1) * h * w * k];
            let out = &mut out[b * oh * ow * c..(b + 1) * oh * ow * c];
            // Image rows the band holds.
            let mut have = [0, 0];
            for oy0 in (0..oh).step_by(per_band) {
                let oy1 = (oy0 + per_band).min(oh);
                let [lo, _] = self.depthwise.input_rows(h, oy0);
                let [_, hi] = self.depthwise.input_rows(h, oy1 - 1);
                let band = self.band.slice_mut((hi - lo).max(have[1] - have[0]) * row);
                let start = if have[1] > lo {
                    band.copy_within((lo - have[0]) * row..(have[1] - have[0]) * row, 0);
                    have[1]
                } else {
                    lo
                };
                if hi > start {
                    self.expand.forward(
                        &image[start * w * k..hi * w * k],
                        (hi - start) * w,
                        &mut band[(start - lo) * row..(hi - lo) * row],
                        self.expand_epilogue,
                    );
                }
                have = [lo, hi];
                self.depthwise.forward_band(
                    &band[..(hi - lo) * row],
                    lo,
                    [h, w],
                    oy0,
                    &mut out[oy0 * ow * c..oy1 * ow * c],
                    self.depthwise_epilogue,
                );
            }
        }
    }
}
