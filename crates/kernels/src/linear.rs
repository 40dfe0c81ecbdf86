//! A Linear layer `y = x W + b` (W is `[K, N]`, Burn's layout) with its weights packed once.
//!
//! The weights are packed once (see `pack`): f32 transposed to `[N, K]` rows, bf16 in AMX's VNNI
//! blocks.
//! Few rows (`m` up to [`F32_GEMV_MAX_ROWS`], or bf16 below [`BF16_AMX_MIN_ROWS`]) run GEMV
//! kernels that stream the weights once (AVX-512, else AVX2 + FMA for f32 weights); many rows run
//! `gemm` (f32) or AMX tiles, else AVX512-BF16's `vdpbf16ps` (bf16), except
//! f32 layers of small K (up to [`DIRECT_MAX_K`]: mobile 1x1 convolutions), which run the
//! register-blocked AVX-512 tiles of `direct`.
//! Every kernel applies bias and epilogue per output block it owns.

mod amx;
mod bf16_blocks;
mod cpu;

pub use cpu::bf16_units;
pub(crate) use cpu::{has_avx2_fma, has_avx512, has_avx512_bf16};
pub(crate) mod direct;
mod dpbf16;
mod finish;
mod gemv;
mod pack;
#[cfg(target_arch = "x86_64")]
mod skip_pairs;
mod skip_zeros;
mod tiles;
mod weights;

pub use weights::LinearWeights;

use std::marker::PhantomData;

use rayon::prelude::*;

use crate::activation;
use crate::error::{KernelError, check_weights};
use crate::matmul::matmul;
use crate::precision::Precision;
use pack::{Panels, Transposed, Vnni, pad_rows};

/// f32 layers use the GEMV kernel up to this many rows, `gemm` above (measured on Sapphire
/// Rapids: `cargo bench -p egopat3d-kernels --bench kernels`).
pub const F32_GEMV_MAX_ROWS: usize = 16;

/// bf16 layers use AMX tiles (where the CPU has AMX), else `vdpbf16ps` (where it has
/// AVX512-BF16), from this many rows on, GEMV below.
pub const BF16_AMX_MIN_ROWS: usize = 8;

/// bf16 layers of [`Rows::FewSparse`] on CPUs with bf16 units read only the weight rows of
/// nonzero inputs up to this many rows, the VNNI blocks above: the zero-skipping GEMV runs row by
/// row, so after a ReLU (half the inputs zero) two rows read as many bytes as the dense GEMV reads
/// once for both (`cargo bench -p egopat3d-kernels --bench kernels -- heads`).
pub const BF16_SKIP_ZEROS_MAX_ROWS: usize = 1;

/// The rows a layer's calls have, which decides the one layout its f32 weights are kept in (a
/// call of any other row count still runs, through `gemm`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rows {
    /// Up to [`F32_GEMV_MAX_ROWS`] (one row per stream: the MLPs, the LSTM, the heads): `W^T`,
    /// which the GEMV kernels stream and `gemm` reads as a column-major right-hand side.
    Few,
    /// More (pixels or tokens: convolutions, ConvNeXt's pointwise layers): on CPUs with AVX2
    /// but not AVX-512, N a multiple of 8 and K at least 16, the 16-column panels of
    /// [`Kernel::TilesAvx2`];
    /// otherwise `W [K, N]` as given, for `gemm` (up to twice as fast on it as on `W^T` for
    /// large K), and for small layers the panels of [`Kernel::Direct`].
    Many,
    /// Few rows whose inputs are mostly zero (the layer after a ReLU: the second Linear of the
    /// MLPs and heads): f32 `W [K, N]` as given, with no copy, which [`Kernel::SkipZerosAvx2`]
    /// reads only at the rows of nonzero inputs (and `gemm` past [`F32_GEMV_MAX_ROWS`]); bf16
    /// the same in bf16 bits on CPUs with AVX2 but neither AVX-512 nor bf16 units, as rounded
    /// f32 on other CPUs without bf16 units, and on CPUs with them both the layout of
    /// [`Rows::Few`] and bf16 `W [K, N]` (read up to [`BF16_SKIP_ZEROS_MAX_ROWS`] rows).
    FewSparse,
}

/// The fewest inputs [`Kernel::TilesAvx2`] is used for: a 12544 x 16 x 64 product (MediaPipe's
/// landmark model) runs at 59 GFLOP/s on the tiles and on `gemm` on one thread, 104 against 79 on
/// two (`cargo bench -p egopat3d-kernels --bench kernels -- linear`, a 2-core Zen 3).
const TILES_MIN_K: usize = 16;

/// Whether [`Kernel::TilesAvx2`] is this CPU's kernel for many rows (AVX2 + FMA without
/// AVX-512, where `gemm`'s AVX-512 path is the faster).
fn tiles_cpu() -> bool {
    cpu::has_avx2_fma() && !cpu::has_avx512()
}

/// `weight` in bf16 bits, the same layout.
fn bf16_rows(weight: &[f32]) -> Vec<u16> {
    let mut rows = vec![0; weight.len()];
    pack::bf16_row(weight, &mut rows);
    rows
}

