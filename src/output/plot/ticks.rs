//! Axis ranges and ticks: nice linear and logarithmic ticks with their
//! labels, ticks reduced until their labels fit, and the axis type that
//! hands them to plotters.

use super::text::{text_size, TICK_PX};
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;
use std::ops::Range;

/// Min and max of the finite values, if any.
pub(super) fn finite_min_max<'a>(values: impl IntoIterator<Item = &'a f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, &v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Makes `lo < hi` with a finite, positive span (widens degenerate ranges).
pub(super) fn widen(lo: f64, hi: f64) -> (f64, f64) {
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
pub(super) struct Ticks {
    /// Labelled ticks: position and label.
    pub(super) major: Vec<(f64, String)>,
    /// Unlabelled ticks.
    minor: Vec<f64>,
}

impl Ticks {
    /// The width in pixels of the widest label in text of `size`.
    pub(super) fn max_label_width(&self, size: f64) -> i32 {
        self.major
            .iter()
            .map(|(_, s)| text_size(s, size).0)
            .max()
            .unwrap_or(0)
    }

    /// The label of the major tick nearest `v`.
    pub(super) fn label_for(&self, v: f64) -> String {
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
pub(super) fn linear_ticks(lo: f64, hi: f64, target: usize) -> Ticks {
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
pub(super) fn log_ticks(lo: f64, hi: f64, target: usize) -> Ticks {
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
pub(super) fn fitted_ticks(lo: f64, hi: f64, len_px: i32, horizontal: bool) -> Ticks {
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

/// Axis range with a margin of `frac` of the span on both sides.
pub(super) fn padded(lo: f64, hi: f64, frac: f64, log: bool) -> (f64, f64) {
    let (lo, hi) = if log && (hi - lo <= 1e-9 || (hi - lo).is_nan()) {
        (lo - 0.5, hi + 0.5)
    } else {
        widen(lo, hi)
    };
    let d = (hi - lo) * frac;
    widen(lo - d, hi + d)
}

/// A linear axis with explicitly given major (labelled) and minor ticks.
pub(super) struct TickAxis {
    lo: f64,
    hi: f64,
    major: Vec<f64>,
    minor: Vec<f64>,
}

impl TickAxis {
    /// The axis over `range` with `ticks`.
    pub(super) fn new(range: (f64, f64), ticks: &Ticks) -> Self {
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

#[cfg(test)]
mod tests {
    use super::*;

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
    }
}
