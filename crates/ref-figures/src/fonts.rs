//! The embedded fonts, registered once for plotters (text measurement) and usvg (rendering).

use std::sync::{Arc, OnceLock};

use resvg::usvg;

/// usvg's font database: DejaVu Sans (regular only: svg2pdf orders the fonts of a page by a
/// hash map, so a figure with two fonts would not give the same PDF bytes twice), also
/// answering for the generic families (`sans-serif`, `serif`, `monospace`) SVG text may name.
pub(crate) fn database() -> Arc<usvg::fontdb::Database> {
    static DB: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = usvg::fontdb::Database::new();
        db.load_font_data(dejavu::sans::regular().to_vec());
        db.set_sans_serif_family(crate::FONT_FAMILY);
        db.set_serif_family(crate::FONT_FAMILY);
        db.set_monospace_family(crate::FONT_FAMILY);
        Arc::new(db)
    })
    .clone()
}

/// Registers DejaVu Sans with plotters under the generic name its charts use.
pub(crate) fn register_for_plotters() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        use plotters::style::FontStyle;
        // The embedded font is a valid TrueType file; a failure would only mean plotters
        // measures text with its fallback, never a wrong figure.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}
