//! insta snapshots (in `snapshots/`) of the summary of every shipped
//! scenario at a small resolution, floats to 5 significant digits, without
//! the fields that depend on the machine's speed. Values below 1e-12 in
//! magnitude (round-off conservation errors, whose digits change with any
//! reordering of floating-point sums) are written as 0; the physics tests
//! assert them.

mod common;

fn round(v: &serde_json::Value) -> serde_json::Value {
    match v {
        serde_json::Value::Number(n) if n.is_f64() => {
            let x = n.as_f64().unwrap();
            let r: f64 = if x.abs() < 1e-12 {
                0.0
            } else {
                format!("{x:.4e}").parse().unwrap()
            };
            serde_json::json!(r)
        }
        serde_json::Value::Object(m) => {
            serde_json::Value::Object(m.iter().map(|(k, v)| (k.clone(), round(v))).collect())
        }
        serde_json::Value::Array(a) => serde_json::Value::Array(a.iter().map(round).collect()),
        other => other.clone(),
    }
}

fn snapshot(name: &str, overrides: &[&str]) {
    let s = common::run_scenario(&format!("{name}.json"), overrides);
    let mut v = serde_json::to_value(&s).unwrap();
    let m = v.as_object_mut().unwrap();
    for timing in common::TIMING_KEYS {
        m.remove(timing);
    }
    insta::with_settings!({snapshot_path => "../snapshots", prepend_module_to_snapshot => false}, {
        insta::assert_json_snapshot!(name, round(&v));
    });
}

#[test]
fn sod() {
    snapshot("sod", &["grid.nx=64"]);
}

#[test]
fn einfeldt() {
    snapshot("einfeldt", &["grid.nx=64"]);
}

#[test]
fn kelvin_helmholtz() {
    snapshot(
        "kelvin_helmholtz",
        &["grid.nx=32", "grid.ny=32", "time.t_end=0.8"],
    );
}

#[test]
fn blast_hydro() {
    snapshot(
        "blast_hydro",
        &["grid.nx=32", "grid.ny=32", "time.t_end=0.05"],
    );
}

#[test]
fn uniform_drift() {
    snapshot(
        "uniform_drift",
        &["grid.nx=16", "grid.ny=16", "time.t_end=0.5"],
    );
}

#[test]
fn field_loop() {
    snapshot(
        "field_loop",
        &["grid.nx=32", "grid.ny=16", "time.t_end=0.25"],
    );
}

#[test]
fn orszag_tang() {
    snapshot(
        "orszag_tang",
        &["grid.nx=32", "grid.ny=32", "time.t_end=0.1"],
    );
}

#[test]
fn brio_wu() {
    snapshot("brio_wu", &["grid.nx=64"]);
}

#[test]
fn rotor() {
    snapshot("rotor", &["grid.nx=32", "grid.ny=32", "time.t_end=0.03"]);
}

#[test]
fn mhd_blast() {
    snapshot(
        "mhd_blast",
        &["grid.nx=32", "grid.ny=32", "time.t_end=0.05"],
    );
}

#[test]
fn linear_wave() {
    snapshot("linear_wave", &["grid.nx=16", "grid.ny=8"]);
}
