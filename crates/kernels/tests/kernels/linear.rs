//! `Linear` against an f64 triple-loop reference, through every kernel this CPU runs (forced with
//! `forward_with`), every epilogue and shapes that are not multiples of any block or tile size.

use egopat3d_kernels::linear::{
    BF16_AMX_MIN_ROWS, DIRECT_MAX_K, DIRECT_MAX_MACS, F32_GEMV_MAX_ROWS, Kernel,
};
use egopat3d_kernels::{Epilogue, Fused, KernelError, Linear, Precision, Rows};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const KERNELS: [Kernel; 11] = [
    Kernel::Gemm,
    Kernel::Direct,
    Kernel::GemvAvx512,
    Kernel::GemvAvx2,
    Kernel::GemvPortable,
    Kernel::Amx,
    Kernel::Bf16Avx512,
    Kernel::TilesAvx2,
    Kernel::SkipZerosAvx2,
    Kernel::SkipZerosPortable,
    Kernel::SkipZerosAvx512,
];

const EPILOGUES: [Epilogue; 5] = [
    Epilogue::None,
    Epilogue::Relu,
    Epilogue::Gelu,
    Epilogue::Accumulate,
    Epilogue::Clamp {
        min: -0.5,
        max: 0.75,
    },
];

/// (m, k, n): odd sizes (every GEMV row block), a K of 42 as the model's first MLP, one GEMV and one AMX case big enough
/// to be split over threads, K = 0 (bias only), and MediaPipe hands 1x1 convolutions (odd N and
/// K among them; one big enough for the direct kernel to split over threads, two of at most 16
/// outputs).
const SHAPES: [(usize, usize, usize); 21] = [
    (1, 42, 5),
    // Outputs a multiple of 16 (the AVX2 tiles' panels): 6-row blocks and a remainder of 5, and
    // a K too deep for one row tile.
    (17, 30, 32),
    (45, 3000, 48),
    // Two and fourteen rows: the AVX2 GEMV's 2-row block, and its 4-row blocks then a 2-row one.
    (2, 61, 19),
    (14, 130, 24),
    (3, 42, 5),
    (1, 1, 1),
    (5, 300, 70),
    (17, 100, 37),
    (33, 64, 40),
    (3, 700, 1000),
    (100, 96, 390),
    (4, 0, 3),
    (49, 192, 1152),
    (196, 112, 672),
    (23, 7, 45),
    (61, 33, 17),
    (2304, 64, 64),
    // At most 16 outputs: the direct kernel's 16-row, one-vector tiles and their remainder.
    (37, 20, 16),
    (50, 24, 9),
    // Outputs 8 past a multiple of 16 (the AVX2 tiles' 8-column last panel) with no whole panel
    // before it ((33, 64, 40) has two), and the fewest inputs the tiles take.
    (29, 16, 8),
];

