//! Sedov-like blast: the shock radius converges to the cylindrical
//! Sedov–Taylor solution, and the run stays positive with every limiter use
//! counted.

mod common;
use common::{error, run_scenario};

/// R = ξ₀ (E t²/ρ)^{1/4} with ξ₀(1.4) = 1.00402 (cylindrical). The set-up
/// departs from the point blast by its finite initial radius (0.05) and the
/// ambient pressure 0.1 (post-shock pressure ~2 at t = 0.1), both of order a
/// per cent. The error is 6.3% at 64², 2.5% at 128², 0.3% at 256²
/// (`errors.shock_radius_rel_error` of `flipmhd run
/// scenarios/blast_hydro.json --no-snapshots --set grid.nx=N --set
/// grid.ny=N`, 2026-12-14). We assert 5% at 128² and that the error falls
/// from 64² to 128².
#[test]
fn shock_radius_approaches_sedov_taylor() {
    let coarse = run_scenario(
        "blast_hydro.json",
        &["grid.nx=64", "grid.ny=64", "output.every=0"],
    );
    let fine = run_scenario(
        "blast_hydro.json",
        &["grid.nx=128", "grid.ny=128", "output.every=0"],
    );
    let theory = error(&fine, "shock_radius_theory");
    assert!(
        (theory - 1.00402 * (0.01f64).powf(0.25)).abs() < 1e-4,
        "theory {theory}"
    );
    let (ec, ef) = (
        error(&coarse, "shock_radius_rel_error"),
        error(&fine, "shock_radius_rel_error"),
    );
    assert!(ef < 0.05, "128²: {ef}");
    assert!(ef < ec, "error does not fall: {ec} → {ef}");
    for s in [&coarse, &fine] {
        assert!(s.health.min_density > 0.0 && s.health.min_pressure > 0.0);
        assert_eq!(s.health.floors_used, 0);
        // The vacuum-edge limiter acts (in the evacuated centre) and is counted.
        assert!(s.health.limiters_used > 0);
        // Walls: force and work adjoint, the kinetic deficit and the limiter's
        // unconverted work returned as heat: round-off (1e-14 in these
        // runs, 2026-12-14).
        assert!(
            s.conservation.energy_rel < 1e-12,
            "energy {}",
            s.conservation.energy_rel
        );
    }
}
