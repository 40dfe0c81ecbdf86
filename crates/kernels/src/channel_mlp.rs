//! ConvNeXt's channel MLP for training, `y = γ ⊙ (gelu(x W1 + b1) W2 + b2)` over rows of C
//! channels (Linear C -> H, exact GELU, Linear H -> C, layer scale), forward and backward as one
//! operation each. Burn's autodiff runs it as seven tensor operations, each a pass over memory
//! and its own backward (a transposed copy per Linear, GELU's derivative from exact erf and exp,
//! broadcasts); here rows run in blocks of [`ROWS_PER_BLOCK`] whose intermediates stay in cache,
//! the transposes are `gemm` strides, and GELU and its derivative come from one vector pass.
//!
//! The forward pass keeps `h = x W1 + b1` and `z = gelu(h) W2 + b2` for the backward pass, which
//! is, per block: `gz = g ⊙ γ`, `dγ += Σ g ⊙ z`, `db2 += Σ gz`, `dW2 += gelu(h)ᵀ gz`,
//! `dh = (gz W2ᵀ) ⊙ gelu'(h)`, `db1 += Σ dh`, `dW1 += xᵀ dh`, `dx = dh W1ᵀ`. The blocks are
//! split into a fixed number of contiguous groups (a function of the shapes alone), one rayon
//! task each with its own partial sums, added in group order: the result does not depend on the
//! thread count.

use rayon::prelude::*;

use crate::activation::{gelu_inplace, gelu_with_derivative};
use crate::error::KernelError;
use crate::matmul::matmul;

/// Rows per block (a block's `H`-wide intermediates stay in L2 at ConvNeXt's widths).
pub const ROWS_PER_BLOCK: usize = 128;

/// At most this many groups of blocks (tasks with their own weight-gradient sums).
const MAX_GROUPS: usize = 8;

/// The groups' partial weight gradients together stay below this many values.
const PARTIAL_VALUES: usize = 16 << 20;

/// The parameters of a channel MLP, as Burn's `Linear` holds them (`weight [d_in, d_out]`).
#[derive(Clone, Copy, Debug)]
pub struct MlpWeights<'a> {
    /// `W1 [C, H]`.
    pub w1: &'a [f32],
    /// `b1 [H]`.
    pub b1: &'a [f32],
    /// `W2 [H, C]`.
    pub w2: &'a [f32],
    /// `b2 [C]`.
    pub b2: &'a [f32],
    /// `γ [C]`, the layer scale.
    pub scale: &'a [f32],
}

/// The forward pass's output and what its backward pass needs.
#[derive(Clone, Debug, PartialEq)]
pub struct MlpForward {
    /// `y [M, C]`.
    pub output: Vec<f32>,
    /// `h = x W1 + b1`, `[M, H]` (before GELU).
    pub hidden: Vec<f32>,
    /// `z = gelu(h) W2 + b2`, `[M, C]` (before the layer scale).
    pub branch: Vec<f32>,
}

/// The gradients of a channel MLP.
#[derive(Clone, Debug, PartialEq)]
pub struct MlpGrads {
    /// Of the input, `[M, C]`.
    pub input: Vec<f32>,
    /// Of `W1`, `[C, H]`.
    pub w1: Vec<f32>,
    /// Of `b1`, `[H]`.
    pub b1: Vec<f32>,
    /// Of `W2`, `[H, C]`.
    pub w2: Vec<f32>,
    /// Of `b2`, `[C]`.
    pub b2: Vec<f32>,
    /// Of `γ`, `[C]`.
    pub scale: Vec<f32>,
}

impl MlpWeights<'_> {
    /// `(C, H)` once every length agrees, else the mismatch named.
    fn widths(&self) -> Result<(usize, usize), KernelError> {
        let (c, h) = (self.scale.len(), self.b1.len());
        for (what, got, want) in [
            ("W1", self.w1.len(), c * h),
            ("W2", self.w2.len(), h * c),
            ("b2", self.b2.len(), c),
        ] {
            if got != want || c == 0 || h == 0 {
                return Err(KernelError::InputShape {
                    what: format!("channel MLP {what}"),
                    detail: format!("holds {got} values, expected {want} for C = {c}, H = {h}"),
                });
            }
        }
        Ok((c, h))
    }

    /// `(C, H, M)` for `values` rows of the input width (and `others`, each `[M, width]`).
    fn rows(
        &self,
        x: &[f32],
        others: &[(&str, &[f32], bool)],
    ) -> Result<(usize, usize, usize), KernelError> {
        let (c, h) = self.widths()?;
        if !x.len().is_multiple_of(c) {
            return Err(KernelError::InputShape {
                what: "channel MLP input".into(),
                detail: format!("{} values are not rows of {c} channels", x.len()),
            });
        }
        let m = x.len() / c;
        for &(what, values, hidden) in others {
            let want = m * if hidden { h } else { c };
            if values.len() != want {
                return Err(KernelError::InputShape {
                    what: format!("channel MLP {what}"),
                    detail: format!(
                        "holds {} values, expected {want} for {m} rows",
                        values.len()
                    ),
                });
            }
        }
        Ok((c, h, m))
    }
}

