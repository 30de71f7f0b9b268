//! Contract: every stiff and extreme case of `scenarios/extreme/` (blasts
//! at pressure ratios 1e2–1e6, plasma β down to 2e-5, a rotor at 10× its
//! field, Mach 50 and Mach 200 flows, a vacuum, a 1e6 density contrast,
//! Kelvin–Helmholtz at density ratio 100) runs at its test resolution with
//! every strategy of `scenarios/studies/extreme.json` and ends with finite,
//! positive density and pressure (particle volumes are positive by
//! construction: the volume updates stop the run otherwise), conserved
//! energy where the scheme conserves it, `∇·B` at round-off where the
//! strategy guarantees it, and errors within stated bounds of the exact
//! solutions. A genuinely unstable combination stops with the step, time,
//! particle, quantity and value named, a `failed` summary, and a non-zero
//! exit.

mod common;
use common::{flipmhd, repo};

use flipmhd::study::{study, StudyOptions, StudyRow};

/// The study's rows at its default ladder. The figures given as measured
/// in the comments below are those of this study's report, `flipmhd study
/// scenarios/studies/extreme.json` (report.md), on 2026-12-15; the 64² ones
/// are of `--ladder full` (docs/results/extreme/report.md).
fn rows() -> Vec<StudyRow> {
    let tmp = tempfile::tempdir().unwrap();
    let opts = StudyOptions {
        out_dir: tmp.path().to_path_buf(),
        ladder: "default".into(),
        jobs: 1,
        threads: None,
        command: "flipmhd study scenarios/studies/extreme.json".into(),
        progress: false,
    };
    let path = repo().join("scenarios/studies/extreme.json");
    study(&path, &opts)
        .expect("the extreme study runs")
        .results
        .rows
}

fn error(r: &StudyRow, key: &str) -> f64 {
    *r.errors
        .get(key)
        .unwrap_or_else(|| panic!("{} / {}: no {key} in {:?}", r.case, r.variant, r.errors))
}

#[test]
fn every_extreme_case_stays_finite_and_positive() {
    let rows = rows();
    assert_eq!(rows.len(), 34, "cases × strategies of extreme.json");
    for r in &rows {
        let what = format!("{} / {}", r.case, r.variant);
        assert_eq!(r.status, "completed", "{what}: {:?}", r.failure);
        let (rho, p) = (r.min_density.unwrap(), r.min_pressure.unwrap());
        assert!(
            rho > 0.0 && p > 0.0,
            "{what}: min density {rho}, min pressure {p}"
        );
        let e = r.energy_rel.expect("energy error");
        assert!(e.is_finite(), "{what}");
        if let Some(d) = r.div_b_max_rel {
            // Every strategy here is divergence-free by construction (curl
            // of a potential, or a Poisson projection): round-off only.
            assert!(d < 1e-10, "{what}: div_b_max_rel {d}");
        } else {
            // Hydrodynamics conserves total energy to round-off (the
            // kinetic deficit of the FLIP increments is returned as heat,
            // the outflow and boundary work are accounted): anything above
            // 1e-10 is a bug, not truncation error. Measured ≤ 2e-13.
            assert!(e.abs() < 1e-10, "{what}: energy_rel {e}");
        }
    }
    let find = |case: &str, variant: &str| {
        rows.iter()
            .find(|r| r.case == case && r.variant == variant)
            .unwrap_or_else(|| panic!("no row {case} / {variant}"))
    };
    for v in ["no volume update", "deformation gradient"] {
        // A stationary contact at contrast 1e6: the exact solution is the
        // initial state. Spreading the jump (Δρ ≈ 1) over at most two cells
        // costs at most 2 Δx = 2/128 of L1; measured 2.4e-3 (0.3 of a cell).
        let c = error(find("contact_1e6", v), "density_l1");
        assert!(c < 2.0 / 128.0, "{v}: contact density_l1 {c}");
        // The Mach ~200 shock tube: the exact density profile has total
        // variation ≈ 10.8 (1 → 0.575 → 5.99 → 1); smeared over w, the L1
        // error is about TV w / 4, so 0.1 allows w ≈ 4 cells at 128.
        // Measured 5.7e-2.
        let s = error(find("strong_shock_tube", v), "density_l1");
        assert!(s < 0.1, "{v}: strong shock density_l1 {s}");
        // The vacuum: total variation 2 (1 → 0 → 1); 0.05 allows the two
        // vacuum edges to be smeared over w ≈ 0.1 (13 cells). Measured
        // 3.5e-2 without and 2.6e-2 with the volume update.
        let e = error(find("einfeldt_vacuum", v), "density_l1");
        assert!(e < 0.05, "{v}: vacuum density_l1 {e}");
    }
    for v in ["no volume update", "deformation gradient"] {
        // The blasts' shock radius against Sedov–Taylor (R = 0.317 at
        // t = 0.1): at 32² a cell is 0.031, a tenth of R, and the shock is
        // located to within about a cell (measured 6.5–10.6%). 0.15 allows
        // 1.5 cells.
        for case in ["blast_p1e2", "blast_p1e4", "blast_p1e6"] {
            let e = error(find(case, v), "shock_radius_rel_error");
            assert!(e < 0.15, "{case} / {v}: shock radius error {e}");
        }
        // Kelvin–Helmholtz at density ratio 100: the linear growth rate
        // against the compressible vortex sheet. It converges at first
        // order (standard KH: 25% at 32², 13% at 64², 6% at 128²,
        // docs/results/volume_evolution); here measured 31% / 28% at 32²
        // and 13% / 3% at 64². The bound 0.4 is the 32² figure of a
        // first-order method whose 64² error is up to 20%.
        let k = error(find("kh_density_100", v), "growth_rate_rel_error");
        assert!(k < 0.4, "{v}: KH growth-rate error {k}");
    }
    // Mach 50 over a density bump at uniform pressure: no force acts, so
    // the exact velocity is the uniform drift. With the volume update the
    // cell pressure stays exactly uniform and the velocity noise is zero to
    // round-off; without it the particles' mass-only density rings
    // (measured 4.8e-4 of the sound speed).
    let with = error(
        find("mach50_bump", "deformation gradient"),
        "velocity_noise_rms",
    );
    let without = error(
        find("mach50_bump", "no volume update"),
        "velocity_noise_rms",
    );
    assert!(with < 1e-12, "with the volume update: {with}");
    assert!(without > 1e-6, "without it the flow should ring: {without}");
}

