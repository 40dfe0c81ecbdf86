//! This machine's limits, measured rather than assumed: the f32 FMA peak (independent FMA chains
//! in registers on every thread), the bf16 dot-product peak where the CPU has AVX512-BF16 (the
//! same chains of `vdpbf16ps`), the rate of one large f32 GEMM (the `gemm` crate the kernels
//! use) and the memory bandwidth (a parallel read and a STREAM triad over arrays far larger than
//! the caches; lengths a multiple of 16). The benches divide their figures by these.

use std::time::Instant;

use rayon::prelude::*;

/// Independent accumulator chains per thread: enough to cover the FMA latency on both units.
const CHAINS: usize = 12;

/// Values per bandwidth array (3 x 128 MiB for the triad).
const STREAM_VALUES: usize = 32 << 20;

/// What one [`measure`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    /// Threads used (rayon's pool).
    pub threads: usize,
    /// The vector instructions of the FMA measurement ("AVX-512", "AVX2+FMA", "portable").
    pub isa: &'static str,
    /// f32 FLOP/s of register-resident FMAs on every thread.
    pub fma_flops: f64,
    /// FLOP/s of register-resident AVX512-BF16 `vdpbf16ps` (bf16 pairs into f32) on every
    /// thread, where the CPU has it.
    pub bf16_flops: Option<f64>,
    /// f32 FLOP/s of a `gemm_size`-cubed GEMM on every thread.
    pub gemm_flops: f64,
    /// M = N = K of that GEMM.
    pub gemm_size: usize,
    /// Bytes/s read by a parallel sum.
    pub read_bandwidth: f64,
    /// Bytes/s of the triad `a = b + s c` (three arrays counted, as STREAM does).
    pub triad_bandwidth: f64,
}

impl Limits {
    /// One line for the benches' output.
    pub fn describe(&self) -> String {
        let bf16 = self.bf16_flops.map_or(String::new(), |f| {
            format!(", bf16 dot peak {:.1} GFLOP/s (AVX512-BF16)", f / 1e9)
        });
        format!(
            "measured on {} threads: f32 FMA peak {:.1} GFLOP/s ({}){bf16}, f32 GEMM {n}^3 {:.1} \
             GFLOP/s, memory read {:.1} GB/s, triad {:.1} GB/s",
            self.threads,
            self.fma_flops / 1e9,
            self.isa,
            self.gemm_flops / 1e9,
            self.read_bandwidth / 1e9,
            self.triad_bandwidth / 1e9,
            n = self.gemm_size,
        )
    }
}

/// Measures every limit (about a second; allocates 384 MiB for the bandwidth and frees it).
pub fn measure() -> Limits {
    measure_with(50_000_000, 1536, STREAM_VALUES)
}

/// [`measure`] with `iterations` FMA rounds, an `n`-cubed GEMM and `values`-value arrays.
fn measure_with(iterations: usize, gemm_size: usize, values: usize) -> Limits {
    let (isa, fma_flops) = fma_peak(iterations);
    let bf16_flops = bf16_isa().then(|| bf16_peak(iterations));
    let (read_bandwidth, triad_bandwidth) = bandwidth(values);
    Limits {
        threads: rayon::current_num_threads(),
        isa,
        fma_flops,
        bf16_flops,
        gemm_flops: gemm_rate(gemm_size),
        gemm_size,
        read_bandwidth,
        triad_bandwidth,
    }
}