impl Rows {
    /// The kind of a layer whose calls have `rows` rows.
    pub fn of(rows: usize) -> Self {
        if rows <= F32_GEMV_MAX_ROWS {
            Rows::Few
        } else {
            Rows::Many
        }
    }
}

/// f32 layers of [`Rows::Many`] with at most this many weights also keep the 32-column panels of
/// [`Kernel::Direct`].
pub const DIRECT_MAX_VALUES: usize = 1 << 18;

/// f32 calls of more than [`F32_GEMV_MAX_ROWS`] rows, at most [`DIRECT_MAX_K`] inputs and at most
/// this many multiply-adds run [`Kernel::Direct`] (where kept and AVX-512 is present), the others
/// `gemm`.
pub const DIRECT_MAX_MACS: usize = 1 << 25;

/// The largest K [`Linear::forward`] runs [`Kernel::Direct`] for: above it `gemm`'s cache
/// blocking wins (measured with `cargo bench -p egopat3d-kernels --bench kernels -- linear`).
pub const DIRECT_MAX_K: usize = 64;

/// Outputs below which `gemm`'s bias / activation pass runs on the calling thread (as it does on
/// a one-thread pool).
const SERIAL_EPILOGUE_MAX_VALUES: usize = 1 << 17;

/// What happens to `x W + b` before it is stored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Epilogue {
    /// Store as is.
    None,
    /// max(0, .).
    Relu,
    /// Exact (erf) GELU, as torch's `nn.GELU()` and Burn's `gelu`.
    Gelu,
    /// Add to what `out` already holds (a residual connection).
    Accumulate,
    /// clamp(., min, max): TFLite's RELU6 (0, 6) and RELU_N1_TO_1 (-1, 1).
    Clamp {
        /// Lower bound.
        min: f32,
        /// Upper bound.
        max: f32,
    },
}

/// Elementwise work applied after the epilogue in the same pass over the output: a residual
/// added, then a per-column PReLU (the CONV -> ADD -> PRELU of MediaPipe's blocks).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Fused<'a> {
    /// `out += residual`, `[m, N]` like `out`.
    pub residual: Option<&'a [f32]>,
    /// Then `max(v, 0) + alpha[j] min(v, 0)`, `[N]`.
    pub prelu: Option<&'a [f32]>,
}

impl Fused<'_> {
    /// Whether there is nothing to do.
    pub fn is_empty(&self) -> bool {
        self.residual.is_none() && self.prelu.is_none()
    }

    /// Applies both to `rows` (`[r, n]`, starting at row `first` of the whole output), in plain
    /// loops (`finish::rows` runs them on AVX-512 where it can).
    pub(crate) fn apply(&self, rows: &mut [f32], first: usize, n: usize) {
        if let Some(res) = self.residual {
            let res = &res[first * n..first * n + rows.len()];
            rows.iter_mut().zip(res).for_each(|(v, r)| *v += r);
        }
        if let Some(alpha) = self.prelu {
            for row in rows.chunks_exact_mut(n) {
                row.iter_mut()
                    .zip(alpha)
                    .for_each(|(v, a)| *v = crate::activation::prelu(*v, *a));
            }
        }
    }
}

/// The inner kernel a forward call runs; [`Linear::forward`] picks one by rows and CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// f32 through the `gemm` crate (f32 layers only).
    Gemm,
    /// Dot-product GEMV with AVX-512 FMA (f32 weights, or bf16 weights widened to f32).
    GemvAvx512,
    /// The f32 dot-product GEMV with AVX2 + FMA (f32 weights; CPUs without AVX-512).
    GemvAvx2,
    /// The same GEMV in plain Rust (any CPU).
    GemvPortable,
    /// Register-blocked AVX-512 tiles of 8 rows x 32 columns over 32-column weight panels (f32
    /// layers of at most [`DIRECT_MAX_VALUES`] weights).
    Direct,
    /// bf16 inputs and weights on AMX tiles with f32 accumulation (bf16 layers only).
    Amx,
    /// bf16 inputs and weights on AVX512-BF16's `vdpbf16ps`, f32 accumulation, 12 rows x 32
    /// columns per micro-kernel (bf16 layers in VNNI blocks only).
    Bf16Avx512,
    /// Register-blocked AVX2 + FMA tiles of 6 rows x 16 columns over 16-column weight panels
    /// (6 x 8 in a last panel of 8; f32 layers of [`Rows::Many`] of at least 16 inputs whose
    /// outputs are a multiple of 8, on CPUs with AVX2 but not AVX-512).
    TilesAvx2,
    /// The GEMV that reads only the weight rows of nonzero inputs, AVX2 + FMA (layers of
    /// [`Rows::FewSparse`]: f32 weights, or bf16 ones widened in registers).
    SkipZerosAvx2,
    /// The same in plain Rust (any CPU).
    SkipZerosPortable,
    /// The zero-skipping GEMV over the bf16 `W [K, N]` that a bf16 layer of [`Rows::FewSparse`]
    /// keeps beside its VNNI blocks on CPUs with bf16 units, one row at a time, AVX-512 F: the
    /// sums of [`Kernel::GemvAvx512`] over the blocks, bit for bit.
    SkipZerosAvx512,
}

