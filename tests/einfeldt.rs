//! Einfeldt 1-2-0-3 strong rarefaction (near vacuum): the run stays positive
//! without floors, with a bounded density error against the exact solution.

mod common;
use common::{error, run_scenario};

/// The exact density falls to ~1e-2 in the centre, where equal-volume
/// particles of the initial lattice spread to one per several cells. Measured
/// at 256 cells: density L1 4.6e-2 with the shipped set-up (the seed paper's
/// volume-normalised pressure, deformation gradient), 1.7e-2 when the flow
/// uses the classic energy pressure and the volume update only normalises the
/// reported density (isolated particles then still report their own
/// `m/V`), 4.7e-2 with fixed volumes. We assert 0.06 and 0.025. Neither
/// converges past 256 cells: see docs/findings.md.
#[test]
fn near_vacuum_rarefaction_stays_positive() {
    for (pressure, bound) in [("density", 0.06), ("energy", 0.025)] {
        let set = format!("grid_solver.pressure={pressure}");
        let s = run_scenario("einfeldt.json", &["grid.nx=256", &set]);
        let l1 = error(&s, "density_l1");
        assert!(l1 < bound, "{pressure}: density L1 {l1}");
        assert!(s.health.min_density > 0.0 && s.health.min_pressure > 0.0);
        assert_eq!(s.health.floors_used, 0);
        assert!(s.conservation.mass_rel < 1e-13);
        // Counting the outflow sides' pressure work, only the vacuum-edge
        // limiter breaks energy conservation: measured 1.4e-4 to 1.5e-3.
        assert!(
            s.conservation.energy_rel < 5e-3,
            "{pressure}: energy {}",
            s.conservation.energy_rel
        );
    }
}
