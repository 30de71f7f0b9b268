//! PNG pictures of simulation results.
//!
//! * [`field_png`]: a cell field as a colour image (viridis-like map, grey
//!   for NaN) with axes in physical units and a labelled colour bar,
//! * [`field_panels_png`]: several fields on the same grid side by side with
//!   one shared colour range and colour bar (comparisons),
//! * [`line_png`]: line / point plots with a legend and optional logarithmic
//!   axes (profiles against exact solutions, time histories, convergence).
//!
//! Pictures are rendered with plotters' `BitMapBackend` into an in-memory RGB
//! buffer and encoded as PNG with the `image` crate; the functions return the
//! PNG bytes (write them with [`crate::output::atomic::write_atomic`]). The
//! text font (Ubuntu Light, from `epaint_default_fonts`) is compiled in and
//! registered with plotters on first use, so nothing is needed from the
//! system. The functions never panic on bad input: they return a
//! [`PlotError`] or draw what can be drawn.

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;
use plotters::style::register_font;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::sync::Once;

/// Errors of the plotting functions.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    /// Plotters failed to draw (message of the underlying error).
    #[error("plot drawing failed: {0}")]
    Drawing(String),
    /// PNG encoding failed.
    #[error("PNG encoding failed: {0}")]
    Encoding(String),
    /// Nothing to draw: zero cells, no panels or no series.
    #[error("nothing to plot: {0}")]
    EmptyInput(String),
    /// An array does not have the length implied by the other arguments.
    #[error("plot input `{what}`: expected {expected} values, got {actual}")]
    LengthMismatch {
        /// Which array (panel subtitle or series name, and component).
        what: String,
        /// Required length.
        expected: usize,
        /// Given length.
        actual: usize,
    },
    /// No finite (for logarithmic axes: finite and positive) data point in
    /// any series of a line plot, so no axis range can be chosen.
    #[error("no finite data to plot in `{0}`")]
    NoFiniteData(String),
    /// The physical extent is not finite or not increasing (`x0 < x1`,
    /// `y0 < y1`).
    #[error("invalid plot extent {0:?}: need finite x0 < x1 and y0 < y1")]
    InvalidExtent([f64; 4]),
    /// A colour range given explicitly is not finite.
    #[error("invalid colour range ({0}, {1}): bounds must be finite")]
    InvalidRange(f64, f64),
}

/// A cell field to be drawn by [`field_png`].
#[derive(Debug, Clone, Copy)]
pub struct FieldPicture<'a> {
    /// Title drawn on top, e.g. `"density  t = 0.200"`.
    pub title: &'a str,
    /// Number of cells in x.
    pub nx: usize,
    /// Number of cells in y.
    pub ny: usize,
    /// `nx*ny` cell values, row-major with x fastest; row 0 is at the bottom
    /// (y = y0).
    pub values: &'a [f64],
    /// `[x0, x1, y0, y1]` in physical units (axis ticks, aspect ratio).
    pub extent: [f64; 4],
    /// Label of the colour bar (quantity and units).
    pub colorbar_label: &'a str,
    /// Colour range; `None`: min..max of the finite values. Values outside
    /// are clamped to the end colours.
    pub range: Option<(f64, f64)>,
}

/// Drawing style of a [`Series`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeriesStyle {
    /// Points joined by a line (broken at non-finite points).
    Line,
    /// Unconnected filled circles.
    Points,
    /// Points joined by a line, each point marked by a filled circle.
    LinePoints,
    /// A dashed dark-grey line (reference slopes, guides); it does not take
    /// a colour from the palette.
    Dashed,
    /// A dotted dark-grey line (a second guide beside a dashed one); no
    /// palette colour either.
    Dotted,
}

/// A text label at a data point of a [`line_png_labelled`] plot (drawn
/// just above and right of the point).
#[derive(Debug, Clone)]
pub struct PointLabel {
    /// Abscissa in data units.
    pub x: f64,
    /// Ordinate in data units.
    pub y: f64,
    /// The text.
    pub text: String,
}

/// One data set of a [`line_png`] plot.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend entry (an empty name gets no legend entry).
    pub name: &'a str,
    /// Abscissae.
    pub x: &'a [f64],
    /// Ordinates, same length as `x`.
    pub y: &'a [f64],
    /// Line or points.
    pub style: SeriesStyle,
}

// ---------------------------------------------------------------------------
// Fonts, sizes, colours
// ---------------------------------------------------------------------------

const FONT: &str = "sans-serif";
const TITLE_PX: f64 = 22.0;
const SUBTITLE_PX: f64 = 18.0;
const LABEL_PX: f64 = 17.0;
const TICK_PX: f64 = 16.0;
const TICK_LEN: i32 = 6;
const PAD: i32 = 14;
const GREY: [u8; 3] = [150, 150, 150];

/// The TTF used for all text. Ubuntu Light rather than the monospaced Hack:
/// plotters' ab_glyph renderer ignores glyph side bearings, which with a
/// monospaced font opens visible gaps after narrow glyphs ("0. 5").
const FONT_BYTES: &[u8] = epaint_default_fonts::UBUNTU_LIGHT;

static FONTS: Once = Once::new();

/// Registers the built-in font under the generic family names (once).
fn ensure_fonts() {
    FONTS.call_once(|| {
        for family in [FONT, "serif", "monospace"] {
            let _ = register_font(family, FontStyle::Normal, FONT_BYTES);
        }
    });
}

fn font(size: f64) -> FontDesc<'static> {
    (FONT, size).into_font()
}

fn text_style(size: f64, h: HPos, v: VPos) -> TextStyle<'static> {
    font(size).color(&BLACK).pos(Pos::new(h, v))
}

/// Draws unrotated text at pixel `(x, y)`; `v` aligns the digits' cap
/// height (Top / Center) or the baseline (Bottom) with `y`, correcting for
/// where plotters' ab_glyph renderer actually puts the glyphs.
fn put_text<DB: DrawingBackend>(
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
fn text_size(text: &str, size: f64) -> (i32, i32) {
    match font(size).box_size(text) {
        Ok((w, h)) => (w as i32, h as i32),
        Err(_) => (
            (text.chars().count() as f64 * size * 0.6) as i32,
            size as i32,
        ),
    }
}

fn drawing_error<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Drawing(e.to_string())
}

/// Matplotlib's viridis sampled at ten equidistant points.
const VIRIDIS: [[u8; 3]; 10] = [
    [68, 1, 84],
    [72, 40, 120],
    [62, 74, 137],
    [49, 104, 142],
    [38, 130, 142],
    [31, 158, 137],
    [53, 183, 121],
    [110, 206, 88],
    [181, 222, 43],
    [253, 231, 37],
];

/// Colour for `t` in [0, 1] (clamped); grey for NaN.
fn viridis(t: f64) -> [u8; 3] {
    if t.is_nan() {
        return GREY;
    }
    let x = t.clamp(0.0, 1.0) * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |k: usize| (a[k] as f64 + (b[k] as f64 - a[k] as f64) * f).round() as u8;
    [mix(0), mix(1), mix(2)]
}

/// Line colours (matplotlib's "tab10").
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

// ---------------------------------------------------------------------------
// Ranges and ticks
// ---------------------------------------------------------------------------

