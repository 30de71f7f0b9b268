//! The snapshot files of a run's state at its output times: VTK fields and
//! particles with their `.pvd` time collections, and the PNG pictures the
//! scenario asks for.

use super::output_dir::io_err;
use crate::cycle::Simulation;
use crate::error::OutputError;
use crate::output::atomic::write_atomic;
use crate::output::plot::{field_png, FieldPicture};
use crate::output::vtk::{image_data, poly_points, FieldData, NamedField, PvdCollection};
use crate::scenario::Scenario;
use std::path::{Path, PathBuf};

/// The name of snapshot `k` of a series (`fields`, `particles`, or a
/// picture field) with extension `ext`: `<stem>_NNNN.<ext>` (four digits or
/// more).
pub(super) fn snapshot_name(stem: &str, k: usize, ext: &str) -> String {
    format!("{stem}_{k:04}.{ext}")
}

/// Writes the snapshot files of the current state.
#[derive(Debug)]
pub(super) struct Snapshots {
    dir: PathBuf,
    /// Snapshots written so far (the number of the next one).
    pub(super) count: usize,
    /// Simulated time of the last snapshot written.
    pub(super) last_time: Option<f64>,
    /// The time collection of the field files (`fields.pvd`).
    pub(super) fields: PvdCollection,
    /// The time collection of the particle files (`particles.pvd`).
    pub(super) particles: PvdCollection,
}

/// The interior cell fields of a snapshot, row-major with x fastest.
struct CellFields {
    nx: usize,
    ny: usize,
    rho: Vec<f64>,
    p: Vec<f64>,
    e: Vec<f64>,
    /// The magnetic field (empty in a scene without one).
    bx: Vec<f64>,
    by: Vec<f64>,
    /// Magnetic pressure `B²/2`.
    pb: Vec<f64>,
    /// Cell velocity: mean of the four corner nodes.
    cu: Vec<f64>,
    cv: Vec<f64>,
}

impl CellFields {
    fn of(sim: &Simulation) -> CellFields {
        let g = &sim.grid;
        let s = &sim.state;
        let (nx, ny) = (g.x.n, g.y.n);
        let rho = g.interior(&s.rho);
        let p = g.interior(&s.p);
        let e = g.interior(&s.e);
        let (bx, by) = match &s.magnetic {
            Some(b) => (g.interior(&b.x), g.interior(&b.y)),
            None => (Vec::new(), Vec::new()),
        };
        let pb: Vec<f64> = bx
            .iter()
            .zip(&by)
            .map(|(a, b)| 0.5 * (a * a + b * b))
            .collect();
        let (cu, cv) = s.cell_velocity(g);
        CellFields {
            nx,
            ny,
            rho,
            p,
            e,
            bx,
            by,
            pb,
            cu,
            cv,
        }
    }
}

/// A file whose contents could not be formatted.
fn format_err(path: &Path, reason: String) -> OutputError {
    OutputError::Format {
        path: path.display().to_string(),
        reason,
    }
}

impl Snapshots {
    pub(super) fn new(dir: &Path) -> Snapshots {
        Snapshots {
            dir: dir.to_path_buf(),
            count: 0,
            last_time: None,
            fields: PvdCollection::new(),
            particles: PvdCollection::new(),
        }
    }

    /// Writes snapshot number `count`: the files the scenario's `output`
    /// asks for.
    pub(super) fn write(&mut self, sim: &Simulation, scn: &Scenario) -> Result<(), OutputError> {
        let out = &scn.output;
        let cells = CellFields::of(sim);
        if out.vtk {
            self.write_fields(sim, &cells)?;
        }
        if out.particles {
            self.write_particles(sim)?;
        }
        if out.png {
            self.write_pictures(sim, scn, &cells)?;
        }
        self.count += 1;
        self.last_time = Some(sim.time);
        Ok(())
    }

