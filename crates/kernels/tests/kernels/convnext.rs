//! The ConvNeXt executor against a naive f64 NCHW implementation of torchvision's ConvNeXt
//! written here from the definition (no code shared with the executor).

use egopat3d_kernels::convnext::{
    BlockWeights, ConvNeXt, ConvNeXtWeights, ConvWeights, DownsampleWeights, NormWeights,
};
use egopat3d_kernels::{KernelError, LinearWeights, Precision};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DIMS: [usize; 4] = [8, 16, 16, 32];
const DEPTHS: [usize; 4] = [1, 1, 2, 1];
const OUTPUTS: usize = 10;

fn uniform(rng: &mut ChaCha8Rng, n: usize, bound: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
}

fn conv(rng: &mut ChaCha8Rng, cout: usize, cin: usize, k: usize) -> ConvWeights {
    let bound = 1.0 / ((cin * k * k) as f32).sqrt();
    ConvWeights {
        weight: uniform(rng, cout * cin * k * k, bound),
        bias: uniform(rng, cout, 0.2),
    }
}

fn norm(rng: &mut ChaCha8Rng, c: usize) -> NormWeights {
    NormWeights {
        gamma: (0..c).map(|_| rng.random_range(0.5..1.5)).collect(),
        beta: uniform(rng, c, 0.3),
    }
}

fn linear(rng: &mut ChaCha8Rng, inputs: usize, outputs: usize) -> LinearWeights {
    LinearWeights {
        weight: uniform(rng, inputs * outputs, 1.0 / (inputs as f32).sqrt()),
        bias: Some(uniform(rng, outputs, 0.2)),
        inputs,
        outputs,
    }
}

fn random_weights(seed: u64) -> ConvNeXtWeights {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let stages = DIMS
        .iter()
        .zip(DEPTHS)
        .map(|(&c, depth)| {
            (0..depth)
                .map(|_| BlockWeights {
                    dwconv: conv(&mut rng, c, 1, 7),
                    norm: norm(&mut rng, c),
                    pwconv1: linear(&mut rng, c, 4 * c),
                    pwconv2: linear(&mut rng, 4 * c, c),
                    layer_scale: (0..c).map(|_| rng.random_range(0.2..1.0)).collect(),
                })
                .collect()
        })
        .collect();
    let downsamples = DIMS
        .windows(2)
        .map(|pair| DownsampleWeights {
            norm: norm(&mut rng, pair[0]),
            conv: conv(&mut rng, pair[1], pair[0], 2),
        })
        .collect();
    ConvNeXtWeights {
        dims: DIMS,
        stem_conv: conv(&mut rng, DIMS[0], 3, 4),
        stem_norm: norm(&mut rng, DIMS[0]),
        stages,
        downsamples,
        norm: norm(&mut rng, DIMS[3]),
        head: linear(&mut rng, DIMS[3], OUTPUTS),
    }
}

/// One image's feature map, NCHW without the batch axis.
struct Map {
    c: usize,
    h: usize,
    w: usize,
    v: Vec<f64>,
}

impl Map {
    fn at(&self, c: usize, y: usize, x: usize) -> f64 {
        self.v[(c * self.h + y) * self.w + x]
    }
}

/// torch Conv2d with zero padding `pad` on all sides and `groups` groups.
fn conv2d(
    x: &Map,
    w: &ConvWeights,
    cout: usize,
    k: usize,
    stride: usize,
    pad: usize,
    groups: usize,
) -> Map {
    let cin_g = x.c / groups;
    let cout_g = cout / groups;
    let oh = (x.h + 2 * pad - k) / stride + 1;
    let ow = (x.w + 2 * pad - k) / stride + 1;
    let mut v = vec![0.0; cout * oh * ow];
    for o in 0..cout {
        let g = o / cout_g;
        for oy in 0..oh {
            for ox in 0..ow {
                let mut acc = f64::from(w.bias[o]);
                for i in 0..cin_g {
                    for ky in 0..k {
                        for kx in 0..k {
                            let iy = (oy * stride + ky) as isize - pad as isize;
                            let ix = (ox * stride + kx) as isize - pad as isize;
                            if iy < 0 || ix < 0 || iy >= x.h as isize || ix >= x.w as isize {
                                continue;
                            }
                            let wv = w.weight[((o * cin_g + i) * k + ky) * k + kx];
                            acc += f64::from(wv) * x.at(g * cin_g + i, iy as usize, ix as usize);
                        }
                    }
                }
                v[(o * oh + oy) * ow + ox] = acc;
            }
        }
    }
    Map {
        c: cout,
        h: oh,
        w: ow,
        v,
    }
}

