//! The depthwise convolution against naive loops, on both paths and in bands of rows.

use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A naive f64 NHWC depthwise convolution.
#[allow(clippy::too_many_arguments)]
fn reference(
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
    [batch, h, w, c]: [usize; 4],
    [kh, kw]: [usize; 2],
    [sh, sw]: [usize; 2],
    [top, left, bottom, right]: [usize; 4],
) -> (Vec<f64>, [usize; 2]) {
    let oh = (h + top + bottom - kh) / sh + 1;
    let ow = (w + left + right - kw) / sw + 1;
    let mut out = vec![0.0; batch * oh * ow * c];
    for b in 0..batch {
        for oy in 0..oh {
            for ox in 0..ow {
                for ch in 0..c {
                    let mut acc = bias.map_or(0.0, |b| f64::from(b[ch]));
                    for ky in 0..kh {
                        for kx in 0..kw {
                            let iy = (oy * sh + ky) as isize - top as isize;
                            let ix = (ox * sw + kx) as isize - left as isize;
                            if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                continue;
                            }
                            let (iy, ix) = (iy as usize, ix as usize);
                            acc += f64::from(x[((b * h + iy) * w + ix) * c + ch])
                                * f64::from(weight[(ky * kw + kx) * c + ch]);
                        }
                    }
                    out[((b * oh + oy) * ow + ox) * c + ch] = acc;
                }
            }
        }
    }
    (out, [oh, ow])
}

/// Input, weights and bias of the given lengths, uniform in [-1, 1).
fn random_layer(rng: &mut ChaCha8Rng, lens: [usize; 3]) -> [Vec<f32>; 3] {
    lens.map(|n| (0..n).map(|_| rng.random_range(-1.0..1.0)).collect())
}

#[test]
fn matches_naive_loops() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    /// batch, h, w, c, kernel, stride, padding, bias.
    type Case = (usize, usize, usize, usize, usize, usize, [usize; 4], bool);
    let cases: [Case; 26] = [
        (2, 14, 13, 96, 7, 1, [3, 3, 3, 3], true),
        (1, 8, 29, 40, 7, 1, [3, 3, 3, 3], false),
        (1, 7, 40, 24, 3, 2, [1, 1, 1, 1], true),
        (1, 9, 11, 20, 7, 1, [3, 3, 3, 3], true),
        (1, 12, 12, 24, 3, 1, [1, 1, 1, 1], true),
        (1, 12, 12, 24, 3, 2, [0, 0, 1, 1], false),
        (1, 13, 10, 33, 5, 1, [2, 2, 2, 2], true),
        (2, 16, 16, 40, 5, 2, [1, 1, 2, 2], true),
        (1, 5, 6, 7, 3, 1, [0, 0, 0, 0], false),
        (1, 4, 4, 17, 5, 1, [4, 4, 4, 4], true),
        (1, 3, 20, 16, 3, 3, [1, 2, 0, 1], true),
        (1, 0, 3, 5, 3, 1, [2, 1, 2, 1], true),
        // C a multiple of 16: the AVX-512 path reads NHWC directly.
        (2, 12, 11, 32, 5, 2, [1, 2, 2, 1], true),
        (1, 10, 19, 64, 3, 1, [1, 1, 1, 1], false),
        // Rows wide enough for eight-pixel interior groups of every specialised window, and
        // one that is not specialised (7x7, stride 2).
        (1, 6, 27, 48, 5, 1, [2, 2, 2, 2], true),
        (1, 9, 40, 20, 5, 2, [1, 1, 2, 2], true),
        (1, 5, 30, 8, 3, 1, [1, 1, 1, 1], true),
        (1, 9, 44, 16, 7, 2, [3, 3, 3, 3], true),
        // Inputs wider than NARROW_MAX_WIDTH: border pixels clipped in place.
        (1, 5, 70, 24, 3, 1, [1, 1, 1, 1], true),
        (1, 6, 75, 40, 5, 2, [1, 1, 2, 2], true),
        (1, 4, 40, 16, 5, 1, [2, 2, 2, 2], false),
        (1, 9, 40, 32, 7, 1, [3, 3, 3, 3], true),
        // A padded copy that crops the last image row and column.
        (1, 10, 10, 20, 3, 2, [1, 1, 1, 1], true),
        // Stride 2 over four or more blocks (four pixels x four blocks), wide and narrow.
        (1, 7, 40, 80, 3, 2, [0, 0, 1, 1], true),
        (1, 9, 45, 64, 5, 2, [1, 1, 2, 2], false),
        (1, 14, 14, 96, 5, 2, [1, 1, 2, 2], true),
    ];
    for (batch, h, w, c, k, s, pad, with_bias) in cases {
        let [x, weight, bias] = random_layer(&mut rng, [batch * h * w * c, k * k * c, c]);
        let bias = with_bias.then_some(&bias[..]);
        let conv = DepthwiseConv2d::new("dw", &weight, bias, c, [k, k], [s, s], pad)
            .expect("valid weights");
        let mut out = vec![f32::NAN; 3];
        let shape = conv.forward(&x, batch, h, w, &mut out);
        let mut portable = vec![f32::NAN; out.len()];
        conv.rows(
            &x,
            [h, w],
            pad,
            &mut portable,
            (Simd::None, false),
            Epilogue::None,
        );
        // The clamp epilogue, on both paths, against the clamped reference.
        let clamp = Epilogue::Clamp {
            min: -0.5,
            max: 0.75,
        };
        let mut clamped = Vec::new();
        conv.forward_with(&x, batch, h, w, &mut clamped, clamp);
        let mut clamped_portable = vec![f32::NAN; out.len()];
        conv.rows(
            &x,
            [h, w],
            pad,
            &mut clamped_portable,
            (Simd::None, false),
            clamp,
        );
        let (want, want_shape) =
            reference(&x, &weight, bias, [batch, h, w, c], [k, k], [s, s], pad);
        assert_eq!(shape, want_shape, "case {h}x{w}x{c} k{k} s{s} {pad:?}");
        assert_eq!(out.len(), want.len());
        let want_clamped: Vec<f64> = want.iter().map(|v| v.clamp(-0.5, 0.75)).collect();
        for (got, want) in [
            (&out, &want),
            (&portable, &want),
            (&clamped, &want_clamped),
            (&clamped_portable, &want_clamped),
        ] {
            assert_eq!(got.len(), want.len());
            for (i, (got, want)) in got.iter().zip(want).enumerate() {
                assert!(
                    (f64::from(*got) - want).abs() <= 1e-5 * (1.0 + want.abs()),
                    "case {h}x{w}x{c} k{k} s{s} {pad:?} at {i}: {got} vs {want}"
                );
            }
        }
    }
}

