//! A figure as an SVG document, and its PNG and PDF renderings.

use resvg::usvg;
use tiny_skia::{Pixmap, Transform};

/// Why a figure could not be made.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// The SVG could not be parsed (a bug in the code that wrote it).
    #[error("figure: not valid SVG: {0}")]
    Svg(String),
    /// Drawing or encoding failed.
    #[error("figure: {0}")]
    Draw(String),
}

/// The usvg options every figure is read with: the embedded fonts only.
pub(crate) fn options() -> usvg::Options<'static> {
    usvg::Options { fontdb: crate::fonts::database(), font_family: crate::FONT_FAMILY.into(), ..Default::default() }
}

/// Parses an SVG document with the embedded fonts.
pub(crate) fn parse(svg: &str) -> Result<usvg::Tree, FigureError> {
    usvg::Tree::from_str(svg, &options()).map_err(|e| FigureError::Svg(e.to_string()))
}

/// A figure: an SVG document whose text is DejaVu Sans.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Figure {
    /// The document.
    pub svg: String,
}

impl Figure {
    /// The figure rendered at `scale` pixels per SVG unit on white, as PNG bytes.
    pub fn png(&self, scale: f32) -> Result<Vec<u8>, FigureError> {
        let tree = parse(&self.svg)?;
        let size = tree.size();
        let (w, h) = ((size.width() * scale).ceil() as u32, (size.height() * scale).ceil() as u32);
        let mut pm = Pixmap::new(w.max(1), h.max(1)).ok_or_else(|| FigureError::Draw(format!("{w}x{h} pixels")))?;
        pm.fill(tiny_skia::Color::WHITE);
        resvg::render(&tree, Transform::from_scale(scale, scale), &mut pm.as_mut());
        pm.encode_png().map_err(|e| FigureError::Draw(e.to_string()))
    }

    /// The figure as a one-page PDF, text embedded as text (selectable, subset font).
    pub fn pdf(&self) -> Result<Vec<u8>, FigureError> {
        let tree = parse(&self.svg)?;
        svg2pdf::to_pdf(&tree, svg2pdf::ConversionOptions::default(), svg2pdf::PageOptions::default())
            .map(canonical_resources)
            .map_err(|e| FigureError::Draw(format!("PDF: {e}")))
    }

    /// The figure's files: `svg`, `png` (at twice the SVG's size, for print) and `pdf`, as
    /// (extension, bytes).
    pub fn files(&self) -> Result<Vec<(&'static str, Vec<u8>)>, FigureError> {
        self.files_at(2.0)
    }

    /// [`Figure::files`] with the PNG at `png_scale` pixels per SVG unit (1 for pictures of
    /// images, so each image pixel stays one pixel).
    pub fn files_at(&self, png_scale: f32) -> Result<Vec<(&'static str, Vec<u8>)>, FigureError> {
        Ok(vec![("svg", self.svg.clone().into_bytes()), ("png", self.png(png_scale)?), ("pdf", self.pdf()?)])
    }

    /// The file for `extension` (`svg`, `png` at `png_scale`, or `pdf`), `None` for another.
    pub fn file(&self, extension: &str, png_scale: f32) -> Result<Option<Vec<u8>>, FigureError> {
        Ok(match extension.to_ascii_lowercase().as_str() {
            "svg" => Some(self.svg.clone().into_bytes()),
            "png" => Some(self.png(png_scale)?),
            "pdf" => Some(self.pdf()?),
            _ => None,
        })
    }
}

/// An SVG `<image>` element showing PNG bytes at `(x, y)`, `w` x `h` units, embedded as a
/// `data:` URI and drawn without smoothing (so at one pixel per unit each image pixel is one
/// output pixel, and zooming in shows pixels).
pub fn png_element(x: f32, y: f32, w: u32, h: u32, png: &[u8]) -> String {
    use base64::Engine as _;
    format!(
        "<image x=\"{x}\" y=\"{y}\" width=\"{w}\" height=\"{h}\" image-rendering=\"optimizeSpeed\" \
         preserveAspectRatio=\"none\" href=\"data:image/png;base64,{}\"/>",
        base64::engine::general_purpose::STANDARD.encode(png)
    )
}

/// The resource sub-dictionaries svg2pdf 0.13 writes (`ResourceContainer::finish`).
const RESOURCE_KINDS: [&[u8]; 6] = [b"/XObject", b"/Pattern", b"/ExtGState", b"/Shading", b"/Font", b"/ColorSpace"];

