//! Side-by-side runs of one scenario: `flipmhd compare SCENARIO --vary
//! magnetic=a,b,c` runs every combination of the varied values and writes a
//! table (Markdown, CSV, JSON) of each run's error measures, `∇·B`, energy
//! error, steps, wall seconds and particle-steps per second.
//!
//! A value for a plugin family (`magnetic`, `volume`, `kernel`,
//! `grid_solver`) that is a bare name replaces the whole object with
//! `{"type": name}` (the plugin's defaults); any other `key=value` is a
//! `--set` override. A run that fails is a row marked `failed`, not the end
//! of the comparison.

use crate::error::ScenarioError;
use crate::output::atomic::write_atomic;
use crate::run::{check_output_dir, run_to_summary, RunOptions};
use crate::scenario::Scenario;
use crate::study::{error_keys, slug, RowPlace, StudyRow};
use std::path::{Path, PathBuf};

/// One `--vary key=v1,v2,…`.
#[derive(Debug, Clone)]
pub struct Variation {
    /// Scenario path (`magnetic`, `particles.per_cell`, …).
    pub key: String,
    /// Its values.
    pub values: Vec<String>,
}

impl Variation {
    /// Parses `key=v1,v2,…`; commas inside `{}` or `[]` do not split.
    pub fn parse(spec: &str) -> Result<Variation, ScenarioError> {
        let err = |reason: &str| ScenarioError::Override {
            spec: spec.to_string(),
            reason: reason.to_string(),
        };
        let (key, rest) = spec
            .split_once('=')
            .ok_or_else(|| err("expected `key=value1,value2,…`"))?;
        if key.is_empty() {
            return Err(err("empty key"));
        }
        let mut values = Vec::new();
        let (mut depth, mut cur) = (0i32, String::new());
        for c in rest.chars() {
            match c {
                '{' | '[' => depth += 1,
                '}' | ']' => depth -= 1,
                _ => {}
            }
            if c == ',' && depth == 0 {
                values.push(std::mem::take(&mut cur));
            } else {
                cur.push(c);
            }
        }
        values.push(cur);
        if values.iter().any(|v| v.trim().is_empty()) {
            return Err(err("an empty value: separate values with single commas"));
        }
        Ok(Variation {
            key: key.to_string(),
            values: values.into_iter().map(|v| v.trim().to_string()).collect(),
        })
    }

    /// The `--set` override for one of its values.
    fn override_for(&self, value: &str) -> String {
        const FAMILIES: [&str; 4] = ["magnetic", "volume", "kernel", "grid_solver"];
        let bare = value.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if FAMILIES.contains(&self.key.as_str()) && bare {
            format!("{}={{\"type\": \"{value}\"}}", self.key)
        } else {
            format!("{}={value}", self.key)
        }
    }
}

/// One run of a comparison: a study row (case = the scenario's name, one
/// rung).
pub type Row = StudyRow;

/// How to compare.
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// Directory of the table and of one sub-directory per run.
    pub out_dir: PathBuf,
    /// Worker threads per run.
    pub threads: Option<usize>,
    /// Overrides applied to every run.
    pub sets: Vec<String>,
    /// The command line, written above the tables.
    pub command: String,
    /// Replace the runs of an earlier comparison in `out_dir`.
    pub overwrite: bool,
}

