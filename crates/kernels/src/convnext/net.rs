//! The ConvNeXt executor: torchvision's ConvNeXt in eval mode over channels-last buffers.
//!
//! Stem Conv2d 4x4/4 -> LayerNorm; per stage (stages 1..3 first: LayerNorm -> Conv2d 2x2/2)
//! blocks of `x += Linear2(GELU(Linear1(LayerNorm(dwconv7x7(x))))) * layer_scale`; then the mean
//! over all tokens -> LayerNorm -> head Linear. The layer scale is folded into Linear2's columns
//! so that the residual add is its `Accumulate` epilogue; activations stay `[tokens, C]`
//! (NHWC) throughout, in buffers reused across blocks and calls.

use super::weights::{BlockWeights, ConvNeXtWeights, ConvWeights, NormWeights};
use crate::conv::Conv2d;
use crate::depthwise::DepthwiseConv2d;
use crate::error::{KernelError, check_weights};
use crate::linear::{Bf16Rows, Epilogue, Linear, LinearWeights, Rows};
use crate::norm::LayerNorm;
use crate::precision::Precision;
use std::cell::Cell;
use std::time::{Duration, Instant};

/// LayerNorm epsilon of torchvision's ConvNeXt.
const LAYER_NORM_EPS: f32 = 1e-6;

/// The depthwise kernel side of every block.
const DW_KERNEL: usize = 7;

/// Input sides must be multiples of this (the stem's 4 times three 2x downsamples).
const INPUT_MULTIPLE: usize = 32;

/// A ConvNeXt ready to run: weights transposed to channels-last kernels and packed.
#[derive(Debug, Clone)]
pub struct ConvNeXt {
    stem: Conv2d,
    stem_norm: LayerNorm,
    stages: Vec<Stage>,
    norm: LayerNorm,
    head: Linear,
}

/// One stage: its downsampling layer (all stages but the first) and its blocks.
#[derive(Debug, Clone)]
struct Stage {
    downsample: Option<(LayerNorm, Conv2d)>,
    blocks: Vec<Block>,
}

/// One block, layer scale folded into `pwconv2`.
#[derive(Debug, Clone)]
struct Block {
    dwconv: DepthwiseConv2d,
    norm: LayerNorm,
    pwconv1: Linear,
    pwconv2: Linear,
}

/// Activation buffers a forward pass reuses (grown on first use, kept between calls).
#[derive(Debug, Default)]
pub struct Scratch {
    /// The images, NHWC.
    images: Vec<f32>,
    /// The residual stream `[tokens, C]`.
    x: Vec<f32>,
    /// Block branch / downsample output `[tokens, C]`.
    branch: Vec<f32>,
    /// Block hidden layer `[tokens, 4C]`: f32, or bf16 rows where the two pointwise layers chain
    /// ([`Linear::chains_bf16`]).
    hidden: Hidden,
    /// im2col rows of the stem and downsampling convolutions.
    cols: Vec<f32>,
}

/// A block's hidden layer, in whichever form its pointwise layers hand it over.
#[derive(Debug, Default)]
struct Hidden {
    f32: Vec<f32>,
    bf16: Bf16Rows,
}

/// Wall-clock time a forward pass spent per part (summed over calls).
#[derive(Debug, Clone, Copy, Default)]
pub struct Timings {
    /// NCHW -> NHWC, stem convolution and LayerNorm.
    pub stem: Duration,
    /// Downsampling LayerNorms and 2x2/2 convolutions.
    pub downsample: Duration,
    /// Blocks' 7x7 depthwise convolutions.
    pub depthwise: Duration,
    /// Blocks' LayerNorms.
    pub norm: Duration,
    /// Blocks' first Linear with its fused GELU.
    pub pwconv1: Duration,
    /// Blocks' second Linear with the fused residual add.
    pub pwconv2: Duration,
    /// Pooling, the last LayerNorm and the head Linear.
    pub head: Duration,
}

impl Timings {
    /// The sum of all parts.
    pub fn total(&self) -> Duration {
        self.stem
            + self.downsample
            + self.depthwise
            + self.norm
            + self.pwconv1
            + self.pwconv2
            + self.head
    }
}

thread_local! {
    /// The scratch buffers of [`ConvNeXt::forward`], one set per calling thread (taken while in
    /// use, so a nested call on the same thread, e.g. through rayon work stealing, just
    /// allocates its own).
    static SCRATCH: Cell<Scratch> = Cell::new(Scratch::default());
}

/// Runs `f`, adding its wall-clock time to `slot`.
fn timed<R>(slot: &mut Duration, f: impl FnOnce() -> R) -> R {
    let start = Instant::now();
    let result = f();
    *slot += start.elapsed();
    result
}