/// Min and max of the finite values, if any.
fn finite_min_max<'a>(values: impl IntoIterator<Item = &'a f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, &v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Makes `lo < hi` with a finite, positive span (widens degenerate ranges).
fn widen(lo: f64, hi: f64) -> (f64, f64) {
    let (mut lo, mut hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    let span = hi - lo;
    let scale = lo.abs().max(hi.abs());
    if span <= scale * 1e-12 || !span.is_finite() {
        let d = if scale > 0.0 { scale * 0.05 } else { 1.0 };
        let mid = lo / 2.0 + hi / 2.0;
        lo = mid - d;
        hi = mid + d;
    }
    // Keep the span representable.
    if !(hi - lo).is_finite() {
        lo /= 2.0;
        hi /= 2.0;
    }
    (lo.max(-f64::MAX), hi.min(f64::MAX))
}

/// Tick positions with their labels.
#[derive(Debug, Clone, Default)]
struct Ticks {
    major: Vec<(f64, String)>,
    minor: Vec<f64>,
}

impl Ticks {
    fn max_label_width(&self, size: f64) -> i32 {
        self.major
            .iter()
            .map(|(_, s)| text_size(s, size).0)
            .max()
            .unwrap_or(0)
    }

    fn label_for(&self, v: f64) -> String {
        self.major
            .iter()
            .min_by(|a, b| (a.0 - v).abs().total_cmp(&(b.0 - v).abs()))
            .map(|(_, s)| s.clone())
            .unwrap_or_default()
    }
}

/// 1, 2 or 5 times a power of ten, about `span / target`.
fn nice_step(span: f64, target: usize) -> f64 {
    let raw = span / target.max(1) as f64;
    if !(raw.is_finite() && raw > 0.0) {
        return f64::NAN;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    let m = if norm <= 1.0 {
        1.0
    } else if norm <= 2.0 {
        2.0
    } else if norm <= 5.0 {
        5.0
    } else {
        10.0
    };
    m * mag
}

/// Label of a linear tick at `v` for tick spacing `step` on an axis whose
/// largest magnitude is `mag`.
fn format_tick(v: f64, step: f64, mag: f64) -> String {
    // Normalise -0 so that no "-0.0" label appears.
    let v = if v == 0.0 { 0.0 } else { v };
    if !(step.is_finite() && step > 0.0) {
        return format!("{v:.3e}");
    }
    if !(1e-3..1e5).contains(&mag) {
        if v == 0.0 {
            return "0".to_string();
        }
        let digits = (mag.log10().floor() - step.log10().floor()).clamp(0.0, 15.0) as usize;
        format!("{v:.digits$e}")
    } else {
        let digits = (-step.log10().floor()).clamp(0.0, 15.0) as usize;
        format!("{v:.digits$}")
    }
}

/// About `target` nice ticks in `[lo, hi]` (always at least the two ends).
fn linear_ticks(lo: f64, hi: f64, target: usize) -> Ticks {
    let step = nice_step(hi - lo, target);
    let mag = lo.abs().max(hi.abs());
    let mut major = Vec::new();
    if step.is_finite() && step > 0.0 {
        let k0 = (lo / step).ceil();
        let k1 = (hi / step).floor();
        if k0.is_finite() && k1.is_finite() && k1 - k0 < 100.0 {
            let mut k = k0;
            while k <= k1 {
                let v = k * step;
                let v = if v.abs() < step * 1e-9 { 0.0 } else { v };
                if v >= lo - step * 1e-9 && v <= hi + step * 1e-9 {
                    major.push((v.clamp(lo, hi), format_tick(v, step, mag)));
                }
                k += 1.0;
            }
        }
    }
    if major.len() < 2 {
        let s = if step.is_finite() { step } else { hi - lo };
        major = vec![(lo, format_tick(lo, s, mag)), (hi, format_tick(hi, s, mag))];
    }
    Ticks {
        major,
        minor: Vec::new(),
    }
}

/// Label of `m * 10^d` on a logarithmic axis: plain decimals if `plain`
/// (axis within 0.001 .. 9999), otherwise `"{m}e{d}"`.
fn format_log_label(m: u32, d: i32, plain: bool) -> String {
    if plain && (0..=3).contains(&d) {
        format!("{}", m as u64 * 10u64.pow(d as u32))
    } else if plain && (-3..0).contains(&d) {
        format!("{:.*}", (-d) as usize, m as f64 * 10f64.powi(d))
    } else {
        format!("{m}e{d}")
    }
}

/// Ticks for an axis showing `log10(value)` in `[lo, hi]`: decades (every
/// n-th if many), 2 and 5 (or all of 1..9) multiples on short ranges, and
/// minor ticks at 2..9 when each decade is labelled.
fn log_ticks(lo: f64, hi: f64, target: usize) -> Ticks {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0 && span < 700.0) {
        return linear_ticks(lo, hi, target);
    }
    let eps = span * 1e-9;
    let inside = |l: f64| l >= lo - eps && l <= hi + eps;
    let d_lo = lo.floor() as i32;
    let d_hi = hi.ceil() as i32;
    let plain = lo >= -3.0 - eps && hi < 4.0;
    let candidates = |ms: &[u32]| -> Vec<(f64, String)> {
        let mut out = Vec::new();
        for d in d_lo..=d_hi {
            for &m in ms {
                let l = (m as f64).log10() + d as f64;
                if inside(l) {
                    out.push((l.clamp(lo, hi), format_log_label(m, d, plain)));
                }
            }
        }
        out
    };

    let decades = candidates(&[1]);
    let mut ticks = Ticks::default();
    if decades.len() >= 2 {
        let every = decades.len().div_ceil(target.max(2)).max(1);
        ticks.major = decades.into_iter().step_by(every).collect();
        if every == 1 && d_hi - d_lo <= 30 {
            ticks.minor = candidates(&[2, 3, 4, 5, 6, 7, 8, 9])
                .into_iter()
                .map(|(l, _)| l)
                .collect();
        }
    } else {
        let with_25 = candidates(&[1, 2, 5]);
        let all = candidates(&[1, 2, 3, 4, 5, 6, 7, 8, 9]);
        ticks.major = if with_25.len() >= 3 {
            with_25
        } else if all.len() >= 3 {
            all
        } else {
            // Less than about a factor of three: linear ticks in value space.
            let (a, b) = (10f64.powf(lo), 10f64.powf(hi));
            linear_ticks(a, b, target)
                .major
                .into_iter()
                .filter(|(v, _)| *v > 0.0)
                .map(|(v, s)| (v.log10().clamp(lo, hi), s))
                .collect()
        };
        if ticks.major.len() > 2 * target.max(2) {
            let every = ticks.major.len().div_ceil(target.max(2));
            ticks.major = ticks.major.into_iter().step_by(every).collect();
        }
        if ticks.major.len() < 2 {
            ticks.major = vec![
                (lo, format!("{:.3e}", 10f64.powf(lo))),
                (hi, format!("{:.3e}", 10f64.powf(hi))),
            ];
        }
    }
    ticks
}

/// Ticks along an axis of `len_px` pixels, reduced until the labels fit.
fn fitted_ticks(lo: f64, hi: f64, len_px: i32, horizontal: bool) -> Ticks {
    let per = if horizontal { 90 } else { 40 };
    let mut target = (len_px / per).clamp(2, 8) as usize;
    loop {
        let t = linear_ticks(lo, hi, target);
        let need = if horizontal {
            t.major.len() as i32 * (t.max_label_width(TICK_PX) + 12)
        } else {
            t.major.len() as i32 * (text_size("0", TICK_PX).1 + 8)
        };
        if need <= len_px || target <= 2 {
            return t;
        }
        target -= 1;
    }
}

// ---------------------------------------------------------------------------
// Field pictures
// ---------------------------------------------------------------------------

/// A pixel rectangle (top-left corner, size).
#[derive(Debug, Clone, Copy)]
struct PixRect {
    x: i32,
    y: i32,
    w: i32,
    h: i32,
}

/// An RGB image buffer.
struct Canvas {
    w: u32,
    h: u32,
    buf: Vec<u8>,
}

impl Canvas {
    fn new(w: u32, h: u32) -> Self {
        Self {
            w,
            h,
            buf: vec![255; w as usize * h as usize * 3],
        }
    }

    fn set(&mut self, x: i32, y: i32, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.w && (y as u32) < self.h {
            let k = (y as usize * self.w as usize + x as usize) * 3;
            self.buf[k..k + 3].copy_from_slice(&c);
        }
    }

    fn encode_png(&self) -> Result<Vec<u8>, PlotError> {
        use image::ImageEncoder as _;
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(&self.buf, self.w, self.h, image::ColorType::Rgb8)
            .map_err(|e| PlotError::Encoding(e.to_string()))?;
        Ok(out)
    }
}

/// Paints the cells of a field into `r` (nearest-cell sampling).
fn paint_field(c: &mut Canvas, r: PixRect, nx: usize, ny: usize, values: &[f64], lo: f64, hi: f64) {
    let inv = 1.0 / (hi - lo);
    let cols: Vec<usize> = (0..r.w)
        .map(|px| (((px as f64 + 0.5) / r.w as f64 * nx as f64) as usize).min(nx - 1))
        .collect();
    for py in 0..r.h {
        let j = ((((r.h - 1 - py) as f64 + 0.5) / r.h as f64 * ny as f64) as usize).min(ny - 1);
        let row = &values[j * nx..(j + 1) * nx];
        for (px, &i) in cols.iter().enumerate() {
            let v = row[i];
            let colour = if v.is_nan() {
                GREY
            } else {
                viridis((v - lo) * inv)
            };
            c.set(r.x + px as i32, r.y + py, colour);
        }
    }
}

/// Paints a vertical colour bar (low values at the bottom).
fn paint_colorbar(c: &mut Canvas, r: PixRect) {
    for py in 0..r.h {
        let t = ((r.h - 1 - py) as f64 + 0.5) / r.h as f64;
        let colour = viridis(t);
        for px in 0..r.w {
            c.set(r.x + px, r.y + py, colour);
        }
    }
}

/// Pixel column of the physical coordinate `t` in [0, 1] across `r`, so
/// that 0 and 1 fall on the frame lines just outside the image.
fn map_x(r: PixRect, t: f64) -> i32 {
    (r.x - 1) + (t.clamp(0.0, 1.0) * (r.w + 1) as f64).round() as i32
}

fn map_y(r: PixRect, t: f64) -> i32 {
    (r.y + r.h) - (t.clamp(0.0, 1.0) * (r.h + 1) as f64).round() as i32
}

/// Image area size for a physical aspect ratio (height / width).
fn image_size(aspect: f64, max_w: i32, max_h: i32) -> (i32, i32) {
    const MIN_SIDE: i32 = 120;
    let aspect = if aspect.is_finite() && aspect > 0.0 {
        aspect
    } else {
        1.0
    };
    if aspect <= max_h as f64 / max_w as f64 {
        let h = ((max_w as f64 * aspect).round() as i32).max(MIN_SIDE);
        (max_w, h)
    } else {
        let w = ((max_h as f64 / aspect).round() as i32).max(MIN_SIDE);
        (w, max_h)
    }
}

/// Shared implementation of [`field_png`] and [`field_panels_png`].
fn render_fields(
    title: &str,
    nx: usize,
    ny: usize,
    extent: [f64; 4],
    panels: &[(&str, &[f64])],
    colorbar_label: &str,
    range: Option<(f64, f64)>,
) -> Result<Vec<u8>, PlotError> {
    ensure_fonts();
    if nx == 0 || ny == 0 {
        return Err(PlotError::EmptyInput(format!("grid of {nx} x {ny} cells")));
    }
    if panels.is_empty() {
        return Err(PlotError::EmptyInput("no panels".to_string()));
    }
    let n_cells = nx
        .checked_mul(ny)
        .ok_or_else(|| PlotError::EmptyInput(format!("grid of {nx} x {ny} cells is too large")))?;
    for (name, v) in panels {
        if v.len() != n_cells {
            return Err(PlotError::LengthMismatch {
                what: name.to_string(),
                expected: n_cells,
                actual: v.len(),
            });
        }
    }
    let [x0, x1, y0, y1] = extent;
    let valid = extent.iter().all(|v| v.is_finite())
        && x0 < x1
        && y0 < y1
        && (x1 - x0).is_finite()
        && (y1 - y0).is_finite();
    if !valid {
        return Err(PlotError::InvalidExtent(extent));
    }

    // Colour range.
    let (lo, hi) = match range {
        Some((a, b)) => {
            if !(a.is_finite() && b.is_finite()) {
                return Err(PlotError::InvalidRange(a, b));
            }
            widen(a, b)
        }
        None => {
            let mm = finite_min_max(panels.iter().flat_map(|(_, v)| v.iter()));
            let (a, b) = mm.unwrap_or((0.0, 1.0));
            widen(a, b)
        }
    };

    // Geometry.
    let n = panels.len() as i32;
    let (max_w, max_h) = if n == 1 {
        (800, 800)
    } else {
        ((1400 / n).clamp(240, 560), 640)
    };
    let (pw, ph) = image_size((y1 - y0) / (x1 - x0), max_w, max_h);
    let xt = fitted_ticks(x0, x1, pw, true);
    let yt = fitted_ticks(y0, y1, ph, false);
    let ct = fitted_ticks(lo, hi, ph, false);

    let (_, tick_h) = text_size("0.123456789", TICK_PX);
    let (_, label_h) = text_size("xy", LABEL_PX);
    let (title_w, title_h) = text_size(title, TITLE_PX);
    let has_sub = panels.iter().any(|(s, _)| !s.is_empty());
    let (_, sub_h) = text_size("Ag", SUBTITLE_PX);
    let sub_w = panels
        .iter()
        .map(|(s, _)| text_size(s, SUBTITLE_PX).0)
        .max()
        .unwrap_or(0);
    // Panels are separated enough for their subtitles and for the last /
    // first x tick labels of neighbours.
    let gap = if n > 1 {
        24.max(sub_w - pw + 12)
            .max(xt.max_label_width(TICK_PX) + 12)
    } else {
        0
    };
    const CB_GAP: i32 = 22;
    const CB_W: i32 = 22;

    let left0 = PAD + label_h + 8 + yt.max_label_width(TICK_PX) + 6 + TICK_LEN;
    let top =
        PAD + if title.is_empty() { 0 } else { title_h + 12 } + if has_sub { sub_h + 8 } else { 0 };
    let bottom = TICK_LEN + 4 + tick_h + 8 + label_h + PAD;
    let right = CB_GAP + CB_W + TICK_LEN + 5 + ct.max_label_width(TICK_PX) + 10 + label_h + PAD;
    let content_w = left0 + n * pw + (n - 1) * gap + right;
    let extra = (title_w + 2 * PAD - content_w).max(0);
    let left = left0 + extra / 2;
    let total_w = content_w + extra;
    let total_h = top + ph + bottom;

    let rects: Vec<PixRect> = (0..n)
        .map(|k| PixRect {
            x: left + k * (pw + gap),
            y: top,
            w: pw,
            h: ph,
        })
        .collect();
    let cb = PixRect {
        x: left + n * pw + (n - 1) * gap + CB_GAP,
        y: top,
        w: CB_W,
        h: ph,
    };

    let mut canvas = Canvas::new(total_w as u32, total_h as u32);
    for (r, (_, v)) in rects.iter().zip(panels) {
        paint_field(&mut canvas, *r, nx, ny, v, lo, hi);
    }
    paint_colorbar(&mut canvas, cb);

    {
        let (w, h) = (canvas.w, canvas.h);
        let root = BitMapBackend::with_buffer(&mut canvas.buf, (w, h)).into_drawing_area();
        let black = BLACK.stroke_width(1);
        let frame =
            |r: PixRect| Rectangle::new([(r.x - 1, r.y - 1), (r.x + r.w, r.y + r.h)], black);
        let line = |a: (i32, i32), b: (i32, i32)| PathElement::new(vec![a, b], black);
        let rotated = font(LABEL_PX)
            .transform(FontTransform::Rotate270)
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Center));

        if !title.is_empty() {
            put_text(
                &root,
                title,
                (total_w / 2, PAD),
                TITLE_PX,
                HPos::Center,
                VPos::Top,
            )?;
        }

        for (k, (r, (sub, values))) in rects.iter().zip(panels).enumerate() {
            root.draw(&frame(*r)).map_err(drawing_error)?;
            if !sub.is_empty() {
                put_text(
                    &root,
                    sub,
                    (r.x + r.w / 2, r.y - 10),
                    SUBTITLE_PX,
                    HPos::Center,
                    VPos::Bottom,
                )?;
            }
            // x axis.
            for (v, s) in &xt.major {
                let px = map_x(*r, (v - x0) / (x1 - x0));
                root.draw(&line((px, r.y + r.h), (px, r.y + r.h + TICK_LEN)))
                    .map_err(drawing_error)?;
                put_text(
                    &root,
                    s,
                    (px, r.y + r.h + TICK_LEN + 5),
                    TICK_PX,
                    HPos::Center,
                    VPos::Top,
                )?;
            }
            put_text(
                &root,
                "x",
                (r.x + r.w / 2, r.y + r.h + TICK_LEN + 5 + tick_h + 8),
                LABEL_PX,
                HPos::Center,
                VPos::Top,
            )?;
            // y axis (labels on the first panel only).
            for (v, s) in &yt.major {
                let py = map_y(*r, (v - y0) / (y1 - y0));
                root.draw(&line((r.x - 1 - TICK_LEN, py), (r.x - 1, py)))
                    .map_err(drawing_error)?;
                if k == 0 {
                    put_text(
                        &root,
                        s,
                        (r.x - 1 - TICK_LEN - 4, py),
                        TICK_PX,
                        HPos::Right,
                        VPos::Center,
                    )?;
                }
            }
            if k == 0 {
                root.draw(&Text::new(
                    "y",
                    (left - (left0 - PAD) + label_h / 2, r.y + r.h / 2),
                    rotated.clone(),
                ))
                .map_err(drawing_error)?;
            }
            if finite_min_max(values.iter()).is_none() {
                put_text(
                    &root,
                    "no finite values",
                    (r.x + r.w / 2, r.y + r.h / 2),
                    LABEL_PX,
                    HPos::Center,
                    VPos::Center,
                )?;
            }
        }

        // Colour bar.
        root.draw(&frame(cb)).map_err(drawing_error)?;
        for (v, s) in &ct.major {
            let py = map_y(cb, (v - lo) / (hi - lo));
            root.draw(&line((cb.x + cb.w, py), (cb.x + cb.w + TICK_LEN, py)))
                .map_err(drawing_error)?;
            put_text(
                &root,
                s,
                (cb.x + cb.w + TICK_LEN + 5, py),
                TICK_PX,
                HPos::Left,
                VPos::Center,
            )?;
        }
        if !colorbar_label.is_empty() {
            let x = cb.x + cb.w + TICK_LEN + 5 + ct.max_label_width(TICK_PX) + 10 + label_h / 2;
            root.draw(&Text::new(
                colorbar_label.to_string(),
                (x, cb.y + cb.h / 2),
                rotated.clone(),
            ))
            .map_err(drawing_error)?;
        }
        root.present().map_err(drawing_error)?;
    }
    canvas.encode_png()
}

