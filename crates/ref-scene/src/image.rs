//! Decoded texture images.

/// Channel layout of [`Image::pixels`]; every channel is 8 bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PixelFormat {
    /// sRGB colour, opaque.
    Rgb8,
    /// sRGB colour with linear alpha.
    Rgba8,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn channels(self) -> usize {
        match self {
            PixelFormat::Rgb8 => 3,
            PixelFormat::Rgba8 => 4,
        }
    }
}

/// A decoded image, rows top to bottom, pixels left to right, tightly packed.
#[derive(Clone, PartialEq, Eq)]
pub struct Image {
    /// Name from the file (image name or file name), for messages.
    pub name: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Channel layout.
    pub format: PixelFormat,
    /// `width * height * channels` bytes.
    pub pixels: Vec<u8>,
}

impl std::fmt::Debug for Image {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Image")
            .field("name", &self.name)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("format", &self.format)
            .field("bytes", &self.pixels.len())
            .finish()
    }
}

impl Image {
    /// The pixel at `(x, y)` as RGBA (alpha 255 for [`PixelFormat::Rgb8`]); `None` outside.
    pub fn rgba(&self, x: u32, y: u32) -> Option<[u8; 4]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let c = self.format.channels();
        let at = (y as usize * self.width as usize + x as usize) * c;
        let p = self.pixels.get(at..at + c)?;
        Some(match self.format {
            PixelFormat::Rgb8 => [p[0], p[1], p[2], 255],
            PixelFormat::Rgba8 => [p[0], p[1], p[2], p[3]],
        })
    }
}