#[test]
fn bands_of_rows_give_the_whole_image_output() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    // (h, w, c, kernel, stride, padding, band of output rows)
    let cases = [
        (13, 40, 24, 3, 1, [1, 1, 1, 1], 4),
        (16, 37, 20, 5, 2, [1, 1, 2, 2], 3),
        (9, 30, 16, 3, 2, [0, 0, 1, 1], 1),
        (11, 24, 8, 5, 1, [2, 2, 2, 2], 5),
    ];
    for (h, w, c, k, s, pad, band) in cases {
        let [x, weight, bias] = random_layer(&mut rng, [h * w * c, k * k * c, c]);
        let conv = DepthwiseConv2d::new("dw", &weight, Some(&bias), c, [k, k], [s, s], pad)
            .expect("valid weights");
        let relu6 = Epilogue::Clamp { min: 0.0, max: 6.0 };
        let mut whole = Vec::new();
        let [oh, ow] = conv.forward_with(&x, 1, h, w, &mut whole, relu6);
        let mut banded = vec![f32::NAN; whole.len()];
        for oy0 in (0..oh).step_by(band) {
            let oy1 = (oy0 + band).min(oh);
            let [first, _] = conv.input_rows(h, oy0);
            let [_, end] = conv.input_rows(h, oy1 - 1);
            conv.forward_band(
                &x[first * w * c..end * w * c],
                first,
                [h, w],
                oy0,
                &mut banded[oy0 * ow * c..oy1 * ow * c],
                relu6,
            );
        }
        assert_eq!(banded, whole, "case {h}x{w}x{c} k{k} s{s} band {band}");
    }
}

#[test]
fn nan_survives_the_fused_clamps() {
    // A corrupt input must stay visible after ReLU / clamp (the hands engine checks outputs).
    let (h, w, c) = (4, 20, 16);
    let mut x = vec![0.5f32; h * w * c];
    x[(2 * w + 10) * c + 3] = f32::NAN;
    let conv = DepthwiseConv2d::new("dw", &vec![1.0; 9 * c], None, c, [3, 3], [1, 1], [1; 4])
        .expect("valid weights");
    for epilogue in [Epilogue::Relu, Epilogue::Clamp { min: 0.0, max: 6.0 }] {
        let mut out = Vec::new();
        conv.forward_with(&x, 1, h, w, &mut out, epilogue);
        assert!(out[(2 * w + 10) * c + 3].is_nan(), "{epilogue:?}");
        assert!(out[(2 * w + 9) * c + 3].is_nan(), "{epilogue:?}");
        assert_eq!(out[(2 * w + 10) * c + 4], 4.5, "{epilogue:?}");
    }
}

#[test]
fn rejects_bad_weights() {
    let err = DepthwiseConv2d::new("dw", &[0.0; 8], None, 1, [3, 3], [1, 1], [1; 4]);
    assert!(matches!(err, Err(KernelError::WeightSize { .. })));
    let err = DepthwiseConv2d::new(
        "dw",
        &[0.0; 9],
        Some(&[1.0, 2.0]),
        1,
        [3, 3],
        [1, 1],
        [1; 4],
    );
    assert!(matches!(err, Err(KernelError::WeightSize { .. })));
    let err = DepthwiseConv2d::new("dw", &[0.0; 9], None, 1, [3, 3], [0, 1], [1; 4]);
    assert!(matches!(err, Err(KernelError::Geometry { .. })));
}
