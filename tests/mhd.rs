//! MHD: the magnetic strategies on the shipped magnetic problems.
//!
//! Resolutions are the smallest that discriminate; the issue's headline
//! figures (field loop at 128×64 to t = 2) are run at full size.
//!
//! A figure given below as measured is that of the test's own runs, the
//! same as `flipmhd run scenarios/NAME.json --no-snapshots --set …` with
//! the test's overrides (the summary's `errors`, `conservation` and
//! `magnetic`), on 2026-12-14.

mod common;

use common::{error, run_scenario};
use flipmhd::run::Summary;

const VECTOR_POTENTIALS: [&str; 2] = ["vector_potential_moving_grid", "particle_vector_potential"];

fn magnetic(s: &Summary) -> &flipmhd::run::MagneticSummary {
    s.magnetic
        .as_ref()
        .expect("a magnetic run reports its field")
}

fn with_strategy(name: &str, strategy: &str, extra: &[&str]) -> Summary {
    let set = format!("magnetic={{\"type\": \"{strategy}\"}}");
    let mut o = vec![set.as_str()];
    o.extend_from_slice(extra);
    run_scenario(name, &o)
}

/// Runs a shipped scenario with overrides, keeping the output directory.
fn run_kept(name: &str, overrides: &[&str]) -> (Summary, tempfile::TempDir) {
    let loaded = common::load(name, overrides);
    let dir = tempfile::tempdir().unwrap();
    let mut opts = flipmhd::run::RunOptions::for_scenario(&loaded.scenario);
    opts.out_dir = dir.path().to_path_buf();
    opts.progress = false;
    opts.snapshots = false;
    (flipmhd::run::run(&loaded, &opts).unwrap(), dir)
}

/// The field loop at 128×64 to t = 2: both vector-potential strategies keep
/// `∇·B` at round-off (the curl of any nodal potential is solenoidal in the
/// measured sense, so 1e-12 is a loose round-off bound) and at least 95% of
/// the magnetic energy (Athena++ keeps 79% here), at every step. At t = 2
/// the displacement is a whole number of cells, so the markers and particles
/// are back on their starting lattice; the history's minimum over the run,
/// when they are between lattice points, is the discriminating check. A
/// uniform flow moves them rigidly: the error is one interpolation, never an
/// accumulation.
#[test]
fn field_loop_keeps_div_b_at_round_off_and_the_energy() {
    for strategy in VECTOR_POTENTIALS {
        let set = format!("magnetic={{\"type\": \"{strategy}\"}}");
        let (s, dir) = run_kept("field_loop.json", &[&set]);
        let m = magnetic(&s);
        assert!(m.div_b_max_rel <= 1e-12, "{strategy}: {}", m.div_b_max_rel);
        let ratio = error(&s, "magnetic_energy_ratio");
        assert!((0.95..=1.05).contains(&ratio), "{strategy}: {ratio}");
        let energy = history_column(dir.path(), "magnetic_energy");
        let worst = energy.iter().fold(f64::INFINITY, |a, &e| a.min(e)) / m.magnetic_energy_initial;
        assert!(worst >= 0.95, "{strategy}: minimum over the run {worst}");
        assert!(
            error(&s, "az_l1").is_finite() && error(&s, "b_l1") < 0.2,
            "{:?}",
            s.errors
        );
        // Energy is conserved to truncation error in MHD; the loop is so weak
        // (magnetic energy 2e-8 of the total) that this is round-off here,
        // back on the lattice (measured 2.4e-14 and 8.9e-15). The momentum
        // (|P| = 4.5 of the drift) keeps round-off (measured 1.1e-14 and
        // 3.6e-15).
        assert_conserved(&s, strategy, 1e-12, 1e-13);
    }
}

