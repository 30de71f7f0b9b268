//! Field pictures: cell fields as colour images with axes in physical
//! units and a labelled colour bar, alone or as panels side by side with
//! one colour range.

use super::canvas::{Canvas, PixRect, PAD};
use super::colour::{viridis, GREY};
use super::error::{drawing_error, PlotError};
use super::text::{
    ensure_fonts, font, put_text, text_size, LABEL_PX, SUBTITLE_PX, TICK_PX, TITLE_PX,
};
use super::ticks::{finite_min_max, fitted_ticks, widen, Ticks};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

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

/// Length in pixels of an axis tick.
const TICK_LEN: i32 = 6;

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

/// Pixel row of the physical coordinate `t` in [0, 1] up `r` (see
/// [`map_x`]).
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

/// Refuses an empty grid, no panels, a panel whose length is not the
/// grid's, and an extent that is not finite and increasing.
fn check_fields(
    nx: usize,
    ny: usize,
    extent: [f64; 4],
    panels: &[(&str, &[f64])],
) -> Result<(), PlotError> {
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
    Ok(())
}

/// The colour range: `range` where given (it must be finite), else min..max
/// of the finite values of all panels; widened where degenerate.
fn colour_range(
    range: Option<(f64, f64)>,
    panels: &[(&str, &[f64])],
) -> Result<(f64, f64), PlotError> {
    Ok(match range {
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
    })
}

/// Where everything of a field picture goes, in pixels, with the ticks of
/// its axes and colour bar.
struct Layout {
    /// `[x0, x1, y0, y1]` in physical units.
    extent: [f64; 4],
    /// The colour range.
    range: (f64, f64),
    xt: Ticks,
    yt: Ticks,
    ct: Ticks,
    tick_h: i32,
    label_h: i32,
    /// Left edge of the first panel, before centring under a wide title.
    left0: i32,
    /// Left edge of the first panel.
    left: i32,
    total_w: i32,
    total_h: i32,
    /// The panels' image areas.
    rects: Vec<PixRect>,
    /// The colour bar.
    cb: PixRect,
}

impl Layout {
    /// The layout of `panels` under `title` over `extent`, coloured over
    /// `(lo, hi)`.
    fn new(
        title: &str,
        extent: [f64; 4],
        panels: &[(&str, &[f64])],
        (lo, hi): (f64, f64),
    ) -> Layout {
        let [x0, x1, y0, y1] = extent;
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
        let top = PAD
            + if title.is_empty() { 0 } else { title_h + 12 }
            + if has_sub { sub_h + 8 } else { 0 };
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
        Layout {
            extent,
            range: (lo, hi),
            xt,
            yt,
            ct,
            tick_h,
            label_h,
            left0,
            left,
            total_w,
            total_h,
            rects,
            cb,
        }
    }
}

/// Frames, titles, axes with their ticks and labels, and the colour bar's
/// ticks and label, drawn over the painted `canvas`.
fn annotate(
    canvas: &mut Canvas,
    l: &Layout,
    title: &str,
    panels: &[(&str, &[f64])],
    colorbar_label: &str,
) -> Result<(), PlotError> {
    let (w, h) = (canvas.w, canvas.h);
    let [x0, x1, y0, y1] = l.extent;
    let (lo, hi) = l.range;
    let root = BitMapBackend::with_buffer(&mut canvas.buf, (w, h)).into_drawing_area();
    let black = BLACK.stroke_width(1);
    let frame = |r: PixRect| Rectangle::new([(r.x - 1, r.y - 1), (r.x + r.w, r.y + r.h)], black);
    let line = |a: (i32, i32), b: (i32, i32)| PathElement::new(vec![a, b], black);
    let rotated = font(LABEL_PX)
        .transform(FontTransform::Rotate270)
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Center));

    if !title.is_empty() {
        put_text(
            &root,
            title,
            (l.total_w / 2, PAD),
            TITLE_PX,
            HPos::Center,
            VPos::Top,
        )?;
    }

    for (k, (r, (sub, values))) in l.rects.iter().zip(panels).enumerate() {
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
        for (v, s) in &l.xt.major {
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
            (r.x + r.w / 2, r.y + r.h + TICK_LEN + 5 + l.tick_h + 8),
            LABEL_PX,
            HPos::Center,
            VPos::Top,
        )?;
        // y axis (labels on the first panel only).
        for (v, s) in &l.yt.major {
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
                (l.left - (l.left0 - PAD) + l.label_h / 2, r.y + r.h / 2),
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
    root.draw(&frame(l.cb)).map_err(drawing_error)?;
    for (v, s) in &l.ct.major {
        let py = map_y(l.cb, (v - lo) / (hi - lo));
        root.draw(&line(
            (l.cb.x + l.cb.w, py),
            (l.cb.x + l.cb.w + TICK_LEN, py),
        ))
        .map_err(drawing_error)?;
        put_text(
            &root,
            s,
            (l.cb.x + l.cb.w + TICK_LEN + 5, py),
            TICK_PX,
            HPos::Left,
            VPos::Center,
        )?;
    }
    if !colorbar_label.is_empty() {
        let x = l.cb.x + l.cb.w + TICK_LEN + 5 + l.ct.max_label_width(TICK_PX) + 10 + l.label_h / 2;
        root.draw(&Text::new(
            colorbar_label.to_string(),
            (x, l.cb.y + l.cb.h / 2),
            rotated.clone(),
        ))
        .map_err(drawing_error)?;
    }
    root.present().map_err(drawing_error)?;
    Ok(())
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
    check_fields(nx, ny, extent, panels)?;
    let (lo, hi) = colour_range(range, panels)?;
    let l = Layout::new(title, extent, panels, (lo, hi));
    let mut canvas = Canvas::new(l.total_w as u32, l.total_h as u32);
    for (r, (_, v)) in l.rects.iter().zip(panels) {
        paint_field(&mut canvas, *r, nx, ny, v, lo, hi);
    }
    paint_colorbar(&mut canvas, l.cb);
    annotate(&mut canvas, &l, title, panels, colorbar_label)?;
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

#[cfg(test)]
mod tests {
    use super::super::testing::{decode, keep};
    use super::*;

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
}
