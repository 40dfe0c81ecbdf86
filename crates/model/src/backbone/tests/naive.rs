//! A plain-loop f64 reference of the layers the backbones use (batch 1, CHW), for checking the
//! Burn forward passes independently of Burn's kernels.

use burn::module::{Module, ModuleMapper, Param};
use burn::tensor::{Distribution, Tensor};

/// A CHW image.
#[derive(Debug, Clone)]
pub struct Img {
    pub c: usize,
    pub h: usize,
    pub w: usize,
    pub v: Vec<f64>,
}

impl Img {
    pub fn zeros(c: usize, h: usize, w: usize) -> Self {
        Img {
            c,
            h,
            w,
            v: vec![0.0; c * h * w],
        }
    }

    pub fn at(&self, c: usize, y: usize, x: usize) -> f64 {
        self.v[(c * self.h + y) * self.w + x]
    }

    fn at_mut(&mut self, c: usize, y: usize, x: usize) -> &mut f64 {
        &mut self.v[(c * self.h + y) * self.w + x]
    }

    /// The C values of one pixel.
    pub fn pixel(&self, y: usize, x: usize) -> Vec<f64> {
        (0..self.c).map(|c| self.at(c, y, x)).collect()
    }

    /// Applies `f` to every pixel's channel vector (which may change length).
    pub fn map_pixels(&self, f: impl Fn(Vec<f64>) -> Vec<f64>) -> Img {
        let mut out: Option<Img> = None;
        for y in 0..self.h {
            for x in 0..self.w {
                let p = f(self.pixel(y, x));
                let o = out.get_or_insert_with(|| Img::zeros(p.len(), self.h, self.w));
                for (c, v) in p.into_iter().enumerate() {
                    *o.at_mut(c, y, x) = v;
                }
            }
        }
        out.expect("non-empty image")
    }

    pub fn add(&self, other: &Img) -> Img {
        let v = self.v.iter().zip(&other.v).map(|(a, b)| a + b).collect();
        Img { v, ..*self }
    }

    pub fn relu(&self) -> Img {
        Img {
            v: self.v.iter().map(|a| a.max(0.0)).collect(),
            ..*self
        }
    }

    /// Global average pool to C values.
    pub fn mean_pool(&self) -> Vec<f64> {
        let n = (self.h * self.w) as f64;
        self.v
            .chunks(self.h * self.w)
            .map(|plane| plane.iter().sum::<f64>() / n)
            .collect()
    }
}

/// Values of a tensor as f64.
pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.into_data()
        .try_to_vec::<f32>()
        .unwrap()
        .into_iter()
        .map(f64::from)
        .collect()
}

/// Cross-correlation like `torch.nn.functional.conv2d`; `weight` is `[O, C/groups, K, K]`.
pub fn conv2d(
    x: &Img,
    weight: &Param<Tensor<4>>,
    bias: Option<&Param<Tensor<1>>>,
    stride: usize,
    pad: usize,
    groups: usize,
) -> Img {
    let [o, cg, k, _] = weight.dims();
    let w = values(weight.val());
    let b = bias
        .map(|b| values(b.val()))
        .unwrap_or_else(|| vec![0.0; o]);
    let oh = (x.h + 2 * pad - k) / stride + 1;
    let ow = (x.w + 2 * pad - k) / stride + 1;
    let og = o / groups;
    let mut out = Img::zeros(o, oh, ow);
    for oc in 0..o {
        let g = oc / og;
        for oy in 0..oh {
            for ox in 0..ow {
                let mut acc = b[oc];
                for ic in 0..cg {
                    for ky in 0..k {
                        for kx in 0..k {
                            let iy = (oy * stride + ky) as isize - pad as isize;
                            let ix = (ox * stride + kx) as isize - pad as isize;
                            if iy < 0 || ix < 0 || iy >= x.h as isize || ix >= x.w as isize {
                                continue;
                            }
                            let xv = x.at(g * cg + ic, iy as usize, ix as usize);
                            acc += xv * w[((oc * cg + ic) * k + ky) * k + kx];
                        }
                    }
                }
                *out.at_mut(oc, oy, ox) = acc;
            }
        }
    }
    out
}

/// MaxPool2d(k, stride, padding) with -inf padding.
pub fn max_pool(x: &Img, k: usize, stride: usize, pad: usize) -> Img {
    let oh = (x.h + 2 * pad - k) / stride + 1;
    let ow = (x.w + 2 * pad - k) / stride + 1;
    let mut out = Img::zeros(x.c, oh, ow);
    for c in 0..x.c {
        for oy in 0..oh {
            for ox in 0..ow {
                let mut m = f64::NEG_INFINITY;
                for ky in 0..k {
                    for kx in 0..k {
                        let iy = (oy * stride + ky) as isize - pad as isize;
                        let ix = (ox * stride + kx) as isize - pad as isize;
                        if iy >= 0 && ix >= 0 && iy < x.h as isize && ix < x.w as isize {
                            m = m.max(x.at(c, iy as usize, ix as usize));
                        }
                    }
                }
                *out.at_mut(c, oy, ox) = m;
            }
        }
    }
    out
}

/// LayerNorm of one vector (biased variance, like torch).
pub fn layer_norm(v: &[f64], gamma: &[f64], beta: &[f64], eps: f64) -> Vec<f64> {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n;
    v.iter()
        .zip(gamma.iter().zip(beta))
        .map(|(a, (g, b))| (a - mean) / (var + eps).sqrt() * g + b)
        .collect()
}

/// BatchNorm2d in eval mode.
pub fn batch_norm(
    x: &Img,
    gamma: &[f64],
    beta: &[f64],
    mean: &[f64],
    var: &[f64],
    eps: f64,
) -> Img {
    x.map_pixels(|p| {
        p.iter()
            .enumerate()
            .map(|(c, a)| (a - mean[c]) / (var[c] + eps).sqrt() * gamma[c] + beta[c])
            .collect()
    })
}

/// `v @ W + b` with Burn's `[in, out]` weight layout.
pub fn linear(v: &[f64], weight: &[f64], bias: &[f64]) -> Vec<f64> {
    let out = bias.len();
    (0..out)
        .map(|o| {
            bias[o]
                + v.iter()
                    .enumerate()
                    .map(|(i, a)| a * weight[i * out + o])
                    .sum::<f64>()
        })
        .collect()
}

/// Exact GELU, `x * Phi(x)`.
pub fn gelu(x: f64) -> f64 {
    0.5 * x * (1.0 + libm::erf(x / std::f64::consts::SQRT_2))
}

/// Replaces every 1-D parameter / running statistic and every layer scale with random values
/// (positive where a scale or variance is expected), so biases, norms and layer scales matter.
pub struct RandomizeSmallParams {
    path: Vec<String>,
}

/// `module` with [`RandomizeSmallParams`] applied.
pub fn randomize_small_params<M: Module>(module: M) -> M {
    module.map(&mut RandomizeSmallParams { path: Vec::new() })
}

impl ModuleMapper for RandomizeSmallParams {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let leaf = self.path.last().map(String::as_str).unwrap_or("");
        let range = match leaf {
            "gamma" | "running_var" | "layer_scale" => (0.5, 1.5),
            "beta" | "bias" | "running_mean" => (-0.5, 0.5),
            _ => return param,
        };
        let shape = param.lazy_shape();
        let device = param.lazy_device();
        let values = Tensor::<D>::random(shape, Distribution::Uniform(range.0, range.1), &device);
        Param::initialized(param.id, values)
    }
}
