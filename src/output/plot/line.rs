//! Line and point plots: several series with a legend in the emptiest
//! corner, optional logarithmic axes, dashed and dotted guides, and text
//! labels at data points.

use super::canvas::{Canvas, PAD};
use super::colour::PALETTE;
use super::error::{drawing_error, PlotError};
use super::text::{ensure_fonts, font, text_size, LABEL_PX, TICK_PX, TITLE_PX};
use super::ticks::{finite_min_max, linear_ticks, log_ticks, padded, TickAxis};
use plotters::prelude::*;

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

/// The coordinate of `v` on an axis (`log`: its log10; none where not
/// positive).
fn to_axis(v: f64, log: bool) -> Option<f64> {
    if log {
        (v > 0.0).then(|| v.log10())
    } else {
        Some(v)
    }
}

/// A series prepared for drawing: valid points in axis coordinates
/// (log10 already applied), split at invalid points.
struct Prepared {
    segments: Vec<Vec<(f64, f64)>>,
}

/// `s` prepared for drawing on axes that are logarithmic where `log_x`,
/// `log_y` say.
fn prepare(s: &Series, log_x: bool, log_y: bool) -> Prepared {
    let mut segments = Vec::new();
    let mut cur = Vec::new();
    for (&x, &y) in s.x.iter().zip(s.y) {
        match (to_axis(x, log_x), to_axis(y, log_y)) {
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

        draw_series(&mut chart, series, &prepared, xr, yr)?;
        draw_point_labels(&mut chart, labels, (log_x, log_y), xr, yr)?;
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

/// The chart a line plot draws into.
type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<TickAxis, TickAxis>>;

/// Draws each series in its style (lines first, so that markers stay
/// visible on top of them), with its legend entry.
fn draw_series<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    series: &[Series],
    prepared: &[Prepared],
    xr: (f64, f64),
    yr: (f64, f64),
) -> Result<(), PlotError> {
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
                    let piece = move |a: i32, b: i32| PathElement::new(vec![(a, 0), (b, 0)], style);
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
                    anno.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], style));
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
    Ok(())
}

/// Draws the labels that can be drawn (each text once where points
/// coincide).
fn draw_point_labels<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    labels: &[PointLabel],
    (log_x, log_y): (bool, bool),
    xr: (f64, f64),
    yr: (f64, f64),
) -> Result<(), PlotError> {
    let mut placed: Vec<((f64, f64), &str)> = Vec::new();
    for l in labels {
        let (Some(a), Some(b)) = (to_axis(l.x, log_x), to_axis(l.y, log_y)) else {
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

    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::testing::{decode, keep};
    use super::*;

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
}
