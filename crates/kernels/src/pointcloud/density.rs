//! The inverse Gaussian kernel density of every point of a level, as the reference's
//! `compute_density` followed by `1 / density`:
//! `1 / (mean_j exp(-|p_i - p_j|^2 / (2 h^2)) / (2.5 h))`, the point itself included.
//!
//! N x N work: rows are split over threads, and each task walks all points 16 at a time for four
//! rows at once (the four rows' coordinates and sums stay in registers, each loaded point serves
//! four rows), with a vectorised exp (Cephes' polynomial, within 2 ulp of libm); on CPUs with AVX2
//! and FMA but no AVX-512, the same 8 points at a time.

use rayon::prelude::*;

use super::{planes, points};
use crate::KernelError;

/// Rows per rayon task.
const TASK_ROWS: usize = 64;

/// Writes the inverse density of each point of `xyz` ([N, 3] row-major) for bandwidth `h`.
pub fn inverse_density(xyz: &[f32], bandwidth: f32, out: &mut [f32]) -> Result<(), KernelError> {
    let n = points("kernel density", xyz)?;
    if out.len() != n || n == 0 || !(bandwidth > 0.0 && bandwidth.is_finite()) {
        return Err(KernelError::InputShape {
            what: "kernel density".into(),
            detail: format!(
                "{n} points, {} outputs, bandwidth {bandwidth}: need one output per point, at \
                 least one point and a positive bandwidth",
                out.len()
            ),
        });
    }
    let planes = planes(xyz);
    let scale = -1.0 / (2.0 * bandwidth * bandwidth);
    // 1 / (sum / n / (2.5 h)) = n 2.5 h / sum.
    let numerator = n as f32 * 2.5 * bandwidth;
    out.par_chunks_mut(TASK_ROWS)
        .enumerate()
        .for_each(|(task, rows)| {
            let first = task * TASK_ROWS;
            sums(&planes, first, scale, rows);
            rows.iter_mut().for_each(|s| *s = numerator / *s);
        });
    Ok(())
}

/// `out[r] = sum_j exp(scale |p_{first + r} - p_j|^2)`.
fn sums(planes: &[Vec<f32>; 3], first: usize, scale: f32, out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU supports AVX-512F (checked just above).
        unsafe { avx512::sums(planes, first, scale, out) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        unsafe { avx2::sums(planes, first, scale, out) };
        return;
    }
    portable(planes, first, scale, out);
}

/// [`sums`] in plain Rust (libm's exp).
fn portable(planes: &[Vec<f32>; 3], first: usize, scale: f32, out: &mut [f32]) {
    for (r, sum) in out.iter_mut().enumerate() {
        *sum = row_sum(planes, first + r, 0, scale);
    }
}