/// LayerNorm of a vector (torch: biased variance, eps inside the square root).
fn layer_norm(x: &[f64], n: &NormWeights) -> Vec<f64> {
    let len = x.len() as f64;
    let mean = x.iter().sum::<f64>() / len;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / len;
    x.iter()
        .enumerate()
        .map(|(i, v)| {
            (v - mean) / (var + 1e-6).sqrt() * f64::from(n.gamma[i]) + f64::from(n.beta[i])
        })
        .collect()
}

/// torchvision's LayerNorm2d: a LayerNorm over channels at every pixel.
fn layer_norm_2d(x: &Map, n: &NormWeights) -> Map {
    let mut v = x.v.clone();
    for y in 0..x.h {
        for xx in 0..x.w {
            let pixel: Vec<f64> = (0..x.c).map(|c| x.at(c, y, xx)).collect();
            for (c, value) in layer_norm(&pixel, n).into_iter().enumerate() {
                v[(c * x.h + y) * x.w + xx] = value;
            }
        }
    }
    Map { v, ..*x }
}

/// `x W + b` with W `[inputs, outputs]`.
fn linear_ref(x: &[f64], l: &LinearWeights) -> Vec<f64> {
    (0..l.outputs)
        .map(|o| {
            let bias = l.bias.as_ref().map_or(0.0, |b| f64::from(b[o]));
            bias + x
                .iter()
                .enumerate()
                .map(|(i, v)| v * f64::from(l.weight[i * l.outputs + o]))
                .sum::<f64>()
        })
        .collect()
}

fn gelu(x: f64) -> f64 {
    0.5 * x * (1.0 + libm::erf(x / std::f64::consts::SQRT_2))
}

/// torchvision CNBlock in eval mode.
fn block(x: &Map, b: &BlockWeights) -> Map {
    let dw = conv2d(x, &b.dwconv, x.c, 7, 1, 3, x.c);
    let mut out = x.v.clone();
    for y in 0..x.h {
        for xx in 0..x.w {
            let pixel: Vec<f64> = (0..x.c).map(|c| dw.at(c, y, xx)).collect();
            let hidden: Vec<f64> = linear_ref(&layer_norm(&pixel, &b.norm), &b.pwconv1)
                .into_iter()
                .map(gelu)
                .collect();
            for (c, v) in linear_ref(&hidden, &b.pwconv2).into_iter().enumerate() {
                out[(c * x.h + y) * x.w + xx] += v * f64::from(b.layer_scale[c]);
            }
        }
    }
    Map { v: out, ..*x }
}

/// The whole network on one NCHW image `[3, h, w]`.
fn reference(weights: &ConvNeXtWeights, image: &[f32], h: usize, w: usize) -> Vec<f64> {
    let x = Map {
        c: 3,
        h,
        w,
        v: image.iter().map(|&v| f64::from(v)).collect(),
    };
    let mut x = layer_norm_2d(
        &conv2d(&x, &weights.stem_conv, DIMS[0], 4, 4, 0, 1),
        &weights.stem_norm,
    );
    for (i, stage) in weights.stages.iter().enumerate() {
        if i > 0 {
            let d = &weights.downsamples[i - 1];
            x = conv2d(&layer_norm_2d(&x, &d.norm), &d.conv, DIMS[i], 2, 2, 0, 1);
        }
        for b in stage {
            x = block(&x, b);
        }
    }
    let tokens = (x.h * x.w) as f64;
    let pooled: Vec<f64> =
        x.v.chunks_exact(x.h * x.w)
            .map(|plane| plane.iter().sum::<f64>() / tokens)
            .collect();
    linear_ref(&layer_norm(&pooled, &weights.norm), &weights.head)
}

fn images(batch: usize, h: usize, w: usize, seed: u64) -> Vec<f32> {
    uniform(&mut ChaCha8Rng::seed_from_u64(seed), batch * 3 * h * w, 2.0)
}

