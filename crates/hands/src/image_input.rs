//! Any decoded image (grey, RGBA, 16-bit) as the 8-bit RGB frame MediaPipe takes.

use std::path::Path;

use image::{DynamicImage, RgbImage};

use crate::error::HandsError;

/// Converts to 8-bit RGB (grey is replicated, alpha dropped, 16-bit scaled to 8); empty images are an error.
pub fn to_rgb(image: &DynamicImage) -> Result<RgbImage, HandsError> {
    if image.width() == 0 || image.height() == 0 {
        return Err(HandsError::EmptyImage {
            width: image.width(),
            height: image.height(),
        });
    }
    Ok(match image {
        DynamicImage::ImageRgb8(rgb) => rgb.clone(),
        other => other.to_rgb8(),
    })
}

/// Decodes an image file (PNG or JPEG) into 8-bit RGB.
pub fn load_rgb(path: &Path) -> Result<RgbImage, HandsError> {
    let reader = image::ImageReader::open(path).map_err(|error| HandsError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    let decoded = reader
        .with_guessed_format()
        .map_err(|error| HandsError::Io {
            path: path.to_path_buf(),
            error,
        })?
        .decode()
        .map_err(|e| HandsError::Image {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
    to_rgb(&decoded)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageBuffer, Luma, LumaA, Rgba};

    #[test]
    fn grey_rgba_and_16_bit_become_rgb8() {
        let grey = DynamicImage::ImageLuma8(ImageBuffer::from_pixel(3, 2, Luma([77u8])));
        assert_eq!(to_rgb(&grey).unwrap().get_pixel(2, 1).0, [77, 77, 77]);
        let rgba = DynamicImage::ImageRgba8(ImageBuffer::from_pixel(2, 2, Rgba([1u8, 2, 3, 0])));
        assert_eq!(to_rgb(&rgba).unwrap().get_pixel(0, 0).0, [1, 2, 3]);
        let deep = DynamicImage::ImageLumaA16(ImageBuffer::from_pixel(1, 1, LumaA([65535u16, 0])));
        assert_eq!(to_rgb(&deep).unwrap().get_pixel(0, 0).0, [255, 255, 255]);
    }

    #[test]
    fn empty_image_is_an_error() {
        let empty = DynamicImage::new_rgb8(0, 5);
        assert!(matches!(
            to_rgb(&empty),
            Err(HandsError::EmptyImage {
                width: 0,
                height: 5
            })
        ));
    }

    #[test]
    fn corrupt_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.png");
        std::fs::write(&path, b"\x89PNG\r\n\x1a\nnot really").unwrap();
        let err = load_rgb(&path).unwrap_err().to_string();
        assert!(err.contains("bad.png"), "{err}");
    }
}
