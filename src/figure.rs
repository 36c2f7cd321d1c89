//! What every figure shares: the font that plotters draws text with.
//!
//! plotters lays out and draws text through `ab_glyph` with fonts the
//! program registers. The font is DejaVu Sans, embedded by the `dejavu`
//! crate, so SVG and PNG figures need no system font.

use plotters::style::FontStyle;
use std::sync::OnceLock;

/// The family name figures ask plotters for.
pub const FONT: &str = "sans-serif";

/// Registers DejaVu Sans (regular and bold) as [`FONT`], once per process.
/// Every function that draws text calls this first.
pub fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            for (style, bytes) in [
                (FontStyle::Normal, dejavu::sans::regular()),
                (FontStyle::Bold, dejavu::sans::bold()),
            ] {
                plotters::style::register_font(FONT, style, bytes).map_err(|_| {
                    format!("the embedded font ({}) is not a valid font", style.as_str())
                })?;
            }
            Ok(())
        })
        .clone()
}