/// The field loop between lattice points: at t = 1.00390625 the loop has
/// moved 128.5 cells in x and 64.25 in y, so no marker or particle sits
/// where a node started and the field is read off interpolated positions.
/// Both vector potentials still keep at least 97% of the magnetic energy
/// (measured 0.980 with the moving grid, 0.9986 with the particle
/// potential; Athena++ keeps 0.79 by t = 2) and the field's L1 error is
/// under 8% of its mean (measured 5.3% and 4.4%, against 3.2% and 3.8% at
/// t = 2, back on the lattice).
#[test]
fn field_loop_keeps_its_energy_between_lattice_points() {
    for strategy in VECTOR_POTENTIALS {
        let set = format!("magnetic={{\"type\": \"{strategy}\"}}");
        let s = run_scenario("field_loop.json", &[&set, "time.t_end=1.00390625"]);
        let ratio = error(&s, "magnetic_energy_ratio");
        assert!((0.97..=1.0).contains(&ratio), "{strategy}: {ratio}");
        assert!(error(&s, "b_l1") < 0.08, "{strategy}: {:?}", s.errors);
        // The magnetic energy interpolation loses here (2% of a field holding
        // 2e-8 of the total) is the energy error: measured 3.4e-10.
        assert_conserved(&s, strategy, 1e-9, 1e-13);
    }
}

/// In the Orszag–Tang flow the uncleaned moments' `∇·B` grows by orders of
/// magnitude while every other strategy keeps it at round-off (vector
/// potentials) or at the Poisson tolerance (projection; 1e-10 relative
/// residual of the node divergence gives well below 1e-8 in the measure).
#[test]
fn uncleaned_div_b_grows_where_the_others_do_not() {
    let extra = ["grid.nx=32", "grid.ny=32", "time.t_end=0.3"];
    let mut max = Vec::new();
    for strategy in [
        "vector_potential_moving_grid",
        "particle_vector_potential",
        "projection_poisson",
        "uncleaned",
    ] {
        let s = with_strategy("orszag_tang.json", strategy, &extra);
        // Measured 1.6e-2 (moving grid), 6.3e-4 to 8.7e-4 (the others);
        // momentum 9e-16 in the periodic box.
        assert_conserved(&s, strategy, 0.03, 1e-13);
        max.push((strategy, magnetic(&s).div_b_max_rel));
    }
    let (vp, pp, proj, unc) = (max[0].1, max[1].1, max[2].1, max[3].1);
    assert!(vp < 1e-12 && pp < 1e-12, "{max:?}");
    assert!(proj < 1e-8, "{max:?}");
    assert!(unc > 1e-2, "{max:?}");
    assert!(unc > 1e6 * vp.max(pp).max(proj), "{max:?}");
}

/// Conservation at the bounds a test states, beside its physics: mass to
/// round-off (outflow included), the total energy (kinetic + internal +
/// magnetic, the pressure's work through open sides included, the Poynting
/// flux not: the rotor and Brio–Wu end before their waves reach the sides)
/// under `energy` (truncation error in MHD: the field's energy follows the
/// strategy, not an adjoint of the Lorentz force), and the momentum under
/// `momentum` (round-off in a periodic box, and in a flow symmetric about
/// the box's centre whose open sides push alike on both ends).
fn assert_conserved(s: &Summary, what: &str, energy: f64, momentum: f64) {
    let c = &s.conservation;
    assert!(
        c.mass_rel < 1e-12 && c.energy_rel < energy && c.momentum_abs < momentum,
        "{what}: {c:?} (bounds: energy {energy:e}, momentum {momentum:e})"
    );
}

