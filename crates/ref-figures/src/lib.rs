//! Figures: what every picture the project draws is made with.
//!
//! - [`chart`]: line charts (recall against yaw with intervals, MMA curves, loss curves) laid
//!   out by `plotters` as SVG;
//! - [`Figure`]: an SVG document, rendered to PNG by `resvg` and to PDF by `svg2pdf`; pictures
//!   of images (match pictures) embed them as PNG ([`png_element`]) under vector lines and text;
//! - [`text`]: labels on raster pictures (maps, match pictures), drawn by `resvg` onto
//!   `tiny_skia` pixmaps.
//!
//! All text is set in DejaVu Sans, embedded in the binary (the `dejavu` crate): measuring
//! (plotters), rendering (resvg) and embedding (svg2pdf) use the same font, no output depends
//! on the fonts a machine has, and the same inputs give the same bytes in every format.

pub mod chart;
mod fonts;
pub mod render;
pub mod text;

pub use chart::{LineChart, Series};
pub use render::{Figure, FigureError, png_element};
pub use text::{draw_text, text_element, text_height_px, text_width_px};

/// The family all text is set in.
pub const FONT_FAMILY: &str = "DejaVu Sans";