/// Image of a cell field with a viridis-like colour map, axes with ticks in
/// physical units and a colour bar with labelled ticks, as PNG bytes.
///
/// The image area is about 800 px on its long side with the physical aspect
/// ratio of `extent`, but at least 120 px on its short side so that thin
/// strips stay readable. NaN cells are drawn grey; values outside the colour
/// range take the end colours. A constant field (or range with min == max)
/// gets a widened range; an all-NaN field is drawn grey with the note
/// "no finite values".
///
/// # Errors
/// [`PlotError::EmptyInput`] for zero cells, [`PlotError::LengthMismatch`] if
/// `values.len() != nx*ny`, [`PlotError::InvalidExtent`],
/// [`PlotError::InvalidRange`] for a non-finite explicit range, and drawing /
/// encoding failures.
pub fn field_png(p: &FieldPicture) -> Result<Vec<u8>, PlotError> {
    render_fields(
        p.title,
        p.nx,
        p.ny,
        p.extent,
        &[("", p.values)],
        p.colorbar_label,
        p.range,
    )
}

/// Several fields on the same `nx × ny` grid drawn side by side, each with
/// its subtitle, all with the same colour range (`range`, or min..max of the
/// finite values of all panels) and one shared colour bar; used for
/// comparisons such as "with / without volume evolution". Panel values are
/// laid out as in [`FieldPicture::values`].
///
/// # Errors
/// As [`field_png`]; [`PlotError::EmptyInput`] also for an empty `panels`.
pub fn field_panels_png(
    title: &str,
    nx: usize,
    ny: usize,
    extent: [f64; 4],
    panels: &[(&str, &[f64])],
    colorbar_label: &str,
    range: Option<(f64, f64)>,
) -> Result<Vec<u8>, PlotError> {
    render_fields(title, nx, ny, extent, panels, colorbar_label, range)
}