fn history_column(dir: &std::path::Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(dir.join("history.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let c = head.iter().position(|h| *h == name).expect("column");
    lines
        .map(|l| l.split(',').nth(c).unwrap().parse().unwrap())
        .collect()
}

/// The growth itself, from the history: the uncleaned `∇·B` starts small
/// (the projection of a smooth field) and grows more than 100-fold.
#[test]
fn uncleaned_div_b_history_grows() {
    let (s, dir) = run_kept(
        "orszag_tang.json",
        &[
            "grid.nx=32",
            "grid.ny=32",
            "time.t_end=0.3",
            "magnetic.type=uncleaned",
        ],
    );
    assert_conserved(&s, "uncleaned", 2e-3, 1e-13); // measured 6.3e-4, 9e-16
    let d = history_column(dir.path(), "div_b_max_rel");
    let (first, last) = (d[0], *d.last().unwrap());
    assert!(last > 100.0 * first, "{first} -> {last}");
}

/// Orszag–Tang at 64² to t = 0.5 and the rotor at 64² to t = 0.15 complete
/// with positive density and pressure for both vector-potential
/// strategies. The total energy is conserved to truncation error (the
/// field's energy follows the strategy, not an adjoint of the force): under
/// 3% (measured 1.3% and 0.19% for Orszag–Tang, 0.31% and 0.048% for the
/// rotor), and the momentum to round-off (measured under 5e-16: the box is
/// periodic, and the rotor's outflow sides push alike on opposite sides).
#[test]
fn orszag_tang_and_rotor_stay_positive() {
    for strategy in VECTOR_POTENTIALS {
        for (name, extra) in [
            ("orszag_tang.json", ["grid.nx=64", "grid.ny=64"]),
            ("rotor.json", ["grid.nx=64", "grid.ny=64"]),
        ] {
            let s = with_strategy(name, strategy, &extra);
            assert_eq!(s.status, "completed");
            assert!(
                s.health.min_density > 0.0 && s.health.min_pressure > 0.0,
                "{name} {strategy}: {:?}",
                s.health
            );
            assert_conserved(&s, &format!("{name} {strategy}"), 0.03, 1e-13);
            assert!(magnetic(&s).div_b_max_rel < 1e-12);
        }
    }
}

/// Brio–Wu converges to Athena++ at 4096 cells (an independent Godunov
/// code, `tests/reference/athena/`): from 128 to 256 to 512 cells every
/// error (density, pressure, both velocities, B_y) falls by at least 0.7 a
/// doubling (measured 0.53–0.63, an order of 0.7–0.9; Athena++'s own
/// errors fall by 0.51–0.57). At 256 cells the density error is under
/// 1e-2 (measured 8.9e-3, against Athena++'s own 4.1e-3 at 256 cells: the
/// issue's target is 6e-3), and the summary names the reference.
#[test]
fn brio_wu_converges_to_athena() {
    let fields = [
        "density_l1",
        "pressure_l1",
        "velocity_x_l1",
        "velocity_y_l1",
        "magnetic_y_l1",
    ];
    let runs: Vec<_> = [128, 256, 512]
        .iter()
        .map(|n| run_scenario("brio_wu.json", &[&format!("grid.nx={n}")]))
        .collect();
    // The open ends push the strip by the stress difference across it,
    // (Δp_x, Δp_y) = t L_y ([p + B²/2 − B_x²], [−B_x B_y]) from left to
    // right = 0.1 · 0.015625 · (0.9, −1.5): |ΔP| = 2.733259e-3, measured
    // to 1e-10 of itself at every resolution. The energy error falls from
    // 3.7e-3 (128 cells) to 5.8e-4 (512).
    let push = 0.1 * 0.015625 * (0.9f64).hypot(1.5);
    for s in &runs {
        assert_conserved(s, "brio_wu", 8e-3, f64::INFINITY);
        let m = s.conservation.momentum_abs;
        assert!((m - push).abs() < 1e-8 * push, "{m} against {push}");
    }
    for f in fields {
        let e: Vec<f64> = runs.iter().map(|s| error(s, f)).collect();
        assert!(e[1] < 0.7 * e[0] && e[2] < 0.7 * e[1], "{f}: {e:?}");
        assert!(
            runs[0].error_references[f].starts_with("Athena++"),
            "{f}: {:?}",
            runs[0].error_references
        );
    }
    assert!(error(&runs[1], "density_l1") < 1e-2, "{:?}", runs[1].errors);
}

/// Brio–Wu's strip keeps 4 cells across at every resolution, so at 1024
/// cells they are 4 Δx tall. The moving grid measures its markers'
/// distortion in cell coordinates, where an undeformed tall cell is the unit
/// square, not a stretched one: the run never remaps (measured 0; measured
/// in units of Δx its cells' edges would be 4 cells long from the start, a
/// remap every step and A_z diffused each time), and its density error
/// against Athena++ is under 4.6e-3 (measured 4.07e-3).
#[test]
fn brio_wu_tall_cells_are_not_stretched() {
    let s = run_scenario("brio_wu.json", &["grid.nx=1024"]);
    let remaps = magnetic(&s).counters["remaps"];
    assert_eq!(remaps, 0.0, "{remaps} remaps at 1024 cells");
    assert!(error(&s, "density_l1") < 4.6e-3, "{:?}", s.errors);
}

/// Orszag–Tang at t = 0.25 converges to Athena++ (512² averaged to 256²):
/// from 32² to 64² each field's L1 over its mean falls by at least 0.7
/// (measured 0.52–0.60 for density, pressure, velocity and B), and the 64²
/// density error is under 6% of the mean (measured 5.5%; 3.2% at 128²,
/// 1.9% at 256², `flipmhd run scenarios/orszag_tang.json --set
/// time.t_end=0.25 --set grid.nx=N --set grid.ny=N`).
#[test]
fn orszag_tang_converges_to_athena() {
    let runs: Vec<_> = [32, 64]
        .iter()
        .map(|n| {
            let (nx, ny) = (format!("grid.nx={n}"), format!("grid.ny={n}"));
            run_scenario("orszag_tang.json", &[&nx, &ny, "time.t_end=0.25"])
        })
        .collect();
    for s in &runs {
        // Measured 1.0e-2 (32²) and 2.7e-3 (64²); momentum 9e-16.
        assert_conserved(s, "orszag_tang t=0.25", 0.02, 1e-13);
    }
    for f in [
        "density",
        "pressure",
        "velocity_x",
        "velocity_y",
        "magnetic_x",
        "magnetic_y",
    ] {
        let k = format!("{f}_l1_rel");
        let e: Vec<f64> = runs.iter().map(|s| error(s, &k)).collect();
        assert!(e[1] < 0.7 * e[0], "{k}: {e:?}");
        assert!(runs[1].error_references[&k].starts_with("Athena++"));
    }
    assert!(
        error(&runs[1], "density_l1_rel") < 0.06,
        "{:?}",
        runs[1].errors
    );
}

/// The rotor converges to Athena++ at 512² with every magnetic strategy:
/// from 64² to 128² the density error falls to at most 0.8 of itself
/// (measured 0.63–0.67, order 0.6–0.7, the order Orszag–Tang shows at
/// 0.78), and at 128² it is under 7% of the mean (measured 5.4–6.1%; a
/// uniform initial pressure, Balsara & Spicer's, gives 25% at every
/// resolution, so a set-up that is not Athena++'s fails it).
#[test]
fn rotor_converges_to_athena() {
    for strategy in [
        "vector_potential_moving_grid",
        "particle_vector_potential",
        "projection_poisson",
        "uncleaned",
    ] {
        let e: Vec<f64> = [64, 128]
            .iter()
            .map(|n| {
                let (nx, ny) = (format!("grid.nx={n}"), format!("grid.ny={n}"));
                let s = with_strategy("rotor.json", strategy, &[&nx, &ny]);
                assert!(s.error_references["density_l1"].starts_with("Athena++"));
                // Energy measured 3.3e-4 to 6.7e-3; momentum round-off
                // (the disc is point-symmetric), 1.0e-12 for the projection,
                // whose CG stops at a relative residual of 1e-10.
                assert_conserved(&s, &format!("rotor {strategy} {n}"), 0.015, 1e-11);
                error(&s, "density_l1_rel")
            })
            .collect();
        assert!(e[1] < 0.8 * e[0] && e[1] < 0.07, "{strategy}: {e:?}");
    }
}

/// Linear fast and slow waves: the RMS L1 error after one period falls with
/// resolution at an order of at least 1.2 (measured 1.4–1.9 for the fast
/// wave: the kernel projection is second order, the explicit cycle first
/// order in time with Δt ∝ Δx, docs/mhd.md). The phase speed, measured from
/// the density's phase after the period, converges to the dispersion
/// relation's at an order of at least 1.5 (measured: the fast wave lags by
/// 18.5%, 5.6%, 1.65% at 16×8, 32×16, 64×32, orders 1.7 and 1.8; the slow
/// by 19.2%, 5.2%, 1.34%, order 1.9 and 2.0), under 2.5% at 64×32, and the
/// amplitude kept is within 2% of 1 there (measured 0.9875 and 0.9871).
#[test]
fn linear_waves_converge() {
    for name in ["linear_wave.json", "linear_wave_slow.json"] {
        let runs: Vec<_> = [8, 16, 32]
            .iter()
            .map(|&n| {
                let (nx, ny) = (format!("grid.nx={}", 2 * n), format!("grid.ny={n}"));
                let s = run_scenario(name, &[&nx, &ny]);
                // Amplitude 1e-6: energy and momentum at round-off
                // (measured 6e-14 and 3e-17).
                assert_conserved(&s, name, 1e-12, 1e-15);
                s
            })
            .collect();
        let e: Vec<f64> = runs.iter().map(|s| error(s, "rms_l1")).collect();
        let lag: Vec<f64> = runs
            .iter()
            .map(|s| error(s, "phase_speed_rel_error").abs())
            .collect();
        for w in e.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!(order > 1.2, "{name}: errors {e:?}");
        }
        for w in lag.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!(order > 1.5, "{name}: phase speed errors {lag:?}");
        }
        assert!(lag[2] < 0.025, "{name}: phase speed errors {lag:?}");
        let kept = error(&runs[2], "amplitude_ratio");
        assert!((0.98..=1.0).contains(&kept), "{name}: amplitude {kept}");
    }
}

