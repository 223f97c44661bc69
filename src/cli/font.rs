//! The one font both plots (`peghole plot`, `peghole stability --plot`) draw text with.
//!
//! plotters' `ab_glyph` backend needs a registered font even for SVG, and its default `ttf`
//! backend would link the system fontconfig; embedding one font keeps plots working on a bare
//! machine.

use anyhow::anyhow;
use plotters::style::FontStyle;

/// DejaVu Sans 2.37 (Bitstream Vera licence, `assets/fonts/LICENSE-DejaVu.txt`).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The family name plots ask for.
pub(crate) const FONT_FAMILY: &str = "sans-serif";

/// Registers the embedded font under [`FONT_FAMILY`] (idempotent).
pub(crate) fn register_font() -> anyhow::Result<()> {
    plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT)
        .map_err(|_| anyhow!("the embedded font is not a valid TrueType font"))
}
