//! Sod shock tube: density L1 error against the exact Riemann solution at 256
//! cells, convergence from 256 to 512 cells, and mass conservation.

mod common;
use common::{error, run_scenario};

/// Athena++ asserts L1 ≤ 0.011 at 128 cells (second order, HLLC); we ask of
/// our FLIP scheme at twice the resolution the 0.01 the issue sets. The
/// error is 5.5e-3 (deformation gradient), 4.9e-3 (trace-only), 4.8e-3
/// (fixed volumes) with the shipped energy pressure, where the volume
/// update only normalises the reported density; 8.8e-3 with the seed
/// paper's volume-normalised pressure, which we check too
/// (`errors.density_l1` of `flipmhd run scenarios/sod.json --no-snapshots
/// --set grid.nx=256 --set volume.type=V --set grid_solver.pressure=P`,
/// 2026-12-14). Volume evolution does not help a shock tube.
#[test]
fn sod_density_error_at_256_cells() {
    for (volume, pressure) in [
        ("deformation_gradient", "energy"),
        ("trace_only", "energy"),
        ("none", "energy"),
        ("deformation_gradient", "density"),
        ("trace_only", "density"),
    ] {
        let set = format!("volume.type={volume}");
        let pset = format!("grid_solver.pressure={pressure}");
        let s = run_scenario("sod.json", &["grid.nx=256", &set, &pset]);
        let l1 = error(&s, "density_l1");
        assert!(l1 <= 0.01, "{volume}: density L1 {l1}");
        // Mass is carried by particles that never change mass and none left
        // by t = 0.2 (the waves have not reached the outflow sides): round-off.
        assert!(
            s.conservation.mass_rel < 1e-13,
            "{volume}: mass {}",
            s.conservation.mass_rel
        );
        // Energy: force and work are adjoint and the kinetic energy the FLIP
        // increments drop is returned as heat (particles.heat_kinetic_deficit,
        // default), so the total holds to round-off (2e-15 in these runs;
        // classic FLIP, `--set particles.heat_kinetic_deficit=false`, loses
        // 2.9e-4; 2026-12-14).
        assert!(
            s.conservation.energy_rel < 1e-12,
            "{volume}: energy {}",
            s.conservation.energy_rel
        );
        assert_eq!(s.health.floors_used, 0);
    }
}

/// A shock-capturing scheme converges at first order in L1 near
/// discontinuities (ratio 0.5); Athena++ asserts 0.6 at second order. We
/// require err(512)/err(256) ≤ 0.75 (0.64 and 0.61 in these runs,
/// 2026-12-14). With the volume-normalised pressure the contact goes
/// unstable at 512 cells (docs/findings.md), so that combination is not
/// part of this test.
#[test]
fn sod_converges_from_256_to_512_cells() {
    for volume in ["deformation_gradient", "none"] {
        let set = format!("volume.type={volume}");
        let e256 = error(
            &run_scenario("sod.json", &["grid.nx=256", &set]),
            "density_l1",
        );
        let e512 = error(
            &run_scenario("sod.json", &["grid.nx=512", &set]),
            "density_l1",
        );
        let ratio = e512 / e256;
        assert!(
            ratio <= 0.75,
            "{volume}: err(512)/err(256) = {e512}/{e256} = {ratio}"
        );
    }
}

/// Why the seed paper's volume-normalised pressure fails at Sod's contact:
/// the density `Σ m W / Σ V W` does not see a void, so nothing closes one,
/// and the particles open a gap at the contact. At 256 cells the emptiest
/// occupied cell holds 0.6% of its area in particle volume with the
/// paper's pressure, 61% with the energy pressure, which sees the missing
/// mass (`health.min_cell_fill` of these runs, 2026-12-14). We assert < 5%
/// and > 40%.
#[test]
fn volume_normalised_pressure_opens_a_void_at_the_contact() {
    let fill = |pressure: &str| {
        let set = format!("grid_solver.pressure={pressure}");
        let s = run_scenario("sod.json", &["grid.nx=256", &set]);
        s.health
            .min_cell_fill
            .expect("a volume update reports the cell fill")
    };
    let (paper, energy) = (fill("density"), fill("energy"));
    assert!(paper < 0.05, "paper's pressure: min fill {paper}");
    assert!(energy > 0.4, "energy pressure: min fill {energy}");
}

/// The affine velocity transfer through a shock and a contact: each
/// particle's own affine momentum's share of the grid's kinetic-energy gain
/// is its heat, so total energy stays at round-off (with the outflow
/// booked) for FLIP increments with affine deposits and for APIC; and both
/// are more accurate than the shipped FLIP at 256 cells (measured density
/// L1 4.92e-3 and 4.66e-3 against 5.45e-3, 0.90 and 0.86 of it; Athena++
/// 2.1e-3). The bound, 0.95 of FLIP's, keeps half the smaller gain as
/// margin.
#[test]
fn affine_transfer_keeps_energy_exact_through_shocks() {
    let flip = error(&run_scenario("sod.json", &["grid.nx=256"]), "density_l1");
    for extra in [
        &["particles.affine=true"][..],
        &["particles.affine=true", "particles.pic_fraction=1"],
    ] {
        let mut o = vec!["grid.nx=256"];
        o.extend_from_slice(extra);
        let s = run_scenario("sod.json", &o);
        let c = &s.conservation;
        assert!(c.energy_rel.abs() < 1e-12, "{extra:?}: {c:?}");
        let l1 = error(&s, "density_l1");
        assert!(
            l1 < 0.95 * flip,
            "{extra:?}: density L1 {l1} against FLIP's {flip}"
        );
    }
}