    /// `fields_NNNN.vti` and `fields.pvd`.
    fn write_fields(&mut self, sim: &Simulation, c: &CellFields) -> Result<(), OutputError> {
        let g = &sim.grid;
        let name = snapshot_name("fields", self.count, "vti");
        let path = self.dir.join(&name);
        let mut fields = vec![
            NamedField {
                name: "density",
                data: FieldData::Scalar(&c.rho),
            },
            NamedField {
                name: "pressure",
                data: FieldData::Scalar(&c.p),
            },
            NamedField {
                name: "specific_energy",
                data: FieldData::Scalar(&c.e),
            },
            NamedField {
                name: "velocity",
                data: FieldData::Vector2(&c.cu, &c.cv),
            },
        ];
        if sim.state.magnetic.is_some() {
            fields.push(NamedField {
                name: "magnetic_field",
                data: FieldData::Vector2(&c.bx, &c.by),
            });
        }
        let bytes = image_data(
            [g.x.lo, g.y.lo],
            [g.x.d, g.y.d],
            [c.nx, c.ny],
            &fields,
            &[],
            sim.time,
        )
        .map_err(|e| format_err(&path, e.to_string()))?;
        write_atomic(&path, &bytes).map_err(io_err(&path))?;
        self.fields.push(sim.time, &name, 0);
        let pvd = self.dir.join("fields.pvd");
        write_atomic(&pvd, &self.fields.to_xml()).map_err(io_err(&pvd))
    }

    /// `particles_NNNN.vtp` and `particles.pvd`.
    fn write_particles(&mut self, sim: &Simulation) -> Result<(), OutputError> {
        let pt = &sim.particles;
        let name = snapshot_name("particles", self.count, "vtp");
        let path = self.dir.join(&name);
        let mut fields = vec![
            NamedField {
                name: "velocity",
                data: FieldData::Vector2(&pt.u, &pt.v),
            },
            NamedField {
                name: "mass",
                data: FieldData::Scalar(&pt.m),
            },
            NamedField {
                name: "specific_energy",
                data: FieldData::Scalar(&pt.e),
            },
        ];
        for (cname, col) in pt.columns() {
            fields.push(NamedField {
                name: cname,
                data: FieldData::Scalar(col),
            });
        }
        let bytes = poly_points(&pt.x, &pt.y, &fields, sim.time)
            .map_err(|e| format_err(&path, e.to_string()))?;
        write_atomic(&path, &bytes).map_err(io_err(&path))?;
        self.particles.push(sim.time, &name, 0);
        let pvd = self.dir.join("particles.pvd");
        write_atomic(&pvd, &self.particles.to_xml()).map_err(io_err(&pvd))
    }

    /// `<field>_NNNN.png` of each picture field.
    fn write_pictures(
        &self,
        sim: &Simulation,
        scn: &Scenario,
        c: &CellFields,
    ) -> Result<(), OutputError> {
        let g = &sim.grid;
        let magnetic = sim.state.magnetic.is_some();
        let speed: Vec<f64> = c.cu.iter().zip(&c.cv).map(|(a, b)| a.hypot(*b)).collect();
        for field in &scn.output.pictures {
            let (values, label): (&[f64], &str) = match field.as_str() {
                "density" => (&c.rho, "density"),
                "pressure" => (&c.p, "pressure"),
                "specific_energy" => (&c.e, "specific internal energy"),
                "speed" => (&speed, "speed"),
                "velocity_x" => (&c.cu, "velocity x"),
                "velocity_y" => (&c.cv, "velocity y"),
                // Validated: magnetic pictures only in magnetic scenes.
                "magnetic_x" if magnetic => (&c.bx, "magnetic field x"),
                "magnetic_y" if magnetic => (&c.by, "magnetic field y"),
                "magnetic_pressure" if magnetic => (&c.pb, "magnetic pressure B²/2"),
                _ => continue,
            };
            let path = self.dir.join(snapshot_name(field, self.count, "png"));
            let title = format!("{}: {label}, t = {:.4}", scn.name, sim.time);
            let bytes = field_png(&FieldPicture {
                title: &title,
                nx: c.nx,
                ny: c.ny,
                values,
                extent: [g.x.lo, g.x.hi(), g.y.lo, g.y.hi()],
                colorbar_label: label,
                range: None,
            })
            .map_err(|e| format_err(&path, e.to_string()))?;
            write_atomic(&path, &bytes).map_err(io_err(&path))?;
        }
        Ok(())
    }
}
