//! The data-movement and reduction ops: PAD, CONCATENATION, MAX_POOL_2D, MEAN over H and W,
//! RESIZE_BILINEAR (RESHAPE is a plain copy, or nothing when fused).

/// Zero padding of an NHWC tensor.
pub struct Pad {
    /// Input shape [N, H, W, C].
    pub input: [usize; 4],
    /// Elements added before each axis.
    pub before: [usize; 4],
    /// Output shape.
    pub output: [usize; 4],
}

impl Pad {
    /// `out` (the output's length) = `x` placed at `before` inside zeros.
    pub fn run(&self, x: &[f32], out: &mut [f32]) {
        let [n, h, w, c] = self.input;
        let [_, oh, ow, oc] = self.output;
        out.fill(0.0);
        for b in 0..n {
            for y in 0..h {
                for xx in 0..w {
                    let src = ((b * h + y) * w + xx) * c;
                    let (ob, oy, ox) =
                        (b + self.before[0], y + self.before[1], xx + self.before[2]);
                    let dst = ((ob * oh + oy) * ow + ox) * oc + self.before[3];
                    out[dst..dst + c].copy_from_slice(&x[src..src + c]);
                }
            }
        }
    }
}

/// Concatenation along one axis: each of `outer` rows takes `chunks[i]` values from input i.
pub struct Concat {
    /// Product of the output dims before the axis.
    pub outer: usize,
    /// Per input, the product of its dims from the axis on.
    pub chunks: Vec<usize>,
}

impl Concat {
    /// `out` (the output's length) = the inputs interleaved row by row.
    pub fn run(&self, inputs: &[&[f32]], out: &mut [f32]) {
        let mut at = 0;
        for o in 0..self.outer {
            for (x, &chunk) in inputs.iter().zip(&self.chunks) {
                out[at..at + chunk].copy_from_slice(&x[o * chunk..(o + 1) * chunk]);
                at += chunk;
            }
        }
    }
}

/// A spatial window over NHWC: input [N, H, W, C], kernel, stride, top/left padding, output H, W.
pub struct Window {
    /// Input shape.
    pub input: [usize; 4],
    /// Kernel height, width.
    pub kernel: [usize; 2],
    /// Stride along H, W.
    pub stride: [usize; 2],
    /// Padding before H, W.
    pub pad: [usize; 2],
    /// Output height, width.
    pub output: [usize; 2],
}

/// MAX_POOL_2D: padded positions are left out of the maximum.
pub struct MaxPool(pub Window);

impl MaxPool {
    /// `out` (the output's length) = windowed channel maxima of `x`.
    pub fn run(&self, x: &[f32], out: &mut [f32]) {
        let Window {
            input: [n, h, w, c],
            kernel: [kh, kw],
            stride: [sh, sw],
            pad: [top, left],
            output: [oh, ow],
        } = self.0;
        out.fill(f32::NEG_INFINITY);
        // The input rows (columns) a window at output row (column) `o` covers.
        let span = |o: usize, s: usize, k: usize, pad: usize, size: usize| {
            (o * s).saturating_sub(pad).min(size)..(o * s + k).saturating_sub(pad).min(size)
        };
        for b in 0..n {
            for oy in 0..oh {
                let rows = span(oy, sh, kh, top, h);
                for ox in 0..ow {
                    let o = ((b * oh + oy) * ow + ox) * c;
                    let dst = &mut out[o..o + c];
                    for iy in rows.clone() {
                        for ix in span(ox, sw, kw, left, w) {
                            let i = ((b * h + iy) * w + ix) * c;
                            // A plain comparison (NaN never wins, as with f32::max) vectorizes.
                            dst.iter_mut()
                                .zip(&x[i..i + c])
                                .for_each(|(d, v)| *d = if *v > *d { *v } else { *d });
                        }
                    }
                }
            }
        }
    }
}

/// MEAN over the spatial axes of [N, H, W, C] -> [N, C].
pub struct Mean {
    /// H * W.
    pub spatial: usize,
    /// C.
    pub channels: usize,
}

impl Mean {
    /// `out` (`[N, C]`) = per-image channel means of `x`.
    pub fn run(&self, x: &[f32], out: &mut [f32]) {
        let c = self.channels;
        out.fill(0.0);
        for (b, dst) in out.chunks_exact_mut(c).enumerate() {
            let image = &x[b * self.spatial * c..(b + 1) * self.spatial * c];
            for row in image.chunks_exact(c) {
                dst.iter_mut().zip(row).for_each(|(d, v)| *d += v);
            }
            dst.iter_mut().for_each(|d| *d /= self.spatial as f32);
        }
    }
}

/// Where one output row (or column) of a bilinear resize samples its input.
#[derive(Clone, Copy)]
struct Tap {
    lo: usize,
    hi: usize,
    frac: f32,
}

/// TFLite's ComputeInterpolationValues for every output index along one axis.
fn taps(input: usize, output: usize, align_corners: bool, half_pixel_centers: bool) -> Vec<Tap> {
    let scale = if align_corners && output > 1 {
        (input - 1) as f32 / (output - 1) as f32
    } else {
        input as f32 / output as f32
    };
    (0..output)
        .map(|o| {
            let v = if half_pixel_centers {
                (o as f32 + 0.5) * scale - 0.5
            } else {
                o as f32 * scale
            };
            let lo = (v.floor().max(0.0)) as usize;
            let hi = (v.ceil().max(0.0) as usize).min(input - 1);
            Tap {
                lo,
                hi,
                frac: v - lo as f32,
            }
        })
        .collect()
}

/// RESIZE_BILINEAR of [N, H, W, C] with TFLite's align_corners / half_pixel_centers rules.
pub struct Resize {
    batch: usize,
    input: [usize; 2],
    channels: usize,
    rows: Vec<Tap>,
    cols: Vec<Tap>,
}

impl Resize {
    /// Plans the resize of `input` [N, H, W, C] to `output` [H', W'] (all sides >= 1).
    pub fn new(
        input: [usize; 4],
        output: [usize; 2],
        align_corners: bool,
        half_pixel_centers: bool,
    ) -> Resize {
        let [batch, h, w, channels] = input;
        Resize {
            batch,
            input: [h, w],
            channels,
            rows: taps(h, output[0], align_corners, half_pixel_centers),
            cols: taps(w, output[1], align_corners, half_pixel_centers),
        }
    }

    /// `out` (the output's length) = `x` resized.
    pub fn run(&self, x: &[f32], out: &mut [f32]) {
        let ([h, w], c) = (self.input, self.channels);
        let mut pixels = out.chunks_exact_mut(c.max(1));
        for b in 0..self.batch {
            let at = |y: usize, xx: usize| &x[((b * h + y) * w + xx) * c..][..c];
            for r in &self.rows {
                for k in &self.cols {
                    let (a, bb, cc, d) = (
                        at(r.lo, k.lo),
                        at(r.hi, k.lo),
                        at(r.lo, k.hi),
                        at(r.hi, k.hi),
                    );
                    let (fy, fx) = (r.frac, k.frac);
                    let Some(pixel) = pixels.next() else { return };
                    for (i, v) in pixel.iter_mut().enumerate() {
                        *v = a[i] * (1.0 - fy) * (1.0 - fx)
                            + bb[i] * fy * (1.0 - fx)
                            + cc[i] * (1.0 - fy) * fx
                            + d[i] * fy * fx;
                    }
                }
            }
        }
    }
}