/// The packed weights, per precision.
#[derive(Debug, Clone)]
enum Weights {
    /// f32 `W^T` (rows padded to 16 K values and to 8 rows) for the GEMV and `gemm`
    /// ([`Rows::Few`]).
    Transposed(Transposed),
    /// f32 `W [K, N]` row-major for `gemm` and, for layers up to [`DIRECT_MAX_VALUES`], in
    /// 32-column panels (with the bias) for [`Kernel::Direct`] ([`Rows::Many`]).
    Dense {
        /// `W [K, N]`.
        weight: Vec<f32>,
        /// The panels.
        panels: Option<Panels>,
    },
    /// f32 `W [K, N]` row-major for the zero-skipping GEMV and `gemm` ([`Rows::FewSparse`]).
    ByInput(Vec<f32>),
    /// bf16 `W [K, N]` row-major for the zero-skipping GEMV: a bf16 layer of
    /// [`Rows::FewSparse`] on a CPU with AVX2 but neither AVX-512 nor bf16 units.
    Bf16ByInput(Vec<u16>),
    /// f32 `W` in 16-column panels with the bias, for [`Kernel::TilesAvx2`] ([`Rows::Many`]).
    Tiles(Panels),
    /// bf16 VNNI blocks of 16 columns, padded to 32 K values and 32 columns (AMX tiles), and for
    /// a layer of [`Rows::FewSparse`] bf16 `W [K, N]` row-major too, for the zero-skipping GEMV
    /// at one stream.
    Bf16 {
        /// The blocks.
        blocks: Vnni,
        /// `W [K, N]` in bf16 bits.
        by_input: Option<Vec<u16>>,
    },
    /// bf16 `W^T` for the AVX2 GEMV: a bf16 layer of [`Rows::Few`] on a CPU with AVX2 but
    /// neither AVX-512 nor bf16 units (half the weight bytes of the f32 kernels).
    Bf16Transposed(Transposed<Vec<u16>>),
}

impl Weights {
    /// f32 `weight [k, n]` in the layout of `rows` (the panels carry `bias`).
    fn f32(weight: Vec<f32>, bias: Option<&[f32]>, k: usize, n: usize, rows: Rows) -> Self {
        match rows {
            Rows::Few => Weights::Transposed(Transposed::new(&weight, k, n)),
            Rows::FewSparse => Weights::ByInput(weight),
            Rows::Many if tiles_cpu() && n.is_multiple_of(tiles::LANES) && k >= TILES_MIN_K => {
                Weights::Tiles(Panels::new(&weight, bias, k, n, tiles::WIDTH))
            }
            Rows::Many => Weights::Dense {
                panels: (weight.len() <= DIRECT_MAX_VALUES)
                    .then(|| Panels::new(&weight, bias, k, n, direct::PANEL)),
                weight,
            },
        }
    }
}

/// A layer's output as bf16 bits in the rows the next bf16 layer's many-row kernel reads (rounded
/// once, padded to its row block and K step): handed on without an f32 copy
/// ([`Linear::forward_into_bf16`], then [`Linear::forward_bf16`]).
#[derive(Debug, Clone, Default)]
pub struct Bf16Rows {
    bits: Vec<u16>,
    /// Rows (padded), the stride (the next layer's padded K) and the values written per row.
    shape: [usize; 3],
}

impl Bf16Rows {
    /// Rows of `shape`. Padding columns (a stride past the values written) must read zero: they
    /// are zeroed when the shape changes and never written. Padding rows need not (their
    /// products are never stored), so without padding columns the old values stay.
    fn reshape(&mut self, shape: [usize; 3]) {
        let [rows, stride, used] = shape;
        if self.shape != shape {
            if stride > used {
                self.bits.clear();
            }
            self.bits.resize(rows * stride, 0);
            self.shape = shape;
        }
    }
}

/// A Linear layer with packed weights.
#[derive(Debug, Clone)]
pub struct Linear {
    k: usize,
    n: usize,
    precision: Precision,
    weights: Weights,
    bias: Option<Vec<f32>>,
}

