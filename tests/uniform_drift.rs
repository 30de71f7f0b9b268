//! Uniform drift (ringing test): the noise of both volume updates, and the
//! seed paper's claim that volume evolution suppresses it.

mod common;
use common::{error, run_scenario};

/// With the deformation-gradient update the grid density is
/// `Σ m W / Σ V W`; every particle keeps `m/V = ρ` in a uniform flow, so
/// the density is exactly uniform whatever the particle positions: the noise
/// stays at round-off (bound 1e-12). With fixed volumes the grid density
/// `Σ m W / ΔV` sees the jittered lattice drifting through the cells
/// (aliasing): density noise 5e-4 and velocity noise 1e-3 c_s at 32², t = 2
/// (`errors` of `flipmhd run scenarios/uniform_drift.json --no-snapshots
/// --set volume.type=none`, 2026-12-14); we assert it is at least 1e-6, a
/// million times the bound with volume evolution.
#[test]
fn volume_evolution_suppresses_drift_noise() {
    let with = run_scenario("uniform_drift.json", &["volume.type=deformation_gradient"]);
    let without = run_scenario("uniform_drift.json", &["volume.type=none"]);
    for key in [
        "density_noise_rms",
        "velocity_noise_rms",
        "velocity_noise_peak",
    ] {
        let (a, b) = (error(&with, key), error(&without, key));
        assert!(a < 1e-12, "{key} with volume evolution: {a}");
        assert!(b > 1e-6, "{key} without volume evolution: {b}");
    }
    let trace = run_scenario("uniform_drift.json", &["volume.type=trace_only"]);
    assert!(error(&trace, "density_noise_rms") < 1e-12);
}
