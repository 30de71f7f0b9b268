//! `results.csv`, the table of a study's runs.

use super::rows::{error_keys, StudyRow};

/// `results.csv`: one row per run, every error measure a column.
pub fn results_csv(rows: &[StudyRow]) -> String {
    let keys = error_keys(rows.iter());
    let mut s = String::from("case,variant,rung,resolution,cells,status,error_measure,error");
    for k in &keys {
        s.push_str(&format!(",{k}"));
    }
    s.push_str(",mass_rel,energy_rel,momentum_abs,div_b_max_rel,div_b_l2_rel,magnetic_energy_ratio,min_density,min_pressure,floors_used,limiters_used,safety,steps,time,wall_seconds,step_seconds,particles,threads,concurrent_runs,particle_steps_per_second,cell_steps_per_second,failure\n");
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:e}"));
    let quote = |t: &str| format!("\"{}\"", t.replace('"', "'").replace('\n', " "));
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{}",
            quote(&r.case),
            quote(&r.variant),
            quote(&r.rung),
            r.resolution,
            r.cells,
            r.status,
            r.error_measure.as_deref().unwrap_or(""),
            opt(r.error)
        ));
        for k in &keys {
            s.push_str(&format!(",{}", opt(r.errors.get(k).copied())));
        }
        s.push_str(&format!(
            ",{},{},{},{},{},{},{},{},{},{},{},{},{:e},{:e},{:e},{},{},{},{:e},{:e},{}\n",
            opt(r.mass_rel),
            opt(r.energy_rel),
            opt(r.momentum_abs),
            opt(r.div_b_max_rel),
            opt(r.div_b_l2_rel),
            opt(r.magnetic_energy_ratio),
            opt(r.min_density),
            opt(r.min_pressure),
            r.floors_used,
            r.limiters_used,
            quote(
                &r.safety
                    .iter()
                    .map(|(k, v)| format!("{k}={v}"))
                    .collect::<Vec<_>>()
                    .join(";")
            ),
            r.steps,
            r.time,
            r.wall_seconds,
            r.step_seconds,
            r.particles,
            r.threads,
            r.concurrent_runs,
            r.particle_steps_per_second,
            r.cell_steps_per_second,
            r.failure.as_deref().map(quote).unwrap_or_default()
        ));
    }
    s
}
