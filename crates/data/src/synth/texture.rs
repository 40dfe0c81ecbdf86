//! Procedural surface textures (checkers, stripes, value noise, wood), sampled in metres.

use rand::Rng;

/// Linear RGB in [0, 1].
pub type Rgb = [f32; 3];

/// A procedural texture over surface coordinates (u, v) in metres.
#[derive(Debug, Clone)]
pub enum Texture {
    /// One colour.
    Solid(Rgb),
    /// Squares of side `size` alternating a and b.
    Checker { a: Rgb, b: Rgb, size: f64 },
    /// Bands of width `width` along u + v * slant.
    Stripes {
        a: Rgb,
        b: Rgb,
        width: f64,
        slant: f64,
    },
    /// Smooth value noise of feature size `scale` blending a and b.
    Noise {
        a: Rgb,
        b: Rgb,
        scale: f64,
        seed: u32,
    },
    /// Wood-like rings: stripes along v warped by noise.
    Wood {
        a: Rgb,
        b: Rgb,
        scale: f64,
        seed: u32,
    },
}

fn mix(a: Rgb, b: Rgb, t: f64) -> Rgb {
    let t = t.clamp(0.0, 1.0) as f32;
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn hash(ix: i64, iy: i64, seed: u32) -> f64 {
    let mut h = (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ u64::from(seed).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// floor(x) as an integer, without a libm call.
fn floor_i(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) > x { i - 1 } else { i }
}

/// Smooth 2-D value noise in [0, 1] with unit feature size.
pub fn value_noise(x: f64, y: f64, seed: u32) -> f64 {
    let (ix, iy) = (floor_i(x), floor_i(y));
    let (fx, fy) = (ix as f64, iy as f64);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (tx, ty) = (s(x - fx), s(y - fy));
    let a = hash(ix, iy, seed) + (hash(ix + 1, iy, seed) - hash(ix, iy, seed)) * tx;
    let b = hash(ix, iy + 1, seed) + (hash(ix + 1, iy + 1, seed) - hash(ix, iy + 1, seed)) * tx;
    a + (b - a) * ty
}

fn fractal_noise(x: f64, y: f64, seed: u32) -> f64 {
    0.7 * value_noise(x, y, seed) + 0.3 * value_noise(2.7 * x, 2.7 * y, seed ^ 0x55)
}

/// A smooth periodic wave of period 1 in [0, 1] (a smoothed triangle wave).
fn wave(x: f64) -> f64 {
    let t = 2.0 * (x - floor_i(x) as f64 - 0.5).abs();
    t * t * (3.0 - 2.0 * t)
}

impl Texture {
    /// The colour at surface coordinates (u, v), metres.
    pub fn sample(&self, u: f64, v: f64) -> Rgb {
        match *self {
            Texture::Solid(c) => c,
            Texture::Checker { a, b, size } => {
                let k = floor_i(u / size) + floor_i(v / size);
                if k.rem_euclid(2) == 0 { a } else { b }
            }
            Texture::Stripes { a, b, width, slant } => {
                let k = floor_i((u + v * slant) / width);
                if k.rem_euclid(2) == 0 { a } else { b }
            }
            Texture::Noise { a, b, scale, seed } => {
                mix(a, b, fractal_noise(u / scale, v / scale, seed))
            }
            Texture::Wood { a, b, scale, seed } => {
                let w = v / scale + 3.0 * value_noise(u / (8.0 * scale), v / (2.0 * scale), seed);
                mix(a, b, wave(w))
            }
        }
    }

    /// A random colourful texture for an object: checkers, stripes or noise in two distinct colours.
    pub fn random_object(rng: &mut impl Rng) -> Texture {
        let a = random_colour(rng, 0.55, 0.95);
        let b = random_colour(rng, 0.1, 0.45);
        match rng.random_range(0..4) {
            0 => Texture::Checker {
                a,
                b,
                size: rng.random_range(0.015..0.04),
            },
            1 => Texture::Stripes {
                a,
                b,
                width: rng.random_range(0.01..0.03),
                slant: rng.random_range(-1.0..1.0),
            },
            2 => Texture::Noise {
                a,
                b,
                scale: rng.random_range(0.01..0.03),
                seed: rng.random(),
            },
            _ => Texture::Solid(a),
        }
    }
}

/// A saturated random colour whose brightest channel lies in [lo, hi].
pub fn random_colour(rng: &mut impl Rng, lo: f32, hi: f32) -> Rgb {
    let hue: f32 = rng.random_range(0.0..6.0);
    let sat: f32 = rng.random_range(0.55..0.95);
    let val: f32 = rng.random_range(lo..hi);
    let f = hue.fract();
    let (p, q, t) = (
        val * (1.0 - sat),
        val * (1.0 - sat * f),
        val * (1.0 - sat * (1.0 - f)),
    );
    match hue as u32 {
        0 => [val, t, p],
        1 => [q, val, p],
        2 => [p, val, t],
        3 => [p, q, val],
        4 => [t, p, val],
        _ => [val, p, q],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checker_alternates_and_noise_is_bounded() {
        let t = Texture::Checker {
            a: [1.0; 3],
            b: [0.0; 3],
            size: 0.1,
        };
        assert_eq!(t.sample(0.05, 0.05), [1.0; 3]);
        assert_eq!(t.sample(0.15, 0.05), [0.0; 3]);
        assert_eq!(t.sample(-0.05, 0.05), [0.0; 3]);
        for i in 0..200 {
            let n = value_noise(i as f64 * 0.37, i as f64 * -0.21, 7);
            assert!((0.0..=1.0).contains(&n));
        }
    }
}