/// A genuinely unstable combination, the 1e6 blast with neither artificial
/// viscosity nor the vacuum-edge limiter, stops with a `SimulationError`
/// that names the step, time, particle, quantity and value; the summary is
/// marked failed, the last good state is the final snapshot, and the exit
/// code is non-zero.
#[test]
fn an_unstable_combination_fails_loudly() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("blast");
    let scn = repo().join("scenarios/extreme/blast_p1e6.json");
    let o = flipmhd(
        tmp.path(),
        &[
            "run",
            scn.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            "output.pictures=[]",
            "--set",
            "grid.nx=32",
            "--set",
            "grid.ny=32",
            "--set",
            r#"grid_solver={"type": "explicit_lagrangian", "viscosity": {"linear": 0.0, "quadratic": 0.0}, "pressure": "energy"}"#,
        ],
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for part in ["simulation failed at step", "t = ", "at particle", "hint:"] {
        assert!(stderr.contains(part), "`{part}` missing from\n{stderr}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "failed");
    assert!(summary["failure"].as_str().unwrap().contains("at particle"));
    assert!(out.join("history.csv").is_file());
    // The last good state, from before the failing step, is the final
    // snapshot, at the time the failing step started.
    let time = summary["time"].as_f64().unwrap();
    let failure = summary["failure"].as_str().unwrap();
    assert!(
        failure.contains(&format!("t = {time:.6e}")),
        "{failure} vs t = {time}"
    );
    let pvd = std::fs::read_to_string(out.join("fields.pvd")).unwrap();
    let last = pvd
        .lines()
        .filter_map(|l| l.split("timestep=\"").nth(1))
        .filter_map(|r| r.split('"').next())
        .next_back()
        .unwrap();
    assert_eq!(last.parse::<f64>().unwrap(), time, "{pvd}");
    assert!(out.join("particles_0001.vtp").is_file());
    let warnings = summary["warnings"].to_string();
    assert!(warnings.contains("last good state"), "{warnings}");
}
