//! Fits of a study's results: convergence orders in resolution and in wall
//! time, the time to reach a target error, and round targets.

use super::rows::StudyRow;
use serde::Serialize;

/// Least-squares fit `log y = a + s log x`; `None` with fewer than two
/// distinct positive points. Returns the slope `s` and `a`.
pub fn fit_loglog(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return None;
    }
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx <= 1e-24 {
        return None;
    }
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let s = sxy / sxx;
    Some((s, my - s * mx))
}

/// The wall seconds at which a ladder first reaches `target`, interpolated
/// log–log between the rung above the target and the first rung at or
/// below it (`points` in ladder order: (wall, error)). `None` if no rung
/// reaches it; the bool is true when the coarsest rung already does (the
/// time is then an upper bound).
pub fn time_to_target(points: &[(f64, f64)], target: f64) -> Option<(f64, bool)> {
    let k = points.iter().position(|&(_, e)| e <= target)?;
    if k == 0 {
        return Some((points[0].0, true));
    }
    let ((t0, e0), (t1, e1)) = (points[k - 1], points[k]);
    if !(t0 > 0.0 && t1 > 0.0 && e0 > 0.0 && e1 > 0.0) || e0 == e1 {
        return Some((t1, false));
    }
    let f = (target.ln() - e0.ln()) / (e1.ln() - e0.ln());
    Some(((t0.ln() + f * (t1.ln() - t0.ln())).exp(), false))
}

/// Round targets (1, 2, 5 × 10^k) spread over `[lo, hi]`, at most `n`.
pub(super) fn auto_targets(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo > 0.0 && hi > lo && lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let mut all = Vec::new();
    for d in (lo.log10().floor() as i32 - 1)..=(hi.log10().ceil() as i32 + 1) {
        for m in [1.0, 2.0, 5.0] {
            let v = m * 10f64.powi(d);
            // Strictly inside: a target every variant reaches at once, or
            // none reaches, says nothing.
            if v > lo * 1.0001 && v < hi / 1.0001 {
                all.push(v);
            }
        }
    }
    if all.len() <= n {
        return all;
    }
    (0..n)
        .map(|k| all[(k * (all.len() - 1) + (n - 1) / 2) / (n - 1).max(1)])
        .collect()
}

/// A ladder's completed points: (cells along x, wall seconds, error).
pub(super) type Points = Vec<(usize, f64, f64)>;

/// The completed rows with a positive error, by increasing resolution
/// (whatever the order of the ladder).
pub(super) fn completed(rs: &[&StudyRow]) -> Points {
    let mut pts: Points = rs
        .iter()
        .filter(|r| r.status == "completed")
        .filter_map(|r| r.error.map(|e| (r.resolution, r.wall_seconds, e)))
        .filter(|(_, _, e)| *e > 0.0)
        .collect();
    pts.sort_by_key(|q| q.0);
    pts
}

/// The fitted convergence of one case and variant.
#[derive(Debug, Clone, Serialize)]
pub struct Convergence {
    /// Order in resolution: `error ∝ N^-order`.
    pub order: Option<f64>,
    /// Order between successive rungs.
    pub local_orders: Vec<f64>,
    /// Exponent in wall time: `error ∝ wall^slope`.
    pub wall_slope: Option<f64>,
}

/// Fits one variant's ladder.
pub fn convergence(rows: &[&StudyRow]) -> Convergence {
    fit_points(&completed(rows))
}

pub(super) fn fit_points(pts: &Points) -> Convergence {
    let order = fit_loglog(
        &pts.iter()
            .map(|&(n, _, e)| (n as f64, e))
            .collect::<Vec<_>>(),
    )
    .map(|(s, _)| -s);
    let wall_slope =
        fit_loglog(&pts.iter().map(|&(_, t, e)| (t, e)).collect::<Vec<_>>()).map(|(s, _)| s);
    let local_orders = pts
        .windows(2)
        .filter(|w| w[1].0 != w[0].0)
        .map(|w| -(w[1].2 / w[0].2).ln() / (w[1].0 as f64 / w[0].0 as f64).ln())
        .collect();
    Convergence {
        order,
        local_orders,
        wall_slope,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_recovers_a_power_law() {
        let pts: Vec<(f64, f64)> = [16.0, 32.0, 64.0]
            .iter()
            .map(|&n: &f64| (n, 3.0 * n.powf(-2.0)))
            .collect();
        let (s, a) = fit_loglog(&pts).unwrap();
        assert!((s + 2.0).abs() < 1e-12, "{s}");
        assert!((a - 3f64.ln()).abs() < 1e-12);
        assert!(fit_loglog(&pts[..1]).is_none());
        assert!(fit_loglog(&[(1.0, 1.0), (1.0, 2.0)]).is_none());
    }

    #[test]
    fn target_time_interpolates_log_log() {
        // error ∝ wall^-1: reaching 1e-2 from (1 s, 1e-1) and (100 s, 1e-3) takes 10 s.
        let pts = [(1.0, 1e-1), (100.0, 1e-3)];
        let (t, bound) = time_to_target(&pts, 1e-2).unwrap();
        assert!((t - 10.0).abs() < 1e-9 && !bound, "{t}");
        assert_eq!(time_to_target(&pts, 1.0), Some((1.0, true)));
        assert_eq!(time_to_target(&pts, 1e-4), None);
    }

    #[test]
    fn automatic_targets_are_round_and_inside() {
        let t = auto_targets(3e-4, 2e-2, 4);
        assert!(!t.is_empty() && t.len() <= 4, "{t:?}");
        assert!(t.iter().all(|&v| v > 3e-4 && v < 2e-2), "{t:?}");
        assert!(t.windows(2).all(|w| w[0] < w[1]));
        assert!(auto_targets(1.0, 1.0, 4).is_empty());
    }
}
