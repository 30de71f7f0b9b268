//! Einfeldt 1-2-0-3 strong rarefaction (near vacuum): the run stays positive
//! without floors, with a bounded density error against the exact solution.

mod common;
use common::{error, run_scenario};

/// The exact density falls to 2.2e-2 in the centre, where equal-volume
/// particles of the initial lattice spread to one per several cells. At
/// 256 cells the density L1 is 1.69e-2 with the shipped set-up (energy
/// pressure; the deformation-gradient update only normalises the reported
/// density, and isolated particles then report their own `m/V`), 4.64e-2
/// with the seed paper's volume-normalised pressure, 4.6e-2 with fixed
/// volumes (`errors.density_l1` of `flipmhd run scenarios/einfeldt.json
/// --no-snapshots --set grid.nx=256`, with `--set
/// grid_solver.pressure=density` or `--set volume.type=none`, 2026-12-14
/// and 2026-12-25). We assert 0.025 and 0.06. See docs/findings.md for
/// resolution.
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

/// Splitting (`particles.split`) below four per cell makes the error
/// converge. Density L1 with square cells (the strip four cells high, as
/// the `particle_splitting` study runs it), without → with splitting:
/// 1.69e-2 → 1.06e-2 at 256 cells, 3.04e-2 → 7.28e-3 at 512 (`flipmhd
/// study scenarios/studies/particle_splitting.json`, 2026-12-25). We
/// assert the target, 512 cells within 0.8 of 256 (0.69 measured),
/// and that splitting cuts the 512-cell error below 0.35 of the unsplit
/// run's (0.24): a split that put its children anywhere but inside their
/// parent's domain, or did not divide the volume, loses those. Mass and
/// energy stay at round-off through thousands of splits.
#[test]
fn splitting_makes_the_near_vacuum_error_converge() {
    let run = |n: usize, split: &str| {
        let nx = format!("grid.nx={n}");
        let y = format!("domain.y=[0,{}]", 4.0 / n as f64);
        let split = format!("particles.split={split}");
        run_scenario("einfeldt.json", &[&nx, &y, &split])
    };
    let four = "{\"min_per_cell\":4}";
    let (coarse, fine, plain) = (run(256, four), run(512, four), run(512, "null"));
    let (a, b) = (error(&coarse, "density_l1"), error(&fine, "density_l1"));
    assert!(b < 0.8 * a, "256 cells {a:e}, 512 cells {b:e}");
    let c = error(&plain, "density_l1");
    assert!(b < 0.35 * c, "512 cells: split {b:e}, unsplit {c:e}");
    assert_eq!(plain.health.particles_split, None);
    for s in [&coarse, &fine] {
        let splits = s.health.particles_split.expect("a splitting run counts");
        assert!(splits > 1000, "{splits} splits");
        assert!(s.conservation.mass_rel < 1e-13);
        assert!(
            s.conservation.energy_rel < 1e-12,
            "energy {}",
            s.conservation.energy_rel
        );
    }
}