fn random(rng: &mut ChaCha8Rng, len: usize) -> Vec<f32> {
    (0..len).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

/// bf16 rounding (round to nearest even) by the `half` crate, independent of the kernels'.
fn bf16(values: &[f32]) -> Vec<f32> {
    values
        .iter()
        .map(|&v| half::bf16::from_f32(v).to_f32())
        .collect()
}

/// erf by its Maclaurin series (exact to ~1e-12 for |x| <= 5) and 1 beyond.
fn erf(x: f64) -> f64 {
    if x.abs() > 5.0 {
        return x.signum();
    }
    let (mut term, mut sum, mut n) = (x, x, 0.0);
    while term.abs() > 1e-17 {
        n += 1.0;
        term *= -x * x / n;
        sum += term / (2.0 * n + 1.0);
    }
    sum * 2.0 / std::f64::consts::PI.sqrt()
}

/// f64 `epilogue(x W + b)` and, per element, `sum |x w| + |b|` (the scale rounding errors grow
/// with); `out0` is what `out` holds before an accumulating call.
#[allow(clippy::too_many_arguments)]
fn reference(
    x: &[f32],
    w: &[f32],
    b: &[f32],
    out0: &[f32],
    m: usize,
    k: usize,
    n: usize,
    epilogue: Epilogue,
) -> (Vec<f64>, Vec<f64>) {
    let mut value = vec![0.0; m * n];
    let mut scale = vec![0.0; m * n];
    for r in 0..m {
        for j in 0..n {
            let (mut s, mut a) = (f64::from(b[j]), f64::from(b[j]).abs());
            for kk in 0..k {
                let p = f64::from(x[r * k + kk]) * f64::from(w[kk * n + j]);
                s += p;
                a += p.abs();
            }
            let o = f64::from(out0[r * n + j]);
            value[r * n + j] = match epilogue {
                Epilogue::None => s,
                Epilogue::Relu => s.max(0.0),
                Epilogue::Gelu => 0.5 * s * (1.0 + erf(s / std::f64::consts::SQRT_2)),
                Epilogue::Accumulate => o + s,
                Epilogue::Clamp { min, max } => s.clamp(f64::from(min), f64::from(max)),
            };
            scale[r * n + j] = a + if epilogue == Epilogue::Accumulate {
                o.abs()
            } else {
                0.0
            };
        }
    }
    (value, scale)
}

/// The reference `(value, scale)` after `fused`: `+ residual`, then PReLU by column.
fn with_fused(
    mut value: Vec<f64>,
    mut scale: Vec<f64>,
    fused: Fused,
    n: usize,
) -> (Vec<f64>, Vec<f64>) {
    for (i, (v, s)) in value.iter_mut().zip(&mut scale).enumerate() {
        if let Some(res) = fused.residual {
            *v += f64::from(res[i]);
            *s += f64::from(res[i]).abs();
        }
        if let Some(alpha) = fused.prelu {
            let a = f64::from(alpha[i % n]);
            *v = if *v >= 0.0 { *v } else { a * *v };
            *s *= a.abs().max(1.0);
        }
    }
    (value, scale)
}

/// Asserts `|got - want| <= tol * (scale + 1e-3)` everywhere.
fn assert_close(got: &[f32], want: &[f64], scale: &[f64], tol: f64, what: &str) {
    for (i, ((&g, &w), &s)) in got.iter().zip(want).zip(scale).enumerate() {
        let err = (f64::from(g) - w).abs();
        assert!(
            err <= tol * (s + 1e-3),
            "{what}: element {i}: got {g}, want {w} (scale {s}, error {err:e})"
        );
    }
}

/// Whether /proc/cpuinfo lists the AVX-512 F / AMX flags (independent of the kernels' detection).
fn cpu_flag(flag: &str) -> bool {
    std::fs::read_to_string("/proc/cpuinfo")
        .map(|info| {
            info.lines()
                .filter(|l| l.starts_with("flags"))
                .any(|l| l.split_whitespace().any(|f| f == flag))
        })
        .unwrap_or(false)
}

#[test]
fn every_kernel_matches_the_f64_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut ran = std::collections::BTreeSet::new();
    for (s, &(m, k, n)) in SHAPES.iter().enumerate() {
        let mut x = random(&mut rng, m * k);
        if s % 2 == 1 {
            // ReLU outputs, about half of them zero (what the zero-skipping GEMV skips).
            x.iter_mut().for_each(|v| *v = v.max(0.0));
        }
        let w = random(&mut rng, k * n);
        let b = random(&mut rng, n);
        let out0 = random(&mut rng, m * n);
        let residual = random(&mut rng, m * n);
        let slopes = random(&mut rng, n);
        let (xr, wr) = (bf16(&x), bf16(&w));
        // F32, Bf16 as this CPU runs it (VNNI blocks with bf16 units, else the f32 kernels on
        // rounded weights), and Bf16 in VNNI blocks whatever the CPU.
        // Each precision in every layout (W^T for few rows, W for many and for few rows of
        // mostly zero inputs).
        let layer = |precision, rows| layer(&w, Some(&b), k, n, precision, rows);
        let layers = [
            ("", layer(Precision::F32, Rows::Few)),
            ("", layer(Precision::F32, Rows::Many)),
            ("", layer(Precision::F32, Rows::FewSparse)),
            ("", layer(Precision::Bf16, Rows::Few)),
            ("", layer(Precision::Bf16, Rows::Many)),
            ("", layer(Precision::Bf16, Rows::FewSparse)),
            (
                " packed",
                Linear::bf16_packed("test", &w, Some(&b), k, n).expect("valid"),
            ),
        ];
        for (packed, linear) in layers {
            let precision = linear.precision();
            for kernel in KERNELS.into_iter().filter(|&kn| linear.supports(kn)) {
                ran.insert(format!("{precision:?}{packed}/{kernel:?}"));
                for (e, epilogue) in EPILOGUES.into_iter().enumerate() {
                    let what = format!("{precision:?} {kernel:?} {epilogue:?} m{m} k{k} n{n}");
                    let mut out = out0.clone();
                    linear.forward_with(kernel, &x, m, &mut out, epilogue);
                    // What the kernel multiplies: bf16 weights, and bf16 inputs on AMX tiles
                    // and `vdpbf16ps`.
                    let (xk, wk): (&[f32], &[f32]) = match (precision, kernel) {
                        (Precision::F32, _) => (&x, &w),
                        (Precision::Bf16, Kernel::Amx | Kernel::Bf16Avx512) => (&xr, &wr),
                        (Precision::Bf16, _) => (&x, &wr),
                    };
                    let (want, scale) = reference(xk, wk, &b, &out0, m, k, n, epilogue);
                    assert_close(&out, &want, &scale, 2e-6, &what);
                    // bf16 stays within bf16 rounding of the exact f32 product.
                    let (exact, exact_scale) = reference(&x, &w, &b, &out0, m, k, n, epilogue);
                    assert_close(&out, &exact, &exact_scale, 1e-2, &what);
                    // The fused residual and PReLU after the epilogue: one of the three
                    // combinations per epilogue, in turn.
                    let fused = Fused {
                        residual: (e % 3 != 1).then_some(&residual[..]),
                        prelu: (e % 3 != 0).then_some(&slopes[..]),
                    };
                    let mut out = out0.clone();
                    linear.forward_fused_with(kernel, &x, m, &mut out, epilogue, fused);
                    let (want, scale) = with_fused(want, scale, fused, n);
                    assert_close(&out, &want, &scale, 2e-6, &format!("{what} {fused:?}"));
                }
            }
        }
    }
    let mut expected = vec![
        "Bf16 packed/GemvPortable",
        "F32/Gemm",
        "F32/GemvPortable",
        "F32/SkipZerosPortable",
    ];
    if cpu_flag("avx512f") {
        expected.extend(["Bf16 packed/GemvAvx512", "F32/GemvAvx512", "F32/Direct"]);
    }
    if cpu_flag("avx2") && cpu_flag("fma") {
        expected.extend(["F32/GemvAvx2", "F32/SkipZerosAvx2"]);
        if !cpu_flag("avx512f") {
            // And a bf16 layer of few rows streams bf16 W^T through the AVX2 GEMV only, or bf16
            // W [K, N] through the zero-skipping GEMVs.
            expected.extend([
                "F32/TilesAvx2",
                "Bf16/GemvAvx2",
                "Bf16/SkipZerosAvx2",
                "Bf16/SkipZerosPortable",
            ]);
        }
    }
    if cpu_flag("avx512f") || !(cpu_flag("avx2") && cpu_flag("fma")) {
        expected.push("Bf16/GemvPortable");
    }
    let bf16_units = cpu_flag("avx512_bf16") || (cpu_flag("amx_tile") && cpu_flag("amx_bf16"));
    if !bf16_units {
        // Without bf16 units a bf16 layer runs the f32 kernels (on rounded weights).
        expected.push("Bf16/Gemm");
    }
    if cpu_flag("avx512f") && cpu_flag("amx_tile") && cpu_flag("amx_bf16") {
        expected.extend(["Bf16/Amx", "Bf16 packed/Amx"]);
    }
    if cpu_flag("avx512f") && cpu_flag("avx512_bf16") {
        expected.extend(["Bf16/Bf16Avx512", "Bf16 packed/Bf16Avx512"]);
    }
    if cpu_flag("avx512f") && bf16_units {
        // A bf16 layer of mostly zero inputs keeps bf16 W [K, N] beside its VNNI blocks.
        expected.push("Bf16/SkipZerosAvx512");
    }
    for path in expected {
        assert!(ran.contains(path), "{path} did not run (ran {ran:?})");
    }
}

