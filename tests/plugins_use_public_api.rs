//! Every in-tree plugin uses only the library's public API, so that any of
//! them is a template for a plugin in an outside crate: the whole
//! `plugins/` tree is compiled here again, as a module of this test crate,
//! whose root offers only what `flipmhd` makes public (its `crate::` paths
//! resolve to the re-exports below). A plugin that reached for a
//! crate-private item would fail to compile here. Its unit tests run here
//! too, against the public API.

pub use flipmhd::{
    buffers, checkpoint, cli, compare, cycle, diagnostics, error, grid, inventory, mhd, output,
    particles, plugin, provenance, register_plugin, run, scenario, simd, state, study, transfer,
};

#[path = "../plugins/mod.rs"]
pub mod plugins;

/// The copy is a working plugin set of its own: a problem deserialised
/// through the copy's `Problem` trait builds and gives the library's
/// initial state, bit for bit.
#[test]
fn the_copy_builds_the_same_problem_as_the_library() {
    let json = r#"{"type": "shock_tube", "left": {"rho": 1.0, "u": 0.0, "p": 1.0},
                   "right": {"rho": 0.125, "u": 0.0, "p": 0.1}, "x0": 0.5}"#;
    let grid = grid::Grid::new(
        grid::Axis::new(16, 0.0, 1.0, grid::Boundary::Wall, grid::Boundary::Wall),
        grid::Axis::new(
            4,
            0.0,
            0.25,
            grid::Boundary::Periodic,
            grid::Boundary::Periodic,
        ),
    );
    let ctx = plugin::BuildContext {
        grid: &grid,
        gamma: 1.4,
        particles_per_cell: 4,
        t_end: 0.2,
        integration: Default::default(),
    };
    let copy: Box<dyn plugins::problem::Problem> = serde_json::from_str(json).unwrap();
    let lib: Box<dyn flipmhd::plugins::problem::Problem> = serde_json::from_str(json).unwrap();
    let (copy, lib) = (copy.build(&ctx).unwrap(), lib.build(&ctx).unwrap());
    for x in [0.1, 0.49, 0.5, 0.51, 0.9] {
        let (a, b) = (copy.initial_state(x, 0.1), lib.initial_state(x, 0.1));
        assert_eq!(
            [a.rho, a.u, a.v, a.p].map(f64::to_bits),
            [b.rho, b.u, b.v, b.p].map(f64::to_bits),
            "at x = {x}"
        );
    }
}