/// MHD Kelvin–Helmholtz at 64²: a field along the flow slows the growth by
/// the factor Chandrasekhar's incompressible theory gives (5.06 / 5.92 =
/// 0.855 at B_x = 0.3; measured 0.83, within 10%), and a field above the
/// threshold (B_x = 0.7 > 0.577) stops it (the seed decays: measured 0.8 of
/// its amplitude at t = 1, against 17× growth at B_x = 0.3).
#[test]
fn magnetic_tension_slows_and_stops_kelvin_helmholtz() {
    let res = ["grid.nx=64", "grid.ny=64"];
    let run = |b: &str, extra: &[&str]| {
        let bx = format!("problem.b_x={b}");
        let mut o = vec![bx.as_str()];
        o.extend_from_slice(&res);
        o.extend_from_slice(extra);
        let s = run_scenario("mhd_kelvin_helmholtz.json", &o);
        // Measured 1.4e-4 (b_x = 0.3), 7e-7 (0.7), round-off without a
        // field; momentum 4e-16 (periodic in x, walls pushing alike).
        assert_conserved(&s, &format!("mhd_kelvin_helmholtz b_x = {b}"), 5e-4, 1e-13);
        s
    };
    let hydro = error(
        &run(
            "0.0",
            &["magnetic.type=none", "output.pictures=[\"density\"]"],
        ),
        "growth_rate",
    );
    let weak = run("0.3", &[]);
    let ratio = error(&weak, "growth_rate") / hydro;
    let theory = error(&weak, "growth_rate_theory_incompressible")
        / error(&weak, "growth_rate_theory_incompressible_no_field");
    assert!(
        (ratio / theory - 1.0).abs() < 0.1,
        "ratio {ratio} vs theory {theory}"
    );
    let strong = run("0.7", &[]);
    assert!(
        error(&strong, "amplitude_growth") < 1.5,
        "{:?}",
        strong.errors
    );
    assert!(error(&weak, "amplitude_growth") > 5.0, "{:?}", weak.errors);
}