// ---------------------------------------------------------------------------
// Line plots
// ---------------------------------------------------------------------------

/// A series prepared for drawing: valid points in axis coordinates
/// (log10 already applied), split at invalid points.
struct Prepared {
    segments: Vec<Vec<(f64, f64)>>,
}

fn prepare(s: &Series, log_x: bool, log_y: bool) -> Prepared {
    let tf = |v: f64, log: bool| {
        if log {
            if v > 0.0 {
                Some(v.log10())
            } else {
                None
            }
        } else {
            Some(v)
        }
    };
    let mut segments = Vec::new();
    let mut cur = Vec::new();
    for (&x, &y) in s.x.iter().zip(s.y) {
        match (tf(x, log_x), tf(y, log_y)) {
            (Some(a), Some(b)) if a.is_finite() && b.is_finite() => cur.push((a, b)),
            _ => {
                if !cur.is_empty() {
                    segments.push(std::mem::take(&mut cur));
                }
            }
        }
    }
    if !cur.is_empty() {
        segments.push(cur);
    }
    Prepared { segments }
}

/// Axis range with a margin of `frac` of the span on both sides.
fn padded(lo: f64, hi: f64, frac: f64, log: bool) -> (f64, f64) {
    let (lo, hi) = if log && (hi - lo <= 1e-9 || (hi - lo).is_nan()) {
        (lo - 0.5, hi + 0.5)
    } else {
        widen(lo, hi)
    };
    let d = (hi - lo) * frac;
    widen(lo - d, hi + d)
}