/// Best of `tries` timings of `run`, seconds.
fn best_of(tries: usize, mut run: impl FnMut()) -> f64 {
    (0..tries)
        .map(|_| {
            let t = Instant::now();
            run();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// FMAs on every thread at once: (isa, FLOP/s).
fn fma_peak(iterations: usize) -> (&'static str, f64) {
    let (isa, lanes) = fma_isa();
    let seconds = chains_seconds(|start| fma_chains(iterations, 0.999_9 + start));
    let flops = (rayon::current_num_threads() * iterations * CHAINS * lanes * 2) as f64;
    (isa, flops / seconds)
}

/// `vdpbf16ps` on every thread at once, FLOP/s (32 products and 32 sums an instruction).
fn bf16_peak(iterations: usize) -> f64 {
    let seconds = chains_seconds(|start| bf16_chains(iterations, 1.0 + start));
    (rayon::current_num_threads() * iterations * CHAINS * 64) as f64 / seconds
}

/// Best of three timings of `chains` run on every thread at once (each from its own start
/// value); their sums are used, so the chains cannot be optimised away.
fn chains_seconds(chains: impl Fn(f32) -> f32 + Sync) -> f64 {
    let mut sink = 0f32;
    let seconds = best_of(3, || {
        sink += rayon::broadcast(|ctx| chains(ctx.index() as f32 * 1e-9))
            .iter()
            .sum::<f32>();
    });
    assert!(sink.is_finite(), "the peak chains diverged");
    seconds
}

/// Whether the CPU runs [`bf16_chains`] (AVX-512 F and AVX512-BF16).
fn bf16_isa() -> bool {
    crate::linear::has_avx512_bf16()
}

/// `iterations` rounds of [`CHAINS`] independent `r += 0.5 * 2^-10 + 0.5 * 2^-10` in bf16 pairs
/// on 16 f32 lanes each, from `start`; returns their sum (`CHAINS * 16 * (start + iterations /
/// 1024)`, exact while it stays below 2^13). The caller checked [`bf16_isa`].
fn bf16_chains(iterations: usize, start: f32) -> f32 {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: the caller checked AVX-512 F and AVX512-BF16.
        unsafe { x86::chains_bf16(iterations, start) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = iterations;
        start
    }
}

/// The instruction set [`fma_chains`] runs and its f32 lanes.
fn fma_isa() -> (&'static str, usize) {
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx512f") {
            return ("AVX-512", 16);
        }
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            return ("AVX2+FMA", 8);
        }
    }
    ("portable", 1)
}

/// `iterations` rounds of [`CHAINS`] independent FMAs `r = r a + b`; returns their sum.
fn fma_chains(iterations: usize, a: f32) -> f32 {
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx512f") {
            // SAFETY: AVX-512 F was detected just above.
            return unsafe { x86::chains_avx512(iterations, a) };
        }
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            // SAFETY: AVX2 and FMA were detected just above.
            return unsafe { x86::chains_avx2(iterations, a) };
        }
    }
    let mut acc = [a; CHAINS];
    for _ in 0..iterations {
        for r in &mut acc {
            *r = r.mul_add(a, 1e-6);
        }
    }
    acc.iter().sum()
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::CHAINS;

    /// [`super::fma_chains`] on 8-lane AVX2 FMAs.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn chains_avx2(iterations: usize, a: f32) -> f32 {
        let (va, vb) = (_mm256_set1_ps(a), _mm256_set1_ps(1e-6));
        let mut acc = [va; CHAINS];
        for _ in 0..iterations {
            for r in &mut acc {
                *r = _mm256_fmadd_ps(*r, va, vb);
            }
        }
        let mut sum = _mm256_setzero_ps();
        for r in acc {
            sum = _mm256_add_ps(sum, r);
        }
        let mut lanes = [0f32; 8];
        // SAFETY: `lanes` holds the 8 values stored.
        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), sum) };
        lanes.iter().sum()
    }

    /// [`super::bf16_chains`] on `vdpbf16ps`.
    #[target_feature(enable = "avx512f,avx512bf16")]
    pub(super) fn chains_bf16(iterations: usize, start: f32) -> f32 {
        let x = _mm512_cvtne2ps_pbh(_mm512_set1_ps(0.5), _mm512_set1_ps(0.5));
        let y = _mm512_cvtne2ps_pbh(_mm512_set1_ps(1.0 / 1024.0), _mm512_set1_ps(1.0 / 1024.0));
        chains_512(_mm512_set1_ps(start), iterations, |r| {
            _mm512_dpbf16_ps(r, x, y)
        })
    }

    /// [`super::fma_chains`] on 16-lane AVX-512 FMAs.
    #[target_feature(enable = "avx512f")]
    pub(super) fn chains_avx512(iterations: usize, a: f32) -> f32 {
        let (va, vb) = (_mm512_set1_ps(a), _mm512_set1_ps(1e-6));
        chains_512(va, iterations, |r| _mm512_fmadd_ps(r, va, vb))
    }

    /// `iterations` rounds of `step` on [`CHAINS`] independent registers from `start`; the sum of
    /// all their lanes.
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn chains_512(start: __m512, iterations: usize, step: impl Fn(__m512) -> __m512) -> f32 {
        let mut acc = [start; CHAINS];
        for _ in 0..iterations {
            for r in &mut acc {
                *r = step(*r);
            }
        }
        let mut sum = _mm512_setzero_ps();
        for r in acc {
            sum = _mm512_add_ps(sum, r);
        }
        _mm512_reduce_add_ps(sum)
    }
}

