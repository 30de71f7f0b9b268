//! Particles → grid: mass and momentum (with the affine part, where the
//! particles carry one) to the nodes; mass, internal energy
//! and (with a volume update) volume to the cells; then the primitive
//! fields.

use super::Simulation;
use crate::grid::Stagger;
use crate::state::derive_primitives;
use crate::transfer::Source;

impl Simulation {
    /// Deposits the particles, folds the ghost layers and derives the
    /// primitives.
    pub(super) fn particles_to_grid(&mut self) {
        let p = &self.particles;
        let s = &mut self.state;
        let pos = (p.x.as_slice(), p.y.as_slice());
        let node_sources = [
            Source::plain(&p.m),
            Source::scaled(&p.u, &p.m),
            Source::scaled(&p.v, &p.m),
        ];
        let node_outs = [&mut s.node_mass[..], &mut s.node_u, &mut s.node_v];
        match self.affine.as_mut() {
            None => self.transfers.deposit(
                &self.grid,
                Stagger::Node,
                pos,
                &node_sources,
                &mut { node_outs },
                &mut self.deposit_ws,
            ),
            Some(a) => {
                // The momenta of the shifted velocity and the affine
                // transfer's four, in one call (one batch of the deposit's
                // eight lanes).
                let (affine_sources, [a0, a1, a2, a3]) = a.deposit_parts(&self.grid, p);
                let mut sources = [node_sources[0]; 7];
                sources[1..].copy_from_slice(&affine_sources);
                let [m, u, v] = node_outs;
                let mut outs = [m, u, v, a0, a1, a2, a3];
                self.transfers.deposit(
                    &self.grid,
                    Stagger::Node,
                    pos,
                    &sources,
                    &mut outs,
                    &mut self.deposit_ws,
                );
                a.combine(&self.grid, &mut s.node_u, &mut s.node_v);
            }
        }
        // Cells: mass and internal energy, and the particle volume when a
        // volume update keeps one.
        let (volume, nc) = match (self.volume.as_ref(), s.cell_volume.as_mut()) {
            (Some(v), Some(cv)) => (Some((p.column(v.volume_column()), cv)), 3),
            _ => (None, 2),
        };
        let (volume_source, volume_out) = volume.unzip();
        let sources = [
            Source::plain(&p.m),
            Source::scaled(&p.e, &p.m),
            Source::plain(volume_source.unwrap_or_default()),
        ];
        let mut outs: [&mut [f64]; 3] = [
            &mut s.cell_mass,
            &mut s.cell_energy,
            volume_out.map_or(&mut [], |v| &mut v[..]),
        ];
        self.transfers.deposit(
            &self.grid,
            Stagger::Cell,
            pos,
            &sources[..nc],
            &mut outs[..nc],
            &mut self.deposit_ws,
        );
        let g = &self.grid;
        g.fold(Stagger::Node, &mut s.node_mass, None);
        g.fold(Stagger::Node, &mut s.node_u, Some(0));
        g.fold(Stagger::Node, &mut s.node_v, Some(1));
        g.fold(Stagger::Cell, &mut s.cell_mass, None);
        g.fold(Stagger::Cell, &mut s.cell_energy, None);
        if let Some(cv) = s.cell_volume.as_mut() {
            g.fold(Stagger::Cell, cv, None);
        }
        derive_primitives(g, s, self.gamma);
    }
}