impl Linear {
    /// Packs `weight` (`[k, n]` row-major, as Burn's `Linear.weight`; kept as it is, without a
    /// copy, for [`Rows::Many`] in f32) and `bias` (`[n]`) for calls of `rows`.
    pub fn new(
        what: &str,
        weight: Vec<f32>,
        bias: Option<&[f32]>,
        [k, n]: [usize; 2],
        precision: Precision,
        rows: Rows,
    ) -> Result<Self, KernelError> {
        check_layer(what, &weight, bias, k, n)?;
        let weights = match precision {
            Precision::F32 => Weights::f32(weight, bias, k, n, rows),
            Precision::Bf16 if cpu::bf16_units().is_some() => Weights::Bf16 {
                blocks: Vnni::new(&weight, k, n),
                by_input: (rows == Rows::FewSparse).then(|| bf16_rows(&weight)),
            },
            // Few rows on AVX2 alone: bf16 W^T, widened in the GEMV's registers.
            Precision::Bf16 if rows == Rows::Few && tiles_cpu() => {
                Weights::Bf16Transposed(Transposed::bf16(&weight, k, n))
            }
            Precision::Bf16 if rows == Rows::FewSparse && tiles_cpu() => {
                Weights::Bf16ByInput(bf16_rows(&weight))
            }
            // Otherwise, without bf16 units: the f32 kernels on the bf16-rounded weights (the
            // zero-skipping one too, so that bf16 never reads more than f32).
            Precision::Bf16 => {
                let mut rounded = weight;
                rounded
                    .iter_mut()
                    .for_each(|w| *w = pack::bf16_value(pack::bf16_bits(*w)));
                Weights::f32(rounded, bias, k, n, rows)
            }
        };
        Ok(Self {
            k,
            n,
            precision,
            weights,
            bias: bias.map(<[f32]>::to_vec),
        })
    }

    /// A bf16 layer packed in VNNI blocks whatever the CPU (tests and benchmarks of the bf16
    /// GEMV on CPUs without bf16 units, where [`Linear::new`] keeps rounded f32 weights).
    pub fn bf16_packed(
        what: &str,
        weight: &[f32],
        bias: Option<&[f32]>,
        k: usize,
        n: usize,
    ) -> Result<Self, KernelError> {
        check_layer(what, weight, bias, k, n)?;
        Ok(Self {
            k,
            n,
            precision: Precision::Bf16,
            weights: Weights::Bf16 {
                blocks: Vnni::new(weight, k, n),
                by_input: None,
            },
            bias: bias.map(<[f32]>::to_vec),
        })
    }