/// Orszag–Tang at t = 0.5 converges to our own 512² run (no independent
/// reference is stored for that time; the summary says so): the density L1
/// error halves from 32² to 64² (measured 2.4e-2 at 64², 1.1e-2 at 128²).
#[test]
fn orszag_tang_converges_to_the_reference() {
    let runs: Vec<_> = [32, 64]
        .iter()
        .map(|n| {
            let (nx, ny) = (format!("grid.nx={n}"), format!("grid.ny={n}"));
            run_scenario("orszag_tang.json", &[&nx, &ny])
        })
        .collect();
    for s in &runs {
        // Measured 3.0e-2 (32²) and 1.3e-2 (64²); momentum 9e-16.
        assert_conserved(s, "orszag_tang t=0.5", 0.06, 1e-13);
    }
    let e: Vec<f64> = runs.iter().map(|s| error(s, "density_l1")).collect();
    let source = &runs[1].error_references["density_l1"];
    assert!(source.contains("our own run"), "{source}");
    assert!(e[1] < 0.75 * e[0], "{e:?}");
    assert!(e[1] < 0.04, "{e:?}");
}

/// The issue's headline: Orszag–Tang at 256² to t = 0.5 completes with
/// positive density and pressure for both vector-potential strategies
/// (over a minute each on 2 cores; the projection from particle moments
/// fails here, docs/mhd.md), and the error against the 512² reference is below
/// the 64² one (measured 4.4e-3 and 4.3e-3 against 2.4e-2).
#[test]
fn orszag_tang_256_completes_with_both_vector_potentials() {
    for strategy in VECTOR_POTENTIALS {
        let s = with_strategy("orszag_tang.json", strategy, &[]);
        assert_eq!(s.status, "completed", "{strategy}");
        assert!(
            s.health.min_density > 0.0 && s.health.min_pressure > 0.0,
            "{strategy}: {:?}",
            s.health
        );
        assert!(error(&s, "density_l1") < 1e-2, "{strategy}: {:?}", s.errors);
        assert!(magnetic(&s).div_b_max_rel < 1e-12, "{strategy}");
        // Measured 4.0e-3 and 1.8e-3; momentum 4e-17.
        assert_conserved(&s, &format!("orszag_tang 256 {strategy}"), 0.01, 1e-13);
    }
}