/// `Linear::new` on a copy of `w`, expected valid.
fn layer(
    w: &[f32],
    b: Option<&[f32]>,
    k: usize,
    n: usize,
    precision: Precision,
    rows: Rows,
) -> Linear {
    Linear::new("test", w.to_vec(), b, [k, n], precision, rows).expect("valid")
}

#[test]
fn a_few_row_layer_run_at_many_rows_reads_w_transposed() {
    // A Rows::Few layer keeps W^T only: past the GEMV's rows gemm reads it column-major.
    let (m, k, n) = (40, 300, 70);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let x = random(&mut rng, m * k);
    let w = random(&mut rng, k * n);
    let b = random(&mut rng, n);
    let out0 = random(&mut rng, m * n);
    let linear = layer(&w, Some(&b), k, n, Precision::F32, Rows::Few);
    assert_eq!(linear.kernel_for(m), Kernel::Gemm);
    assert!(!linear.supports(Kernel::Direct));
    for epilogue in [Epilogue::Relu, Epilogue::Accumulate] {
        let mut out = out0.clone();
        linear.forward(&x, m, &mut out, epilogue);
        let (want, scale) = reference(&x, &w, &b, &out0, m, k, n, epilogue);
        assert_close(&out, &want, &scale, 2e-6, &format!("W^T gemm {epilogue:?}"));
    }
}

