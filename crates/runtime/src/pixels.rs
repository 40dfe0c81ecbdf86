//! RGB bytes to the backbone's input floats: channel-first, ImageNet-normalized or raw 0..255.

use crate::config::Normalize;

/// ImageNet channel means (of x / 255).
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet channel standard deviations (of x / 255).
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// Appends one `size x size` HWC RGB frame to `out` as CHW floats, normalized per `normalize`.
pub fn append_chw(rgb: &[u8], size: usize, normalize: Normalize, out: &mut Vec<f32>) {
    let plane = size * size;
    let start = out.len();
    out.resize(start + 3 * plane, 0.0);
    let dst = &mut out[start..];
    for (i, px) in rgb.chunks_exact(3).take(plane).enumerate() {
        for c in 0..3 {
            let v = f32::from(px[c]);
            dst[c * plane + i] = match normalize {
                Normalize::Imagenet => (v / 255.0 - IMAGENET_MEAN[c]) / IMAGENET_STD[c],
                Normalize::None => v,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chw_layout_and_both_normalizations() {
        // 2x2 image: pixel i = (10i, 10i+1, 10i+2).
        let rgb: Vec<u8> = (0..4)
            .flat_map(|i| [10 * i, 10 * i + 1, 10 * i + 2])
            .collect();
        let mut raw = Vec::new();
        append_chw(&rgb, 2, Normalize::None, &mut raw);
        assert_eq!(
            raw,
            vec![0., 10., 20., 30., 1., 11., 21., 31., 2., 12., 22., 32.]
        );
        let mut net = vec![7.0];
        append_chw(&rgb, 2, Normalize::Imagenet, &mut net);
        assert_eq!(net[0], 7.0);
        // Green of pixel 3: (31 / 255 - 0.456) / 0.224, computed by hand = -1.49299...
        assert!((net[1 + 4 + 3] - (-1.492_997)).abs() < 1e-5, "{}", net[8]);
        // Red of pixel 0 is black: -0.485 / 0.229 = -2.117904
        assert!((net[1] - (-2.117_904)).abs() < 1e-5);
    }
}
