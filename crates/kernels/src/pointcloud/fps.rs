//! Farthest point sampling as the reference's `farthest_point_sample`: start at index 0, keep
//! each point's squared distance to the nearest chosen one (`(dx^2 + dy^2) + dz^2`, as torch sums
//! it), and take the first index of the maximum. The scan is sequential over the samples; each
//! pass is one sweep of the points with the running maximum and its index in registers.

use super::{planes, points};
use crate::KernelError;

/// The reference's initial distance (`torch.ones(B, N) * 1e10`).
const FAR: f32 = 1e10;

/// Writes the indices of `out.len()` farthest points of `xyz` ([N, 3] row-major), the first
/// being point 0. With more samples than points the choice repeats as the reference's does.
pub fn farthest_point_sample(xyz: &[f32], out: &mut [u32]) -> Result<(), KernelError> {
    let n = points("farthest point sampling", xyz)?;
    if n == 0 {
        return Err(KernelError::InputShape {
            what: "farthest point sampling".into(),
            detail: "no points to sample from".into(),
        });
    }
    let planes = planes(xyz);
    let mut distance = vec![FAR; n];
    let mut farthest = 0usize;
    for slot in out.iter_mut() {
        *slot = farthest as u32;
        let centre = [0, 1, 2].map(|axis| planes[axis][farthest]);
        farthest = sweep(&planes, centre, &mut distance);
    }
    Ok(())
}

/// Lowers every point's distance to `centre` and returns the first index of the new maximum.
fn sweep(planes: &[Vec<f32>; 3], centre: [f32; 3], distance: &mut [f32]) -> usize {
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU supports AVX-512F (checked just above).
        return unsafe { avx512::sweep(planes, centre, distance) };
    }
    let mut best = (f32::NEG_INFINITY, 0);
    for j in 0..distance.len() {
        let d = squared(
            planes[0][j] - centre[0],
            planes[1][j] - centre[1],
            planes[2][j] - centre[2],
        );
        if d < distance[j] {
            distance[j] = d;
        }
        if distance[j] > best.0 {
            best = (distance[j], j);
        }
    }
    best.1
}

/// `(dx^2 + dy^2) + dz^2` without fused multiply-adds, as torch's sum over the last axis.
fn squared(dx: f32, dy: f32, dz: f32) -> f32 {
    dx * dx + dy * dy + dz * dz
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! The AVX-512 sweep: 16 points per step, per-lane running maximum and index.

    use crate::lanes::mask;
    use core::arch::x86_64::*;

    #[target_feature(enable = "avx512f")]
    pub(super) fn sweep(planes: &[Vec<f32>; 3], centre: [f32; 3], distance: &mut [f32]) -> usize {
        let n = distance.len();
        let (cx, cy, cz) = (
            _mm512_set1_ps(centre[0]),
            _mm512_set1_ps(centre[1]),
            _mm512_set1_ps(centre[2]),
        );
        let mut best = _mm512_set1_ps(f32::NEG_INFINITY);
        let mut best_index = _mm512_setzero_si512();
        let mut index = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let step = _mm512_set1_epi32(16);
        for start in (0..n).step_by(16) {
            let m = mask(n - start);
            // SAFETY: every access is masked to the lanes below n.
            // No closures in this loop: they would not inherit AVX-512 and could not inline.
            unsafe {
                let dx = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, planes[0].as_ptr().add(start)), cx);
                let dy = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, planes[1].as_ptr().add(start)), cy);
                let dz = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, planes[2].as_ptr().add(start)), cz);
                let d = _mm512_add_ps(
                    _mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)),
                    _mm512_mul_ps(dz, dz),
                );
                let old = _mm512_maskz_loadu_ps(m, distance.as_ptr().add(start));
                let new = _mm512_min_ps(d, old);
                _mm512_mask_storeu_ps(distance.as_mut_ptr().add(start), m, new);
                let greater = _mm512_mask_cmp_ps_mask::<_CMP_GT_OQ>(m, new, best);
                best = _mm512_mask_blend_ps(greater, best, new);
                best_index = _mm512_mask_blend_epi32(greater, best_index, index);
            }
            index = _mm512_add_epi32(index, step);
        }
        let top = _mm512_reduce_max_ps(best);
        let at_top = _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(best, _mm512_set1_ps(top));
        _mm512_mask_reduce_min_epi32(at_top, best_index) as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference loop in f64 (exact for these inputs' comparisons up to f32 rounding).
    fn reference(xyz: &[f32], count: usize) -> Vec<u32> {
        let n = xyz.len() / 3;
        let mut distance = vec![1e10f32; n];
        let mut out = Vec::new();
        let mut farthest = 0;
        for _ in 0..count {
            out.push(farthest as u32);
            let c = &xyz[3 * farthest..3 * farthest + 3];
            let mut best = (f32::NEG_INFINITY, 0);
            for j in 0..n {
                let p = &xyz[3 * j..3 * j + 3];
                let d = squared(p[0] - c[0], p[1] - c[1], p[2] - c[2]);
                distance[j] = distance[j].min(d);
                if distance[j] > best.0 {
                    best = (distance[j], j);
                }
            }
            farthest = best.1;
        }
        out
    }

    fn cloud(n: usize, seed: u64) -> Vec<f32> {
        crate::test_values::uniform(3 * n, seed)
    }

    #[test]
    fn samples_as_the_reference_loop_at_any_tail_length() {
        for (n, count) in [(1, 3), (5, 5), (17, 8), (100, 31), (1000, 64)] {
            let xyz = cloud(n, n as u64);
            let mut out = vec![0; count];
            farthest_point_sample(&xyz, &mut out).unwrap();
            assert_eq!(out, reference(&xyz, count), "n = {n}");
            assert_eq!(out[0], 0);
        }
    }

    #[test]
    fn ties_take_the_first_index_and_duplicates_are_not_chosen_twice() {
        // Points 1 and 3 are equally far from point 0; the first wins.
        let xyz = [
            0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.5, 0.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0,
        ];
        let mut out = [0; 3];
        farthest_point_sample(&xyz, &mut out).unwrap();
        assert_eq!(out, [0, 1, 3]);
    }

    #[test]
    fn bad_shapes_are_errors() {
        assert!(farthest_point_sample(&[0.0; 4], &mut [0; 1]).is_err());
        assert!(farthest_point_sample(&[], &mut [0; 1]).is_err());
    }
}