/// Runs every combination and writes `comparison.md`, `.csv`, `.json` in `out_dir`.
pub fn compare(
    scenario: &Path,
    vary: &[Variation],
    opts: &CompareOptions,
) -> anyhow::Result<Vec<Row>> {
    // Every combination, first variation slowest.
    let mut combos: Vec<Vec<(usize, usize)>> = vec![Vec::new()];
    for (vi, v) in vary.iter().enumerate() {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                (0..v.values.len()).map(move |k| {
                    let mut c = c.clone();
                    c.push((vi, k));
                    c
                })
            })
            .collect();
    }
    // Validate every combination before running any.
    let mut plans = Vec::new();
    for c in &combos {
        let mut sets = opts.sets.clone();
        let mut label = Vec::new();
        for &(vi, k) in c {
            let v = &vary[vi];
            sets.push(v.override_for(&v.values[k]));
            label.push(format!("{}={}", v.key, v.values[k]));
        }
        let loaded = Scenario::load(scenario, &sets)?;
        // Build every plugin too (as `flipmhd check` does), so a bad
        // combination is refused before any run starts.
        crate::cycle::Simulation::new(&loaded.scenario)
            .map_err(|e| anyhow::anyhow!("variant {}: {e}", label.join(", ")))?;
        plans.push((label.join(", "), loaded));
    }
    // An earlier comparison's runs are refused before any run starts.
    if !opts.overwrite {
        let table = opts.out_dir.join("comparison.json");
        if table.exists() {
            anyhow::bail!(
                "`{}` already holds a comparison ({})\n  fix: pass --overwrite to replace it, or choose another directory with --out DIR",
                opts.out_dir.display(),
                table.display()
            );
        }
        for (label, _) in &plans {
            check_output_dir(&opts.out_dir.join(slug(label)), false)?;
        }
    }
    std::fs::create_dir_all(&opts.out_dir)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", opts.out_dir.display()))?;
    let mut rows = Vec::new();
    for (label, loaded) in &plans {
        let run_opts = RunOptions {
            out_dir: opts.out_dir.join(slug(label)),
            threads: opts.threads,
            progress: false,
            snapshots: false,
            overwrite: opts.overwrite,
            checkpoint_every: None,
            stop_after: None,
        };
        eprintln!("running {}", if label.is_empty() { "base" } else { label });
        let place = RowPlace {
            case: loaded.scenario.name.clone(),
            variant: label.clone(),
            rung: format!("{}x{}", loaded.scenario.grid.nx, loaded.scenario.grid.ny),
            resolution: loaded.scenario.grid.nx,
            run_dir: run_opts.out_dir.display().to_string(),
            error: None,
            concurrent_runs: 1,
        };
        // A failed simulation is a row; an output that cannot be written
        // ends the comparison.
        let row = StudyRow::from_summary(&place, &run_to_summary(loaded, &run_opts)?);
        rows.push(row);
    }
    let md = markdown(&rows, &opts.command);
    write_atomic(&opts.out_dir.join("comparison.md"), md.as_bytes())?;
    write_atomic(&opts.out_dir.join("comparison.csv"), csv(&rows).as_bytes())?;
    write_atomic(
        &opts.out_dir.join("comparison.json"),
        serde_json::to_string_pretty(&rows)?.as_bytes(),
    )?;
    Ok(rows)
}

fn num(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.3e}"),
        Some(x) => format!("{x}"),
        None => "–".into(),
    }
}

/// The comparison as a Markdown table, the command above it.
pub fn markdown(rows: &[Row], command: &str) -> String {
    let keys = error_keys(rows.iter());
    let mut s = format!("`{command}`\n\n| variant | status | ");
    for k in &keys {
        s.push_str(&format!("{k} | "));
    }
    s.push_str(
        "div_b_max_rel | B² ratio (grid) | energy_rel | steps | wall s | particle-steps/s |\n|",
    );
    for _ in 0..keys.len() + 8 {
        s.push_str("---|");
    }
    s.push('\n');
    for r in rows {
        s.push_str(&format!("| {} | {} | ", r.variant, r.status));
        for k in &keys {
            let v = r.errors.get(k).copied();
            // Ratios near 1 need their digits, not an exponent.
            let cell = match v {
                Some(x) if k.contains("ratio") && x.is_finite() => format!("{x:.6}"),
                _ => num(v),
            };
            s.push_str(&format!("{cell} | "));
        }
        s.push_str(&format!(
            "{} | {} | {} | {} | {:.2} | {:.3e} |\n",
            num(r.div_b_max_rel),
            r.magnetic_energy_ratio
                .map_or("–".into(), |v| format!("{v:.6}")),
            num(r.energy_rel),
            r.steps,
            r.wall_seconds,
            r.particle_steps_per_second
        ));
    }
    s
}

fn csv(rows: &[Row]) -> String {
    let keys = error_keys(rows.iter());
    let mut s = String::from("variant,status");
    for k in &keys {
        s.push_str(&format!(",{k}"));
    }
    s.push_str(",div_b_max_rel,magnetic_energy_ratio,energy_rel,steps,wall_seconds,particle_steps_per_second\n");
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:e}"));
    for r in rows {
        s.push_str(&format!("\"{}\",{}", r.variant.replace('"', "'"), r.status));
        for k in &keys {
            s.push_str(&format!(",{}", opt(r.errors.get(k).copied())));
        }
        s.push_str(&format!(
            ",{},{},{},{},{},{}\n",
            opt(r.div_b_max_rel),
            opt(r.magnetic_energy_ratio),
            opt(r.energy_rel),
            r.steps,
            r.wall_seconds,
            r.particle_steps_per_second
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_values_and_keeps_json_whole() {
        let v = Variation::parse(
            "magnetic=uncleaned,{\"type\":\"projection_poisson\",\"poisson\":{\"type\":\"cg\"}}",
        )
        .unwrap();
        assert_eq!(v.values.len(), 2);
        assert_eq!(
            v.override_for("uncleaned"),
            "magnetic={\"type\": \"uncleaned\"}"
        );
        assert!(v.override_for(&v.values[1]).starts_with("magnetic={"));
        let n = Variation::parse("particles.per_cell=1,4").unwrap();
        assert_eq!(n.override_for("4"), "particles.per_cell=4");
        assert!(Variation::parse("magnetic").is_err());
        assert!(Variation::parse("magnetic=a,,b").is_err());
    }
}