/// torch's `[Cout, Cin, kh, kw]` conv weight to HWIO `[kh, kw, Cin, Cout]`, after checking its size.
fn torch_to_hwio(
    what: &str,
    weight: &[f32],
    [cout, cin, kh, kw]: [usize; 4],
) -> Result<Vec<f32>, KernelError> {
    check_weights(
        &format!("{what}.weight"),
        weight,
        cout * cin * kh * kw,
        &format!("[{cout}, {cin}, {kh}, {kw}]"),
    )?;
    let mut hwio = vec![0.0; weight.len()];
    for (o, filter) in weight.chunks_exact(cin * kh * kw).enumerate() {
        for (i, plane) in filter.chunks_exact(kh * kw).enumerate() {
            for (tap, &v) in plane.iter().enumerate() {
                hwio[(tap * cin + i) * cout + o] = v;
            }
        }
    }
    Ok(hwio)
}

/// A torch-layout convolution with `stride = kernel` and no padding (stem and downsamples).
fn patchify(
    what: &str,
    w: &ConvWeights,
    cin: usize,
    cout: usize,
    side: usize,
    precision: Precision,
) -> Result<Conv2d, KernelError> {
    let hwio = torch_to_hwio(what, &w.weight, [cout, cin, side, side])?;
    Conv2d::new(
        what,
        hwio,
        Some(&w.bias),
        cin,
        cout,
        [side, side],
        [side, side],
        [0; 4],
        precision,
    )
}

/// A LayerNorm over `channels` with torchvision ConvNeXt's epsilon.
fn layer_norm(what: &str, w: &NormWeights, channels: usize) -> Result<LayerNorm, KernelError> {
    check_weights(
        &format!("{what}.gamma"),
        &w.gamma,
        channels,
        &format!("[{channels}]"),
    )?;
    LayerNorm::new(what, &w.gamma, &w.beta, LAYER_NORM_EPS)
}

/// Checks a Linear's declared widths against what the network needs.
fn check_linear(
    what: &str,
    w: &LinearWeights,
    inputs: usize,
    outputs: Option<usize>,
) -> Result<(), KernelError> {
    let outputs_ok = outputs.is_none_or(|n| n == w.outputs);
    if w.inputs != inputs || !outputs_ok || w.outputs == 0 {
        return Err(KernelError::Geometry {
            what: what.to_string(),
            detail: format!(
                "Linear {} -> {}, expected {inputs} -> {}",
                w.inputs,
                w.outputs,
                outputs.map_or("a positive width".to_string(), |n| n.to_string())
            ),
        });
    }
    Ok(())
}

impl Block {
    /// Checks and packs one block's weights (`c` channels), folding the layer scale into
    /// `pwconv2`.
    fn new(
        what: &str,
        w: BlockWeights,
        c: usize,
        precision: Precision,
    ) -> Result<Self, KernelError> {
        let dw = torch_to_hwio(
            &format!("{what}.dwconv"),
            &w.dwconv.weight,
            [c, 1, DW_KERNEL, DW_KERNEL],
        )?;
        let pad = DW_KERNEL / 2;
        let dwconv = DepthwiseConv2d::new(
            &format!("{what}.dwconv"),
            &dw,
            Some(&w.dwconv.bias),
            c,
            [DW_KERNEL; 2],
            [1, 1],
            [pad; 4],
        )?;
        let norm = layer_norm(&format!("{what}.norm"), &w.norm, c)?;
        let BlockWeights {
            pwconv1: p1,
            pwconv2: p2,
            layer_scale,
            ..
        } = w;
        check_linear(&format!("{what}.pwconv1"), &p1, c, None)?;
        let hidden = p1.outputs;
        // One row per token: the weights are kept as given.
        let pwconv1 = Linear::new(
            &format!("{what}.pwconv1"),
            p1.weight,
            p1.bias.as_deref(),
            [c, hidden],
            precision,
            Rows::Many,
        )?;
        check_linear(&format!("{what}.pwconv2"), &p2, hidden, Some(c))?;
        check_weights(
            &format!("{what}.layer_scale"),
            &layer_scale,
            c,
            &format!("[{c}, 1, 1]"),
        )?;
        check_weights(
            &format!("{what}.pwconv2.weight"),
            &p2.weight,
            hidden * c,
            &format!("[{hidden}, {c}]"),
        )?;
        // W'[:, j] = W[:, j] s_j and b'_j = b_j s_j: the branch times the layer scale, in place.
        let scale = |values: &mut [f32]| {
            for row in values.chunks_exact_mut(c) {
                row.iter_mut().zip(&layer_scale).for_each(|(v, s)| *v *= s);
            }
        };
        let (mut weight, mut bias) = (p2.weight, p2.bias);
        scale(&mut weight);
        if let Some(b) = bias.as_mut() {
            scale(b);
        }
        let pwconv2 = Linear::new(
            &format!("{what}.pwconv2"),
            weight,
            bias.as_deref(),
            [hidden, c],
            precision,
            Rows::Many,
        )?;
        Ok(Self {
            dwconv,
            norm,
            pwconv1,
            pwconv2,
        })
    }

