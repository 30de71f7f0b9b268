//! A simulation's checkpoint sections: what [`Simulation::save_state`]
//! writes and [`Simulation::load_state`] restores into a simulation built
//! afresh from the same scenario, so that the run continues bit for bit.

use super::{StateError, StateSection};
use crate::cycle::{MagneticRecord, Outflowed, PhaseTimes, Simulation};
use crate::error::SimulationError;
use crate::state::FloorCounts;
use std::collections::BTreeMap;

impl Simulation {
    /// Everything a checkpoint needs to continue this simulation bit for
    /// bit, as named sections: `simulation` (time, step, counters),
    /// `particles`, `grid` (every field of the current projection, which
    /// is made first if stale) and one per plugin runtime.
    pub fn save_state(&mut self) -> Result<BTreeMap<String, StateSection>, SimulationError> {
        self.refresh_grid()?;
        let mut sim = StateSection::new();
        sim.put_f64("time", self.time);
        sim.put_u64("step", self.step);
        sim.put_f64s("last_dt", self.last_dt.as_slice());
        sim.put_u64("floor_uses", self.floor_counts.specific_energy);
        sim.put_f64("floor_energy_added", self.floor_counts.energy_added);
        let o = &self.outflowed;
        sim.put_f64s(
            "outflowed",
            &[
                o.mass,
                o.momentum_x,
                o.momentum_y,
                o.energy,
                o.boundary_work,
            ],
        );
        sim.put_f64s("phases", &self.phases.to_array());
        if let Some(s) = &self.split {
            sim.put_u64("particles_split", s.splits);
            sim.put_u64("particles_merged", s.merges);
        }
        if let Some(r) = &self.magnetic_record {
            sim.put_u64("magnetic_projections", r.projections);
            sim.put_f64s(
                "magnetic_record",
                &[
                    r.latest.max_rel,
                    r.latest.l2_rel,
                    r.max_rel,
                    r.l2_rel,
                    r.energy_initial,
                    r.energy,
                ],
            );
        }
        let mut particles = StateSection::new();
        self.particles.save(&mut particles);
        let mut grid = StateSection::new();
        self.state.save(&mut grid);
        let mut solver = StateSection::new();
        self.solver.save_state(&mut solver);
        let mut problem = StateSection::new();
        self.problem.save_state(&mut problem);
        let mut out = BTreeMap::from([
            ("simulation".to_string(), sim),
            ("particles".to_string(), particles),
            ("grid".to_string(), grid),
            ("grid_solver".to_string(), solver),
            ("problem".to_string(), problem),
        ]);
        if let Some(v) = &self.volume {
            let mut s = StateSection::new();
            v.save_state(&mut s);
            out.insert("volume".into(), s);
        }
        if let Some(m) = &self.magnetic {
            let mut s = StateSection::new();
            m.save_state(&mut s);
            out.insert("magnetic".into(), s);
        }
        Ok(out)
    }

    /// The names of the sections [`save_state`](Self::save_state) writes
    /// for this scene.
    pub fn state_sections(&self) -> Vec<&'static str> {
        let mut names = vec!["simulation", "particles", "grid", "grid_solver", "problem"];
        if self.volume.is_some() {
            names.push("volume");
        }
        if self.magnetic.is_some() {
            names.push("magnetic");
        }
        names
    }

    /// Restores what [`save_state`](Self::save_state) saved into a
    /// simulation freshly built from the same scenario. On error, names the
    /// section that did not fit.
    pub fn load_state(
        &mut self,
        saved: &BTreeMap<String, StateSection>,
    ) -> Result<(), (String, StateError)> {
        let section = |name: &str| {
            saved
                .get(name)
                .ok_or_else(|| (name.to_string(), StateError::new("(section)", "is missing")))
        };
        let named = |name: &'static str| move |e: StateError| (name.to_string(), e);
        let s = section("simulation")?;
        let sim_err = named("simulation");
        self.time = s.f64("time").map_err(sim_err)?;
        self.step = s.u64("step").map_err(sim_err)?;
        self.last_dt = s.f64s("last_dt").map_err(sim_err)?.first().copied();
        self.floor_counts = FloorCounts {
            specific_energy: s.u64("floor_uses").map_err(sim_err)?,
            energy_added: s.f64("floor_energy_added").map_err(sim_err)?,
        };
        let [mass, momentum_x, momentum_y, energy, boundary_work] = s
            .f64s_of_len("outflowed", 5)
            .map_err(sim_err)?
            .try_into()
            .expect("five values");
        self.outflowed = Outflowed {
            mass,
            momentum_x,
            momentum_y,
            energy,
            boundary_work,
        };
        self.phases = PhaseTimes::from_array(
            s.f64s_of_len("phases", 9)
                .map_err(sim_err)?
                .try_into()
                .expect("nine values"),
        );
        if let Some(split) = self.split.as_mut() {
            split.splits = s.u64("particles_split").map_err(sim_err)?;
            split.merges = s.u64("particles_merged").map_err(sim_err)?;
        }
        if let Some(r) = self.magnetic_record.as_mut() {
            let [max_now, l2_now, max_rel, l2_rel, energy_initial, energy] = s
                .f64s_of_len("magnetic_record", 6)
                .map_err(sim_err)?
                .try_into()
                .expect("six values");
            *r = MagneticRecord {
                projections: s.u64("magnetic_projections").map_err(sim_err)?,
                latest: crate::mhd::DivergenceMeasure {
                    max_rel: max_now,
                    l2_rel: l2_now,
                },
                max_rel,
                l2_rel,
                energy_initial,
                energy,
            };
        }
        self.particles
            .load(section("particles")?)
            .map_err(named("particles"))?;
        // (A checkpoint may hold another number of particles than were built.)
        self.size_sort_buffers();
        self.state.load(section("grid")?).map_err(named("grid"))?;
        self.solver
            .load_state(section("grid_solver")?)
            .map_err(named("grid_solver"))?;
        self.problem
            .load_state(section("problem")?)
            .map_err(named("problem"))?;
        if let Some(v) = self.volume.as_mut() {
            v.load_state(section("volume")?).map_err(named("volume"))?;
        }
        if let Some(m) = self.magnetic.as_mut() {
            m.load_state(section("magnetic")?)
                .map_err(named("magnetic"))?;
        }
        // The saved grid is the projection of the saved particles.
        self.grid_current = true;
        Ok(())
    }
}