    /// Whether the weights are kept in f32 (f32 layers, and bf16 ones on CPUs without bf16 units
    /// but for the AVX2 GEMV's bf16 W^T).
    fn f32_weights(&self) -> bool {
        !matches!(
            self.weights,
            Weights::Bf16 { .. } | Weights::Bf16Transposed(_) | Weights::Bf16ByInput(_)
        )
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

    /// The many-row bf16 kernel (AMX or `vdpbf16ps`) this layer runs for `m` rows, if it runs one.
    fn blocks_kernel(&self, m: usize) -> Option<Kernel> {
        let kernel = self.kernel_for(m);
        matches!(kernel, Kernel::Amx | Kernel::Bf16Avx512).then_some(kernel)
    }

    /// Whether this layer can hand `next` its output of `m` rows as [`Bf16Rows`]: both run the
    /// same many-row bf16 kernel at `m` rows and `next` takes this layer's outputs.
    pub fn chains_bf16(&self, next: &Linear, m: usize) -> bool {
        let kernel = self.blocks_kernel(m);
        kernel.is_some() && kernel == next.blocks_kernel(m) && next.k == self.n
    }

    /// `out = bf16(epilogue(x W + b))` for `m` rows, laid out as `next`'s many-row kernel reads
    /// its inputs: the bits `next.forward` would round `epilogue(x W + b)` to. Panics unless
    /// [`Linear::chains_bf16`] holds and `x` is `m * K` long (caller bugs).
    pub fn forward_into_bf16(
        &self,
        x: &[f32],
        m: usize,
        epilogue: Epilogue,
        next: &Linear,
        out: &mut Bf16Rows,
    ) {
        assert!(
            self.chains_bf16(next, m),
            "forward_into_bf16: the layers do not chain"
        );
        assert_eq!(x.len(), m * self.k, "Linear input length");
        #[cfg(target_arch = "x86_64")]
        if let (Weights::Bf16 { blocks: w, .. }, Weights::Bf16 { blocks: ahead, .. }) =
            (&self.weights, &next.weights)
        {
            let stride = ahead.k_pad;
            match self.kernel_for(m) {
                Kernel::Amx => self.rows_for_next(&amx::Tiles, w, stride, x, m, epilogue, out),
                _ => self.rows_for_next(&dpbf16::Dots, w, stride, x, m, epilogue, out),
            }
            return;
        }
        unreachable!("a many-row bf16 kernel runs on VNNI blocks, on x86-64");
    }

    /// [`Linear::forward_into_bf16`] on `kernel`.
    #[cfg(target_arch = "x86_64")]
    #[allow(clippy::too_many_arguments)]
    fn rows_for_next<B: bf16_blocks::Blocks>(
        &self,
        kernel: &B,
        w: &Vnni,
        stride: usize,
        x: &[f32],
        m: usize,
        epilogue: Epilogue,
        out: &mut Bf16Rows,
    ) {
        let rows = bf16_blocks::padded_rows::<B>(m);
        out.reshape([rows, stride, self.n]);
        let a = pad_rows(x, m, self.k, w.k_pad, rows, pack::bf16_row);
        let sink = OutRows::new(&mut out.bits, rows, stride);
        bf16_blocks::forward_rows(
            kernel,
            w,
            self.n,
            &a,
            m,
            &sink,
            self.bias.as_deref(),
            epilogue,
        );
    }

    /// `out[m, N] (=|+=) epilogue(a W + b)` from the rows [`Linear::forward_into_bf16`] laid out
    /// for this layer. Panics if `a` was laid out for another layer or row count, or `out` is
    /// not `m * N` long (caller bugs).
    pub fn forward_bf16(&self, a: &Bf16Rows, m: usize, out: &mut [f32], epilogue: Epilogue) {
        #[cfg(target_arch = "x86_64")]
        if let (Weights::Bf16 { blocks: w, .. }, Some(kernel)) =
            (&self.weights, self.blocks_kernel(m))
        {
            match kernel {
                Kernel::Amx => self.rows_from_previous(&amx::Tiles, w, a, m, out, epilogue),
                _ => self.rows_from_previous(&dpbf16::Dots, w, a, m, out, epilogue),
            }
            return;
        }
        let _ = (a, out, epilogue);
        panic!("forward_bf16: the layer runs no many-row bf16 kernel at {m} rows");
    }

    /// [`Linear::forward_bf16`] on `kernel`.
    #[cfg(target_arch = "x86_64")]
    fn rows_from_previous<B: bf16_blocks::Blocks>(
        &self,
        kernel: &B,
        w: &Vnni,
        a: &Bf16Rows,
        m: usize,
        out: &mut [f32],
        epilogue: Epilogue,
    ) {
        let shape = [bf16_blocks::padded_rows::<B>(m), w.k_pad, self.k];
        assert_eq!(
            a.shape, shape,
            "forward_bf16: rows laid out for another layer"
        );
        let out = OutRows::new(out, m, self.n);
        let bias = self.bias.as_deref();
        bf16_blocks::forward_rows(kernel, w, self.n, &a.bits, m, &out, bias, epilogue);
    }

    /// Whether [`Linear::forward_with`] can run `kernel` for this layer on this CPU.
    pub fn supports(&self, kernel: Kernel) -> bool {
        match kernel {
            Kernel::Gemm => matches!(
                self.weights,
                Weights::Transposed(_) | Weights::Dense { .. } | Weights::ByInput(_)
            ),
            Kernel::SkipZerosAvx2 => self.by_input() && cpu::has_avx2_fma(),
            Kernel::SkipZerosPortable => self.by_input(),
            Kernel::SkipZerosAvx512 => {
                matches!(
                    self.weights,
                    Weights::Bf16 {
                        by_input: Some(_),
                        ..
                    }
                ) && cpu::has_avx512()
            }
            Kernel::TilesAvx2 => matches!(self.weights, Weights::Tiles(_)) && cpu::has_avx2_fma(),
            // The GEMV kernels stream W^T or the VNNI blocks.
            Kernel::GemvAvx512 => self.gemv_weights() && cpu::has_avx512(),
            Kernel::GemvAvx2 => {
                matches!(
                    self.weights,
                    Weights::Transposed(_) | Weights::Bf16Transposed(_)
                ) && cpu::has_avx2_fma()
            }
            Kernel::GemvPortable => self.gemv_weights(),
            Kernel::Direct => self.direct_panels().is_some(),
            Kernel::Amx => !self.f32_weights() && cpu::has_amx(),
            Kernel::Bf16Avx512 => {
                matches!(self.weights, Weights::Bf16 { .. }) && cpu::has_avx512_bf16()
            }
        }
    }

    /// Whether the weights are `W [K, N]` for the zero-skipping GEMV (f32 or bf16).
    fn by_input(&self) -> bool {
        matches!(self.weights, Weights::ByInput(_) | Weights::Bf16ByInput(_))
    }

    /// Whether the weights are in a layout the GEMV kernels stream (`W^T`, f32 or bf16, or VNNI
    /// blocks).
    fn gemv_weights(&self) -> bool {
        matches!(
            self.weights,
            Weights::Transposed(_) | Weights::Bf16Transposed(_) | Weights::Bf16 { .. }
        )
    }

    /// The 32-column panels of [`Kernel::Direct`] when this layer keeps them and the CPU has
    /// AVX-512.
    fn direct_panels(&self) -> Option<&Panels> {
        match &self.weights {
            Weights::Dense {
                panels: Some(p), ..
            } if cpu::has_avx512() => Some(p),
            _ => None,
        }
    }

    /// The panels a product whose rows are gathered (as `Conv2d` does) runs on, with their
    /// kernel: [`Kernel::Direct`]'s or [`Kernel::TilesAvx2`]'s, when this layer keeps them and
    /// the CPU runs that kernel.
    #[cfg(target_arch = "x86_64")]
    pub(crate) fn gather_panels(&self) -> Option<GatherPanels<'_>> {
        match &self.weights {
            Weights::Tiles(p) if cpu::has_avx2_fma() => Some(GatherPanels::Tiles(p)),
            _ => self.direct_panels().map(GatherPanels::Direct),
        }
    }

