//! Contract: mutated scenario JSON never panics the scenario loader, the
//! plugin build (what `flipmhd check` does) or the `--set` overrides; every
//! rejection is an error with a message. A deterministic mutation fuzzer
//! (seeded, bounded in cases, so the suite's time is fixed) starts from every
//! shipped scenario, shrunk to a small grid, and applies random edits to the
//! parsed tree (extreme numbers, wrong types, removed and unknown keys, other
//! plugin names), to the text (deleted, inserted, swapped and truncated
//! characters) and through random overrides. A share of the mutants must be
//! accepted and a share rejected, so the fuzzer is not vacuous.

mod common;
use common::{flipmhd, repo};

use flipmhd::cycle::Simulation;
use flipmhd::scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde_json::{json, Value};
use std::fs;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

/// The shipped scenarios, `scenarios/*.json` and `scenarios/extreme/*.json`.
fn shipped() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = ["scenarios", "scenarios/extreme"]
        .iter()
        .flat_map(|d| fs::read_dir(repo().join(d)).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "json"))
        .collect();
    v.sort();
    assert!(v.len() > 20, "{v:?}");
    v
}

/// A clear error says where (`fuzz.json:line:column`, an override, or a
/// field in backquotes) and, for everything but malformed text, how to fix it.
fn assert_clear(e: &dyn std::fmt::Display, text: &str) {
    let m = e.to_string();
    let located = m.contains("fuzz.json:") || m.contains('`');
    assert!(located, "an error that names nothing: {m}\n{text}");
    let parse = m.starts_with("fuzz.json:");
    assert!(
        parse || m.contains("fix"),
        "an error without a fix: {m}\n{text}"
    );
}

/// The scenario with a small grid (16 cells along x), if that still loads;
/// else as shipped.
fn shrunk(text: &str) -> Value {
    let mut v: Value = serde_json::from_str(text).unwrap();
    let (nx, ny) = (
        v["grid"]["nx"].as_u64().unwrap(),
        v["grid"]["ny"].as_u64().unwrap(),
    );
    let mut small = v.clone();
    small["grid"]["nx"] = json!(16);
    small["grid"]["ny"] = json!((ny * 16 / nx).max(4));
    if Scenario::from_text(&small.to_string(), "small.json", &[]).is_ok() {
        v = small;
    }
    v
}

const NUMBERS: [f64; 14] = [
    0.0,
    -0.0,
    -1.0,
    1.0,
    0.5,
    2.0,
    1e-308,
    1e308,
    -1e308,
    9007199254740993.0,
    1e6,
    3.0,
    64.0,
    1e-12,
];
const NAMES: [&str; 12] = [
    "none",
    "bspline",
    "explicit_lagrangian",
    "deformation_gradient",
    "trace_only",
    "vector_potential_moving_grid",
    "projection_poisson",
    "fft",
    "cg",
    "periodic",
    "outflow",
    "wall",
];

fn random_value(rng: &mut Pcg64) -> Value {
    match rng.gen_range(0..9) {
        0 => Value::Null,
        1 => json!(rng.gen::<bool>()),
        2 => json!(NUMBERS[rng.gen_range(0..NUMBERS.len())]),
        3 => json!(rng.gen_range(-5i64..300)),
        4 => json!(NAMES[rng.gen_range(0..NAMES.len())]),
        5 => json!("ünïcødé \u{0} \"quoted\""),
        6 => json!([1.0, 2.0]),
        7 => json!({"type": NAMES[rng.gen_range(0..NAMES.len())]}),
        _ => json!({}),
    }
}

