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
            .map_err(|e| FigureError::Draw(format!("PDF: {e}")))
    }

    /// The figure's files: `svg`, `png` (at twice the SVG's size, for print) and `pdf`, as
    /// (extension, bytes).
    pub fn files(&self) -> Result<Vec<(&'static str, Vec<u8>)>, FigureError> {
        Ok(vec![("svg", self.svg.clone().into_bytes()), ("png", self.png(2.0)?), ("pdf", self.pdf()?)])
    }
}

/// Escapes text for an SVG document.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}