/// A linear axis with explicitly given major (labelled) and minor ticks.
struct TickAxis {
    lo: f64,
    hi: f64,
    major: Vec<f64>,
    minor: Vec<f64>,
}

impl TickAxis {
    fn new(range: (f64, f64), ticks: &Ticks) -> Self {
        Self {
            lo: range.0,
            hi: range.1,
            major: ticks.major.iter().map(|t| t.0).collect(),
            minor: ticks.minor.clone(),
        }
    }
}

impl Ranged for TickAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let t = (value - self.lo) / (self.hi - self.lo);
        let t = if t.is_nan() {
            0.0
        } else {
            t.clamp(-10.0, 11.0)
        };
        limit.0 + (t * (limit.1 - limit.0) as f64).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor.clone()
        } else {
            self.major.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.lo..self.hi
    }
}

/// The legend corner with the least data under it. `size` is the legend's
/// size as a fraction of the plotting area.
fn legend_position(
    all: &[Prepared],
    xr: (f64, f64),
    yr: (f64, f64),
    size: (f64, f64),
) -> SeriesLabelPosition {
    let (fu, fv) = (size.0.clamp(0.05, 0.6), size.1.clamp(0.05, 0.6));
    // (position, u range, v range) in normalised axis coordinates.
    let corners = [
        (
            SeriesLabelPosition::UpperRight,
            (1.0 - fu, 1.0),
            (1.0 - fv, 1.0),
        ),
        (SeriesLabelPosition::UpperLeft, (0.0, fu), (1.0 - fv, 1.0)),
        (SeriesLabelPosition::LowerRight, (1.0 - fu, 1.0), (0.0, fv)),
        (SeriesLabelPosition::LowerLeft, (0.0, fu), (0.0, fv)),
    ];
    let mut counts = [0usize; 4];
    let mut count = |u: f64, v: f64| {
        for (k, (_, ur, vr)) in corners.iter().enumerate() {
            if u >= ur.0 && u <= ur.1 && v >= vr.0 && v <= vr.1 {
                counts[k] += 1;
            }
        }
    };
    let norm = |(x, y): (f64, f64)| ((x - xr.0) / (xr.1 - xr.0), (y - yr.0) / (yr.1 - yr.0));
    for p in all {
        for seg in &p.segments {
            let mut prev: Option<(f64, f64)> = None;
            for &q in seg {
                let (u, v) = norm(q);
                count(u, v);
                // Sample the connecting line too (the style is not known
                // here; points-only series are counted a little too much).
                if let Some((u0, v0)) = prev {
                    for k in 1..8 {
                        let t = k as f64 / 8.0;
                        count(u0 + (u - u0) * t, v0 + (v - v0) * t);
                    }
                }
                prev = Some((u, v));
            }
        }
    }
    let best = (0..4).min_by_key(|&k| (counts[k], k)).unwrap_or(0);
    corners[best].0.clone()
}

/// Line / point plot with legend, as PNG bytes (900 × 600 px).
///
/// `log_x` / `log_y` select logarithmic axes; points with non-positive
/// coordinates on a logarithmic axis are skipped. Lines are broken at
/// non-finite (or skipped) points. Axis ranges cover all drawable points of
/// all series; degenerate ranges are widened. Series with an empty name get
/// no legend entry; the legend goes into the corner with the least data.
///
/// # Errors
/// [`PlotError::EmptyInput`] for no series, [`PlotError::LengthMismatch`]
/// if a series' `x` and `y` differ in length, [`PlotError::NoFiniteData`]
/// if no series has a drawable point, and drawing / encoding failures.
pub fn line_png(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    log_x: bool,
    log_y: bool,
) -> Result<Vec<u8>, PlotError> {
    line_png_labelled(title, x_label, y_label, series, log_x, log_y, &[])
}

/// Splits a polyline (axis coordinates) into dashes and gaps of length
/// `dash`, measured in axis-normalised units (1 = the width of the plot).
fn dashes(seg: &[(f64, f64)], xr: (f64, f64), yr: (f64, f64), dash: f64) -> Vec<Vec<(f64, f64)>> {
    let dash = dash.max(1e-4);
    let (sx, sy) = ((xr.1 - xr.0).max(1e-300), (yr.1 - yr.0).max(1e-300));
    let mut out = Vec::new();
    let mut on = true;
    let mut left = dash;
    let mut cur = vec![];
    for w in seg.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (((b.0 - a.0) / sx).powi(2) + ((b.1 - a.1) / sy).powi(2)).sqrt();
        let mut t = 0.0;
        if on && cur.is_empty() {
            cur.push(a);
        }
        while len > 0.0 && (1.0 - t) * len > left {
            t += left / len;
            let p = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            if on {
                cur.push(p);
                out.push(std::mem::take(&mut cur));
            } else {
                cur.push(p);
            }
            on = !on;
            left = dash;
        }
        left -= (1.0 - t) * len;
        if on {
            cur.push(b);
        }
    }
    if on && cur.len() > 1 {
        out.push(cur);
    }
    out
}