/// The kernel a `Rows::Many` f32 layer of `n` outputs (and at least 16 inputs) runs for more
/// than 16 rows on this CPU: the AVX2 tiles where `n` is a multiple of 8 and the CPU has AVX2
/// without AVX-512, else the direct tiles (AVX-512, small K and layers) or `gemm`.
fn many_rows_kernel(n: usize, direct: bool) -> Kernel {
    let avx2 = cpu_flag("avx2") && cpu_flag("fma");
    if cpu_flag("avx512f") {
        if direct { Kernel::Direct } else { Kernel::Gemm }
    } else if avx2 && n.is_multiple_of(8) {
        Kernel::TilesAvx2
    } else {
        Kernel::Gemm
    }
}

#[test]
fn a_many_row_layer_runs_few_rows_through_its_many_row_kernel() {
    for n in [48, 40, 36] {
        let w = vec![0.5f32; 64 * n];
        let many = layer(&w, None, 64, n, Precision::F32, Rows::Many);
        for kernel in [Kernel::GemvAvx512, Kernel::GemvAvx2, Kernel::GemvPortable] {
            assert!(!many.supports(kernel), "{kernel:?} on W [K, N]");
        }
        // A 64 x n layer is small enough for the direct tiles where the CPU has AVX-512.
        let kernel = many_rows_kernel(n, true);
        assert_eq!(many.kernel_for(1), kernel);
        assert_eq!(many.supports(Kernel::Gemm), kernel != Kernel::TilesAvx2);
        let mut out = vec![0.0; n];
        many.forward(&[1.0; 64], 1, &mut out, Epilogue::None);
        assert!(out.iter().all(|&v| v == 32.0), "{out:?}");
    }
    assert_eq!(Rows::of(F32_GEMV_MAX_ROWS), Rows::Few);
    assert_eq!(Rows::of(F32_GEMV_MAX_ROWS + 1), Rows::Many);
}

#[test]
fn a_layer_of_mostly_zero_inputs_skips_them_up_to_the_gemv_rows() {
    // One range of inputs, and (600 x 1000, over 2^19 weights) two, run as parallel tasks.
    for (k, n) in [(200, 37), (600, 1000)] {
        zero_skipping_layer(k, n);
    }
}

