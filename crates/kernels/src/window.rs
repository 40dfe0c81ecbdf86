//! Window geometry shared by the dense and depthwise convolutions: output sizes, the taps of a
//! window inside the image, and zero-padded copies of an image.

use crate::error::KernelError;

/// Checks that a window's `kernel` and `stride` are positive (`what` names the layer).
pub(crate) fn check_window(
    what: &str,
    kernel: [usize; 2],
    stride: [usize; 2],
) -> Result<(), KernelError> {
    if kernel.contains(&0) || stride.contains(&0) {
        return Err(KernelError::Geometry {
            what: what.to_string(),
            detail: format!("kernel {kernel:?} and stride {stride:?} must be positive"),
        });
    }
    Ok(())
}

/// Output side of a convolution: floor((input + pads - kernel) / stride) + 1.
pub fn output_size(
    input: usize,
    kernel: usize,
    stride: usize,
    pad_before: usize,
    pad_after: usize,
) -> usize {
    (input + pad_before + pad_after).saturating_sub(kernel) / stride + 1
}

/// Output `[height, width]` of a window of `kernel`, `stride` and `padding` (top, left, bottom,
/// right) over an input of `[height, width]`.
pub fn window_output(
    [height, width]: [usize; 2],
    kernel: [usize; 2],
    stride: [usize; 2],
    [top, left, bottom, right]: [usize; 4],
) -> [usize; 2] {
    [
        output_size(height, kernel[0], stride[0], top, bottom),
        output_size(width, kernel[1], stride[1], left, right),
    ]
}

/// First and one-past-last kernel tap whose input coordinate `start + tap - pad` is inside
/// `[0, size)`.
pub(crate) fn tap_range(start: usize, pad: usize, kernel: usize, size: usize) -> [usize; 2] {
    let lo = pad.saturating_sub(start).min(kernel);
    let hi = (size + pad).saturating_sub(start).min(kernel);
    [lo, hi.max(lo)]
}

/// `[height, width]` of the smallest zero-padded image that holds every window of an `[oh, ow]`
/// output: `(oh - 1) sh + kh` rows, columns likewise.
#[cfg(target_arch = "x86_64")]
pub(crate) fn padded_size(
    [oh, ow]: [usize; 2],
    [kh, kw]: [usize; 2],
    [sh, sw]: [usize; 2],
) -> [usize; 2] {
    [(oh - 1) * sh + kh, (ow - 1) * sw + kw]
}

/// `x` `[batch, h, w, c]` placed at (`top`, `left`) in zeros of `[batch, ph, pw, c]` (cropped
/// where the padded image is smaller), written into `padded` (exactly that long).
#[cfg(target_arch = "x86_64")]
pub(crate) fn pad_image(
    x: &[f32],
    [batch, h, w, c]: [usize; 4],
    [ph, pw]: [usize; 2],
    [top, left]: [usize; 2],
    padded: &mut [f32],
) {
    assert_eq!(padded.len(), batch * ph * pw * c, "padded image length");
    padded.fill(0.0);
    // Image columns that land inside the padded width.
    let cols = w.min(pw.saturating_sub(left));
    for b in 0..batch {
        for iy in 0..h.min(ph.saturating_sub(top)) {
            let src = ((b * h + iy) * w) * c;
            let dst = ((b * ph + top + iy) * pw + left) * c;
            padded[dst..dst + cols * c].copy_from_slice(&x[src..src + cols * c]);
        }
    }
}