/// The forward pass over `x [M, C]` (row-major).
pub fn channel_mlp_forward(x: &[f32], w: &MlpWeights) -> Result<MlpForward, KernelError> {
    let (c, h, m) = w.rows(x, &[])?;
    let mut output = vec![0f32; m * c];
    let mut hidden = vec![0f32; m * h];
    let mut branch = vec![0f32; m * c];
    let par = inner_parallelism(m.div_ceil(ROWS_PER_BLOCK));
    output
        .par_chunks_mut(ROWS_PER_BLOCK * c)
        .zip(hidden.par_chunks_mut(ROWS_PER_BLOCK * h))
        .zip(branch.par_chunks_mut(ROWS_PER_BLOCK * c))
        .zip(x.par_chunks(ROWS_PER_BLOCK * c))
        .for_each_init(Vec::new, |a, (((y, hb), zb), xb)| {
            let rows = xb.len() / c;
            matmul(hb, h, [rows, h, c], (xb, c, 1), (w.w1, h, 1), false, par);
            add_rows(hb, w.b1);
            a.clear();
            a.extend_from_slice(hb);
            gelu_inplace(a);
            matmul(zb, c, [rows, c, h], (a, h, 1), (w.w2, c, 1), false, par);
            add_rows(zb, w.b2);
            for (yr, zr) in y.chunks_exact_mut(c).zip(zb.chunks_exact(c)) {
                for ((y, z), s) in yr.iter_mut().zip(zr).zip(w.scale) {
                    *y = z * s;
                }
            }
        });
    Ok(MlpForward {
        output,
        hidden,
        branch,
    })
}

/// The gradients of the MLP at `x` given `grad` = dL/dy, from the forward pass's `hidden` and
/// `branch`.
pub fn channel_mlp_backward(
    x: &[f32],
    w: &MlpWeights,
    hidden: &[f32],
    branch: &[f32],
    grad: &[f32],
) -> Result<MlpGrads, KernelError> {
    let (c, h, m) = w.rows(
        x,
        &[
            ("hidden", hidden, true),
            ("branch", branch, false),
            ("output gradient", grad, false),
        ],
    )?;
    let blocks = m.div_ceil(ROWS_PER_BLOCK);
    let groups = blocks
        .min(MAX_GROUPS)
        .min((PARTIAL_VALUES / (2 * c * h)).max(1))
        .max(1);
    let rows_per_group = blocks.div_ceil(groups) * ROWS_PER_BLOCK;
    let par = inner_parallelism(groups);
    let mut input = vec![0f32; m * c];
    let partial: Vec<MlpGrads> = input
        .par_chunks_mut((rows_per_group * c).max(1))
        .enumerate()
        .map(|(g, dx)| {
            let r0 = g * rows_per_group;
            let rows = dx.len() / c;
            let mut sums = MlpGrads::zeros(c, h);
            let (mut a, mut d) = (
                vec![0f32; ROWS_PER_BLOCK * h],
                vec![0f32; ROWS_PER_BLOCK * h],
            );
            let mut gz = vec![0f32; ROWS_PER_BLOCK * c];
            for b0 in (0..rows).step_by(ROWS_PER_BLOCK) {
                let n = ROWS_PER_BLOCK.min(rows - b0);
                let at = |values, width| rows_of(values, width, r0 + b0, n);
                let (xb, hb, zb, gb) = (at(x, c), at(hidden, h), at(branch, c), at(grad, c));
                let (a, d, gz) = (&mut a[..n * h], &mut d[..n * h], &mut gz[..n * c]);
                for ((gzr, gr), zr) in gz
                    .chunks_exact_mut(c)
                    .zip(gb.chunks_exact(c))
                    .zip(zb.chunks_exact(c))
                {
                    for i in 0..c {
                        gzr[i] = gr[i] * w.scale[i];
                        sums.scale[i] += gr[i] * zr[i];
                        sums.b2[i] += gzr[i];
                    }
                }
                gelu_with_derivative(hb, a, d);
                matmul(&mut sums.w2, c, [h, c, n], (a, 1, h), (gz, c, 1), true, par);
                // a becomes gz W2ᵀ, then d becomes dh.
                matmul(a, h, [n, h, c], (gz, c, 1), (w.w2, 1, c), false, par);
                for (dr, ar) in d.chunks_exact_mut(h).zip(a.chunks_exact(h)) {
                    for i in 0..h {
                        dr[i] *= ar[i];
                        sums.b1[i] += dr[i];
                    }
                }
                matmul(&mut sums.w1, h, [c, h, n], (xb, 1, c), (d, h, 1), true, par);
                let dxb = &mut dx[b0 * c..(b0 + n) * c];
                matmul(dxb, c, [n, c, h], (d, h, 1), (w.w1, 1, h), false, par);
            }
            sums
        })
        .collect();
    let mut total = MlpGrads::zeros(c, h);
    for p in &partial {
        for (a, b) in [
            (&mut total.w1, &p.w1),
            (&mut total.b1, &p.b1),
            (&mut total.w2, &p.w2),
            (&mut total.b2, &p.b2),
            (&mut total.scale, &p.scale),
        ] {
            a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
        }
    }
    total.input = input;
    Ok(total)
}

