//! Einfeldt 1-2-0-3 strong rarefaction (near vacuum): the run stays positive
//! without floors, with a bounded density error against the exact solution.

mod common;
use common::{error, run_scenario};

/// The exact density falls to ~1e-2 in the centre, where equal-volume
/// particles of the initial lattice spread to one per several cells. At
/// 256 cells the density L1 is 1.7e-2 with the shipped set-up (energy
/// pressure; the deformation-gradient update only normalises the reported
/// density, and isolated particles then report their own `m/V`), 4.6e-2
/// with the seed paper's volume-normalised pressure, 4.6e-2 with fixed
/// volumes (`errors.density_l1` of `flipmhd run scenarios/einfeldt.json
/// --no-snapshots --set grid.nx=256`, with `--set
/// grid_solver.pressure=density` or `--set volume.type=none`, 2026-12-14).
/// We assert 0.025 and 0.06. See docs/findings.md for resolution.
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
        // Counting the outflow sides' pressure work and the limiter's heat,
        // energy is conserved to round-off (3e-16 to 2e-15 in these runs,
        // 2026-12-14).
        assert!(s.health.limiters_used > 0);
        assert!(
            s.conservation.energy_rel < 1e-12,
            "{pressure}: energy {}",
            s.conservation.energy_rel
        );
    }
}