/// Largest |got - want| over the largest |want|.
fn relative_error(got: &[f32], want: &[f64]) -> f64 {
    assert_eq!(got.len(), want.len());
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = got
        .iter()
        .zip(want)
        .fold(0.0f64, |m, (g, w)| m.max((f64::from(*g) - w).abs()));
    worst / scale
}

#[test]
fn matches_the_naive_reference_in_f32_and_bf16() {
    let weights = random_weights(1);
    let (batch, h, w) = (2, 64, 96);
    let input = images(batch, h, w, 2);
    let plane = 3 * h * w;
    let want: Vec<f64> = input
        .chunks_exact(plane)
        .flat_map(|img| reference(&weights, img, h, w))
        .collect();
    let f32_net = ConvNeXt::new(weights.clone(), Precision::F32).expect("valid weights");
    assert_eq!(f32_net.outputs(), OUTPUTS);
    let got = f32_net.forward(&input, batch, h, w).expect("valid input");
    let error = relative_error(&got, &want);
    assert!(error <= 1e-4, "f32 relative error {error}");
    // A second call reuses the scratch buffers and must give the same result.
    assert_eq!(
        f32_net.forward(&input, batch, h, w).expect("valid input"),
        got
    );
    // Each image alone gives its row of the batch.
    let single = f32_net
        .forward(&input[plane..], 1, h, w)
        .expect("valid input");
    let error = relative_error(&single, &want[OUTPUTS..]);
    assert!(error <= 1e-4, "f32 single-image relative error {error}");

    let bf16_net = ConvNeXt::new(weights.clone(), Precision::Bf16).expect("valid weights");
    let got = bf16_net.forward(&input, batch, h, w).expect("valid input");
    let error = relative_error(&got, &want);
    assert!(error <= 2e-2, "bf16 relative error {error}");
}

#[test]
fn rejects_bad_input() {
    let net = ConvNeXt::new(random_weights(3), Precision::F32).expect("valid weights");
    let good = images(1, 32, 64, 4);
    assert!(matches!(
        net.forward(&good[1..], 1, 32, 64),
        Err(KernelError::InputShape { .. })
    ));
    assert!(net.forward(&good, 1, 64, 32).is_ok());
    assert!(matches!(
        net.forward(&good, 3, 32, 32),
        Err(KernelError::InputShape { .. })
    ));
    assert!(matches!(
        net.forward(&good, 1, 48, 43),
        Err(KernelError::InputShape { .. })
    ));
    assert!(matches!(
        net.forward(&[], 0, 32, 32),
        Err(KernelError::InputShape { .. })
    ));
    let mut nan = good.clone();
    nan[77] = f32::NAN;
    match net.forward(&nan, 1, 32, 64) {
        Err(KernelError::NonFinite { index, .. }) => assert_eq!(index, 77),
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

#[test]
fn rejects_bad_weights() {
    let mut w = random_weights(5);
    w.stages[1][0].dwconv.weight.pop();
    match ConvNeXt::new(w.clone(), Precision::F32) {
        Err(KernelError::WeightSize { what, .. }) => assert_eq!(what, "stages.1.0.dwconv.weight"),
        other => panic!("expected WeightSize, got {other:?}"),
    }
    let mut w = random_weights(5);
    w.stages[2][1].pwconv2.inputs = 63;
    assert!(matches!(
        ConvNeXt::new(w.clone(), Precision::F32),
        Err(KernelError::Geometry { .. })
    ));
    let mut w = random_weights(5);
    w.stages[3][0].layer_scale.push(1.0);
    assert!(matches!(
        ConvNeXt::new(w.clone(), Precision::F32),
        Err(KernelError::WeightSize { .. })
    ));
    let mut w = random_weights(5);
    w.downsamples.pop();
    assert!(matches!(
        ConvNeXt::new(w.clone(), Precision::F32),
        Err(KernelError::Geometry { .. })
    ));
    let mut w = random_weights(5);
    w.stem_conv.weight[3] = f32::INFINITY;
    assert!(matches!(
        ConvNeXt::new(w.clone(), Precision::F32),
        Err(KernelError::NonFinite { .. })
    ));
    let mut w = random_weights(5);
    w.head.inputs = 31;
    assert!(matches!(
        ConvNeXt::new(w.clone(), Precision::F32),
        Err(KernelError::Geometry { .. })
    ));
}