    /// `x += Linear2(GELU(Linear1(LayerNorm(branch))))` over `[tokens, C]` (`branch` is the
    /// depthwise output, normalized in place; `hidden` holds the `[tokens, 4C]` activations, in
    /// bf16 rows where the two layers chain).
    fn mlp(
        &self,
        branch: &mut [f32],
        x: &mut [f32],
        tokens: usize,
        hidden: &mut Hidden,
        timings: &mut Timings,
    ) {
        timed(&mut timings.norm, || self.norm.forward_inplace(branch));
        let (p1, p2) = (&self.pwconv1, &self.pwconv2);
        if p1.chains_bf16(p2, tokens) {
            timed(&mut timings.pwconv1, || {
                p1.forward_into_bf16(branch, tokens, Epilogue::Gelu, p2, &mut hidden.bf16)
            });
            timed(&mut timings.pwconv2, || {
                p2.forward_bf16(&hidden.bf16, tokens, x, Epilogue::Accumulate)
            });
            return;
        }
        let hidden = &mut hidden.f32;
        timed(&mut timings.pwconv1, || {
            // Every value is overwritten by the product: no need to clear.
            hidden.resize(tokens * p1.outputs(), 0.0);
            p1.forward(branch, tokens, hidden, Epilogue::Gelu);
        });
        timed(&mut timings.pwconv2, || {
            p2.forward(hidden, tokens, x, Epilogue::Accumulate)
        });
    }
}

impl ConvNeXt {
    /// Checks every buffer of `weights` and packs them; `precision` applies to every Linear and
    /// convolution product (depthwise convolutions and LayerNorms always run in f32).
    /// The weights are moved in: the pointwise layers keep their buffers without a copy.
    pub fn new(weights: ConvNeXtWeights, precision: Precision) -> Result<Self, KernelError> {
        let dims = weights.dims;
        if dims.contains(&0) || weights.stages.len() != 4 || weights.downsamples.len() != 3 {
            return Err(KernelError::Geometry {
                what: "convnext".to_string(),
                detail: format!(
                    "dims {dims:?}, {} stages and {} downsamples: expected positive dims, 4 stages and 3 downsamples",
                    weights.stages.len(),
                    weights.downsamples.len()
                ),
            });
        }
        let ConvNeXtWeights {
            stem_conv,
            stem_norm,
            stages,
            downsamples,
            norm,
            head: h,
            ..
        } = weights;
        let stem = patchify("stem.conv", &stem_conv, 3, dims[0], 4, precision)?;
        let stem_norm = layer_norm("stem.norm", &stem_norm, dims[0])?;
        let stages = stages
            .into_iter()
            .enumerate()
            .map(|(i, blocks)| {
                let downsample = match i {
                    0 => None,
                    _ => {
                        let d = &downsamples[i - 1];
                        let what = format!("downsamples.{}", i - 1);
                        Some((
                            layer_norm(&format!("{what}.norm"), &d.norm, dims[i - 1])?,
                            patchify(
                                &format!("{what}.conv"),
                                &d.conv,
                                dims[i - 1],
                                dims[i],
                                2,
                                precision,
                            )?,
                        ))
                    }
                };
                let blocks = blocks
                    .into_iter()
                    .enumerate()
                    .map(|(j, b)| Block::new(&format!("stages.{i}.{j}"), b, dims[i], precision))
                    .collect::<Result<_, _>>()?;
                Ok(Stage { downsample, blocks })
            })
            .collect::<Result<_, KernelError>>()?;
        let norm = layer_norm("norm", &norm, dims[3])?;
        check_linear("head", &h, dims[3], None)?;
        // One row per image.
        let head = Linear::new(
            "head",
            h.weight,
            h.bias.as_deref(),
            [dims[3], h.outputs],
            precision,
            Rows::Few,
        )?;
        Ok(Self {
            stem,
            stem_norm,
            stages,
            norm,
            head,
        })
    }

    /// Width of the output (the head's outputs).
    pub fn outputs(&self) -> usize {
        self.head.outputs()
    }

