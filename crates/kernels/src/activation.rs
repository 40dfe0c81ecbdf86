//! Pointwise activations over f32 buffers.

/// Exact (erf) GELU in place, x Phi(x), as torch's `nn.GELU()` and Burn's `gelu`.
pub fn gelu_inplace(values: &mut [f32]) {
    values.iter_mut().for_each(|v| *v = gelu(*v));
}

/// ReLU in place.
pub fn relu_inplace(values: &mut [f32]) {
    values.iter_mut().for_each(|v| *v = v.max(0.0));
}

/// Exact GELU of one value (placeholder scalar version through f64).
fn gelu(x: f32) -> f32 {
    let x = f64::from(x);
    (0.5 * x * (1.0 + erf(x / std::f64::consts::SQRT_2))) as f32
}

/// erf (placeholder: Abramowitz-Stegun 7.1.26, |error| < 1.5e-7).
fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = ((((1.061_405_429 * t - 1.453_152_027) * t + 1.421_413_741) * t - 0.284_496_736)
        * t
        + 0.254_829_592)
        * t;
    (1.0 - poly * (-x * x).exp()).copysign(x)
}
