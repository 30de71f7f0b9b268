//! Every registered plugin's example deserialises into its family and
//! round-trips its `type`; every expected implementation is registered.

use flipmhd::plugin::{registered, Family};

#[test]
fn every_example_round_trips_its_type() {
    let all = registered();
    assert!(!all.is_empty());
    for p in &all {
        let v = p.family.round_trip(p.example).unwrap_or_else(|e| {
            panic!(
                "{} {}: example does not deserialise: {e}",
                p.family.key(),
                p.name
            )
        });
        assert_eq!(v["type"], p.name, "{} example round-trips to {v}", p.name);
        assert!(!p.summary.is_empty());
    }
}

#[test]
fn expected_implementations_are_registered() {
    let names: Vec<(Family, &str)> = registered().iter().map(|p| (p.family, p.name)).collect();
    for (f, n) in [
        (Family::Kernel, "bspline"),
        (Family::GridSolver, "explicit_lagrangian"),
        (Family::Volume, "none"),
        (Family::Volume, "deformation_gradient"),
        (Family::Volume, "trace_only"),
        (Family::Magnetic, "none"),
        (Family::Magnetic, "vector_potential_moving_grid"),
        (Family::Magnetic, "particle_vector_potential"),
        (Family::Magnetic, "projection_poisson"),
        (Family::Magnetic, "uncleaned"),
        (Family::Poisson, "fft"),
        (Family::Poisson, "cg"),
        (Family::Problem, "field_loop"),
        (Family::Problem, "orszag_tang"),
        (Family::Problem, "rotor"),
        (Family::Problem, "brio_wu"),
        (Family::Problem, "mhd_blast"),
        (Family::Problem, "linear_wave"),
        (Family::Problem, "shock_tube"),
        (Family::Problem, "kelvin_helmholtz"),
        (Family::Problem, "blast"),
        (Family::Problem, "uniform_drift"),
    ] {
        assert!(names.contains(&(f, n)), "{n} ({f:?}) is not registered");
    }
    // Sorted by family and name, no duplicates.
    let mut sorted = names.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted, names);
}

#[test]
fn unknown_type_lists_the_known_ones() {
    let err = Family::Kernel
        .round_trip(r#"{"type": "bsplin", "order": 2}"#)
        .unwrap_err();
    assert!(err.to_string().contains("bspline"), "{err}");
}
