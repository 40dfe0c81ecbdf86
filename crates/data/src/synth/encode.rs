//! Encoding: a rendered frame as the JPEG or PNG bytes the released files store.

use image::ImageEncoder;

use super::render;

/// JPEG quality of the stored frames.
const JPEG_QUALITY: u8 = 90;

/// JPEG (quality 90) or PNG bytes of a frame.
pub(super) fn encode(frame: &render::Frame, png: bool) -> Result<Vec<u8>, image::ImageError> {
    let mut out = Vec::new();
    let (w, h) = (frame.width as u32, frame.height as u32);
    if png {
        image::codecs::png::PngEncoder::new(&mut out).write_image(
            &frame.rgb,
            w,
            h,
            image::ExtendedColorType::Rgb8,
        )?;
    } else {
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, JPEG_QUALITY).write_image(
            &frame.rgb,
            w,
            h,
            image::ExtendedColorType::Rgb8,
        )?;
    }
    Ok(out)
}
