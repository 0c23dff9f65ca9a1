//! Figures: what the maps (`ref-capture`), recall plots and match pictures (`ref-eval`) draw
//! text with: [`font`], the project's 5x7 bitmap font rendered onto `tiny_skia` pixmaps, so
//! every figure is deterministic (the same inputs give the same PNG bytes) without a font file.

pub mod font;

pub use font::{draw_text, text_height_px, text_width_px};