/// `sum_{j >= from} exp(scale |p_i - p_j|^2)` in plain Rust.
fn row_sum(planes: &[Vec<f32>; 3], i: usize, from: usize, scale: f32) -> f32 {
    (from..planes[0].len())
        .map(|j| {
            let d = [0, 1, 2].map(|a| planes[a][j] - planes[a][i]);
            (scale * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2])).exp()
        })
        .sum()
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! Four rows x 8 points per step; the last n mod 8 points of each row in plain Rust.

    use core::arch::x86_64::*;

    /// Rows walked together.
    const ROWS: usize = 4;

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn sums(planes: &[Vec<f32>; 3], first: usize, scale: f32, out: &mut [f32]) {
        let n = planes[0].len();
        let full = n - n % 8;
        let vscale = _mm256_set1_ps(scale);
        let [xs, ys, zs] = [planes[0].as_ptr(), planes[1].as_ptr(), planes[2].as_ptr()];
        for (block, chunk) in out.chunks_mut(ROWS).enumerate() {
            // Rows past the chunk's end repeat its last row (computed, not written).
            let mut rows = [0usize; ROWS];
            let mut centre = [[_mm256_setzero_ps(); 3]; ROWS];
            for r in 0..ROWS {
                rows[r] = first + block * ROWS + r.min(chunk.len() - 1);
                for a in 0..3 {
                    centre[r][a] = _mm256_set1_ps(planes[a][rows[r]]);
                }
            }
            let mut acc = [_mm256_setzero_ps(); ROWS];
            let mut start = 0;
            // No closures in this loop: they would not inherit AVX2 and could not inline.
            while start < full {
                // SAFETY: start + 8 <= full <= n, the planes' length.
                let (px, py, pz) = unsafe {
                    (
                        _mm256_loadu_ps(xs.add(start)),
                        _mm256_loadu_ps(ys.add(start)),
                        _mm256_loadu_ps(zs.add(start)),
                    )
                };
                for r in 0..ROWS {
                    let dx = _mm256_sub_ps(px, centre[r][0]);
                    let dy = _mm256_sub_ps(py, centre[r][1]);
                    let dz = _mm256_sub_ps(pz, centre[r][2]);
                    let d = _mm256_add_ps(
                        _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
                        _mm256_mul_ps(dz, dz),
                    );
                    acc[r] = _mm256_add_ps(acc[r], exp(_mm256_mul_ps(d, vscale)));
                }
                start += 8;
            }
            for (r, sum) in chunk.iter_mut().enumerate() {
                let mut lanes = [0f32; 8];
                // SAFETY: `lanes` holds 8 floats.
                unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), acc[r]) };
                *sum = lanes.iter().sum::<f32>() + super::row_sum(planes, rows[r], full, scale);
            }
        }
    }

    /// exp(x) for x <= 0 (Cephes expf: x = n ln 2 + r, |r| <= ln 2 / 2, a degree-6 polynomial,
    /// times 2^n built in the exponent bits); x is clamped at -87.3, where exp is 1e-38: nothing
    /// beside the point's own term 1 of its sum.
    #[target_feature(enable = "avx2,fma")]
    fn exp(x: __m256) -> __m256 {
        let x = _mm256_max_ps(x, _mm256_set1_ps(-87.3));
        let n = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
            _mm256_mul_ps(x, _mm256_set1_ps(std::f32::consts::LOG2_E)),
        );
        let r = _mm256_fnmadd_ps(n, _mm256_set1_ps(0.693_359_4), x);
        let r = _mm256_fnmadd_ps(n, _mm256_set1_ps(-2.121_944_4e-4), r);
        let p = _mm256_set1_ps(1.987_569_1e-4);
        let p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.398_2e-3));
        let p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(8.333_452e-3));
        let p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(4.166_579_6e-2));
        let p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(0.166_666_65));
        let p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(0.5));
        let r2 = _mm256_mul_ps(r, r);
        let y = _mm256_add_ps(_mm256_fmadd_ps(p, r2, r), _mm256_set1_ps(1.0));
        let biased = _mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127));
        _mm256_mul_ps(y, _mm256_castsi256_ps(_mm256_slli_epi32::<23>(biased)))
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! Four rows x 16 points per step.

    use crate::lanes::mask;
    use core::arch::x86_64::*;

    /// Rows walked together.
    const ROWS: usize = 4;

    #[target_feature(enable = "avx512f")]
    pub(super) fn sums(planes: &[Vec<f32>; 3], first: usize, scale: f32, out: &mut [f32]) {
        let n = planes[0].len();
        let scale = _mm512_set1_ps(scale);
        let [xs, ys, zs] = [planes[0].as_ptr(), planes[1].as_ptr(), planes[2].as_ptr()];
        for (block, chunk) in out.chunks_mut(ROWS).enumerate() {
            // Rows past the chunk's end repeat its last row (computed, not written).
            let mut centre = [[_mm512_setzero_ps(); 3]; ROWS];
            for (r, c) in centre.iter_mut().enumerate() {
                let i = first + block * ROWS + r.min(chunk.len() - 1);
                *c = [
                    _mm512_set1_ps(planes[0][i]),
                    _mm512_set1_ps(planes[1][i]),
                    _mm512_set1_ps(planes[2][i]),
                ];
            }
            let mut acc = [_mm512_setzero_ps(); ROWS];
            // No closures in this loop: they would not inherit AVX-512 and could not inline.
            for start in (0..n).step_by(16) {
                let m = mask(n - start);
                // SAFETY: the loads are masked to the lanes below n.
                let (px, py, pz) = unsafe {
                    (
                        _mm512_maskz_loadu_ps(m, xs.add(start)),
                        _mm512_maskz_loadu_ps(m, ys.add(start)),
                        _mm512_maskz_loadu_ps(m, zs.add(start)),
                    )
                };
                for r in 0..ROWS {
                    let dx = _mm512_sub_ps(px, centre[r][0]);
                    let dy = _mm512_sub_ps(py, centre[r][1]);
                    let dz = _mm512_sub_ps(pz, centre[r][2]);
                    let d = _mm512_add_ps(
                        _mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)),
                        _mm512_mul_ps(dz, dz),
                    );
                    acc[r] = _mm512_mask_add_ps(acc[r], m, acc[r], exp(_mm512_mul_ps(d, scale)));
                }
            }
            for (sum, acc) in chunk.iter_mut().zip(acc) {
                *sum = _mm512_reduce_add_ps(acc);
            }
        }
    }

    /// exp(x) for x <= 0 (Cephes expf: x = n ln 2 + r, |r| <= ln 2 / 2, a degree-6 polynomial,
    /// times 2^n); below -87.3 the result is 0 or subnormal, as libm's.
    #[target_feature(enable = "avx512f")]
    fn exp(x: __m512) -> __m512 {
        let x = _mm512_max_ps(x, _mm512_set1_ps(-103.0));
        let n = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
            _mm512_mul_ps(x, _mm512_set1_ps(std::f32::consts::LOG2_E)),
        );
        let r = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693_359_4), x);
        let r = _mm512_fnmadd_ps(n, _mm512_set1_ps(-2.121_944_4e-4), r);
        let p = _mm512_set1_ps(1.987_569_1e-4);
        let p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.398_2e-3));
        let p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(8.333_452e-3));
        let p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(4.166_579_6e-2));
        let p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(0.166_666_65));
        let p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(0.5));
        let r2 = _mm512_mul_ps(r, r);
        let y = _mm512_add_ps(_mm512_fmadd_ps(p, r2, r), _mm512_set1_ps(1.0));
        _mm512_scalef_ps(y, n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(xyz: &[f32], h: f64) -> Vec<f64> {
        let n = xyz.len() / 3;
        (0..n)
            .map(|i| {
                let mean = (0..n)
                    .map(|j| {
                        let d2: f64 = (0..3)
                            .map(|a| f64::from(xyz[3 * i + a] - xyz[3 * j + a]).powi(2))
                            .sum();
                        (-d2 / (2.0 * h * h)).exp() / (2.5 * h)
                    })
                    .sum::<f64>()
                    / n as f64;
                1.0 / mean
            })
            .collect()
    }

    #[test]
    fn matches_the_f64_formula_at_every_tail_and_bandwidth() {
        let mut state = 7u64;
        for (n, h) in [
            (1, 0.1),
            (3, 0.1),
            (17, 0.2),
            (200, 0.1),
            (333, 0.4),
            (1000, 0.05),
        ] {
            let xyz: Vec<f32> = (0..3 * n)
                .map(|_| {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                    (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5
                })
                .collect();
            let mut out = vec![0.0; n];
            inverse_density(&xyz, h as f32, &mut out).unwrap();
            for (i, (&ours, theirs)) in out.iter().zip(reference(&xyz, h)).enumerate() {
                let rel = (f64::from(ours) - theirs).abs() / theirs;
                assert!(
                    rel < 2e-5,
                    "n = {n}, h = {h}, point {i}: {ours} vs {theirs}"
                );
            }
        }
    }

    #[test]
    fn the_vector_paths_equal_the_plain_one_to_rounding() {
        let n = 203;
        let xyz: Vec<f32> = (0..3 * n)
            .map(|i| ((i * 37 % 101) as f32 / 101.0) - 0.5)
            .collect();
        let planes = planes(&xyz);
        let scale = -1.0 / (2.0 * 0.1 * 0.1);
        let (mut fast, mut plain) = (vec![0.0; 9], vec![0.0; 9]);
        sums(&planes, 194, scale, &mut fast);
        portable(&planes, 194, scale, &mut plain);
        for (a, b) in fast.iter().zip(&plain) {
            assert!((a - b).abs() <= 1e-5 * b, "{a} vs {b}");
        }
    }

    #[test]
    fn far_apart_points_have_the_inverse_of_their_own_kernel() {
        // exp underflows to 0 between the two points: each sees only itself, density 1 / (2 2.5 h).
        let xyz = [0.0, 0.0, 0.0, 100.0, 0.0, 0.0];
        let mut out = [0.0; 2];
        inverse_density(&xyz, 0.1, &mut out).unwrap();
        for v in out {
            assert!((v - 0.5).abs() < 1e-6, "{v}");
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(inverse_density(&[0.0; 3], 0.0, &mut [0.0]).is_err());
        assert!(inverse_density(&[0.0; 3], 0.1, &mut [0.0; 2]).is_err());
        assert!(inverse_density(&[], 0.1, &mut []).is_err());
    }
}