impl MlpGrads {
    /// Zero parameter gradients (and no input gradient) for widths C and H.
    fn zeros(c: usize, h: usize) -> Self {
        MlpGrads {
            input: Vec::new(),
            w1: vec![0.0; c * h],
            b1: vec![0.0; h],
            w2: vec![0.0; h * c],
            b2: vec![0.0; c],
            scale: vec![0.0; c],
        }
    }
}

/// Rows `start..start + n` of `values`, rows of `width`.
fn rows_of(values: &[f32], width: usize, start: usize, n: usize) -> &[f32] {
    &values[start * width..(start + n) * width]
}

/// `gemm`'s own threads inside a task when the tasks alone cannot fill the pool.
fn inner_parallelism(tasks: usize) -> gemm::Parallelism {
    if tasks < rayon::current_num_threads() {
        gemm::Parallelism::Rayon(0)
    } else {
        gemm::Parallelism::None
    }
}

/// Adds `bias` to every row of `values`.
fn add_rows(values: &mut [f32], bias: &[f32]) {
    for row in values.chunks_exact_mut(bias.len()) {
        row.iter_mut().zip(bias).for_each(|(v, b)| *v += b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_values::uniform;

    /// `[W1, b1, W2, b2, γ]` for widths C and H, drawn from seeds `seed..seed + 5`.
    fn params(c: usize, h: usize, seed: u64) -> [Vec<f32>; 5] {
        [c * h, h, h * c, c, c]
            .into_iter()
            .zip(seed..)
            .map(|(n, s)| uniform(n, s))
            .collect::<Vec<_>>()
            .try_into()
            .unwrap()
    }

    /// The parameters `[W1, b1, W2, b2, γ]` as the kernels take them.
    fn borrow<'a>([w1, b1, w2, b2, scale]: &[&'a Vec<f32>; 5]) -> MlpWeights<'a> {
        MlpWeights {
            w1,
            b1,
            w2,
            b2,
            scale,
        }
    }

    /// The MLP in f64, its loss `sum(y * weights)`.
    struct Reference {
        x: Vec<f64>,
        p: [Vec<f64>; 5],
        weights: Vec<f64>,
    }

    impl Reference {
        fn loss(&self) -> f64 {
            let [w1, b1, w2, b2, s] = &self.p;
            let (c, h) = (s.len(), b1.len());
            let gelu = |v: f64| 0.5 * v * (1.0 + libm::erf(v / std::f64::consts::SQRT_2));
            let mut total = 0.0;
            for (row, wt) in self.x.chunks(c).zip(self.weights.chunks(c)) {
                let a: Vec<f64> = (0..h)
                    .map(|j| gelu(b1[j] + (0..c).map(|i| row[i] * w1[i * h + j]).sum::<f64>()))
                    .collect();
                for i in 0..c {
                    let z = b2[i] + (0..h).map(|j| a[j] * w2[j * c + i]).sum::<f64>();
                    total += z * s[i] * wt[i];
                }
            }
            total
        }

        /// d loss / d (tensor `t`, element `i`) by central differences (t = 0: x, else p[t-1]).
        fn derivative(&mut self, t: usize, i: usize) -> f64 {
            let e = 1e-5;
            let mut at = |delta: f64| {
                let v = if t == 0 {
                    &mut self.x
                } else {
                    &mut self.p[t - 1]
                };
                v[i] += delta;
                let l = self.loss();
                let v = if t == 0 {
                    &mut self.x
                } else {
                    &mut self.p[t - 1]
                };
                v[i] -= delta;
                l
            };
            (at(e) - at(-e)) / (2.0 * e)
        }
    }

    #[test]
    fn gradients_match_central_differences() {
        // 300 rows: two full blocks and a partial one; widths that are not multiples of 8.
        for (m, c, h) in [(300, 5, 12), (3, 16, 64), (1, 1, 1)] {
            let x = uniform(m * c, 1);
            let [w1, b1, w2, b2, scale] = params(c, h, 2);
            let weights = uniform(m * c, 7);
            let w = borrow(&[&w1, &b1, &w2, &b2, &scale]);
            let fwd = channel_mlp_forward(&x, &w).unwrap();
            let grads = channel_mlp_backward(&x, &w, &fwd.hidden, &fwd.branch, &weights).unwrap();
            let d = |v: &[f32]| v.iter().map(|&a| f64::from(a)).collect::<Vec<_>>();
            let mut reference = Reference {
                x: d(&x),
                p: [d(&w1), d(&b1), d(&w2), d(&b2), d(&scale)],
                weights: d(&weights),
            };
            let loss: f64 = fwd
                .output
                .iter()
                .zip(&weights)
                .map(|(y, w)| f64::from(y * w))
                .sum();
            let want = reference.loss();
            assert!(
                (loss - want).abs() <= 1e-4 * want.abs().max(1.0),
                "{m}x{c}x{h} loss"
            );
            let got = [
                &grads.input,
                &grads.w1,
                &grads.b1,
                &grads.w2,
                &grads.b2,
                &grads.scale,
            ];
            for (t, g) in got.iter().enumerate() {
                // Every entry of the small shapes, a spread of the large one's.
                let step = (g.len() / 40).max(1);
                for i in (0..g.len()).step_by(step) {
                    let want = reference.derivative(t, i);
                    assert!(
                        (f64::from(g[i]) - want).abs() <= 1e-4 * want.abs().max(1.0),
                        "{m}x{c}x{h}: tensor {t}[{i}] {} against {want}",
                        g[i]
                    );
                }
            }
        }
    }

    #[test]
    fn gradients_do_not_depend_on_the_thread_count() {
        let (m, c, h) = (2000, 16, 64);
        let x = uniform(m * c, 11);
        let [w1, b1, w2, b2, scale] = params(c, h, 12);
        let grad = uniform(m * c, 17);
        let w = borrow(&[&w1, &b1, &w2, &b2, &scale]);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let fwd = channel_mlp_forward(&x, &w).unwrap();
                (
                    channel_mlp_backward(&x, &w, &fwd.hidden, &fwd.branch, &grad).unwrap(),
                    fwd,
                )
            })
        };
        // 12 threads run gemm's own threads inside the 8 groups' tasks.
        assert_eq!(run(1), run(12));
    }

    #[test]
    fn wrong_lengths_are_named() {
        let w = MlpWeights {
            w1: &[0.0; 6],
            b1: &[0.0; 3],
            w2: &[0.0; 5],
            b2: &[0.0; 2],
            scale: &[1.0; 2],
        };
        let e = channel_mlp_forward(&[0.0; 4], &w).unwrap_err();
        assert!(e.to_string().contains("W2"), "{e}");
        let w = MlpWeights { w2: &[0.0; 6], ..w };
        let e = channel_mlp_forward(&[0.0; 5], &w).unwrap_err();
        assert!(e.to_string().contains("rows of 2"), "{e}");
        let e = channel_mlp_backward(&[0.0; 4], &w, &[0.0; 5], &[0.0; 4], &[0.0; 4]).unwrap_err();
        assert!(e.to_string().contains("hidden"), "{e}");
    }
}
