//! Kernel throughput: `cargo bench -p egopat3d-kernels --bench kernels` prints ms per call and
//! GFLOP/s per kernel family and shape. One function per section, called from `main`.

use std::time::{Duration, Instant};

use egopat3d_kernels::activation::gelu_inplace;
use egopat3d_kernels::convnext::{
    BlockWeights, ConvNeXt, ConvNeXtWeights, ConvWeights, DownsampleWeights, NormWeights, Scratch,
    Timings,
};
use egopat3d_kernels::linear::Kernel;
use egopat3d_kernels::{
    DepthwiseConv2d, Epilogue, LayerNorm, Linear, LinearWeights, Precision, Rows,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Runs every section, or only those named on the command line (`-- linear convnext`).
fn main() {
    let named: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let sections: [(&str, fn()); 4] = [
        ("linear", linear_section),
        ("heads", heads_section),
        ("depthwise", depthwise_section),
        ("convnext", convnext_section),
    ];
    for (name, section) in sections {
        if named.is_empty() || named.iter().any(|n| n == name) {
            section();
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Shared helpers.

/// Median seconds per call of `f` (after one warm-up call), sampling for about 0.3 s.
fn seconds_per_call(mut f: impl FnMut()) -> f64 {
    f();
    let mut samples = Vec::new();
    let start = Instant::now();
    while samples.len() < 3 || (start.elapsed() < Duration::from_millis(300) && samples.len() < 500)
    {
        let t = Instant::now();
        f();
        samples.push(t.elapsed().as_secs_f64());
    }
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

/// `len` uniform values in [-1, 1).
fn random(rng: &mut ChaCha8Rng, len: usize) -> Vec<f32> {
    (0..len).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

// ---------------------------------------------------------------------------------------------
// Linear.

/// One Linear shape: rows, inputs, outputs, how often it runs per image / step.
struct Shape {
    what: &'static str,
    m: usize,
    k: usize,
    n: usize,
    repeats: usize,
}

const fn shape(what: &'static str, m: usize, k: usize, n: usize, repeats: usize) -> Shape {
    Shape {
        what,
        m,
        k,
        n,
        repeats,
    }
}

/// ConvNeXt-Tiny at 224 x 224: stem / downsample im2col products and the pointwise layers of the
/// four stages (depths 3, 3, 9, 3).
const CONVNEXT: [Shape; 12] = [
    shape("stem 4x4", 3136, 48, 96, 1),
    shape("s1 pw1", 3136, 96, 384, 3),
    shape("s1 pw2", 3136, 384, 96, 3),
    shape("down1 2x2", 784, 384, 192, 1),
    shape("s2 pw1", 784, 192, 768, 3),
    shape("s2 pw2", 784, 768, 192, 3),
    shape("down2 2x2", 196, 768, 384, 1),
    shape("s3 pw1", 196, 384, 1536, 9),
    shape("s3 pw2", 196, 1536, 384, 9),
    shape("down3 2x2", 49, 1536, 768, 1),
    shape("s4 pw1", 49, 768, 3072, 3),
    shape("s4 pw2", 49, 3072, 768, 3),
];

/// The network's MLP / LSTM / heads (one row per stream) and MediaPipe hands 1x1 convolutions.
const OTHERS: [Shape; 23] = [
    shape("mlp 42->2048", 1, 42, 2048, 1),
    shape("mlp 2048->1024", 1, 2048, 1024, 1),
    shape("lstm gates", 1, 1024, 4096, 1),
    shape("head 1024->5120", 1, 1024, 5120, 1),
    shape("head 5120->5120", 1, 5120, 5120, 1),
    shape("head 5120->5120", 4, 5120, 5120, 1),
    shape("head 5120->5120", 8, 5120, 5120, 1),
    shape("head 5120->5120", 16, 5120, 5120, 1),
    shape("lstm gates", 16, 1024, 4096, 1),
    shape("hands 1x1", 9216, 24, 96, 1),
    shape("hands 1x1", 2304, 96, 144, 1),
    shape("hands 1x1", 576, 288, 96, 1),
    shape("hands 1x1", 144, 288, 288, 1),
    shape("palm 1x1", 9216, 32, 32, 1),
    shape("palm 1x1", 144, 256, 256, 1),
    shape("landmark 1x1", 49, 192, 1152, 1),
    shape("landmark 1x1", 49, 1152, 192, 1),
    shape("landmark 1x1", 196, 112, 672, 1),
    shape("landmark 1x1", 12544, 16, 64, 1),
    shape("landmark 1x1", 196, 80, 480, 1),
    shape("landmark 1x1", 196, 672, 112, 1),
    shape("landmark 1x1", 3136, 144, 24, 1),
    shape("palm 1x1", 576, 256, 128, 1),
];

/// A Linear shape's layers and input, built once and timed through each path.
struct LinearCase {
    shape: &'static Shape,
    weight: Vec<f32>,
    bias: Vec<f32>,
    x: Vec<f32>,
    f32_layer: Linear,
    bf16_layer: Linear,
}

impl LinearCase {
    fn new(shape: &'static Shape, rng: &mut ChaCha8Rng) -> Self {
        let weight = random(rng, shape.k * shape.n);
        let bias = random(rng, shape.n);
        let x = random(rng, shape.m * shape.k);
        let rows = Rows::of(shape.m);
        let build = |p| {
            Linear::new(
                shape.what,
                weight.clone(),
                Some(&bias),
                [shape.k, shape.n],
                p,
                rows,
            )
        };
        let f32_layer = build(Precision::F32).expect("random weights are finite");
        let bf16_layer = build(Precision::Bf16).expect("random weights are finite");
        Self {
            shape,
            weight,
            bias,
            x,
            f32_layer,
            bf16_layer,
        }
    }

    /// Seconds per call of the pre-kernel placeholder: `gemm` on the `[k, n]` weights, then bias.
    fn old_gemm(&self) -> f64 {
        let Shape { m, k, n, .. } = *self.shape;
        let mut out = vec![0.0f32; m * n];
        seconds_per_call(|| {
            // SAFETY: row-major x [m, k], weight [k, n], out [m, n] of exactly those lengths.
            unsafe {
                gemm::gemm(
                    m,
                    n,
                    k,
                    out.as_mut_ptr(),
                    1,
                    n as isize,
                    false,
                    self.x.as_ptr(),
                    1,
                    k as isize,
                    self.weight.as_ptr(),
                    1,
                    n as isize,
                    1.0,
                    1.0,
                    false,
                    false,
                    false,
                    gemm::Parallelism::Rayon(0),
                );
            }
            for row in out.chunks_exact_mut(n) {
                row.iter_mut().zip(&self.bias).for_each(|(y, b)| *y += b);
            }
        })
    }

    /// Seconds per call of `layer` through `kernel` (None: the kernel `forward` picks).
    fn time(&self, layer: &Linear, kernel: Option<Kernel>) -> f64 {
        let Shape { m, n, .. } = *self.shape;
        let mut out = vec![0.0f32; m * n];
        let kernel = kernel.unwrap_or_else(|| layer.kernel_for(m));
        seconds_per_call(|| layer.forward_with(kernel, &self.x, m, &mut out, Epilogue::None))
    }

    /// Prints one path's line: ms, GFLOP/s and, for few rows, GB/s of weights read.
    fn report(&self, path: &str, seconds: f64, weight_bytes: usize) {
        let Shape { what, m, k, n, .. } = *self.shape;
        let gflops = 2.0 * (m * k * n) as f64 / seconds / 1e9;
        let gbs = if m <= 16 {
            format!("{:7.1} GB/s", (k * n * weight_bytes) as f64 / seconds / 1e9)
        } else {
            String::new()
        };
        println!(
            "{what:<16} {m:>5} x {k:>5} x {n:>5}  {path:<22} {:9.3} ms {gflops:8.1} GFLOP/s {gbs}",
            seconds * 1e3
        );
    }

    /// Times and prints every path this CPU runs; returns (old gemm, f32 auto, bf16 auto) s/call.
    fn run(&self) -> (f64, f64, f64) {
        let few = self.shape.m <= 16;
        let old = self.old_gemm();
        self.report("old: gemm [k,n]", old, 4);
        let f32_auto = self.time(&self.f32_layer, None);
        let f32_kernel = self.f32_layer.kernel_for(self.shape.m);
        self.report(&format!("f32 auto ({f32_kernel:?})"), f32_auto, 4);
        for kernel in [
            Kernel::Gemm,
            Kernel::Direct,
            Kernel::GemvAvx512,
            Kernel::GemvAvx2,
        ] {
            let gemv = matches!(kernel, Kernel::GemvAvx512 | Kernel::GemvAvx2);
            if kernel != f32_kernel && self.f32_layer.supports(kernel) && (few || !gemv) {
                self.report(
                    &format!("f32 {kernel:?}"),
                    self.time(&self.f32_layer, Some(kernel)),
                    4,
                );
            }
        }
        let bf16_auto = self.time(&self.bf16_layer, None);
        let bf16_kernel = self.bf16_layer.kernel_for(self.shape.m);
        self.report(&format!("bf16 auto ({bf16_kernel:?})"), bf16_auto, 2);
        for kernel in [Kernel::GemvAvx512, Kernel::Amx, Kernel::Bf16Avx512] {
            let worth = if matches!(kernel, Kernel::Amx | Kernel::Bf16Avx512) {
                self.shape.m >= 4
            } else {
                few
            };
            if kernel != bf16_kernel && self.bf16_layer.supports(kernel) && worth {
                self.report(
                    &format!("bf16 {kernel:?}"),
                    self.time(&self.bf16_layer, Some(kernel)),
                    2,
                );
            }
        }
        (old, f32_auto, bf16_auto)
    }
}

/// Linear layers: every shape through every path, the ConvNeXt-Tiny pointwise total per image and
/// the three 1024 -> 5120 -> 5120 heads at one row.
fn linear_section() {
    println!("== Linear (ms per call, GFLOP/s, GB/s of weights for m <= 16) ==");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut totals = [0.0f64; 3];
    let mut flops = 0.0;
    for shape in &CONVNEXT {
        let (old, f32_auto, bf16_auto) = LinearCase::new(shape, &mut rng).run();
        for (t, s) in totals.iter_mut().zip([old, f32_auto, bf16_auto]) {
            *t += s * shape.repeats as f64;
        }
        flops += 2.0 * (shape.m * shape.k * shape.n * shape.repeats) as f64;
    }
    println!(
        "ConvNeXt-Tiny pointwise + stem/downsample per image ({:.2} GFLOP): old gemm {:.1} ms, \
         f32 {:.1} ms, bf16 {:.1} ms",
        flops / 1e9,
        totals[0] * 1e3,
        totals[1] * 1e3,
        totals[2] * 1e3
    );
    for shape in &OTHERS {
        LinearCase::new(shape, &mut rng).run();
    }
}

/// Three heads of 1024 -> 5120 -> 5120 (ReLU between), at 1, 2, 4 and 16 rows (streams), f32 and
/// bf16 weights: the second layers streamed whole (`Rows::Few`) and reading only the rows of
/// nonzero inputs (`Rows::FewSparse`, what the predictor runs).
fn heads_section() {
    println!("== Heads ==");
    let rng = &mut ChaCha8Rng::seed_from_u64(3);
    let cases = [
        (Precision::F32, Rows::Few),
        (Precision::F32, Rows::FewSparse),
        (Precision::Bf16, Rows::Few),
        (Precision::Bf16, Rows::FewSparse),
    ];
    for (precision, second_rows) in cases {
        let layers: Vec<[Linear; 2]> = (0..3)
            .map(|_| {
                [(1024, 5120, Rows::Few), (5120, 5120, second_rows)].map(|(k, n, rows)| {
                    let w = random(rng, k * n);
                    let b = random(rng, n);
                    Linear::new("head", w, Some(&b), [k, n], precision, rows)
                        .expect("finite weights")
                })
            })
            .collect();
        for m in [1, 2, 4, 16] {
            let x = random(rng, m * 1024);
            let (mut hidden, mut out) = (vec![0.0f32; m * 5120], vec![0.0f32; m * 5120]);
            let mut zeros = 0;
            let seconds = seconds_per_call(|| {
                zeros = 0;
                for [first, second] in &layers {
                    first.forward(&x, m, &mut hidden, Epilogue::Relu);
                    zeros += hidden.iter().filter(|&&v| v == 0.0).count();
                    second.forward(&hidden, m, &mut out, Epilogue::None);
                }
            });
            let bytes = 3 * (1024 + 5120) * 5120 * if precision == Precision::F32 { 4 } else { 2 };
            println!(
                "3 heads 1024->5120->5120, m = {m:2}, {precision:?}, second layers {second_rows:?} \
                 ({:.0}% of their inputs zero, {:?}): {:.2} ms ({:.0} MB of weights, {:.1} GB/s \
                 as if all read once)",
                100.0 * zeros as f64 / (3.0 * 5120.0 * m as f64),
                layers[0][1].kernel_for(m),
                seconds * 1e3,
                bytes as f64 / 1e6,
                bytes as f64 / seconds / 1e9
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Depthwise convolution, LayerNorm and GELU at ConvNeXt-Tiny / MediaPipe shapes.

/// ConvNeXt-Tiny's four stages at 224 x 224: side, channels, blocks.
const TINY_STAGES: [(usize, usize, usize); 4] =
    [(56, 96, 3), (28, 192, 3), (14, 384, 9), (7, 768, 3)];

/// Depthwise convolutions (ConvNeXt 7x7 and MediaPipe 3x3 / 5x5), LayerNorm and GELU per call,
/// and their ConvNeXt-Tiny totals per image.
fn depthwise_section() {
    println!("== Depthwise / LayerNorm / GELU (ms per call) ==");
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    // (side, channels, kernel, stride, blocks per ConvNeXt-Tiny image or 0)
    let mut cases: Vec<(usize, usize, usize, usize, usize)> = TINY_STAGES
        .iter()
        .map(|&(side, c, blocks)| (side, c, 7, 1, blocks))
        .collect();
    // MediaPipe hands (palm and landmark models).
    cases.extend([
        (112, 24, 3, 1, 0),
        (56, 144, 3, 1, 0),
        (112, 64, 3, 2, 0),
        (56, 144, 5, 2, 0),
        (96, 32, 5, 1, 0),
        (48, 64, 5, 1, 0),
        (14, 672, 5, 1, 0),
        (7, 1152, 5, 1, 0),
    ]);
    let mut totals = [0.0f64; 3];
    for (side, c, k, s, blocks) in cases {
        let conv = DepthwiseConv2d::new(
            "dw",
            &random(&mut rng, k * k * c),
            Some(&random(&mut rng, c)),
            c,
            [k, k],
            [s, s],
            [(k - 1) / 2; 4],
        )
        .expect("finite weights");
        let x = random(&mut rng, side * side * c);
        let mut out = Vec::new();
        // MediaPipe's shapes run as the hands engine runs them: inside a one-thread pool.
        let pool = (blocks == 0).then(|| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .expect("one-thread pool")
        });
        let mut call = || {
            conv.forward(&x, 1, side, side, &mut out);
        };
        let seconds = match &pool {
            Some(pool) => pool.install(|| seconds_per_call(&mut call)),
            None => seconds_per_call(call),
        };
        let [oh, ow] = conv.output_shape(side, side);
        let gflops = 2.0 * (oh * ow * c * k * k) as f64 / seconds / 1e9;
        println!(
            "dwconv {k}x{k}/{s} {side}x{side}x{c:<4} {:8.3} ms {gflops:6.1} GFLOP/s{}",
            seconds * 1e3,
            if pool.is_some() { " (1 thread)" } else { "" }
        );
        if blocks == 0 {
            continue;
        }
        totals[0] += seconds * blocks as f64;
        let tokens = side * side;
        let norm =
            LayerNorm::new("ln", &random(&mut rng, c), &random(&mut rng, c), 1e-6).expect("finite");
        let mut t = random(&mut rng, tokens * c);
        let seconds = seconds_per_call(|| norm.forward_inplace(&mut t));
        println!("layernorm [{tokens}, {c}] {:8.3} ms", seconds * 1e3);
        totals[1] += seconds * blocks as f64;
        let hidden = random(&mut rng, tokens * 4 * c);
        let mut h = hidden.clone();
        let seconds = seconds_per_call(|| {
            h.copy_from_slice(&hidden);
            gelu_inplace(&mut h);
        });
        println!(
            "gelu [{tokens}, {}] (incl. a copy) {:8.3} ms",
            4 * c,
            seconds * 1e3
        );
        totals[2] += seconds * blocks as f64;
    }
    println!(
        "ConvNeXt-Tiny per image: depthwise {:.2} ms, block LayerNorms {:.2} ms, GELU {:.2} ms",
        totals[0] * 1e3,
        totals[1] * 1e3,
        totals[2] * 1e3
    );
}

// ---------------------------------------------------------------------------------------------
// The whole ConvNeXt-Tiny.

/// ConvNeXt-Tiny (dims 96..768, depths 3, 3, 9, 3) with random weights and a 768 -> 1024 head.
fn tiny_weights(rng: &mut ChaCha8Rng) -> ConvNeXtWeights {
    let dims = [96, 192, 384, 768];
    let conv = |rng: &mut ChaCha8Rng, cout: usize, cin: usize, k: usize| ConvWeights {
        weight: random(rng, cout * cin * k * k)
            .iter()
            .map(|v| v * 0.1)
            .collect(),
        bias: vec![0.0; cout],
    };
    let stem_conv = conv(rng, dims[0], 3, 4);
    let downsamples = dims
        .windows(2)
        .map(|p| DownsampleWeights {
            norm: NormWeights {
                gamma: vec![1.0; p[0]],
                beta: vec![0.0; p[0]],
            },
            conv: conv(rng, p[1], p[0], 2),
        })
        .collect();
    let stages = TINY_STAGES
        .iter()
        .map(|&(_, c, blocks)| {
            (0..blocks)
                .map(|_| BlockWeights {
                    dwconv: conv(rng, c, 1, 7),
                    norm: NormWeights {
                        gamma: vec![1.0; c],
                        beta: vec![0.0; c],
                    },
                    pwconv1: LinearWeights {
                        weight: random(rng, c * 4 * c),
                        bias: Some(vec![0.0; 4 * c]),
                        inputs: c,
                        outputs: 4 * c,
                    },
                    pwconv2: LinearWeights {
                        weight: random(rng, 4 * c * c),
                        bias: Some(vec![0.0; c]),
                        inputs: 4 * c,
                        outputs: c,
                    },
                    layer_scale: vec![0.1; c],
                })
                .collect()
        })
        .collect();
    ConvNeXtWeights {
        dims,
        stem_conv,
        stem_norm: NormWeights {
            gamma: vec![1.0; dims[0]],
            beta: vec![0.0; dims[0]],
        },
        stages,
        downsamples,
        norm: NormWeights {
            gamma: vec![1.0; dims[3]],
            beta: vec![0.0; dims[3]],
        },
        head: LinearWeights {
            weight: random(rng, dims[3] * 1024),
            bias: Some(vec![0.0; 1024]),
            inputs: dims[3],
            outputs: 1024,
        },
    }
}

/// Median of `values`.
fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// ConvNeXt-Tiny at 224 x 224, batch 1 and 4, F32 and Bf16: ms per image (median of runs), the
/// per-part breakdown and GFLOP/s.
fn convnext_section() {
    /// GFLOP of one 224 x 224 image (convolutions and Linears, 2 per multiply-add).
    const GFLOP_PER_IMAGE: f64 = 8.9;
    println!("== ConvNeXt-Tiny 224x224 (ms per image, median of runs) ==");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let weights = tiny_weights(&mut rng);
    for precision in [Precision::F32, Precision::Bf16] {
        let net = ConvNeXt::new(weights.clone(), precision).expect("finite weights");
        for (batch, runs) in [(1, 9), (4, 3)] {
            let images = random(&mut rng, batch * 3 * 224 * 224);
            let mut scratch = Scratch::default();
            net.forward_timed(
                &images,
                batch,
                224,
                224,
                &mut scratch,
                &mut Timings::default(),
            )
            .expect("valid input");
            let timings: Vec<Timings> = (0..runs)
                .map(|_| {
                    let mut t = Timings::default();
                    net.forward_timed(&images, batch, 224, 224, &mut scratch, &mut t)
                        .expect("valid input");
                    t
                })
                .collect();
            let part = |f: fn(&Timings) -> Duration| {
                median(
                    timings
                        .iter()
                        .map(|t| f(t).as_secs_f64() * 1e3 / batch as f64)
                        .collect(),
                )
            };
            let total = part(|t| t.total());
            println!(
                "{precision:?} batch {batch}: {total:.1} ms/image ({:.0} GFLOP/s) = stem {:.1} + downsample {:.1} + depthwise {:.1} \
                 + block LayerNorm {:.1} + pwconv1+GELU {:.1} + pwconv2+residual {:.1} + head {:.2}",
                GFLOP_PER_IMAGE / total * 1e3,
                part(|t| t.stem),
                part(|t| t.downsample),
                part(|t| t.depthwise),
                part(|t| t.norm),
                part(|t| t.pwconv1),
                part(|t| t.pwconv2),
                part(|t| t.head),
            );
        }
    }
}
