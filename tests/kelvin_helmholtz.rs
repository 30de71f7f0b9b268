//! Kelvin–Helmholtz with sharp interfaces: the measured linear growth rate of
//! the seeded mode against the compressible vortex-sheet dispersion relation.

mod common;
use common::{error, run_scenario};

/// The problem solves Landau–Miles for its own parameters (σ = 5.5696 for
/// ρ 1/2, ΔU = 1, p = 2.5, γ = 5/3, k = 4π) and fits ln A(t) over
/// t ∈ [0.4, 0.8], after the seed has relaxed onto the eigenmode and before
/// saturation. Measured at 128²: 9.2% below theory (the finite-resolution
/// shear layer grows slower than a vortex sheet); the bound is 10%.
#[test]
fn growth_rate_matches_vortex_sheet_theory() {
    let s = run_scenario(
        "kelvin_helmholtz.json",
        &[
            "grid.nx=128",
            "grid.ny=128",
            "time.t_end=0.8",
            "output.every=0",
        ],
    );
    let theory = error(&s, "growth_rate_theory");
    assert!((theory - 5.5696).abs() < 1e-3, "theory {theory}");
    let rel = error(&s, "growth_rate_rel_error");
    assert!(
        rel < 0.10,
        "growth rate {} vs {theory}: {rel}",
        error(&s, "growth_rate")
    );
    assert!(s.conservation.mass_rel < 1e-13);
    // Periodic box, adjoint force and work, kinetic deficit returned as heat:
    // total energy to round-off.
    assert!(
        s.conservation.energy_rel < 1e-12,
        "energy {}",
        s.conservation.energy_rel
    );
}
