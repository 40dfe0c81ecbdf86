//! Lazy frame decoding: JPEG/PNG bytes from HDF5 -> RGB u8, resized to size x size.
//!
//! Aspect is not kept (as the reference does). The filter is [`FilterType::Triangle`]: bilinear
//! interpolation whose support widens with the downscale factor (PIL's `BILINEAR`, which
//! torchvision's `Resize` uses on PIL images), so a 4K frame is averaged, not aliased.

use image::imageops::FilterType;

use crate::dataset::Dataset;
use crate::errors::{DataError, Result};

/// Side of the square frames the network sees.
pub const DEFAULT_FRAME_SIZE: u32 = 224;

/// The resize filter, named in cache keys so a different choice never reads old entries.
pub const RESIZE_FILTER: &str = "triangle";

/// Bytes from the end of a JPEG within which its end-of-image marker must lie.
const JPEG_TAIL: usize = 1024;

/// Decodes JPEG or PNG `bytes` and resizes to `size` x `size` RGB, row-major, 3 bytes a pixel;
/// Err says why the bytes are not a complete image. A JPEG without its end-of-image marker
/// near the end is refused as truncated (the decoder would fill the missing part in).
pub fn decode_resized(bytes: &[u8], size: u32) -> std::result::Result<Vec<u8>, String> {
    if bytes.starts_with(&[0xFF, 0xD8]) {
        let tail = &bytes[bytes.len().saturating_sub(JPEG_TAIL)..];
        if !tail.windows(2).any(|w| w == [0xFF, 0xD9]) {
            return Err(format!(
                "truncated JPEG: no end-of-image marker in the last {JPEG_TAIL} of {} bytes",
                bytes.len()
            ));
        }
    }
    let img = image::load_from_memory(bytes).map_err(|e| e.to_string())?;
    let rgb = img.to_rgb8();
    let resized = image::imageops::resize(&rgb, size, size, FilterType::Triangle);
    Ok(resized.into_raw())
}

impl Dataset {
    /// Colour frame `frame` (1-based) decoded and resized to `size` x `size` RGB
    /// (`size * size * 3` bytes).
    pub fn frame_rgb(
        &self,
        scene: &str,
        recording: &str,
        frame: usize,
        size: u32,
    ) -> Result<Vec<u8>> {
        if size == 0 {
            return Err(DataError::InvalidParameter {
                name: "frame size",
                value: size.to_string(),
                expected: "at least 1 pixel".to_string(),
            });
        }
        let bytes = self.frame_bytes(scene, recording, frame)?;
        decode_resized(&bytes, size).map_err(|e| DataError::BadImage {
            file: self.frames_file().to_path_buf(),
            path: self.frame_path(scene, recording, frame),
            reason: e,
        })
    }
}