/// svg2pdf 0.13 writes the entries of each resource sub-dictionary of a page (`/XObject`,
/// `/ExtGState`, ...: one `/name ...` line each) in the order of a `HashMap`, so a figure with
/// two images or several opacities would differ from run to run. This sorts those lines in
/// place: the same bytes in another order, so every object keeps its length and offset and the
/// cross-reference table stays valid. Stream data is skipped; a block that is not all one-line
/// entries is left as it is.
fn canonical_resources(mut pdf: Vec<u8>) -> Vec<u8> {
    let find = |hay: &[u8], needle: &[u8], from: usize| {
        hay.get(from..).and_then(|h| h.windows(needle.len()).position(|w| w == needle)).map(|p| p + from)
    };
    let mut i = 0;
    while i < pdf.len() {
        // `i` is at the start of a line. Stream contents are skipped.
        if pdf[i..].starts_with(b"stream\n") {
            i = find(&pdf, b"\nendstream", i + 6).map_or(pdf.len(), |e| e + 1);
            continue;
        }
        let Some(eol) = find(&pdf, b"\n", i) else { break };
        let line = pdf[i..eol].trim_ascii();
        let opens =
            RESOURCE_KINDS.iter().any(|k| line.len() == k.len() + 3 && line.starts_with(k) && line.ends_with(b" <<"));
        if !opens {
            i = eol + 1;
            continue;
        }
        // The entry lines up to the closing `>>`.
        let body = eol + 1;
        let mut end = body;
        let mut lines: Vec<Vec<u8>> = Vec::new();
        let mut closed = false;
        while let Some(next) = find(&pdf, b"\n", end) {
            let l = &pdf[end..next];
            if l.trim_ascii() == b">>" {
                closed = true;
                break;
            }
            if !l.trim_ascii().starts_with(b"/") || l.windows(2).any(|w| w == b"<<" || w == b">>") {
                break;
            }
            lines.push(l.to_vec());
            end = next + 1;
        }
        if closed && lines.len() > 1 {
            lines.sort();
            let sorted: Vec<u8> = lines.iter().flat_map(|l| l.iter().copied().chain([b'\n'])).collect();
            pdf[body..end].copy_from_slice(&sorted);
        }
        i = end.max(eol + 1);
    }
    pdf
}

/// Escapes text for an SVG document.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_entries_are_sorted_in_place_and_streams_are_left_alone() {
        let pdf = b"4 0 obj\n<<\n  /Resources <<\n    /ExtGState <<\n      /gs2 11 0 R\n      /gs0 9 0 R\n      /gs1 10 0 R\n    >>\n    /Font <<\n      /fo0 1 0 R\n    >>\n  >>\n>>\nendobj\n5 0 obj\n<<\n  /Length 40\n>>\nstream\n    /XObject <<\n      /b 1 0 R\n      /a 2 0 R\n    >>\nendstream\nendobj\n".to_vec();
        let out = canonical_resources(pdf.clone());
        assert_eq!(out.len(), pdf.len());
        let text = String::from_utf8_lossy(&out);
        assert!(text.contains("      /gs0 9 0 R\n      /gs1 10 0 R\n      /gs2 11 0 R\n"), "{text}");
        // The stream's look-alike is data: untouched.
        assert!(text.contains("      /b 1 0 R\n      /a 2 0 R\n"), "{text}");
        // Everything outside the sorted block is the same bytes.
        let (a, b) = (text.find("/ExtGState").unwrap_or(0), text.find("    >>\n    /Font").unwrap_or(0));
        assert_eq!(out[..a], pdf[..a]);
        assert_eq!(out[b..], pdf[b..]);
    }

    #[test]
    fn a_figure_with_images_and_opacities_gives_the_same_pdf_every_time() {
        let png = {
            let mut pm = Pixmap::new(4, 3).unwrap_or_else(|| panic!("pixmap"));
            pm.fill(tiny_skia::Color::from_rgba8(10, 200, 30, 255));
            pm.encode_png().unwrap_or_else(|e| panic!("{e}"))
        };
        let mut svg = String::from("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"20\" height=\"10\">");
        svg.push_str(&png_element(0.0, 0.0, 4, 3, &png));
        svg.push_str(&png_element(10.0, 0.0, 4, 3, &png));
        for (k, o) in [0.2, 0.4, 0.6, 0.8].iter().enumerate() {
            svg.push_str(&format!(
                "<line x1=\"0\" y1=\"{k}\" x2=\"20\" y2=\"5\" stroke=\"red\" stroke-opacity=\"{o}\"/>"
            ));
        }
        svg.push_str("</svg>");
        let fig = Figure { svg };
        let first = fig.pdf().unwrap_or_else(|e| panic!("{e}"));
        for _ in 0..8 {
            assert!(fig.pdf().unwrap_or_else(|e| panic!("{e}")) == first, "the PDF changed between runs");
        }
    }
}
