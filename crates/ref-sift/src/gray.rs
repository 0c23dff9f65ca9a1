//! The 8-bit grayscale image SIFT runs on, converted from RGB exactly as OpenCV does.

use ref_features::RgbImage;

/// An 8-bit single-channel image, rows top to bottom, `width * height` bytes.
#[derive(Clone, PartialEq, Eq)]
pub struct GrayImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl std::fmt::Debug for GrayImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "GrayImage({}x{})", self.width, self.height)
    }
}

// OpenCV 4.x's 15-bit fixed-point weights for 8-bit RGB -> gray (0.299, 0.587, 0.114 scaled by
// 2^15 and rounded so that they sum to 2^15).
const R_WEIGHT: u32 = 9798;
const G_WEIGHT: u32 = 19235;
const B_WEIGHT: u32 = 3735;
const SHIFT: u32 = 15;

impl GrayImage {
    /// Wraps pixel data; `None` when the length does not match the size.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Option<Self> {
        (data.len() == width as usize * height as usize).then_some(GrayImage { width, height, data })
    }

    /// Gray as OpenCV's `cvtColor(COLOR_RGB2GRAY)` computes it for 8-bit images:
    /// `(9798 R + 19235 G + 3735 B + 2^14) >> 15`. This equals OpenCV 4.12 on all 2^24 colours
    /// (checked against `cv2.cvtColor`), so SIFT here sees the same pixels as `cv2.SIFT` fed
    /// `cvtColor(imread(path), COLOR_BGR2GRAY)`. (`RgbImage::to_gray_f32` keeps the fraction and
    /// would differ from OpenCV by up to half a gray level.)
    pub fn from_rgb(image: &RgbImage) -> Self {
        let data = image
            .data
            .chunks_exact(3)
            .map(|p| {
                let v = R_WEIGHT * p[0] as u32 + G_WEIGHT * p[1] as u32 + B_WEIGHT * p[2] as u32 + (1 << (SHIFT - 1));
                (v >> SHIFT) as u8
            })
            .collect();
        GrayImage { width: image.width, height: image.height, data }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gray_matches_opencv_fixed_point() {
        // Values printed by cv2.cvtColor(np.array([[[b, g, r]]], np.uint8), cv2.COLOR_BGR2GRAY)
        // (OpenCV 4.12): rounding of 0.299 R + 0.587 G + 0.114 B at exact halves goes up.
        let cases =
            [([53u8, 79, 20], 65u8), ([71, 97, 38], 83), ([255, 255, 255], 255), ([0, 0, 0], 0), ([255, 0, 0], 76)];
        for (rgb, want) in cases {
            let img = RgbImage::new(1, 1, rgb.to_vec()).unwrap_or_else(|| unreachable!());
            assert_eq!(GrayImage::from_rgb(&img).data, vec![want], "{rgb:?}");
        }
        assert!(GrayImage::new(2, 2, vec![0; 3]).is_none());
        assert_eq!(R_WEIGHT + G_WEIGHT + B_WEIGHT, 1 << SHIFT);
    }
}