/// Orszag–Tang and the rotor are point-symmetric about the box's centre,
/// and so is the discrete scheme up to the order of its sums: at 64², with
/// every magnetic strategy, the density at t = 0.5 (Orszag–Tang) and 0.15
/// (the rotor) is point-symmetric to under 1e-9 of the mean (measured
/// 1.3e-13 to 4.0e-13, and 3.8e-11 for the rotor's projection, whose CG
/// stops at a relative residual of 1e-10). A stencil or a sweep biased to
/// one side would show at the level of the truncation error, 1e-3 or more.
#[test]
fn orszag_tang_and_rotor_keep_their_point_symmetry() {
    for name in ["orszag_tang.json", "rotor.json"] {
        for strategy in [
            "vector_potential_moving_grid",
            "particle_vector_potential",
            "projection_poisson",
            "uncleaned",
        ] {
            let s = with_strategy(name, strategy, &["grid.nx=64", "grid.ny=64"]);
            // Energy measured 4.8e-4 to 1.3e-2, momentum under 1e-15
            // (2.9e-13 for the rotor's projection).
            assert_conserved(&s, &format!("{name} {strategy} 64"), 0.03, 1e-11);
            let asym = error(&s, "density_point_symmetry");
            assert!(asym < 1e-9, "{name} {strategy}: {asym}");
        }
    }
}

/// The viscosity limiter (`grid_solver.viscosity.limiter = christensen`)
/// lets a large linear coefficient act at shocks only. With c₁ = 2 at 64²
/// (Orszag–Tang at t = 0.25, density against Athena++) and 64×32 (the fast
/// linear wave, RMS L1): limited, Orszag–Tang's error is under 0.85 of the
/// shipped c₁ = 0.2's (measured 4.42% against 5.52%) and the wave's under
/// the shipped one's (2.63e-7 against 2.77e-7); unlimited, the same
/// coefficient damps everything, Orszag–Tang worse than shipped (8.0%) and
/// the wave more than twice (8.58e-7).
#[test]
fn limited_viscosity_sharpens_shocks_and_spares_the_wave() {
    let ot = |v: &str| {
        let set = format!("grid_solver.viscosity={v}");
        let s = run_scenario(
            "orszag_tang.json",
            &["grid.nx=64", "grid.ny=64", "time.t_end=0.25", &set],
        );
        error(&s, "density_l1_rel")
    };
    let wave = |v: &str| {
        let set = format!("grid_solver.viscosity={v}");
        let s = run_scenario("linear_wave.json", &["grid.nx=64", "grid.ny=32", &set]);
        error(&s, "rms_l1")
    };
    let (shipped, limited, plain) = (
        r#"{"linear": 0.2}"#,
        r#"{"linear": 2.0, "limiter": "christensen"}"#,
        r#"{"linear": 2.0}"#,
    );
    let (o, ol, op) = (ot(shipped), ot(limited), ot(plain));
    assert!(ol < 0.85 * o && op > o, "Orszag–Tang: {o} {ol} {op}");
    let (w, wl, wp) = (wave(shipped), wave(limited), wave(plain));
    assert!(wl < w && wp > 2.0 * w, "linear wave: {w} {wl} {wp}");
}