    /// `images` NCHW `[batch, 3, height, width]` (normalized) -> `[batch, outputs]` row-major;
    /// `height` and `width` must be positive multiples of 32. Uses per-thread scratch buffers.
    pub fn forward(
        &self,
        images: &[f32],
        batch: usize,
        height: usize,
        width: usize,
    ) -> Result<Vec<f32>, KernelError> {
        let mut scratch = SCRATCH.take();
        let result = self.forward_timed(
            images,
            batch,
            height,
            width,
            &mut scratch,
            &mut Timings::default(),
        );
        SCRATCH.set(scratch);
        result
    }

    /// [`ConvNeXt::forward`] with explicit scratch buffers, adding each part's time to `timings`.
    pub fn forward_timed(
        &self,
        images: &[f32],
        batch: usize,
        height: usize,
        width: usize,
        scratch: &mut Scratch,
        timings: &mut Timings,
    ) -> Result<Vec<f32>, KernelError> {
        check_input(images, batch, height, width)?;
        let Scratch {
            images: nhwc,
            x,
            branch,
            hidden,
            cols,
        } = scratch;
        let [mut h, mut w] = timed(&mut timings.stem, || {
            nhwc.resize(images.len(), 0.0);
            nchw_to_nhwc(images, nhwc, height * width);
            let shape = self
                .stem
                .forward_with(nhwc, batch, height, width, x, Epilogue::None, cols);
            self.stem_norm.forward_inplace(x);
            shape
        });
        for stage in &self.stages {
            if let Some((norm, conv)) = &stage.downsample {
                [h, w] = timed(&mut timings.downsample, || {
                    norm.forward_inplace(x);
                    let shape = conv.forward_with(x, batch, h, w, branch, Epilogue::None, cols);
                    std::mem::swap(x, branch);
                    shape
                });
            }
            let tokens = batch * h * w;
            for block in &stage.blocks {
                timed(&mut timings.depthwise, || {
                    block.dwconv.forward(x, batch, h, w, branch)
                });
                block.mlp(branch, x, tokens, hidden, timings);
            }
        }
        Ok(timed(&mut timings.head, || self.head_forward(x, batch)))
    }

    /// Mean over each image's tokens of `x` `[batch * tokens, C]`, LayerNorm, head.
    fn head_forward(&self, x: &[f32], batch: usize) -> Vec<f32> {
        let c = self.norm.channels();
        let per_image = x.len() / (batch * c);
        let mut pooled = vec![0.0f32; batch * c];
        for (sum, image) in pooled
            .chunks_exact_mut(c)
            .zip(x.chunks_exact(per_image * c))
        {
            for token in image.chunks_exact(c) {
                sum.iter_mut().zip(token).for_each(|(s, v)| *s += v);
            }
            let scale = 1.0 / per_image as f32;
            sum.iter_mut().for_each(|s| *s *= scale);
        }
        self.norm.forward_inplace(&mut pooled);
        let mut out = vec![0.0; batch * self.outputs()];
        self.head.forward(&pooled, batch, &mut out, Epilogue::None);
        out
    }
}

/// Checks the images' shape and values.
fn check_input(
    images: &[f32],
    batch: usize,
    height: usize,
    width: usize,
) -> Result<(), KernelError> {
    let bad = |detail: String| {
        Err(KernelError::InputShape {
            what: "convnext images".to_string(),
            detail,
        })
    };
    if batch == 0
        || height == 0
        || width == 0
        || !height.is_multiple_of(INPUT_MULTIPLE)
        || !width.is_multiple_of(INPUT_MULTIPLE)
    {
        return bad(format!(
            "batch {batch} of {height}x{width}: expected a positive batch and sides that are positive multiples of {INPUT_MULTIPLE}"
        ));
    }
    let expected = batch * 3 * height * width;
    if images.len() != expected {
        return bad(format!(
            "{} values, expected {expected} ([{batch}, 3, {height}, {width}])",
            images.len()
        ));
    }
    match images.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(KernelError::NonFinite {
            what: "convnext images".to_string(),
            index,
        }),
        None => Ok(()),
    }
}

/// `[batch, 3, plane]` -> `[batch, plane, 3]`.
fn nchw_to_nhwc(nchw: &[f32], nhwc: &mut [f32], plane: usize) {
    for (src, dst) in nchw
        .chunks_exact(3 * plane)
        .zip(nhwc.chunks_exact_mut(3 * plane))
    {
        for (p, pixel) in dst.chunks_exact_mut(3).enumerate() {
            for (ch, v) in pixel.iter_mut().enumerate() {
                *v = src[ch * plane + p];
            }
        }
    }
}
