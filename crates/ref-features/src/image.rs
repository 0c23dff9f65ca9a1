//! The image type extractors take: 8-bit RGB, row-major, no padding.

/// An 8-bit RGB image, rows top to bottom, `width * height * 3` bytes.
#[derive(Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl std::fmt::Debug for RgbImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RgbImage({}x{})", self.width, self.height)
    }
}

impl RgbImage {
    /// Wraps pixel data; `None` when the length does not match the size.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Option<Self> {
        (data.len() == width as usize * height as usize * 3).then_some(RgbImage { width, height, data })
    }

    /// The pixel at column `x`, row `y`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Rotated by 90 degrees counter-clockwise as displayed (numpy `rot90(k=1)`, PIL
    /// `ROTATE_90`): the output is `height x width` and output pixel (x, y) is input pixel
    /// (width - 1 - y, x).
    pub fn rot90_ccw(&self) -> RgbImage {
        let (w, h) = (self.width, self.height);
        let mut data = Vec::with_capacity(self.data.len());
        for y in 0..w {
            for x in 0..h {
                data.extend_from_slice(&self.pixel(w - 1 - y, x));
            }
        }
        RgbImage { width: h, height: w, data }
    }

    /// Grayscale in [0, 255] with OpenCV's `COLOR_RGB2GRAY` weights (0.299, 0.587, 0.114).
    pub fn to_gray_f32(&self) -> Vec<f32> {
        self.data.chunks_exact(3).map(|p| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rot90_matches_numpy() {
        // 3 wide, 2 high; value = 10*y + x in every channel.
        let data: Vec<u8> = (0..2).flat_map(|y| (0..3).flat_map(move |x| [10 * y + x; 3])).collect();
        let img = RgbImage::new(3, 2, data).unwrap_or_else(|| unreachable!());
        let r = img.rot90_ccw();
        assert_eq!((r.width, r.height), (2, 3));
        // numpy rot90 of [[0,1,2],[10,11,12]] = [[2,12],[1,11],[0,10]].
        let got: Vec<u8> = r.data.chunks(3).map(|p| p[0]).collect();
        assert_eq!(got, vec![2, 12, 1, 11, 0, 10]);
        assert!(RgbImage::new(3, 2, vec![0; 5]).is_none());
    }
}