/// All paths to nodes of the tree (object keys and array indices).
fn paths(v: &Value, prefix: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        Value::Object(m) => {
            for (k, c) in m {
                prefix.push(k.clone());
                out.push(prefix.clone());
                paths(c, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (k, c) in a.iter().enumerate() {
                prefix.push(k.to_string());
                out.push(prefix.clone());
                paths(c, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn parent_mut<'a>(v: &'a mut Value, path: &[String]) -> Option<&'a mut Value> {
    let mut node = v;
    for p in &path[..path.len() - 1] {
        node = match node {
            Value::Object(m) => m.get_mut(p)?,
            Value::Array(a) => a.get_mut(p.parse::<usize>().ok()?)?,
            _ => return None,
        };
    }
    Some(node)
}

fn mutate_tree(v: &mut Value, rng: &mut Pcg64) {
    let mut all = Vec::new();
    paths(v, &mut Vec::new(), &mut all);
    let path = all[rng.gen_range(0..all.len())].clone();
    let last = path.last().unwrap().clone();
    let Some(parent) = parent_mut(v, &path) else {
        return;
    };
    // Half the edits of a number keep its type and scale (most of those
    // are accepted, and exercise the build with other parameters).
    let is_number = match &*parent {
        Value::Object(m) => m.get(&last).is_some_and(Value::is_number),
        Value::Array(a) => last
            .parse::<usize>()
            .ok()
            .and_then(|k| a.get(k))
            .is_some_and(Value::is_number),
        _ => false,
    };
    if is_number && rng.gen::<bool>() {
        let slot = match parent {
            Value::Object(m) => m.get_mut(&last),
            Value::Array(a) => last.parse::<usize>().ok().and_then(|k| a.get_mut(k)),
            _ => None,
        };
        if let Some(slot) = slot {
            *slot = match slot.as_u64() {
                Some(n) => json!((n as i64 + rng.gen_range(-2i64..=2)).max(0)),
                None => json!(slot.as_f64().unwrap_or(1.0) * rng.gen_range(0.5..2.0)),
            };
        }
        return;
    }
    match parent {
        Value::Object(m) => match rng.gen_range(0..4) {
            0 => {
                m.remove(&last);
            }
            1 => {
                m.insert(format!("{last}_typo"), random_value(rng));
            }
            _ => {
                m.insert(last, random_value(rng));
            }
        },
        Value::Array(a) => {
            let k: usize = last.parse().unwrap();
            match rng.gen_range(0..3) {
                0 => {
                    a.remove(k);
                }
                1 => a.push(random_value(rng)),
                _ => a[k] = random_value(rng),
            }
        }
        _ => {}
    }
}

fn mutate_text(s: &str, rng: &mut Pcg64) -> String {
    let mut c: Vec<char> = s.chars().collect();
    const ALPHABET: &[char] = &[
        '{', '}', '[', ']', ',', ':', '"', '0', '9', '-', 'e', '.', ' ', 'x', '\\', 'é',
    ];
    for _ in 0..rng.gen_range(1..4) {
        if c.is_empty() {
            break;
        }
        let k = rng.gen_range(0..c.len());
        match rng.gen_range(0..4) {
            0 => {
                let end = (k + rng.gen_range(1..20)).min(c.len());
                c.drain(k..end);
            }
            1 => c.insert(k, ALPHABET[rng.gen_range(0..ALPHABET.len())]),
            2 => {
                let j = rng.gen_range(0..c.len());
                c.swap(k, j);
            }
            _ => c.truncate(k),
        }
    }
    c.into_iter().collect()
}

fn random_override(rng: &mut Pcg64) -> String {
    const PATHS: [&str; 10] = [
        "grid.nx",
        "grid",
        "particles.per_cell",
        "eos.gamma",
        "time.t_end",
        "problem.type",
        "boundaries.left",
        "domain.x.1",
        "magnetic.poisson.tolerance",
        "volume",
    ];
    let v = random_value(rng);
    match rng.gen_range(0..5) {
        0 => format!("{}", v),
        1 => format!("{}={v}", PATHS[rng.gen_range(0..PATHS.len())]),
        2 => format!("{}.deeper.still={v}", PATHS[rng.gen_range(0..PATHS.len())]),
        3 => format!("={v}"),
        _ => format!("{}=not json {{", PATHS[rng.gen_range(0..PATHS.len())]),
    }
}

#[derive(Default, Debug)]
struct Tally {
    accepted: usize,
    rejected: usize,
    built: usize,
    refused_at_build: usize,
}

/// Loads (and, when small enough to build in milliseconds, builds) one
/// mutant; panics in either are test failures naming the input.
fn try_one(text: &str, overrides: &[String], tally: &mut Tally) {
    let loaded = catch_unwind(AssertUnwindSafe(|| {
        Scenario::from_text(text, "fuzz.json", overrides)
    }))
    .unwrap_or_else(|_| panic!("the loader panicked on {overrides:?}\n{text}"));
    match loaded {
        Err(e) => {
            assert_clear(&e, text);
            tally.rejected += 1;
        }
        Ok(l) => {
            tally.accepted += 1;
            let s = &l.scenario;
            let work = s.grid.nx * s.grid.ny * s.particles.per_cell;
            if work > 100_000 {
                return;
            }
            // Build, then take up to three steps: a failure must be a
            // `SimulationError`, never a panic.
            let built = catch_unwind(AssertUnwindSafe(|| {
                Simulation::new(s).map(|mut sim| {
                    for _ in 0..3 {
                        if sim
                            .step(s.time.t_end)
                            .and_then(|_| sim.refresh_grid())
                            .is_err()
                        {
                            break;
                        }
                    }
                })
            }))
            .unwrap_or_else(|_| panic!("building or stepping panicked on {overrides:?}\n{text}"));
            match built {
                Ok(()) => tally.built += 1,
                Err(e) => {
                    assert_clear(&e, text);
                    tally.refused_at_build += 1;
                }
            }
        }
    }
}

#[test]
fn mutated_scenarios_never_panic() {
    let mut rng = Pcg64::seed_from_u64(20261214);
    let mut tally = Tally::default();
    for path in shipped() {
        let base = shrunk(&fs::read_to_string(&path).unwrap());
        for _ in 0..400 {
            let mut v = base.clone();
            for _ in 0..rng.gen_range(1..4) {
                mutate_tree(&mut v, &mut rng);
            }
            try_one(&v.to_string(), &[], &mut tally);
        }
        let text = serde_json::to_string_pretty(&base).unwrap();
        for _ in 0..80 {
            try_one(&mutate_text(&text, &mut rng), &[], &mut tally);
        }
        for _ in 0..40 {
            let o = vec![random_override(&mut rng)];
            try_one(&text, &o, &mut tally);
        }
    }
    eprintln!("{tally:?}");
    // Not vacuous: both outcomes occur, and accepted mutants are built.
    let total = tally.accepted + tally.rejected;
    assert!(tally.rejected > total / 4, "{tally:?}");
    assert!(tally.accepted > total / 20, "{tally:?}");
    assert!(tally.built > 20 && tally.refused_at_build > 0, "{tally:?}");
}

/// The same through the binary: `flipmhd check` exits 0 or 1, never with a
/// panic (exit 101), on mutated files.
#[test]
fn check_never_panics_on_mutated_files() {
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = Pcg64::seed_from_u64(7);
    let files = shipped();
    for k in 0..40 {
        let path = &files[k % files.len()];
        let base = shrunk(&fs::read_to_string(path).unwrap());
        let text = if k % 2 == 0 {
            let mut v = base;
            mutate_tree(&mut v, &mut rng);
            v.to_string()
        } else {
            mutate_text(&base.to_string(), &mut rng)
        };
        let file = tmp.path().join(format!("m{k}.json"));
        fs::write(&file, &text).unwrap();
        let out = flipmhd(tmp.path(), &["check", file.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        let code = out.status.code();
        assert!(
            matches!(code, Some(0) | Some(1)) && !stderr.contains("panicked"),
            "check exited {code:?} on\n{text}\n{stderr}"
        );
        if code == Some(1) {
            assert!(stderr.starts_with("error: "), "{stderr}");
        }
    }
}
