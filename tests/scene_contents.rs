//! A scene builds only what it needs: no magnetic object, no magnetic
//! storage; no volume update, no particle volume or J.

mod common;
use flipmhd::cycle::Simulation;

fn build(overrides: &[&str]) -> Simulation {
    let loaded = common::load("sod.json", overrides);
    Simulation::new(&loaded.scenario).expect("builds")
}

#[test]
fn hydrodynamic_scene_has_no_magnetic_storage() {
    let sim = build(&["grid.nx=32"]);
    assert!(sim.state.magnetic.is_none());
    // Naming the `none` strategy explicitly is the same as leaving it out.
    let sim = build(&["grid.nx=32", "magnetic={\"type\":\"none\"}"]);
    assert!(sim.state.magnetic.is_none());
}

#[test]
fn fixed_volumes_store_no_volume_or_deformation_gradient() {
    let sim = build(&["grid.nx=32", "volume.type=none"]);
    assert_eq!(sim.particles.columns().count(), 0);
    assert!(sim.state.cell_volume.is_none());
    let sim = build(&["grid.nx=32", "volume.type=trace_only"]);
    let names: Vec<_> = sim.particles.columns().map(|(n, _)| n).collect();
    assert_eq!(names, ["volume0", "volume", "J"]);
    let sim = build(&["grid.nx=32", "volume.type=deformation_gradient"]);
    let names: Vec<_> = sim.particles.columns().map(|(n, _)| n).collect();
    assert_eq!(
        names,
        ["volume0", "volume", "J_xx", "J_xy", "J_yx", "J_yy", "J_det"]
    );
    assert!(sim.state.cell_volume.is_some());
}
