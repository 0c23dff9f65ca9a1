//! Texture decoding shared by the glTF and OBJ importers: PNG and JPEG through the `image`
//! crate, with explicit limits so that a forged header cannot trigger a huge allocation.

use ref_scene::{Image, PixelFormat};

/// Largest accepted image side (a 32k texture still loads; a forged 1e6 x 1e6 header does not).
pub const MAX_IMAGE_SIDE: u32 = 32_768;
/// Largest accepted decode allocation (a 16k RGBA texture needs 1 GiB; 32k RGB needs 3 GiB).
pub const MAX_IMAGE_BYTES: u64 = 4 << 30;

/// Decodes PNG or JPEG bytes to 8-bit RGB or RGBA (RGBA only when the file has alpha).
/// The error is a problem description; the caller adds file and image names.
pub fn decode_image(name: &str, bytes: &[u8]) -> Result<Image, String> {
    let format =
        image::guess_format(bytes).map_err(|_| "not a recognised image file (PNG or JPEG expected)".to_owned())?;
    if !matches!(format, image::ImageFormat::Png | image::ImageFormat::Jpeg) {
        return Err(format!("{format:?} images are not supported (PNG and JPEG are)"));
    }
    let mut reader = image::ImageReader::with_format(std::io::Cursor::new(bytes), format);
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    limits.max_alloc = Some(MAX_IMAGE_BYTES);
    reader.limits(limits);
    let decoded = reader.decode().map_err(|e| format!("cannot decode {format:?}: {e}"))?;
    let (width, height) = (decoded.width(), decoded.height());
    let (format, pixels) = if decoded.color().has_alpha() {
        (PixelFormat::Rgba8, decoded.into_rgba8().into_raw())
    } else {
        (PixelFormat::Rgb8, decoded.into_rgb8().into_raw())
    };
    Ok(Image { name: name.to_owned(), width, height, format, pixels })
}