/// [`line_png`] with text labels at data points (e.g. the resolution of
/// each point of a convergence plot). Labels at points that cannot be drawn
/// (non-positive on a logarithmic axis, non-finite) are skipped.
///
/// # Errors
/// As [`line_png`].
pub fn line_png_labelled(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    log_x: bool,
    log_y: bool,
    labels: &[PointLabel],
) -> Result<Vec<u8>, PlotError> {
    ensure_fonts();
    if series.is_empty() {
        return Err(PlotError::EmptyInput("no series".to_string()));
    }
    for s in series {
        if s.x.len() != s.y.len() {
            return Err(PlotError::LengthMismatch {
                what: format!("{} (y)", s.name),
                expected: s.x.len(),
                actual: s.y.len(),
            });
        }
    }
    let prepared: Vec<Prepared> = series.iter().map(|s| prepare(s, log_x, log_y)).collect();
    let pts = || prepared.iter().flat_map(|p| p.segments.iter().flatten());
    let (Some(xmm), Some(ymm)) = (
        finite_min_max(pts().map(|p| &p.0)),
        finite_min_max(pts().map(|p| &p.1)),
    ) else {
        return Err(PlotError::NoFiniteData(title.to_string()));
    };
    let xr = padded(xmm.0, xmm.1, 0.02, log_x);
    let yr = padded(ymm.0, ymm.1, 0.05, log_y);

    const W: u32 = 900;
    const H: u32 = 600;
    let xt = if log_x {
        log_ticks(xr.0, xr.1, 8)
    } else {
        linear_ticks(xr.0, xr.1, 8)
    };
    let yt = if log_y {
        log_ticks(yr.0, yr.1, 7)
    } else {
        linear_ticks(yr.0, yr.1, 7)
    };
    let (_, label_h) = text_size("xy", LABEL_PX);
    let (_, tick_h) = text_size("0", TICK_PX);
    let y_area = yt.max_label_width(TICK_PX) + 12 + label_h + 10;
    let x_area = tick_h + 12 + label_h + 10;

    // Legend size relative to the (approximate) plotting area.
    let named: Vec<&str> = series
        .iter()
        .map(|s| s.name)
        .filter(|n| !n.is_empty())
        .collect();
    let legend_w = 30
        + 22
        + named
            .iter()
            .map(|n| text_size(n, TICK_PX).0)
            .max()
            .unwrap_or(0);
    let legend_h = named.len() as i32 * (TICK_PX as i32 + 6) + 12;
    let plot_w = W as i32 - y_area - 4 * PAD;
    let plot_h = H as i32 - x_area - 2 * PAD - if title.is_empty() { 0 } else { 40 };
    let legend_size = (
        (legend_w + 14) as f64 / plot_w.max(1) as f64,
        (legend_h + 14) as f64 / plot_h.max(1) as f64,
    );

    let mut canvas = Canvas::new(W, H);
    {
        let root = BitMapBackend::with_buffer(&mut canvas.buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(drawing_error)?;
        let x_range = TickAxis::new(xr, &xt);
        let y_range = TickAxis::new(yr, &yt);
        let mut builder = ChartBuilder::on(&root);
        builder
            .margin(PAD as u32)
            .margin_right(3 * PAD as u32)
            .x_label_area_size(x_area as u32)
            .y_label_area_size(y_area as u32);
        if !title.is_empty() {
            builder.caption(title, font(TITLE_PX));
        }
        let mut chart = builder
            .build_cartesian_2d(x_range, y_range)
            .map_err(drawing_error)?;
        let x_fmt = |v: &f64| xt.label_for(*v);
        let y_fmt = |v: &f64| yt.label_for(*v);
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .label_style(font(TICK_PX))
            .axis_desc_style(font(LABEL_PX))
            .bold_line_style(RGBColor(215, 215, 215).stroke_width(1))
            .light_line_style(RGBColor(238, 238, 238).stroke_width(1))
            .axis_style(BLACK.stroke_width(1))
            .draw()
            .map_err(drawing_error)?;

        // Lines first, so that markers stay visible on top of them.
        let mut order: Vec<usize> = (0..series.len()).collect();
        order.sort_by_key(|&k| series[k].style == SeriesStyle::Points);
        // Dashed guides take no palette colour.
        let palette_index: Vec<usize> = series
            .iter()
            .scan(0usize, |n, s| {
                let k = *n;
                if !matches!(s.style, SeriesStyle::Dashed | SeriesStyle::Dotted) {
                    *n += 1;
                }
                Some(k)
            })
            .collect();
        for k in order {
            let (s, p) = (&series[k], &prepared[k]);
            let colour = PALETTE[palette_index[k] % PALETTE.len()];
            let anno = match s.style {
                SeriesStyle::Dashed | SeriesStyle::Dotted => {
                    let dotted = s.style == SeriesStyle::Dotted;
                    let style = RGBColor(70, 70, 70).stroke_width(1);
                    let dash = if dotted { 0.007 } else { 0.025 };
                    let pieces: Vec<Vec<(f64, f64)>> = p
                        .segments
                        .iter()
                        .flat_map(|seg| dashes(seg, xr, yr, dash))
                        .collect();
                    let anno = chart
                        .draw_series(pieces.into_iter().map(|d| PathElement::new(d, style)))
                        .map_err(drawing_error)?;
                    if !s.name.is_empty() {
                        let piece =
                            move |a: i32, b: i32| PathElement::new(vec![(a, 0), (b, 0)], style);
                        if dotted {
                            anno.legend(move |(x, y)| {
                                EmptyElement::at((x, y))
                                    + piece(0, 2)
                                    + piece(5, 7)
                                    + piece(10, 12)
                                    + piece(15, 17)
                                    + piece(20, 22)
                            });
                        } else {
                            anno.legend(move |(x, y)| {
                                EmptyElement::at((x, y)) + piece(0, 8) + piece(14, 22)
                            });
                        }
                    }
                    anno
                }
                SeriesStyle::LinePoints => {
                    let line = colour.stroke_width(2);
                    let dot = colour.filled();
                    chart
                        .draw_series(
                            p.segments
                                .iter()
                                .map(|seg| PathElement::new(seg.clone(), line)),
                        )
                        .map_err(drawing_error)?;
                    let anno = chart
                        .draw_series(p.segments.iter().flatten().map(|&q| Circle::new(q, 4, dot)))
                        .map_err(drawing_error)?;
                    if !s.name.is_empty() {
                        anno.legend(move |(x, y)| {
                            EmptyElement::at((x, y))
                                + PathElement::new(vec![(0, 0), (22, 0)], line)
                                + Circle::new((11, 0), 4, dot)
                        });
                    }
                    anno
                }
                SeriesStyle::Line => {
                    let style = colour.stroke_width(2);
                    let anno = chart
                        .draw_series(
                            p.segments
                                .iter()
                                .map(|seg| PathElement::new(seg.clone(), style)),
                        )
                        .map_err(drawing_error)?;
                    if !s.name.is_empty() {
                        anno.legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 22, y)], style)
                        });
                    }
                    anno
                }
                SeriesStyle::Points => {
                    let style = colour.filled();
                    let anno = chart
                        .draw_series(
                            p.segments
                                .iter()
                                .flatten()
                                .map(|&q| Circle::new(q, 3, style)),
                        )
                        .map_err(drawing_error)?;
                    if !s.name.is_empty() {
                        anno.legend(move |(x, y)| Circle::new((x + 11, y), 4, style));
                    }
                    anno
                }
            };
            if !s.name.is_empty() {
                anno.label(s.name);
            }
        }
        let tf = |v: f64, log: bool| {
            if log {
                (v > 0.0).then(|| v.log10())
            } else {
                Some(v)
            }
        };
        let mut placed: Vec<((f64, f64), &str)> = Vec::new();
        for l in labels {
            let (Some(a), Some(b)) = (tf(l.x, log_x), tf(l.y, log_y)) else {
                continue;
            };
            if !(a.is_finite() && b.is_finite()) {
                continue;
            }
            // The same text at (nearly) the same place once: coinciding
            // points of several series would print it on top of itself.
            let near = |q: &((f64, f64), &str)| {
                q.1 == l.text
                    && ((q.0 .0 - a) / (xr.1 - xr.0)).abs() < 0.04
                    && ((q.0 .1 - b) / (yr.1 - yr.0)).abs() < 0.04
            };
            if !placed.iter().any(near) {
                placed.push(((a, b), l.text.as_str()));
            }
        }
        let label_font = font(TICK_PX - 2.0).color(&RGBColor(60, 60, 60));
        chart
            .draw_series(placed.into_iter().map(|(q, text)| {
                EmptyElement::at(q) + Text::new(text.to_string(), (6, -18), label_font.clone())
            }))
            .map_err(drawing_error)?;

        if series.iter().any(|s| !s.name.is_empty()) {
            chart
                .configure_series_labels()
                .position(legend_position(&prepared, xr, yr, legend_size))
                .margin(12)
                .legend_area_size(30)
                .label_font(font(TICK_PX))
                .background_style(WHITE.mix(0.9))
                .border_style(RGBColor(120, 120, 120))
                .draw()
                .map_err(drawing_error)?;
        }
        root.present().map_err(drawing_error)?;
    }
    canvas.encode_png()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: &[u8]) -> image::RgbImage {
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        image::load_from_memory(bytes)
            .expect("decodable PNG")
            .to_rgb8()
    }

    /// Writes pictures for visual inspection when `FLIPMHD_PLOT_CHECK` names
    /// a directory.
    fn keep(name: &str, bytes: &[u8]) {
        if let Ok(dir) = std::env::var("FLIPMHD_PLOT_CHECK") {
            let dir = std::path::Path::new(&dir);
            std::fs::create_dir_all(dir).unwrap();
            std::fs::write(dir.join(name), bytes).unwrap();
        }
    }

    fn bump(nx: usize, ny: usize, extent: [f64; 4]) -> Vec<f64> {
        let mut v = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let x = extent[0] + (i as f64 + 0.5) / nx as f64 * (extent[1] - extent[0]);
                let y = extent[2] + (j as f64 + 0.5) / ny as f64 * (extent[3] - extent[2]);
                v.push(1.0 + (-(x * x + y * y) * 8.0).exp() + 0.3 * y);
            }
        }
        v
    }

    fn picture<'a>(values: &'a [f64], nx: usize, ny: usize, extent: [f64; 4]) -> FieldPicture<'a> {
        FieldPicture {
            title: "density  t = 0.200",
            nx,
            ny,
            values,
            extent,
            colorbar_label: "density",
            range: None,
        }
    }

    #[test]
    fn field_png_square() {
        let e = [-0.5, 0.5, -0.5, 0.5];
        let v = bump(64, 64, e);
        let png = field_png(&picture(&v, 64, 64, e)).unwrap();
        let img = decode(&png);
        keep("field_square.png", &png);
        assert!(img.width() > 800 && img.width() < 1200, "{}", img.width());
        assert!(
            img.height() > 800 && img.height() < 1000,
            "{}",
            img.height()
        );
        // The image area contains viridis colours, not only white.
        let coloured = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert!(coloured > 600 * 600);
    }

    #[test]
    fn field_png_thin_strip_and_tall() {
        let e = [0.0, 1.0, 0.0, 0.01];
        let v = bump(200, 2, e);
        let png = field_png(&picture(&v, 200, 2, e)).unwrap();
        let img = decode(&png);
        keep("field_strip.png", &png);
        assert!(img.height() >= 120 + 60, "{}", img.height());

        let e = [0.0, 0.25, 0.0, 4.0];
        let v = bump(8, 128, e);
        let png = field_png(&picture(&v, 8, 128, e)).unwrap();
        let img = decode(&png);
        keep("field_tall.png", &png);
        assert!(img.height() > 800 && img.height() < 1000);
        assert!(img.width() >= 120);
    }

    #[test]
    fn field_png_pixel_orientation() {
        // 2 x 2 field: bottom row low, top row high; range fixed so the
        // bottom-left corner is the darkest colour and top the brightest.
        let v = [0.0, 0.0, 1.0, 1.0];
        let mut p = picture(&v, 2, 2, [0.0, 1.0, 0.0, 1.0]);
        p.range = Some((0.0, 1.0));
        p.title = "";
        let img = decode(&field_png(&p).unwrap());
        // Find the image area by the darkest viridis colour.
        let low = viridis(0.0);
        let high = viridis(1.0);
        let (mut low_y, mut high_y) = (Vec::new(), Vec::new());
        for (_, y, px) in img.enumerate_pixels() {
            if px.0 == low {
                low_y.push(y);
            }
            if px.0 == high {
                high_y.push(y);
            }
        }
        assert!(!low_y.is_empty() && !high_y.is_empty());
        let mean = |v: &[u32]| v.iter().map(|&y| y as f64).sum::<f64>() / v.len() as f64;
        assert!(mean(&low_y) > mean(&high_y), "row 0 must be at the bottom");
    }

    #[test]
    fn field_png_constant_nan_and_extreme() {
        // A thin strip keeps these (many) pictures small and the test fast.
        let e = [0.0, 1.0, 0.0, 0.1];
        for values in [
            vec![3.0; 16],
            vec![0.0; 16],
            vec![f64::NAN; 16],
            vec![f64::INFINITY; 16],
            {
                let mut v = vec![1.0; 16];
                v[3] = f64::NAN;
                v[5] = f64::NEG_INFINITY;
                v[7] = 2.0;
                v
            },
            [1e-300, 2e-300, 3e-300, 4e-300].repeat(4),
            [-f64::MAX, f64::MAX].repeat(8),
            [1.0, 1.0 + 1e-13].repeat(8),
        ] {
            let png = field_png(&picture(&values, 4, 4, e)).unwrap();
            decode(&png);
        }
        let nan = vec![f64::NAN; 16];
        keep(
            "field_nan.png",
            &field_png(&picture(&nan, 4, 4, e)).unwrap(),
        );
        // Explicit ranges: reversed and degenerate are accepted.
        let v = vec![0.5; 16];
        for r in [(1.0, 0.0), (0.5, 0.5), (-1e300, 1e300)] {
            let mut p = picture(&v, 4, 4, e);
            p.range = Some(r);
            decode(&field_png(&p).unwrap());
        }
    }

    #[test]
    fn field_png_errors() {
        let e = [0.0, 1.0, 0.0, 1.0];
        let v = vec![1.0; 6];
        assert!(matches!(
            field_png(&picture(&v, 4, 4, e)),
            Err(PlotError::LengthMismatch {
                expected: 16,
                actual: 6,
                ..
            })
        ));
        assert!(matches!(
            field_png(&picture(&[], 0, 4, e)),
            Err(PlotError::EmptyInput(_))
        ));
        let v = vec![1.0; 4];
        for bad in [
            [0.0, 0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 1.0],
            [0.0, f64::NAN, 0.0, 1.0],
            [-f64::MAX, f64::MAX, 0.0, 1.0],
        ] {
            assert!(matches!(
                field_png(&picture(&v, 2, 2, bad)),
                Err(PlotError::InvalidExtent(_))
            ));
        }
        let mut p = picture(&v, 2, 2, e);
        p.range = Some((0.0, f64::NAN));
        assert!(matches!(field_png(&p), Err(PlotError::InvalidRange(..))));
    }

    #[test]
    fn field_panels() {
        let e = [-1.0, 1.0, -0.5, 0.5];
        let a = bump(80, 40, e);
        let b: Vec<f64> = a.iter().map(|v| v * 0.9).collect();
        let png = field_panels_png(
            "pressure  t = 1.000",
            80,
            40,
            e,
            &[
                ("with volume evolution", &a),
                ("without volume evolution", &b),
            ],
            "pressure",
            None,
        )
        .unwrap();
        let img = decode(&png);
        keep("field_panels.png", &png);
        assert!(img.width() > 1000);

        let one = field_panels_png("", 80, 40, e, &[("only", &a)], "", Some((0.0, 2.0))).unwrap();
        decode(&one);
        let nan = vec![f64::NAN; 80 * 40];
        let three = field_panels_png(
            "three",
            80,
            40,
            e,
            &[("a", &a), ("nan", &nan), ("", &b)],
            "p",
            None,
        )
        .unwrap();
        decode(&three);

        assert!(matches!(
            field_panels_png("t", 80, 40, e, &[], "", None),
            Err(PlotError::EmptyInput(_))
        ));
        assert!(matches!(
            field_panels_png("t", 80, 40, e, &[("a", &a), ("short", &a[1..])], "", None),
            Err(PlotError::LengthMismatch { ref what, .. }) if what == "short"
        ));
    }

    #[test]
    fn line_plots() {
        let x: Vec<f64> = (0..=200).map(|i| i as f64 / 200.0).collect();
        let exact: Vec<f64> = x
            .iter()
            .map(|&x| if x < 0.5 { 1.0 } else { 0.125 })
            .collect();
        let num: Vec<f64> = x
            .iter()
            .map(|&x| 0.5625 - 0.4375 * ((x - 0.5) * 40.0).tanh())
            .collect();
        let xs: Vec<f64> = x.iter().step_by(5).copied().collect();
        let ns: Vec<f64> = num.iter().step_by(5).copied().collect();
        let png = line_png(
            "Sod shock tube  t = 0.200",
            "x",
            "density",
            &[
                Series {
                    name: "exact",
                    x: &x,
                    y: &exact,
                    style: SeriesStyle::Line,
                },
                Series {
                    name: "FLIP",
                    x: &xs,
                    y: &ns,
                    style: SeriesStyle::Points,
                },
            ],
            false,
            false,
        )
        .unwrap();
        let img = decode(&png);
        keep("line_profile.png", &png);
        assert_eq!((img.width(), img.height()), (900, 600));

        let n = [16.0, 32.0, 64.0, 128.0, 256.0];
        let err: Vec<f64> = n.iter().map(|n: &f64| 0.3 / n.powi(2)).collect();
        let first: Vec<f64> = n.iter().map(|n: &f64| 0.5 / n).collect();
        let png = line_png(
            "convergence",
            "cells",
            "L1 error",
            &[
                Series {
                    name: "L1 error",
                    x: &n,
                    y: &err,
                    style: SeriesStyle::Points,
                },
                Series {
                    name: "2nd order",
                    x: &n,
                    y: &err,
                    style: SeriesStyle::Line,
                },
                Series {
                    name: "1st order",
                    x: &n,
                    y: &first,
                    style: SeriesStyle::Line,
                },
            ],
            true,
            true,
        )
        .unwrap();
        keep("line_loglog.png", &png);
        assert_eq!(decode(&png).dimensions(), (900, 600));

        let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.01).collect();
        let e: Vec<f64> = t.iter().map(|t| 1.0 + 1e-6 * (t * 30.0).sin()).collect();
        let png = line_png(
            "energy",
            "t",
            "E",
            &[Series {
                name: "total",
                x: &t,
                y: &e,
                style: SeriesStyle::Line,
            }],
            false,
            true,
        )
        .unwrap();
        keep("line_history.png", &png);
        decode(&png);
    }

    #[test]
    fn line_plot_edge_cases() {
        let s = |name, x, y| Series {
            name,
            x,
            y,
            style: SeriesStyle::Line,
        };
        // Constant, single point, NaN gaps, empty series alongside data,
        // non-positive values on log axes, unnamed series.
        let x = [0.0, 1.0, 2.0, 3.0];
        let c = [2.0; 4];
        let gaps = [1.0, f64::NAN, 3.0, f64::INFINITY];
        let neg = [-1.0, 0.0, 1.0, 10.0];
        let cases: Vec<(Vec<Series>, bool, bool)> = vec![
            (vec![s("const", &x, &c)], false, false),
            (vec![s("one", &x[..1], &c[..1])], false, false),
            (vec![s("one", &x[1..2], &c[..1])], true, true),
            (
                vec![s("gaps", &x, &gaps), s("empty", &[], &[])],
                false,
                false,
            ),
            (vec![s("neg", &x, &neg)], true, true),
            (vec![s("", &x, &neg)], false, false),
            (
                vec![s("tiny", &x, &[1e-300, 2e-300, 3e-300, 4e-300])],
                false,
                true,
            ),
            (
                vec![s("huge", &x, &[-f64::MAX, f64::MAX, 0.0, 1.0])],
                false,
                false,
            ),
            (
                vec![s("close", &[1.0, 1.0 + 1e-15], &[1.0, 1.0])],
                true,
                false,
            ),
        ];
        for (series, lx, ly) in &cases {
            let png = line_png("edge", "x", "y", series, *lx, *ly).unwrap();
            decode(&png);
        }
        assert!(matches!(
            line_png("t", "x", "y", &[], false, false),
            Err(PlotError::EmptyInput(_))
        ));
        assert!(matches!(
            line_png("t", "x", "y", &[s("nan", &x, &[f64::NAN; 4])], false, false),
            Err(PlotError::NoFiniteData(_))
        ));
        assert!(matches!(
            line_png("t", "x", "y", &[s("neg", &x, &[-1.0; 4])], false, true),
            Err(PlotError::NoFiniteData(_))
        ));
        assert!(matches!(
            line_png("t", "x", "y", &[s("bad", &x, &c[..2])], false, false),
            Err(PlotError::LengthMismatch {
                expected: 4,
                actual: 2,
                ..
            })
        ));
    }

    #[test]
    fn tick_helpers() {
        let t = linear_ticks(0.0, 1.0, 5);
        let labels: Vec<&str> = t.major.iter().map(|m| m.1.as_str()).collect();
        assert_eq!(labels, ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
        let t = linear_ticks(-0.5, 0.5, 4);
        assert!(t.major.iter().any(|m| m.1 == "0.0"));
        assert!(!t.major.iter().any(|m| m.1.starts_with("-0.0")));
        let t = linear_ticks(0.0, 1e-6, 4);
        assert!(t.major.iter().any(|m| m.1.contains('e')));
        let t = log_ticks(-3.0, 0.0, 8);
        let labels: Vec<&str> = t.major.iter().map(|m| m.1.as_str()).collect();
        assert_eq!(labels, ["0.001", "0.01", "0.1", "1"]);
        let t = log_ticks(-5.0, -2.0, 8);
        let labels: Vec<&str> = t.major.iter().map(|m| m.1.as_str()).collect();
        assert_eq!(labels, ["1e-5", "1e-4", "1e-3", "1e-2"]);
        assert_eq!(t.minor.len(), 24);
        let t = log_ticks(-20.0, 20.0, 8);
        assert!(t.major.len() <= 8 && t.major.len() >= 2);
        assert!(log_ticks(0.1, 0.2, 8).major.len() >= 2);
        for (lo, hi) in [(0.0, 0.0), (1.0, 1.0), (-f64::MAX, f64::MAX), (5.0, -5.0)] {
            let (a, b) = widen(lo, hi);
            assert!(a < b && (b - a).is_finite(), "{a} {b}");
            assert!(linear_ticks(a, b, 6).major.len() >= 2);
        }
        assert_eq!(viridis(0.0), VIRIDIS[0]);
        assert_eq!(viridis(1.0), VIRIDIS[9]);
        assert_eq!(viridis(f64::NAN), GREY);
    }
}
