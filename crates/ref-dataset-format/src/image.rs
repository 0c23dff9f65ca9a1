//! Image codecs of dataset files: 8-bit sRGB colour PNGs and 16-bit greyscale depth PNGs
//! written, and PNG or JPEG read as 8-bit RGB (how feature extractors read images).
//!
//! Encoding uses fast deflate with a fixed filter choice, so the same pixels always give the
//! same bytes.

use image::ImageEncoder as _;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};

/// Encodes 8-bit sRGB pixels (3 bytes each, rows top first) as PNG.
pub fn encode_png_rgb8(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(rgb, width, height, image::ExtendedColorType::Rgb8)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

/// Encodes 16-bit greyscale samples (rows top first) as PNG.
pub fn encode_png_gray16(values: &[u16], width: u32, height: u32) -> Result<Vec<u8>, String> {
    let native: Vec<u8> = values.iter().flat_map(|v| v.to_ne_bytes()).collect();
    let mut out = Vec::new();
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Paeth)
        .write_image(&native, width, height, image::ExtendedColorType::L16)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

/// Decodes a 16-bit greyscale PNG into `(width, height, samples)`.
pub fn decode_png_gray16(bytes: &[u8]) -> Result<(u32, u32, Vec<u16>), String> {
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .map_err(|e| format!("not a readable PNG: {e}"))?;
    let (w, h) = (img.width(), img.height());
    match img {
        image::DynamicImage::ImageLuma16(b) => Ok((w, h, b.into_raw())),
        other => Err(format!("a {:?} PNG, not 16-bit greyscale", other.color())),
    }
}

/// Decodes a PNG or JPEG into 8-bit RGB `(width, height, bytes)`: grey is replicated, alpha is
/// dropped and 16-bit samples are rounded to 8 bits. This is how feature extractors read images.
pub fn decode_rgb8(bytes: &[u8]) -> Result<(u32, u32, Vec<u8>), String> {
    let img = image::load_from_memory(bytes).map_err(|e| format!("not a readable PNG or JPEG image: {e}"))?;
    let rgb = img.into_rgb8();
    Ok((rgb.width(), rgb.height(), rgb.into_raw()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gray16_round_trips_and_rgb8_decodes() {
        let v: Vec<u16> = (0..12u16).map(|k| k.wrapping_mul(6007)).collect();
        let png = encode_png_gray16(&v, 4, 3).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(decode_png_gray16(&png), Ok((4, 3, v)));
        let rgb: Vec<u8> = (0..36u8).collect();
        let png = encode_png_rgb8(&rgb, 4, 3).unwrap_or_else(|e| panic!("{e}"));
        let back = image::load_from_memory(&png).unwrap_or_else(|e| panic!("{e}")).to_rgb8();
        assert_eq!(back.into_raw(), rgb);
        assert!(decode_png_gray16(&png).is_err(), "an RGB PNG is not depth");
    }
}
