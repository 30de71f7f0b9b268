//! Einfeldt 1-2-0-3 strong rarefaction (near vacuum): the run stays positive
//! without floors, with a bounded density error against the exact solution.

mod common;
use common::{error, run_scenario};

/// The exact density falls to ~1e-2 in the centre, where equal-volume
/// particles of the initial lattice spread to one per several cells. At 256
/// cells the density L1 is 1.7e-2 (measured); we assert 2.5e-2. It does not
/// converge past 256 cells (3.1e-2 at 512): see docs/findings.md.
#[test]
fn near_vacuum_rarefaction_stays_positive() {
    let s = run_scenario("einfeldt.json", &["grid.nx=256"]);
    let l1 = error(&s, "density_l1");
    assert!(l1 < 0.025, "density L1 {l1}");
    assert!(s.health.min_density > 0.0 && s.health.min_pressure > 0.0);
    assert_eq!(s.health.floors_used, 0);
    assert!(s.conservation.mass_rel < 1e-13);
    // Counting the outflow sides' pressure work, only the vacuum-edge limiter
    // breaks energy conservation: measured 1.4e-4.
    assert!(
        s.conservation.energy_rel < 1e-3,
        "energy {}",
        s.conservation.energy_rel
    );
}