    /// The kernel [`Linear::forward`] runs for `m` rows.
    pub fn kernel_for(&self, m: usize) -> Kernel {
        let avx512 = cpu::has_avx512();
        match self.weights {
            Weights::Tiles(_) => return Kernel::TilesAvx2,
            // Made only on AVX2 + FMA (`new`), whose GEMV is its fastest kernel at any row count.
            Weights::Bf16Transposed(_) => return Kernel::GemvAvx2,
            // The same for bf16 W [K, N], which only the zero-skipping GEMV reads.
            Weights::Bf16ByInput(_) => return Kernel::SkipZerosAvx2,
            Weights::ByInput(_) if m > F32_GEMV_MAX_ROWS => return Kernel::Gemm,
            Weights::ByInput(_) if cpu::has_avx2_fma() => return Kernel::SkipZerosAvx2,
            Weights::ByInput(_) => return Kernel::SkipZerosPortable,
            Weights::Bf16 {
                by_input: Some(_), ..
            } if m <= BF16_SKIP_ZEROS_MAX_ROWS => return Kernel::SkipZerosAvx512,
            _ => {}
        }
        if !self.f32_weights() {
            return if m >= BF16_AMX_MIN_ROWS && cpu::has_amx() {
                Kernel::Amx
            } else if m >= BF16_AMX_MIN_ROWS && self.supports(Kernel::Bf16Avx512) {
                Kernel::Bf16Avx512
            } else if avx512 {
                Kernel::GemvAvx512
            } else {
                Kernel::GemvPortable
            };
        }
        let few = m <= F32_GEMV_MAX_ROWS && self.gemv_weights();
        if few && avx512 {
            Kernel::GemvAvx512
        } else if few && cpu::has_avx2_fma() {
            Kernel::GemvAvx2
        } else if self.k <= DIRECT_MAX_K
            && m * self.k * self.n <= DIRECT_MAX_MACS
            && self.supports(Kernel::Direct)
        {
            Kernel::Direct
        } else {
            Kernel::Gemm
        }
    }

    /// `out[m, N] (=|+=) epilogue(x[m, K] W + b)`; `x` and `out` row-major. Panics if the slices
    /// are not `m * K` and `m * N` long (a caller bug, never input-dependent).
    pub fn forward(&self, x: &[f32], m: usize, out: &mut [f32], epilogue: Epilogue) {
        self.forward_with(self.kernel_for(m), x, m, out, epilogue);
    }

    /// [`Linear::forward`], then `fused` in the same pass over the output where the kernel
    /// allows (the direct and `gemm` paths), else in one more pass. Panics on wrong lengths of
    /// the slices, the residual or the PReLU slopes (caller bugs).
    pub fn forward_fused(
        &self,
        x: &[f32],
        m: usize,
        out: &mut [f32],
        epilogue: Epilogue,
        fused: Fused,
    ) {
        self.forward_fused_with(self.kernel_for(m), x, m, out, epilogue, fused);
    }

    /// [`Linear::forward`] through a chosen kernel (benchmarks, tests). Panics if the slice
    /// lengths are wrong or `!self.supports(kernel)` (caller bugs).
    pub fn forward_with(
        &self,
        kernel: Kernel,
        x: &[f32],
        m: usize,
        out: &mut [f32],
        epilogue: Epilogue,
    ) {
        self.forward_fused_with(kernel, x, m, out, epilogue, Fused::default());
    }

    /// [`Linear::forward_fused`] through a chosen kernel (benchmarks, tests).
    pub fn forward_fused_with(
        &self,
        kernel: Kernel,
        x: &[f32],
        m: usize,
        out: &mut [f32],
        epilogue: Epilogue,
        fused: Fused,
    ) {
        assert_eq!(x.len(), m * self.k, "Linear input length");
        assert_eq!(out.len(), m * self.n, "Linear output length");
        if let Some(r) = fused.residual {
            assert_eq!(r.len(), m * self.n, "Linear residual length");
        }
        if let Some(a) = fused.prelu {
            assert_eq!(a.len(), self.n, "Linear PReLU slopes");
        }
        assert!(
            self.supports(kernel),
            "Linear kernel {kernel:?} unsupported"
        );
        if m == 0 || self.n == 0 {
            return;
        }
        let (k, n) = (self.k, self.n);
        match (&self.weights, kernel) {
            // rhs element (kk, j) is `W[kk * n + j]` or `W^T[j * stride + kk]`.
            (Weights::Dense { weight, .. }, Kernel::Gemm) => {
                self.gemm((weight, n, 1), x, m, out, epilogue, fused)
            }
            (Weights::Transposed(w), Kernel::Gemm) => {
                self.gemm((&w.data, 1, w.stride), x, m, out, epilogue, fused)
            }
            (Weights::ByInput(weight), Kernel::Gemm) => {
                self.gemm((weight, n, 1), x, m, out, epilogue, fused)
            }
            #[cfg(target_arch = "x86_64")]
            (
                Weights::Dense {
                    panels: Some(p), ..
                },
                Kernel::Direct,
            ) => direct::forward(p, k, n, x, m, out, epilogue, fused),
            #[cfg(target_arch = "x86_64")]
            (Weights::Tiles(p), Kernel::TilesAvx2) => {
                tiles::forward(p, [k, n], x, m, out, epilogue, fused)
            }
            _ => {
                self.forward_unfused(kernel, x, m, out, epilogue);
                finish::rows(out, n, 0, None, Epilogue::None, fused);
            }
        }
    }

