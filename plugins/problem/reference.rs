//! Stored reference solutions for problems with no closed form (Brio–Wu,
//! Orszag–Tang): converged high-resolution runs of ours, block-averaged to
//! a coarse grid and kept under `tests/reference/` (compiled into the
//! program, so a run needs no file). Each file says how it was made;
//! `cargo run --release --example make_reference -- …` remakes it.

use crate::grid::Stagger;
use crate::plugins::problem::Observation;
use serde::{Deserialize, Serialize};

/// A block-averaged density field at one time.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reference {
    /// What run this is and how it was made (the command).
    pub made_by: String,
    /// Its time.
    pub time: f64,
    /// Cells of the stored field (x, y); `ny = 1` for a 1D profile.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Domain `[x0, x1, y0, y1]`.
    pub domain: [f64; 4],
    /// Cell densities, x fastest.
    pub density: Vec<f64>,
}

impl Reference {
    /// Parses a stored reference (a malformed one is a build error of the
    /// program, caught by the tests).
    pub fn parse(text: &str) -> Reference {
        serde_json::from_str(text).expect("stored reference parses")
    }

    /// The Orszag–Tang reference at t = 0.5.
    pub fn orszag_tang() -> Option<Reference> {
        Some(Reference::parse(include_str!(
            "../../tests/reference/orszag_tang.json"
        )))
    }

    /// The Brio–Wu reference at t = 0.1.
    pub fn brio_wu() -> Option<Reference> {
        Some(Reference::parse(include_str!(
            "../../tests/reference/brio_wu.json"
        )))
    }

    /// Mean `|ρ − ρ_ref|` on the coarser of the two grids along each axis
    /// (both block-averaged onto it); `None` when the run is not at the
    /// reference's time or domain, or the grids do not nest.
    pub fn density_l1(&self, obs: &Observation) -> Option<f64> {
        let g = obs.grid;
        if (obs.time - self.time).abs() > 1e-9 * self.time.max(1.0) {
            return None;
        }
        let d = [g.x.lo, g.x.hi(), g.y.lo, g.y.hi()];
        // A 1D profile (ny = 1) holds for any strip width.
        let checked = if self.ny == 1 { 2 } else { 4 };
        if d[..checked]
            .iter()
            .zip(&self.domain)
            .any(|(a, b)| (a - b).abs() > 1e-9)
        {
            return None;
        }
        let mut run = Vec::with_capacity(g.cells());
        for j in g.y.canonical(Stagger::Cell) {
            for i in g.x.canonical(Stagger::Cell) {
                run.push(obs.state.rho[g.index(Stagger::Cell, i, j)]);
            }
        }
        let (mx, my) = (g.x.n.min(self.nx), g.y.n.min(self.ny));
        let a = block_average(&run, g.x.n, g.y.n, mx, my)?;
        let b = block_average(&self.density, self.nx, self.ny, mx, my)?;
        if a.len() != b.len() {
            return None;
        }
        Some(a.iter().zip(&b).map(|(p, q)| (p - q).abs()).sum::<f64>() / a.len() as f64)
    }
}

/// `density_l1` against the reference, when it applies to the run.
pub fn density_errors(
    r: Option<&Reference>,
    obs: &Observation,
) -> std::collections::BTreeMap<String, f64> {
    r.and_then(|r| r.density_l1(obs))
        .map(|e| ("density_l1".to_string(), e))
        .into_iter()
        .collect()
}

/// Averages an `nx × ny` field onto `mx × my` blocks (`None` unless they nest).
pub fn block_average(f: &[f64], nx: usize, ny: usize, mx: usize, my: usize) -> Option<Vec<f64>> {
    if mx == 0 || my == 0 || !nx.is_multiple_of(mx) || !ny.is_multiple_of(my) {
        return None;
    }
    let (bx, by) = (nx / mx, ny / my);
    let mut out = vec![0.0; mx * my];
    for j in 0..ny {
        for i in 0..nx {
            out[(j / by) * mx + i / bx] += f[j * nx + i];
        }
    }
    let w = 1.0 / (bx * by) as f64;
    out.iter_mut().for_each(|v| *v *= w);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_average_nests_or_refuses() {
        let f: Vec<f64> = (0..16).map(|k| k as f64).collect();
        assert_eq!(
            block_average(&f, 4, 4, 2, 2).unwrap(),
            vec![2.5, 4.5, 10.5, 12.5]
        );
        assert_eq!(
            block_average(&f, 4, 4, 4, 1).unwrap(),
            vec![6.0, 7.0, 8.0, 9.0]
        );
        assert!(block_average(&f, 4, 4, 3, 1).is_none());
    }

    #[test]
    fn stored_references_parse_and_are_physical() {
        for r in [Reference::orszag_tang(), Reference::brio_wu()]
            .into_iter()
            .flatten()
        {
            assert_eq!(r.density.len(), r.nx * r.ny);
            assert!(r.density.iter().all(|d| d.is_finite() && *d > 0.0));
            assert!(r.made_by.contains("make_reference"));
        }
    }
}
