//! Texture decoding shared by the glTF and OBJ importers: PNG and JPEG through the `image`
//! crate, with explicit limits so that a forged header cannot trigger a huge allocation.

use ref_scene::{Image, PixelFormat};

/// Largest accepted image side (a 32k texture still loads; a forged 1e6 x 1e6 header does not).
pub const MAX_IMAGE_SIDE: u32 = 32_768;
/// Largest accepted decode allocation (a 16k RGBA texture needs 1 GiB; 32k RGB needs 3 GiB).
pub const MAX_IMAGE_BYTES: u64 = 4 << 30;

/// Whether a JPEG has an end-of-image marker (FF D9) after its last start-of-scan (FF DA).
/// Entropy-coded data stuffs every FF byte (FF 00) and restart markers are FF D0-D7, so a
/// marker there is a real one; an embedded EXIF thumbnail's end comes before the main scan.
fn jpeg_has_end(bytes: &[u8]) -> bool {
    let last_scan = bytes.windows(2).rposition(|w| w == [0xFF, 0xDA]);
    let from = last_scan.map_or(0, |k| k + 2);
    bytes[from..].windows(2).any(|w| w == [0xFF, 0xD9])
}

/// Decodes PNG or JPEG bytes to 8-bit RGB or RGBA (RGBA only when the file has alpha).
/// The error is a problem description; the caller adds file and image names.
pub fn decode_image(name: &str, bytes: &[u8]) -> Result<Image, String> {
    let format =
        image::guess_format(bytes).map_err(|_| "not a recognised image file (PNG or JPEG expected)".to_owned())?;
    if !matches!(format, image::ImageFormat::Png | image::ImageFormat::Jpeg) {
        return Err(format!("{format:?} images are not supported (PNG and JPEG are)"));
    }
    if format == image::ImageFormat::Jpeg && !jpeg_has_end(bytes) {
        // The decoder fills a cut-off scan with grey and reports nothing.
        return Err("truncated JPEG: no end-of-image marker after its last scan".to_owned());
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

#[cfg(test)]
mod tests {
    use super::jpeg_has_end;

    #[test]
    fn a_jpeg_must_end_after_its_last_scan() {
        let (soi, sos, eoi) = ([0xFF, 0xD8], [0xFF, 0xDA], [0xFF, 0xD9]);
        let whole = [&soi[..], &sos, &[1, 2, 0xFF, 0x00, 3], &eoi].concat();
        assert!(jpeg_has_end(&whole));
        // A thumbnail's end before the main scan does not count; the main scan is cut off.
        let thumb_then_cut = [&soi[..], &sos, &[1], &eoi, &sos, &[4, 5, 6]].concat();
        assert!(!jpeg_has_end(&thumb_then_cut));
        // Trailing bytes after the end marker are allowed (some cameras append data).
        assert!(jpeg_has_end(&[&whole[..], &[0, 0, 7]].concat()));
        assert!(!jpeg_has_end(&[]));
    }
}