    /// The kernels that leave [`Fused`] work to one more pass: the GEMVs and the bf16 ones.
    fn forward_unfused(
        &self,
        kernel: Kernel,
        x: &[f32],
        m: usize,
        out: &mut [f32],
        epilogue: Epilogue,
    ) {
        let (k, n, bias) = (self.k, self.n, self.bias.as_deref());
        let simd = match kernel {
            Kernel::GemvAvx512 => gemv::Simd::Avx512,
            Kernel::GemvAvx2 => gemv::Simd::Avx2,
            _ => gemv::Simd::None,
        };
        let macs = m * k * n;
        let skip_avx2 = kernel == Kernel::SkipZerosAvx2;
        match (&self.weights, kernel) {
            (Weights::Transposed(w), _) => {
                gemv::transposed(w, [k, n], x, m, out, bias, epilogue, simd)
            }
            (Weights::Bf16Transposed(w), _) => {
                gemv::transposed(w, [k, n], x, m, out, bias, epilogue, simd)
            }
            (Weights::ByInput(weight), _) => {
                skip_zeros::forward(weight, [k, n], x, m, out, bias, epilogue, skip_avx2)
            }
            (Weights::Bf16ByInput(weight), _) => {
                skip_zeros::forward(weight, [k, n], x, m, out, bias, epilogue, skip_avx2)
            }
            #[cfg(target_arch = "x86_64")]
            (
                Weights::Bf16 {
                    by_input: Some(weight),
                    ..
                },
                Kernel::SkipZerosAvx512,
            ) => {
                // SAFETY: `supports` checked AVX-512 F.
                unsafe { skip_pairs::forward(weight, [k, n], x, m, out, bias, epilogue) }
            }
            #[cfg(target_arch = "x86_64")]
            (Weights::Bf16 { blocks: w, .. }, Kernel::Amx) => {
                bf16_blocks::forward(&amx::Tiles, w, [k, n], x, m, out, bias, epilogue)
            }
            #[cfg(target_arch = "x86_64")]
            (Weights::Bf16 { blocks: w, .. }, Kernel::Bf16Avx512) => {
                bf16_blocks::forward(&dpbf16::Dots, w, [k, n], x, m, out, bias, epilogue)
            }
            (Weights::Bf16 { blocks: w, .. }, _) => {
                let x_pad = pad_rows(x, m, k, w.k_pad, m, |s, d| d.copy_from_slice(s));
                gemv::forward(
                    n,
                    m,
                    macs,
                    gemv::BF16_COLUMNS,
                    out,
                    bias,
                    epilogue,
                    |j0, width, acc| {
                        gemv::bf16_columns(
                            w,
                            &x_pad,
                            m,
                            (j0, width),
                            acc,
                            simd == gemv::Simd::Avx512,
                        )
                    },
                )
            }
            (Weights::Dense { .. } | Weights::Tiles(_), _) => {
                unreachable!("forward_fused_with checks the kernel")
            }
        }
    }

    /// The f32 `gemm` path: `out (+)= x W` in place (`rhs`: the weights, their row and column
    /// strides), then bias, activation and `fused` over row chunks.
    fn gemm(
        &self,
        rhs: (&[f32], usize, usize),
        x: &[f32],
        m: usize,
        out: &mut [f32],
        epilogue: Epilogue,
        fused: Fused,
    ) {
        let accumulate = epilogue == Epilogue::Accumulate;
        matmul(
            out,
            self.n,
            [m, self.n, self.k],
            (x, self.k, 1),
            rhs,
            accumulate,
            gemm::Parallelism::Rayon(0),
        );
        let activate = matches!(
            epilogue,
            Epilogue::Relu | Epilogue::Gelu | Epilogue::Clamp { .. }
        );
        if self.bias.is_none() && !activate && fused.is_empty() {
            return;
        }
        let rows_per_chunk = 16_384usize.div_ceil(self.n).max(1);
        let finish = |(i, chunk): (usize, &mut [f32])| {
            let bias = self.bias.as_deref();
            finish::rows(chunk, self.n, i * rows_per_chunk, bias, epilogue, fused);
        };
        if out.len() < SERIAL_EPILOGUE_MAX_VALUES || rayon::current_num_threads() == 1 {
            out.chunks_mut(rows_per_chunk * self.n)
                .enumerate()
                .for_each(finish);
        } else {
            out.par_chunks_mut(rows_per_chunk * self.n)
                .enumerate()
                .for_each(finish);
        }
    }
}