/// The zero-skipping layer of `k` inputs and `n` outputs against the reference.
fn zero_skipping_layer(k: usize, n: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let w = random(&mut rng, k * n);
    let b = random(&mut rng, n);
    let sparse = layer(&w, Some(&b), k, n, Precision::F32, Rows::FewSparse);
    let avx2 = cpu_flag("avx2") && cpu_flag("fma");
    let skip = if avx2 {
        Kernel::SkipZerosAvx2
    } else {
        Kernel::SkipZerosPortable
    };
    assert_eq!(sparse.kernel_for(1), skip);
    assert_eq!(sparse.kernel_for(F32_GEMV_MAX_ROWS), skip);
    assert_eq!(sparse.kernel_for(F32_GEMV_MAX_ROWS + 1), Kernel::Gemm);
    for kernel in [Kernel::GemvAvx512, Kernel::GemvAvx2, Kernel::GemvPortable] {
        assert!(!sparse.supports(kernel), "{kernel:?} on W [K, N]");
    }
    // Rows of every density: all zero (bias alone), one nonzero input, ReLU outputs, none zero;
    // at every row count the kernel handles, and past it (gemm).
    for m in [1, 4, 7, F32_GEMV_MAX_ROWS, F32_GEMV_MAX_ROWS + 3] {
        let mut x = random(&mut rng, m * k);
        for (r, row) in x.chunks_exact_mut(k).enumerate() {
            match r % 4 {
                0 => row.fill(0.0),
                1 => row.iter_mut().skip(1).for_each(|v| *v = 0.0),
                2 => row.iter_mut().for_each(|v| *v = v.max(0.0)),
                _ => {}
            }
        }
        let out0 = random(&mut rng, m * n);
        for epilogue in [Epilogue::Relu, Epilogue::Accumulate] {
            let mut out = out0.clone();
            sparse.forward(&x, m, &mut out, epilogue);
            let (want, scale) = reference(&x, &w, &b, &out0, m, k, n, epilogue);
            assert_close(&out, &want, &scale, 2e-6, &format!("m{m} {epilogue:?}"));
            if m <= F32_GEMV_MAX_ROWS {
                // A row's result is the same bits alone as beside the others (a stream's
                // prediction does not depend on which streams share its batch).
                for (r, row) in x.chunks_exact(k).enumerate() {
                    let mut alone = out0[r * n..][..n].to_vec();
                    sparse.forward(row, 1, &mut alone, epilogue);
                    assert_eq!(alone, out[r * n..][..n], "m{m} row {r} {epilogue:?}");
                }
            }
        }
    }
    // bf16 layers skip zeros too: wherever the CPU has no bf16 units in bf16 W [K, N] on AVX2
    // alone (at any row count: there is no other kernel for it), else in rounded f32 W [K, N];
    // with bf16 units in bf16 W [K, N] at one row, kept beside the few-row layout that takes
    // more rows, with the same bits as the GEMV on that layout.
    let bf16 = layer(&w, Some(&b), k, n, Precision::Bf16, Rows::FewSparse);
    let bf16_few = layer(&w, Some(&b), k, n, Precision::Bf16, Rows::Few);
    let bf16_units = cpu_flag("avx512_bf16") || (cpu_flag("amx_tile") && cpu_flag("amx_bf16"));
    if bf16_units {
        assert_eq!(bf16.kernel_for(1), Kernel::SkipZerosAvx512);
        assert_eq!(bf16.kernel_for(2), bf16_few.kernel_for(2));
        assert!(!bf16.supports(skip));
        let m = 5;
        let mut x = random(&mut rng, m * k);
        for (r, row) in x.chunks_exact_mut(k).enumerate() {
            match r % 3 {
                0 => row.iter_mut().for_each(|v| *v = v.max(0.0)),
                1 => row.iter_mut().skip(1).for_each(|v| *v = 0.0),
                _ => row.fill(0.0),
            }
        }
        let out0 = random(&mut rng, m * n);
        for epilogue in [Epilogue::Relu, Epilogue::Accumulate] {
            let mut batched = out0.clone();
            bf16.forward(&x, m, &mut batched, epilogue);
            assert_eq!(bf16.kernel_for(m), Kernel::GemvAvx512);
            let mut gemv = out0.clone();
            bf16_few.forward(&x, m, &mut gemv, epilogue);
            assert_eq!(batched, gemv, "{epilogue:?}: the two layouts' GEMVs");
            let (want, scale) = reference(&x, &self::bf16(&w), &b, &out0, m, k, n, epilogue);
            assert_close(
                &batched,
                &want,
                &scale,
                2e-6,
                &format!("bf16 m{m} {epilogue:?}"),
            );
            for (r, row) in x.chunks_exact(k).enumerate() {
                let mut alone = out0[r * n..][..n].to_vec();
                bf16.forward(row, 1, &mut alone, epilogue);
                assert_eq!(alone, batched[r * n..][..n], "bf16 row {r} {epilogue:?}");
            }
        }
    } else {
        assert_eq!(bf16.kernel_for(1), skip);
        let avx2_only = avx2 && !cpu_flag("avx512f");
        assert_eq!(bf16.supports(Kernel::Gemm), !avx2_only);
        if avx2_only {
            assert_eq!(
                bf16.kernel_for(F32_GEMV_MAX_ROWS + 1),
                Kernel::SkipZerosAvx2
            );
        }
    }
}

