//! Kelvin–Helmholtz with sharp interfaces: the measured linear growth rate of
//! the seeded mode against the compressible vortex-sheet dispersion relation.

mod common;
use common::{error, run_scenario};

/// The problem solves Landau–Miles for its own parameters (σ = 5.5696 for
/// ρ 1/2, ΔU = 1, p = 2.5, γ = 5/3, k = 4π) and fits ln A(t) over the linear
/// phase, from A = 2 A(0) (the seed has relaxed onto the eigenmode) to
/// A = 6 A(0) (onset of saturation). The rate is 12.3% below theory at
/// 64², 5.8% at 128² (`errors.growth_rate_rel_error` of these runs,
/// `flipmhd run scenarios/kelvin_helmholtz.json --no-snapshots --set
/// grid.nx=N --set grid.ny=N --set time.t_end=0.8`, 2026-12-14): the
/// finite-width numerical shear layer grows more slowly than a vortex
/// sheet, less so as it thins. The bound is 10% at 128²; we also
/// require the error to fall with resolution.
#[test]
fn growth_rate_matches_vortex_sheet_theory() {
    let run = |n: &str| {
        let (nx, ny) = (format!("grid.nx={n}"), format!("grid.ny={n}"));
        run_scenario(
            "kelvin_helmholtz.json",
            &[&nx, &ny, "time.t_end=0.8", "output.every=0"],
        )
    };
    let (coarse, s) = (run("64"), run("128"));
    let theory = error(&s, "growth_rate_theory");
    assert!((theory - 5.5696).abs() < 1e-3, "theory {theory}");
    let rel = error(&s, "growth_rate_rel_error");
    assert!(
        rel < 0.10,
        "growth rate {} vs {theory}: {rel}",
        error(&s, "growth_rate")
    );
    assert!(
        rel < error(&coarse, "growth_rate_rel_error"),
        "error does not fall with resolution"
    );
    // The fit span lies inside the linear phase at 128²: the local rate
    // peaks near t = 0.5 and falls after t ≈ 0.6 (docs/findings.md,
    // section 5, 2026-12-14).
    let (t0, t1) = (
        error(&s, "growth_rate_fit_start"),
        error(&s, "growth_rate_fit_end"),
    );
    assert!(0.3 < t0 && t0 < t1 && t1 < 0.65, "fit span [{t0}, {t1}]");
    assert!(s.conservation.mass_rel < 1e-13);
    // Periodic box, adjoint force and work, kinetic deficit returned as heat:
    // total energy to round-off.
    assert!(
        s.conservation.energy_rel < 1e-12,
        "energy {}",
        s.conservation.energy_rel
    );
}

/// The affine transfer's heat in two dimensions, where every component of
/// `C_p` is at work: each particle's share of the grid's kinetic-energy
/// gain, affine part included, is its heat, so total energy stays at
/// round-off (measured 6.8e-16 at 64² over the whole run) in both layouts
/// of the gathered fields (the deformation gradient differentiating the
/// time-centred velocity, and the end-of-step one), with FLIP increments
/// and with APIC. A heat that paired a component of `C_p` with the wrong
/// moment would leave an error of the order of the affine momentum's
/// work, far above the bound.
#[test]
fn affine_transfer_keeps_energy_exact_in_two_dimensions() {
    for velocity in ["time_centred", "end_of_step"] {
        for pic in ["0", "1"] {
            let v = format!("volume.velocity=\"{velocity}\"");
            let p = format!("particles.pic_fraction={pic}");
            let s = run_scenario(
                "kelvin_helmholtz.json",
                &[
                    "grid.nx=32",
                    "grid.ny=32",
                    "time.t_end=0.6",
                    "problem.fit_window=[0,0.6]",
                    "particles.affine=true",
                    &v,
                    &p,
                ],
            );
            let c = &s.conservation;
            assert!(c.energy_rel.abs() < 1e-12, "{velocity}, pic {pic}: {c:?}");
        }
    }
}