/// ReLU / GELU / clamp in place for those epilogues; nothing for the others.
pub(crate) fn activate_inplace(values: &mut [f32], epilogue: Epilogue) {
    match epilogue {
        Epilogue::Relu => activation::relu_inplace(values),
        Epilogue::Gelu => activation::gelu_inplace(values),
        Epilogue::Clamp { min, max } => values
            .iter_mut()
            .for_each(|v| *v = activation::clamp(*v, min, max)),
        Epilogue::None | Epilogue::Accumulate => {}
    }
}

/// Stores one output row segment from the kernel's sums `acc` (overwritten as scratch):
/// `out = epilogue(acc + bias)`, or `out += acc + bias` for [`Epilogue::Accumulate`].
fn store(out: &mut [f32], acc: &mut [f32], bias: Option<&[f32]>, epilogue: Epilogue) {
    if let Some(b) = bias {
        acc.iter_mut().zip(b).for_each(|(a, b)| *a += b);
    }
    if epilogue == Epilogue::Accumulate {
        out.iter_mut().zip(acc.iter()).for_each(|(o, a)| *o += a);
    } else {
        activate_inplace(acc, epilogue);
        out.copy_from_slice(acc);
    }
}

/// A layer's panels for rows gathered through a table (see [`Linear::gather_panels`]).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) enum GatherPanels<'a> {
    /// [`Kernel::Direct`]'s 32-column panels (AVX-512).
    Direct(&'a Panels),
    /// [`Kernel::TilesAvx2`]'s 16-column panels (AVX2 + FMA).
    Tiles(&'a Panels),
}

#[cfg(target_arch = "x86_64")]
impl GatherPanels<'_> {
    /// `out [rows, n] (=|+=) epilogue(input W + b)`, then `fused`, on the calling thread.
    ///
    /// # Safety
    /// As `direct::rows_on_panels` and `tiles::rows_on_panels`: the value `input` places at row
    /// `r < out.len() / n`, `kk < k` readable, a table of `k` offsets; `k` and `n` the layer's.
    pub(crate) unsafe fn rows(
        self,
        k: usize,
        n: usize,
        input: direct::InputRows,
        out: &mut [f32],
        epilogue: Epilogue,
        fused: Fused,
    ) {
        // SAFETY: the caller's guarantees; each variant exists only where its CPU check held.
        unsafe {
            match self {
                GatherPanels::Direct(p) => {
                    direct::rows_on_panels(p, k, n, input, out, epilogue, fused)
                }
                GatherPanels::Tiles(p) => {
                    tiles::rows_on_panels(p, k, n, input, out, epilogue, fused)
                }
            }
        }
    }
}

/// `out [rows, n]` (f32, or the bf16 bits of [`Bf16Rows`]) shared by parallel tasks that each
/// write a disjoint set of row segments.
struct OutRows<'a, T = f32> {
    ptr: *mut T,
    rows: usize,
    n: usize,
    _out: PhantomData<&'a mut [T]>,
}

// SAFETY: `OutRows` only hands out segments through `segment`, whose callers guarantee that
// concurrently live segments are disjoint; the buffer stays mutably borrowed for `'a`.
unsafe impl<T: Send> Sync for OutRows<'_, T> {}

impl<'a, T> OutRows<'a, T> {
    /// Wraps `out`, `rows * n` long.
    fn new(out: &'a mut [T], rows: usize, n: usize) -> Self {
        assert_eq!(out.len(), rows * n, "output rows");
        Self {
            ptr: out.as_mut_ptr(),
            rows,
            n,
            _out: PhantomData,
        }
    }

    /// The first value of the block of rows `r .. r + rows`, columns `j0 .. j0 + len` (rows at
    /// stride `n`), for a kernel that writes it through raw pointers.
    ///
    /// # Safety
    /// No other live access may overlap the block.
    unsafe fn block(&self, r: usize, rows: usize, j0: usize, len: usize) -> *mut T {
        assert!(r + rows <= self.rows && j0 + len <= self.n, "output block");
        // SAFETY: in bounds (asserted).
        unsafe { self.ptr.add(r * self.n + j0) }
    }

    /// Row `r`, columns `j0 .. j0 + len`.
    ///
    /// # Safety
    /// No other live segment may overlap this one.
    #[allow(clippy::mut_from_ref)]
    unsafe fn segment(&self, r: usize, j0: usize, len: usize) -> &mut [T] {
        assert!(r < self.rows && j0 + len <= self.n, "output segment");
        // SAFETY: in bounds (asserted); exclusivity is the caller's guarantee.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(r * self.n + j0), len) }
    }
}

/// Checks a layer's weight `[k, n]` and bias `[n]`, naming `what.weight` / `what.bias`.
fn check_layer(
    what: &str,
    weight: &[f32],
    bias: Option<&[f32]>,
    k: usize,
    n: usize,
) -> Result<(), KernelError> {
    check_weights(
        &format!("{what}.weight"),
        weight,
        k * n,
        &format!("[{k}, {n}]"),
    )?;
    if let Some(b) = bias {
        check_weights(&format!("{what}.bias"), b, n, &format!("[{n}]"))?;
    }
    Ok(())
}
