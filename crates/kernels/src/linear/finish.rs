//! The output pass of the kernels that do not fuse it into their tiles (`gemm`, the GEMV and
//! bf16 kernels, the direct kernel after GELU): bias, ReLU / clamp, then the [`Fused`] residual
//! and PReLU, in one sweep over each row (AVX-512 where present; GELU and other CPUs take the
//! plain loops).

use super::{Epilogue, Fused, activate_inplace};

/// `rows` (`[r, n]`, the output's rows from `first`) `= prelu(epilogue(rows + bias) + residual)`.
pub(super) fn rows(
    rows: &mut [f32],
    n: usize,
    first: usize,
    bias: Option<&[f32]>,
    epilogue: Epilogue,
    fused: Fused,
) {
    #[cfg(target_arch = "x86_64")]
    if epilogue != Epilogue::Gelu && super::cpu::has_avx512() {
        // SAFETY: AVX-512F is present; the lengths are the caller's (bias `n`, residual the whole
        // output, slopes `n`), checked by `Linear::forward_fused_with`.
        unsafe { avx512::rows(rows, n, first, bias, epilogue, fused) };
        return;
    }
    if let Some(b) = bias {
        for row in rows.chunks_exact_mut(n) {
            row.iter_mut().zip(b).for_each(|(y, b)| *y += b);
        }
    }
    activate_inplace(rows, epilogue);
    fused.apply(rows, first, n);
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! The pass, 16 values a step.

    use super::{Epilogue, Fused};
    use core::arch::x86_64::*;

    /// [`super::rows`] on AVX-512 for every epilogue but GELU.
    ///
    /// # Safety
    /// AVX-512F must be available; `bias` and `fused.prelu` hold `n` values, `fused.residual`
    /// the output's rows up to `first + rows.len() / n`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn rows(
        rows: &mut [f32],
        n: usize,
        first: usize,
        bias: Option<&[f32]>,
        epilogue: Epilogue,
        fused: Fused,
    ) {
        let clamp = match epilogue {
            Epilogue::Relu => Some((0.0, f32::INFINITY)),
            Epilogue::Clamp { min, max } => Some((min, max)),
            _ => None,
        };
        let (lo, hi) = clamp.unwrap_or((f32::NEG_INFINITY, f32::INFINITY));
        let (lo, hi) = (_mm512_set1_ps(lo), _mm512_set1_ps(hi));
        let zero = _mm512_setzero_ps();
        for (r, row) in rows.chunks_exact_mut(n).enumerate() {
            let residual = fused
                .residual
                .map(|res| &res[(first + r) * n..(first + r + 1) * n]);
            for j in (0..n).step_by(16) {
                let mask = crate::lanes::mask(n - j);
                // SAFETY (all loads and stores): masked to the `left` values from `j` of this row,
                // the bias, the residual row and the slopes, each `n` long.
                unsafe {
                    let at = row.as_mut_ptr().add(j);
                    let mut v = _mm512_maskz_loadu_ps(mask, at);
                    if let Some(b) = bias {
                        v = _mm512_add_ps(v, _mm512_maskz_loadu_ps(mask, b.as_ptr().add(j)));
                    }
                    if clamp.is_some() {
                        // The value second: NaN stays NaN.
                        v = _mm512_min_ps(hi, _mm512_max_ps(lo, v));
                    }
                    if let Some(res) = residual {
                        v = _mm512_add_ps(v, _mm512_maskz_loadu_ps(mask, res.as_ptr().add(j)));
                    }
                    if let Some(alpha) = fused.prelu {
                        let a = _mm512_maskz_loadu_ps(mask, alpha.as_ptr().add(j));
                        v = _mm512_fmadd_ps(a, _mm512_min_ps(zero, v), _mm512_max_ps(zero, v));
                    }
                    _mm512_mask_storeu_ps(at, mask, v);
                }
            }
        }
    }
}