#[test]
fn forward_picks_gemv_for_few_rows_and_tiles_for_many() {
    let w = vec![0.5f32; 64 * 48];
    let f32_layer = layer(&w, None, 64, 48, Precision::F32, Rows::Many);
    let bf16_layer = layer(&w, None, 64, 48, Precision::Bf16, Rows::Many);
    let f32_few = layer(&w, None, 64, 48, Precision::F32, Rows::Few);
    let bf16_few = layer(&w, None, 64, 48, Precision::Bf16, Rows::Few);
    let many = F32_GEMV_MAX_ROWS + 1;
    let direct = many_rows_kernel(48, true);
    assert_eq!(f32_layer.kernel_for(many), direct);
    // Past DIRECT_MAX_MACS, gemm (or the AVX2 tiles, for any size).
    let huge = DIRECT_MAX_MACS / (64 * 48) + 1;
    assert_eq!(f32_layer.kernel_for(huge), many_rows_kernel(48, false));
    // Past DIRECT_MAX_K, gemm too (or the AVX2 tiles).
    let wide_k = DIRECT_MAX_K + 1;
    let deep = layer(
        &vec![0.5; wide_k * 8],
        None,
        wide_k,
        8,
        Precision::F32,
        Rows::Many,
    );
    assert_eq!(deep.kernel_for(many), many_rows_kernel(8, false));
    if cpu_flag("avx512f") {
        assert_eq!(f32_few.kernel_for(1), Kernel::GemvAvx512);
        assert_eq!(bf16_few.kernel_for(1), Kernel::GemvAvx512);
    } else if cpu_flag("avx2") && cpu_flag("fma") {
        // f32 weights (and bf16-rounded ones: no bf16 units without AVX-512) on AVX2.
        assert_eq!(f32_few.kernel_for(F32_GEMV_MAX_ROWS), Kernel::GemvAvx2);
        assert_eq!(bf16_few.kernel_for(1), Kernel::GemvAvx2);
        assert!(!packed_supports_avx2(&w));
    }
    let amx = cpu_flag("amx_tile") && cpu_flag("amx_bf16") && cpu_flag("avx512f");
    assert_eq!(
        bf16_layer.kernel_for(BF16_AMX_MIN_ROWS) == Kernel::Amx,
        amx,
        "AMX use vs /proc/cpuinfo"
    );
    // Without AMX, AVX512-BF16's `vdpbf16ps` from the same row count on, the GEMV below it.
    let dpbf16 = !amx && cpu_flag("avx512f") && cpu_flag("avx512_bf16");
    assert_eq!(
        bf16_layer.kernel_for(BF16_AMX_MIN_ROWS) == Kernel::Bf16Avx512,
        dpbf16,
        "AVX512-BF16 use vs /proc/cpuinfo"
    );
    if dpbf16 {
        assert_eq!(
            bf16_layer.kernel_for(BF16_AMX_MIN_ROWS - 1),
            Kernel::GemvAvx512
        );
    }
    assert!(!f32_layer.supports(Kernel::Bf16Avx512));
    // A bf16 layer keeps VNNI blocks where the CPU multiplies bf16, else f32 weights for the f32
    // kernels.
    let bf16_units = cpu_flag("avx512_bf16") || amx;
    let avx2_only = cpu_flag("avx2") && cpu_flag("fma") && !cpu_flag("avx512f");
    // (Few rows on AVX2 alone: bf16 W^T, which the GEMVs read, the AVX2 one chosen at any row
    // count.)
    assert_eq!(bf16_few.supports(Kernel::Gemm), !bf16_units && !avx2_only);
    if avx2_only {
        assert_eq!(bf16_few.kernel_for(F32_GEMV_MAX_ROWS + 1), Kernel::GemvAvx2);
        assert!(bf16_few.supports(Kernel::GemvPortable));
    }
    assert_eq!(bf16_layer.kernel_for(many) == direct, !bf16_units);
    assert_eq!(egopat3d_kernels::linear::bf16_units().is_some(), bf16_units);
    let packed = Linear::bf16_packed("p", &w, None, 64, 48).expect("valid");
    assert!(!packed.supports(Kernel::Gemm));
    if !bf16_units {
        assert_eq!(bf16_layer.kernel_for(many), direct);
        assert_eq!(
            packed.kernel_for(many),
            if cpu_flag("avx512f") {
                Kernel::GemvAvx512
            } else {
                Kernel::GemvPortable
            }
        );
    }
    assert!(!f32_layer.supports(Kernel::Amx));
    // The chosen kernel gives the reference result: 64 * 0.5 * 1 = 32 per output.
    let x = vec![1.0f32; BF16_AMX_MIN_ROWS * 64];
    let mut out = vec![0.0f32; BF16_AMX_MIN_ROWS * 48];
    bf16_layer.forward(&x, BF16_AMX_MIN_ROWS, &mut out, Epilogue::None);
    assert!(out.iter().all(|&v| v == 32.0), "{out:?}");
}