/// The midpoint integration (`time.integration = midpoint`: forces from the
/// half-step state, drift with the time-centred node velocity) is second
/// order in time. With the viscosity limited where the compression is
/// smooth (Christensen's limiter; the unlimited linear term damps a smooth
/// wave at first order in Δx), the fast linear wave's RMS L1 error falls
/// at order ≥ 1.8 from 32×16 to 64×32 to 128×64 (measured 1.95 and 1.99: 1.01e-6, 2.63e-7, 6.63e-8; the
/// shipped symplectic Euler gives 1.90 and 1.77), and its phase speed lags
/// by the spatial error alone: under 0.35% at 128×64 (measured 0.314%,
/// against 0.519% with symplectic Euler, whose lag falls with the CFL
/// number). Energy and momentum stay at round-off.
#[test]
fn midpoint_integration_is_second_order_on_the_fast_wave() {
    let runs: Vec<_> = [16, 32, 64]
        .iter()
        .map(|&n| {
            let (nx, ny) = (format!("grid.nx={}", 2 * n), format!("grid.ny={n}"));
            let s = run_scenario(
                "linear_wave.json",
                &[
                    &nx,
                    &ny,
                    "time.integration=midpoint",
                    "grid_solver.viscosity.limiter=christensen",
                ],
            );
            assert_conserved(&s, "midpoint", 1e-12, 1e-15);
            s
        })
        .collect();
    let e: Vec<f64> = runs.iter().map(|s| error(s, "rms_l1")).collect();
    for w in e.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!(order >= 1.8, "errors {e:?}");
    }
    let lag = error(&runs[2], "phase_speed_rel_error").abs();
    assert!(lag < 3.5e-3, "phase speed error {lag}");
}

/// The affine velocity transfer (`particles.affine`: each particle carries
/// `C_p`, deposits `m_p (u_p + C_p (x_n − x_p))` and takes `C_p` back from
/// the grid's velocity moments) removes most of the transfer's smoothing
/// from the fast linear wave. At 64×32 the shipped FLIP update has RMS L1
/// 2.77e-7 and a 0.99 amplitude; with the affine part, FLIP increments give
/// 1.64e-7 and APIC (`pic_fraction` 1) 1.68e-7: both under 0.7 of FLIP's
/// error, where PIC alone (1.59e-6, amplitude 0.52) is above five times it.
/// The affine momentum's share of the grid's kinetic energy goes to the
/// particles as heat, so energy stays at round-off in every variant.
#[test]
fn affine_transfer_cuts_the_fast_wave_error() {
    let wave = |extra: &[&str]| {
        let mut o = vec!["grid.nx=64", "grid.ny=32"];
        o.extend_from_slice(extra);
        let s = run_scenario("linear_wave.json", &o);
        assert_conserved(&s, &format!("{extra:?}"), 1e-12, 1e-15);
        error(&s, "rms_l1")
    };
    let flip = wave(&[]);
    let affine = wave(&["particles.affine=true"]);
    let apic = wave(&["particles.affine=true", "particles.pic_fraction=1"]);
    let pic = wave(&["particles.pic_fraction=1"]);
    assert!(
        affine < 0.7 * flip && apic < 0.7 * flip && pic > 5.0 * flip,
        "FLIP {flip}, affine FLIP {affine}, APIC {apic}, PIC {pic}"
    );
}
