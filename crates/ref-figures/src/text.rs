//! Labels on raster pictures (maps, match pictures, retrieval strips): DejaVu Sans drawn by
//! resvg onto a `tiny_skia` pixmap.
//!
//! Sizes are given as `scale`, the height of a capital letter in units of 7 pixels (the
//! project's former 5x7 bitmap font, whose layouts these keep): `scale` 2 sets capitals 14
//! pixels high.

use tiny_skia::{Pixmap, Transform};

use crate::render::{escape, parse};

/// DejaVu Sans's capital height as a fraction of its em size (1493 / 2048).
const CAP_HEIGHT_EM: f32 = 0.729;

fn font_size(scale: f32) -> f32 {
    7.0 * scale / CAP_HEIGHT_EM
}

/// An SVG `<text>` element of `text` at `scale` with the top of its capitals at `y` and its
/// start at `x`, as [`draw_text`] draws it (for figures composed as SVG).
pub fn text_element(x: f32, y: f32, text: &str, scale: f32, rgb: [u8; 3]) -> String {
    format!(
        "<text x=\"{x}\" y=\"{}\" font-family=\"{}\" font-size=\"{}\" fill=\"rgb({},{},{})\" \
         xml:space=\"preserve\">{}</text>",
        y + 7.0 * scale,
        crate::FONT_FAMILY,
        font_size(scale),
        rgb[0],
        rgb[1],
        rgb[2],
        escape(text)
    )
}

fn text_svg(x: f32, y: f32, text: &str, scale: f32, rgb: [u8; 3], w: u32, h: u32) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\">{}</svg>",
        text_element(x, y, text, scale, rgb)
    )
}

/// Width in pixels of `text` at `scale` (its ink, from the first glyph's left edge to the last
/// one's right edge).
pub fn text_width_px(text: &str, scale: f32) -> f32 {
    if text.trim().is_empty() {
        return 0.0;
    }
    let Ok(tree) = parse(&text_svg(0.0, 0.0, text, scale, [0, 0, 0], 100_000, 1000)) else { return 0.0 };
    tree.root().abs_bounding_box().right().max(0.0)
}

/// Height in pixels of a line of capitals at `scale`.
pub fn text_height_px(scale: f32) -> f32 {
    7.0 * scale
}

/// Draws `text` with the top of its capitals at `y` and its start at `x`.
pub fn draw_text(pixmap: &mut Pixmap, x: f32, y: f32, text: &str, scale: f32, rgb: [u8; 3]) {
    if text.trim().is_empty() {
        return;
    }
    // The text is generated here and escaped: it always parses.
    if let Ok(tree) = parse(&text_svg(x, y, text, scale, rgb, pixmap.width(), pixmap.height())) {
        resvg::render(&tree, Transform::identity(), &mut pixmap.as_mut());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ink(pm: &Pixmap) -> Option<(u32, u32, u32, u32)> {
        let (w, h) = (pm.width(), pm.height());
        let mut b: Option<(u32, u32, u32, u32)> = None;
        for y in 0..h {
            for x in 0..w {
                if pm.pixel(x, y).is_some_and(|p| p.alpha() > 128) {
                    b = Some(b.map_or((x, y, x, y), |(a, c, d, e)| (a.min(x), c.min(y), d.max(x), e.max(y))));
                }
            }
        }
        b
    }

    #[test]
    fn capitals_are_seven_pixels_a_scale_where_they_are_asked_for() {
        let mut pm = Pixmap::new(200, 60).unwrap_or_else(|| panic!("pixmap"));
        draw_text(&mut pm, 10.0, 20.0, "HEH", 2.0, [0, 0, 0]);
        let (x0, y0, x1, y1) = ink(&pm).unwrap_or_else(|| panic!("nothing drawn"));
        assert!((y0 as f32 - 20.0).abs() <= 1.0 && ((y1 - y0 + 1) as f32 - 14.0).abs() <= 1.0, "{y0}..{y1}");
        assert!((x0 as f32 - 10.0).abs() <= 3.0, "{x0}");
        let w = text_width_px("HEH", 2.0);
        // The measured width is the advance (side bearings included): a little over the ink.
        let ink_w = (x1 - x0 + 1) as f32;
        assert!(w >= ink_w && w <= ink_w * 1.15 + 2.0, "ink {ink_w} vs measured {w}");
        // Lower case is lower case (the bitmap font drew it as capitals): narrower.
        assert!(text_width_px("heh", 2.0) < w);
        // Nothing for blank text, and markup is text.
        assert_eq!(text_width_px("  ", 2.0), 0.0);
        assert!(text_width_px("<a&b>", 1.0) > text_width_px("ab", 1.0));
    }
}