/// Whether a layer in VNNI blocks claims the f32-only AVX2 GEMV.
fn packed_supports_avx2(w: &[f32]) -> bool {
    let packed = Linear::bf16_packed("p", w, None, 64, 48).expect("valid");
    packed.supports(Kernel::GemvAvx2)
}

#[test]
fn bad_weights_are_errors() {
    let w = vec![0.1f32; 6];
    let new = |w: &[f32], b: Option<&[f32]>, precision| {
        Linear::new("fc", w.to_vec(), b, [2, 3], precision, Rows::Few)
    };
    match new(&w[..5], None, Precision::F32) {
        Err(KernelError::WeightSize {
            what,
            got: 5,
            expected: 6,
            ..
        }) => assert_eq!(what, "fc.weight"),
        other => panic!("wrong weight length accepted: {other:?}"),
    }
    match new(&w, Some(&[0.0; 2]), Precision::Bf16) {
        Err(KernelError::WeightSize { what, .. }) => assert_eq!(what, "fc.bias"),
        other => panic!("wrong bias length accepted: {other:?}"),
    }
    let mut nan = w.clone();
    nan[4] = f32::NAN;
    match new(&nan, None, Precision::Bf16) {
        Err(KernelError::NonFinite { what, index: 4 }) => assert_eq!(what, "fc.weight"),
        other => panic!("NaN weight accepted: {other:?}"),
    }
    match new(&w, Some(&[0.0, f32::INFINITY, 0.0]), Precision::F32) {
        Err(KernelError::NonFinite { what, index: 1 }) => assert_eq!(what, "fc.bias"),
        other => panic!("infinite bias accepted: {other:?}"),
    }
}

#[test]
fn a_bf16_layer_hands_the_next_its_rows_with_the_bits_of_the_f32_round_trip() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    // ConvNeXt's pointwise pair in miniature, and a hidden width off the K step (the next
    // layer's rows padded past it).
    for (c, hidden) in [(40, 96), (24, 50)] {
        let w1 = random(&mut rng, c * hidden);
        let b1 = random(&mut rng, hidden);
        let w2 = random(&mut rng, hidden * c);
        let b2 = random(&mut rng, c);
        let first = layer(&w1, Some(&b1), c, hidden, Precision::Bf16, Rows::Many);
        let second = layer(&w2, Some(&b2), hidden, c, Precision::Bf16, Rows::Many);
        let bf16_units = cpu_flag("avx512_bf16") || (cpu_flag("amx_tile") && cpu_flag("amx_bf16"));
        assert_eq!(
            first.chains_bf16(&second, 50),
            bf16_units && cpu_flag("avx512f")
        );
        assert!(!first.chains_bf16(&second, BF16_AMX_MIN_ROWS - 1));
        assert!(!first.chains_bf16(&first, 50) || c == hidden);
        let f32_layer = layer(&w2, Some(&b2), hidden, c, Precision::F32, Rows::Many);
        assert!(!first.chains_bf16(&f32_layer, 50));
        if !first.chains_bf16(&second, 50) {
            continue;
        }
        let mut rows = egopat3d_kernels::linear::Bf16Rows::default();
        // Twice through the same rows: their padding stays zero across calls.
        for m in [50, 37, 50] {
            let x = random(&mut rng, m * c);
            let residual = random(&mut rng, m * c);
            let mut hidden_f32 = vec![0.0; m * hidden];
            first.forward(&x, m, &mut hidden_f32, Epilogue::Gelu);
            let mut want = residual.clone();
            second.forward(&hidden_f32, m, &mut want, Epilogue::Accumulate);
            first.forward_into_bf16(&x, m, Epilogue::Gelu, &second, &mut rows);
            let mut got = residual.clone();
            second.forward_bf16(&rows, m, &mut got, Epilogue::Accumulate);
            assert_eq!(got, want, "c {c} hidden {hidden} m {m}");
        }
    }
}