/// FLOP/s of an `n`-cubed f32 GEMM on rayon's threads (best of three).
fn gemm_rate(n: usize) -> f64 {
    let a: Vec<f32> = (0..n * n).map(|i| (i % 7) as f32 * 0.1).collect();
    let b: Vec<f32> = (0..n * n).map(|i| (i % 5) as f32 * 0.1).collect();
    let mut c = vec![0f32; n * n];
    let mut run = || {
        crate::matmul::matmul(
            &mut c,
            n,
            [n, n, n],
            (&a, n, 1),
            (&b, n, 1),
            false,
            gemm::Parallelism::Rayon(0),
        )
    };
    run();
    2.0 * (n * n * n) as f64 / best_of(3, run)
}

/// (read, triad) bytes/s over `values`-value arrays on rayon's threads (best of three).
fn bandwidth(values: usize) -> (f64, f64) {
    let chunk = 1 << 16;
    let b = vec![1f32; values];
    let c = vec![2f32; values];
    let mut a = vec![0f32; values];
    let bytes = (values * std::mem::size_of::<f32>()) as f64;
    let mut total = 0f64;
    let read = best_of(3, || {
        total += b
            .par_chunks(chunk)
            .map(|x| {
                // Sixteen partial sums, so the adds vectorise instead of waiting on each other.
                let mut lanes = [0f32; 16];
                for v in x.chunks_exact(16) {
                    lanes.iter_mut().zip(v).for_each(|(s, v)| *s += v);
                }
                lanes.iter().sum::<f32>() as f64
            })
            .sum::<f64>();
    });
    assert!(total > 0.0, "the read pass summed nothing");
    let triad = best_of(3, || {
        a.par_chunks_mut(chunk)
            .zip(b.par_chunks(chunk))
            .zip(c.par_chunks(chunk))
            .for_each(|((a, b), c)| {
                for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
                    *a = b + 3.0 * c;
                }
            });
    });
    assert_eq!(a[values - 1], 7.0, "the triad did not run");
    (bytes / read, 3.0 * bytes / triad)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The FMA chains compute what their scalar recurrence does (so the timed loop is the work
    /// counted), and every measurement gives a positive, finite rate.
    #[test]
    fn chains_match_the_scalar_recurrence_and_rates_are_positive() {
        let (a, n) = (0.999f32, 1000);
        let mut r = a as f64;
        for _ in 0..n {
            r = r * a as f64 + 1e-6;
        }
        let (_, lanes) = fma_isa();
        let expected = r * (CHAINS * lanes) as f64;
        let got = fma_chains(n, a) as f64;
        assert!(
            (got - expected).abs() < 1e-3 * expected,
            "{got} vs {expected}"
        );
        let limits = measure_with(20_000, 96, 1 << 20);
        for (name, v) in [
            ("fma", limits.fma_flops),
            ("gemm", limits.gemm_flops),
            ("read", limits.read_bandwidth),
            ("triad", limits.triad_bandwidth),
        ] {
            assert!(v.is_finite() && v > 0.0, "{name}: {v}");
        }
        assert!(limits.describe().contains(limits.isa));
        // The bf16 chains add 2 x 0.5 x 2^-10 per round to every lane, where the CPU has them.
        assert_eq!(limits.bf16_flops.is_some(), bf16_isa());
        if let Some(flops) = limits.bf16_flops {
            assert!(flops.is_finite() && flops > 0.0, "bf16: {flops}");
            assert_eq!(
                bf16_chains(n, 1.0),
                (CHAINS * 16) as f32 * (1.0 + n as f32 / 1024.0)
            );
            assert!(limits.describe().contains("bf16 dot peak"));
        }
    }
}
