//! Text: the built-in font, registered with plotters on first use, the
//! size of each kind of text, and text measured and drawn where it belongs.

use super::error::{drawing_error, PlotError};
use plotters::prelude::*;
use plotters::style::register_font;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::sync::Once;

/// The family the built-in font is registered under and drawn with.
const FONT: &str = "sans-serif";
/// Text sizes in pixels: titles, panel subtitles, axis labels, tick labels.
pub(super) const TITLE_PX: f64 = 22.0;
pub(super) const SUBTITLE_PX: f64 = 18.0;
pub(super) const LABEL_PX: f64 = 17.0;
pub(super) const TICK_PX: f64 = 16.0;

/// The TTF used for all text. Ubuntu Light rather than the monospaced Hack:
/// plotters' ab_glyph renderer ignores glyph side bearings, which with a
/// monospaced font opens visible gaps after narrow glyphs ("0. 5").
const FONT_BYTES: &[u8] = epaint_default_fonts::UBUNTU_LIGHT;

static FONTS: Once = Once::new();

/// Registers the built-in font under the generic family names (once).
pub(super) fn ensure_fonts() {
    FONTS.call_once(|| {
        for family in [FONT, "serif", "monospace"] {
            let _ = register_font(family, FontStyle::Normal, FONT_BYTES);
        }
    });
}

/// The built-in font at `size` pixels.
pub(super) fn font(size: f64) -> FontDesc<'static> {
    (FONT, size).into_font()
}

/// Black text of `size` anchored at `(h, v)`.
fn text_style(size: f64, h: HPos, v: VPos) -> TextStyle<'static> {
    font(size).color(&BLACK).pos(Pos::new(h, v))
}

/// Draws unrotated text at pixel `(x, y)`; `v` aligns the digits' cap
/// height (Top / Center) or the baseline (Bottom) with `y`, correcting for
/// where plotters' ab_glyph renderer actually puts the glyphs.
pub(super) fn put_text<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    text: &str,
    (x, y): (i32, i32),
    size: f64,
    h: HPos,
    v: VPos,
) -> Result<(), PlotError> {
    let dy = match v {
        VPos::Top => 0.12,
        VPos::Center => -0.19,
        VPos::Bottom => -0.5,
    } * size;
    root.draw(&Text::new(
        text.to_string(),
        (x, y + dy.round() as i32),
        text_style(size, h, VPos::Top),
    ))
    .map_err(drawing_error)
}

/// Width and height in pixels of `text` (rough estimate if the font fails).
pub(super) fn text_size(text: &str, size: f64) -> (i32, i32) {
    match font(size).box_size(text) {
        Ok((w, h)) => (w as i32, h as i32),
        Err(_) => (
            (text.chars().count() as f64 * size * 0.6) as i32,
            size as i32,
        ),
    }
}
