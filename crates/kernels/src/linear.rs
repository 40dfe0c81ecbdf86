//! A Linear layer `y = x W + b` (W is `[K, N]`, Burn's layout) with its weights packed once.
//!
//! PLACEHOLDER implementation (f32 through `gemm` for every shape); the fast paths (GEMV for
//! small M, AMX bf16) replace the insides, never the API.

use crate::activation;
use crate::error::{KernelError, check_weights};
use crate::precision::Precision;

/// What happens to `x W + b` before it is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Epilogue {
    /// Store as is.
    None,
    /// max(0, .).
    Relu,
    /// Exact (erf) GELU, as torch's `nn.GELU()` and Burn's `gelu`.
    Gelu,
    /// Add to what `out` already holds (a residual connection).
    Accumulate,
}

/// A Linear layer with packed weights.
#[derive(Debug, Clone)]
pub struct Linear {
    k: usize,
    n: usize,
    precision: Precision,
    weight: Vec<f32>,
    bias: Option<Vec<f32>>,
}

impl Linear {
    /// Packs `weight` (`[k, n]` row-major, as Burn's `Linear.weight`) and `bias` (`[n]`).
    pub fn new(
        what: &str,
        weight: &[f32],
        bias: Option<&[f32]>,
        k: usize,
        n: usize,
        precision: Precision,
    ) -> Result<Self, KernelError> {
        check_weights(
            &format!("{what}.weight"),
            weight,
            k * n,
            &format!("[{k}, {n}]"),
        )?;
        if let Some(b) = bias {
            check_weights(&format!("{what}.bias"), b, n, &format!("[{n}]"))?;
        }
        Ok(Self {
            k,
            n,
            precision,
            weight: weight.to_vec(),
            bias: bias.map(<[f32]>::to_vec),
        })
    }

    /// Input features K.
    pub fn inputs(&self) -> usize {
        self.k
    }

    /// Output features N.
    pub fn outputs(&self) -> usize {
        self.n
    }

    /// The precision the weights are kept in.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// `out[m, N] (=|+=) epilogue(x[m, K] W + b)`; `x` and `out` row-major. Panics if the slices
    /// are not `m * K` and `m * N` long (a caller bug, never input-dependent).
    pub fn forward(&self, x: &[f32], m: usize, out: &mut [f32], epilogue: Epilogue) {
        assert_eq!(x.len(), m * self.k, "Linear input length");
        assert_eq!(out.len(), m * self.n, "Linear output length");
        let accumulate = epilogue == Epilogue::Accumulate;
        // SAFETY: the strides describe row-major buffers of exactly the asserted lengths.
        unsafe {
            gemm::gemm(
                m,
                self.n,
                self.k,
                out.as_mut_ptr(),
                1,
                self.n as isize,
                accumulate,
                x.as_ptr(),
                1,
                self.k as isize,
                self.weight.as_ptr(),
                1,
                self.n as isize,
                1.0,
                1.0,
                false,
                false,
                false,
                gemm::Parallelism::Rayon(0),
            );
        }
        let bias = self.bias.as_deref();
        if let Some(b) = bias {
            for row in out.chunks_exact_mut(self.n) {
                row.iter_mut().zip(b).for_each(|(y, b)| *y += b);
            }
        }
        match epilogue {
            Epilogue::Relu => activation::relu_inplace(out),
            Epilogue::Gelu => activation::gelu_inplace(out),
            Epilogue::None | Epilogue::Accumulate => {}
        }
    }
}
