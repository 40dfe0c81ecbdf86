//! Decodes an image with the `image` crate, as egopat3d does, and writes it as PNG.
//! scripts/mediapipe-hands-fixtures.py feeds Python mediapipe these pixels, so that the parity
//! test compares the hand pipelines and not two JPEG decoders (libjpeg-turbo vs zune-jpeg).
//!
//!     cargo run --release -p egopat3d-hands --example decode_png -- IN.jpg OUT.png

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [input, output] = args.as_slice() else {
        return Err("usage: decode_png IN OUT.png".into());
    };
    let rgb = egopat3d_hands::load_rgb(std::path::Path::new(input))?;
    let tmp = format!("{output}.tmp");
    rgb.save_with_format(&tmp, image::ImageFormat::Png)?;
    std::fs::rename(&tmp, output)?;
    Ok(())
}
