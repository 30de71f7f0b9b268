//! Particles as a structure of arrays.
//!
//! The fluid columns every scene needs are named fields; a plugin that keeps
//! per-particle state of its own (the volume update's deformation gradient, a
//! magnetic moment) adds columns with [`Particles::add_column`] at build time,
//! so a scene stores only what its plugins use. The store has structural
//! methods only; algorithms borrow the columns they need.

use rayon::prelude::*;

pub mod column_buf;
pub mod seeding;
pub mod sort;
pub use column_buf::ColumnBuf;
pub use sort::SortWorkspace;

/// Handle to a plugin-owned column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column(usize);

/// How a plugin column's value is shared when a particle is split into
/// children ([`Particles::split`]) or two are merged ([`Particles::merge`]),
/// so that what the column carries is conserved: a specific quantity (per
/// unit mass) is copied to the children and averaged by mass in a merge, a
/// field sampled at the particle continued linearly to each child's place.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Share {
    /// Copied to every child (a quantity per unit mass, or a property of
    /// the material). The default.
    #[default]
    Intensive,
    /// `value + g · δ` at a child displaced by `δ`, with `g` the two
    /// columns holding the value's gradient (which are copied): the
    /// mass-weighted mean over the children is the parent's value. Averaged
    /// by mass in a merge, as the gradient is.
    Linear {
        /// The columns of `∂/∂x` and `∂/∂y`.
        gradient: [Column; 2],
    },
    /// Copied to the children, left alone by a merge: the column's plugin
    /// sets it itself (the volume update's columns, which describe the
    /// particle's domain: [`VolumeRuntime::split_child`](crate::plugins::volume::VolumeRuntime::split_child)
    /// and [`VolumeRuntime::merge_into`](crate::plugins::volume::VolumeRuntime::merge_into)).
    Owned,
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for usize {}
    impl Sealed for u32 {}
}

/// A particle index in a reordering ([`Particles::permute`]): `usize` or
/// `u32` (sealed).
pub trait ParticleIndex: Copy + Send + Sync + sealed::Sealed {
    /// The index as `usize`.
    fn index(self) -> usize;
}

impl ParticleIndex for usize {
    #[inline]
    fn index(self) -> usize {
        self
    }
}

impl ParticleIndex for u32 {
    #[inline]
    fn index(self) -> usize {
        self as usize
    }
}

/// All particles of a run. Each column is a [`ColumnBuf`] of a class of
/// its own, so that a loop over several columns at one index never touches
/// addresses that agree modulo 4 KiB (see [`column_buf`]): x, y, u, v, m, e
/// start as classes 0 to 5 and each plugin column takes the smallest class
/// no column has. A sort ([`Particles::permute`]) moves the classes round
/// among the columns and its scratch buffer, so after one a column's class
/// is another's, but the classes stay distinct.
#[derive(Debug, Clone)]
pub struct Particles {
    /// Position x.
    pub x: ColumnBuf,
    /// Position y.
    pub y: ColumnBuf,
    /// Velocity x.
    pub u: ColumnBuf,
    /// Velocity y.
    pub v: ColumnBuf,
    /// Mass (fixed).
    pub m: ColumnBuf,
    /// Specific internal energy.
    pub e: ColumnBuf,
    names: Vec<&'static str>,
    extra: Vec<ColumnBuf>,
    shares: Vec<Share>,
}

impl Default for Particles {
    fn default() -> Self {
        Self {
            x: ColumnBuf::with_class(0),
            y: ColumnBuf::with_class(1),
            u: ColumnBuf::with_class(2),
            v: ColumnBuf::with_class(3),
            m: ColumnBuf::with_class(4),
            e: ColumnBuf::with_class(5),
            names: Vec::new(),
            extra: Vec::new(),
            shares: Vec::new(),
        }
    }
}

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Appends one particle; plugin columns get `0.0`.
    pub fn push(&mut self, x: f64, y: f64, u: f64, v: f64, m: f64, e: f64) {
        self.x.push(x);
        self.y.push(y);
        self.u.push(u);
        self.v.push(v);
        self.m.push(m);
        self.e.push(e);
        for c in &mut self.extra {
            c.push(0.0);
        }
    }

    /// Merges particle `j` into particle `i` (which `j` then duplicates
    /// until the caller removes it): the mass is summed, the position and
    /// velocity are the mass-weighted means, and the kinetic energy the
    /// mean velocity does not carry, `½ m_i m_j |u_i − u_j|² / (m_i + m_j)`,
    /// joins the internal energy, so mass, momentum, the centre of mass and
    /// the total energy are kept (angular momentum about the pair's centre
    /// is not). Every plugin column but the [`Share::Owned`] ones becomes
    /// its mass-weighted mean, so `Σ m c` is kept.
    pub fn merge(&mut self, i: usize, j: usize) {
        assert!(
            i != j && i.max(j) < self.len(),
            "merge: particles {i} and {j}"
        );
        let (mi, mj) = (self.m[i], self.m[j]);
        let m = mi + mj;
        let (wi, wj) = (mi / m, mj / m);
        let mean = |c: &ColumnBuf| wi * c[i] + wj * c[j];
        let (du, dv) = (self.u[i] - self.u[j], self.v[i] - self.v[j]);
        let deficit = 0.5 * mi * mj * (du * du + dv * dv) / m;
        let e = (mi * self.e[i] + mj * self.e[j] + deficit) / m;
        let (x, y, u, v) = (mean(&self.x), mean(&self.y), mean(&self.u), mean(&self.v));
        (self.x[i], self.y[i], self.u[i], self.v[i]) = (x, y, u, v);
        (self.m[i], self.e[i]) = (m, e);
        for (c, share) in self.extra.iter_mut().zip(&self.shares) {
            if *share != Share::Owned {
                c[i] = wi * c[i] + wj * c[j];
            }
        }
    }

    /// Adds a plugin column filled with `value`, returning its handle.
    pub fn add_column(&mut self, name: &'static str, value: f64) -> Column {
        self.names.push(name);
        let mut c = ColumnBuf::with_class(self.free_class());
        c.resize(self.len(), value);
        self.extra.push(c);
        self.shares.push(Share::Intensive);
        Column(self.extra.len() - 1)
    }

    /// Declares how a plugin column is shared when a particle is split
    /// (columns are [`Share::Intensive`] unless declared otherwise).
    pub fn set_share(&mut self, c: Column, share: Share) {
        if let Share::Linear { gradient } = share {
            assert!(
                gradient.iter().all(|g| g.0 < self.extra.len() && *g != c),
                "set_share: a linear column's gradient is two other columns of the store"
            );
        }
        self.shares[c.0] = share;
    }

    /// Splits particle `k` into `offsets.len()` children of equal mass at
    /// `x_k + δ` for each `δ` of `offsets`: the first replaces particle `k`,
    /// the others are appended. Velocity and specific energy are copied,
    /// and each plugin column is shared as declared ([`Share`]). So when
    /// the offsets sum to zero, mass, momentum, kinetic and internal
    /// energy, the centre of mass, angular momentum and every
    /// mass-weighted column's total are the parent's (to round-off: the
    /// mass is divided, not re-summed).
    /// Positions are not wrapped or checked against the domain; that is
    /// the caller's.
    pub fn split(&mut self, k: usize, offsets: &[[f64; 2]]) {
        let n = offsets.len();
        assert!(n >= 1 && k < self.len(), "split: particle {k} into {n}");
        let (x, y) = (self.x[k], self.y[k]);
        let (u, v, e) = (self.u[k], self.v[k], self.e[k]);
        let m = self.m[k] / n as f64;
        let parent: Vec<f64> = self.extra.iter().map(|c| c[k]).collect();
        for (i, d) in offsets.iter().enumerate() {
            let place = |c: &mut ColumnBuf, value: f64| {
                if i == 0 {
                    c[k] = value;
                } else {
                    c.push(value);
                }
            };
            place(&mut self.x, x + d[0]);
            place(&mut self.y, y + d[1]);
            place(&mut self.u, u);
            place(&mut self.v, v);
            place(&mut self.m, m);
            place(&mut self.e, e);
            for (c, (share, &value)) in self.extra.iter_mut().zip(self.shares.iter().zip(&parent)) {
                let value = match *share {
                    Share::Intensive | Share::Owned => value,
                    Share::Linear { gradient: [gx, gy] } => {
                        value + parent[gx.0] * d[0] + parent[gy.0] * d[1]
                    }
                };
                place(c, value);
            }
        }
    }

    /// Names and values of every plugin column, in creation order.
    pub fn columns(&self) -> impl Iterator<Item = (&'static str, &[f64])> {
        self.names
            .iter()
            .copied()
            .zip(self.extra.iter().map(|c| c.as_slice()))
    }

    /// The handle of the plugin column named `name`, if there is one.
    pub fn find_column(&self, name: &str) -> Option<Column> {
        self.names.iter().position(|n| *n == name).map(Column)
    }

    /// A plugin column.
    pub fn column(&self, c: Column) -> &[f64] {
        &self.extra[c.0]
    }

    /// A plugin column, mutably.
    pub fn column_mut(&mut self, c: Column) -> &mut [f64] {
        &mut self.extra[c.0]
    }

    /// The positions, velocity and energy columns, and distinct plugin
    /// columns, all mutably: the plugin columns go to `columns` (cleared
    /// first), in the order of `cols`, so that a caller that keeps the list
    /// allocates nothing.
    pub fn flow_and_columns_mut<'a>(
        &'a mut self,
        cols: &[Column],
        columns: &mut Vec<&'a mut [f64]>,
    ) -> FlowMut<'a> {
        columns.clear();
        columns.resize_with(cols.len(), Default::default);
        distinct_columns(&mut self.extra, cols, columns, "flow_and_columns_mut");
        FlowMut {
            position: [&mut self.x, &mut self.y],
            flow: [&mut self.u, &mut self.v, &mut self.e],
        }
    }

    /// Several distinct plugin columns mutably at once, plus read access to the fluid columns.
    pub fn split_columns_mut<const N: usize>(
        &mut self,
        cols: [Column; N],
    ) -> (FluidView<'_>, [&mut [f64]; N]) {
        let mut out: [&mut [f64]; N] = std::array::from_fn(|_| Default::default());
        distinct_columns(&mut self.extra, &cols, &mut out, "split_columns_mut");
        (
            FluidView {
                x: &self.x,
                y: &self.y,
                u: &self.u,
                v: &self.v,
                m: &self.m,
                e: &self.e,
            },
            out,
        )
    }

    /// Keeps the particles for which `keep[p]` is true, in order.
    pub fn retain(&mut self, keep: &[bool]) {
        for c in self.every_column_mut() {
            c.retain_where(keep);
        }
    }

    /// Saves every column (fluid and plugin) bit for bit into a checkpoint section.
    pub fn save(&self, out: &mut crate::checkpoint::StateSection) {
        for (name, c) in self.fluid_columns() {
            out.put_f64s(name, c);
        }
        out.put_text("plugin_columns", &self.names.join("\n"));
        for (name, c) in self.columns() {
            out.put_f64s(&format!("column.{name}"), c);
        }
    }

    /// Replaces every column by the saved one. The plugin columns must be
    /// the ones this store has (the same plugins, in the same order); the
    /// particle count may differ (outflow removes particles).
    pub fn load(
        &mut self,
        saved: &crate::checkpoint::StateSection,
    ) -> Result<(), crate::checkpoint::StateError> {
        use crate::checkpoint::StateError;
        let names = saved.text("plugin_columns")?;
        if names != self.names.join("\n") {
            return Err(StateError::new(
                "plugin_columns",
                format!(
                    "are [{}] where this run's plugins keep [{}]",
                    names.replace('\n', ", "),
                    self.names.join(", ")
                ),
            ));
        }
        let n = saved.f64s("x")?.len();
        // Every column is read (and its length checked) before any is
        // replaced, so a failed load leaves the store as it was.
        let mut columns = Vec::new();
        for (name, _) in self.fluid_columns() {
            columns.push(saved.f64s_of_len(name, n)?);
        }
        for name in &self.names {
            columns.push(saved.f64s_of_len(&format!("column.{name}"), n)?);
        }
        for (c, saved) in self.every_column_mut().zip(columns) {
            c.assign(saved);
        }
        Ok(())
    }

    /// Every column, fluid then plugin, in order.
    fn every_column_mut(&mut self) -> impl Iterator<Item = &mut ColumnBuf> {
        [
            &mut self.x,
            &mut self.y,
            &mut self.u,
            &mut self.v,
            &mut self.m,
            &mut self.e,
        ]
        .into_iter()
        .chain(self.extra.iter_mut())
    }

    /// Makes `scratch` ready for [`Particles::permute`]: if a column has
    /// its class, it takes the smallest class no column has, and it holds
    /// [`Particles::len`] values. What `permute` does first; done ahead (at
    /// build), a sort then allocates nothing. (So a caller that swaps in
    /// another store, or a column, should fit its scratch again:
    /// `Simulation::replace_particles` does.)
    pub fn fit_scratch(&self, scratch: &mut ColumnBuf) {
        if self.every_column().any(|c| c.class() == scratch.class()) {
            // Its values are the next sort's to overwrite: none to move.
            *scratch = ColumnBuf::with_class(self.free_class());
        }
        scratch.resize(self.len(), 0.0);
    }

    /// The smallest class no column has.
    fn free_class(&self) -> usize {
        let mut k = 0;
        while self.every_column().any(|c| c.class() == k) {
            k += 1;
        }
        k
    }

    /// Every column, fluid then plugin, in order.
    fn every_column(&self) -> impl Iterator<Item = &ColumnBuf> {
        [&self.x, &self.y, &self.u, &self.v, &self.m, &self.e]
            .into_iter()
            .chain(&self.extra)
    }

    fn fluid_columns(&self) -> [(&'static str, &[f64]); 6] {
        [
            ("x", &self.x),
            ("y", &self.y),
            ("u", &self.u),
            ("v", &self.v),
            ("m", &self.m),
            ("e", &self.e),
        ]
    }

    /// Reorders all columns so that new particle `k` is old particle
    /// `order[k]` (indices as `usize`, or as `u32`, half the bytes to read
    /// for every column). `order` is a permutation of `0..len()` (an index
    /// out of range panics; a repeated one duplicates a particle).
    ///
    /// Each column is gathered into `scratch`, and the two buffers swap;
    /// `scratch` is first fitted ([`Particles::fit_scratch`]), so the
    /// classes stay distinct whatever scratch is passed. Pass the same one
    /// each time and, once fitted, it allocates nothing.
    pub fn permute<I: ParticleIndex>(&mut self, order: &[I], scratch: &mut ColumnBuf) {
        fn apply<I: ParticleIndex>(c: &mut ColumnBuf, order: &[I], scratch: &mut ColumnBuf) {
            const CHUNK: usize = 8192;
            scratch.resize(order.len(), 0.0);
            let from = c.as_slice();
            scratch
                .par_chunks_mut(CHUNK)
                .zip(order.par_chunks(CHUNK))
                .for_each(|(s, o)| {
                    for (s, &k) in s.iter_mut().zip(o) {
                        *s = from[k.index()];
                    }
                });
            std::mem::swap(c, scratch);
        }
        self.fit_scratch(scratch);
        for c in self.every_column_mut() {
            apply(c, order, scratch);
        }
    }
}

/// Puts plugin column `cols[k]` of `extra` into `out[k]`, without
/// allocating (a pass over the columns for each one asked for: a scene has
/// a handful).
///
/// # Panics
/// If two of `cols` are the same column, or one is not a column of `extra`
/// (`what` names the caller).
fn distinct_columns<'a>(
    extra: &'a mut [ColumnBuf],
    cols: &[Column],
    out: &mut [&'a mut [f64]],
    what: &str,
) {
    for (a, ca) in cols.iter().enumerate() {
        assert!(
            cols[a + 1..].iter().all(|cb| cb != ca),
            "{what}: columns must differ"
        );
        assert!(ca.0 < extra.len(), "{what}: column handle");
    }
    for (i, c) in extra.iter_mut().enumerate() {
        if let Some(k) = cols.iter().position(|col| col.0 == i) {
            out[k] = c.as_mut_slice();
        }
    }
}

/// The columns a particle update changes ([`Particles::flow_and_columns_mut`]).
#[derive(Debug)]
pub struct FlowMut<'a> {
    /// x, y.
    pub position: [&'a mut [f64]; 2],
    /// u, v, e.
    pub flow: [&'a mut [f64]; 3],
}

/// Read-only view of the fluid columns.
#[derive(Debug, Clone, Copy)]
pub struct FluidView<'a> {
    /// Position x.
    pub x: &'a [f64],
    /// Position y.
    pub y: &'a [f64],
    /// Velocity x.
    pub u: &'a [f64],
    /// Velocity y.
    pub v: &'a [f64],
    /// Mass.
    pub m: &'a [f64],
    /// Specific internal energy.
    pub e: &'a [f64],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_split_shares_each_column_as_declared() {
        let mut p = Particles::default();
        p.push(0.5, 0.5, 1.0, -2.0, 0.8, 3.0);
        p.push(0.1, 0.2, 0.0, 0.0, 1.0, 1.0);
        let tag = p.add_column("tag", 7.0);
        let a = p.add_column("a", 2.0);
        let g = [p.add_column("gx", 0.5), p.add_column("gy", -4.0)];
        p.set_share(a, Share::Linear { gradient: g });
        let offsets = [[0.1, 0.0], [-0.1, 0.0], [0.0, 0.05], [0.0, -0.05]];
        p.split(0, &offsets);
        assert_eq!(p.len(), 5);
        // The parent's place is the first child's; the others are appended.
        for (k, d) in [0, 2, 3, 4].into_iter().zip(offsets) {
            assert_eq!((p.x[k], p.y[k]), (0.5 + d[0], 0.5 + d[1]));
            assert_eq!((p.u[k], p.v[k], p.m[k], p.e[k]), (1.0, -2.0, 0.2, 3.0));
            assert_eq!(p.column(tag)[k], 7.0);
            assert_eq!(p.column(a)[k], 2.0 + 0.5 * d[0] - 4.0 * d[1]);
            assert_eq!((p.column(g[0])[k], p.column(g[1])[k]), (0.5, -4.0));
        }
        // The other particle is untouched.
        assert_eq!((p.x[1], p.m[1], p.column(a)[1]), (0.1, 1.0, 2.0));
    }

    #[test]
    fn a_merge_keeps_mass_momentum_energy_and_mass_weighted_columns() {
        let mut p = Particles::default();
        p.push(0.2, 0.4, 1.0, -1.0, 1.0, 2.0);
        p.push(0.3, 0.1, -2.0, 3.0, 3.0, 0.5);
        let tag = p.add_column("tag", 0.0);
        let own = p.add_column("own", 0.0);
        p.set_share(own, Share::Owned);
        p.column_mut(tag).copy_from_slice(&[4.0, 8.0]);
        p.column_mut(own).copy_from_slice(&[1.0, 5.0]);
        let total = |p: &Particles, k: &[usize]| {
            let s = |f: &dyn Fn(usize) -> f64| k.iter().map(|&k| f(k)).sum::<f64>();
            [
                s(&|k| p.m[k]),
                s(&|k| p.m[k] * p.u[k]),
                s(&|k| p.m[k] * p.v[k]),
                s(&|k| p.m[k] * (0.5 * (p.u[k] * p.u[k] + p.v[k] * p.v[k]) + p.e[k])),
                s(&|k| p.m[k] * p.x[k]),
                s(&|k| p.m[k] * p.y[k]),
                s(&|k| p.m[k] * p.column(tag)[k]),
            ]
        };
        let before = total(&p, &[0, 1]);
        p.merge(0, 1);
        let after = total(&p, &[0]);
        for (a, b) in before.iter().zip(after) {
            assert!(
                (a - b).abs() <= 1e-15 * a.abs().max(1.0),
                "{before:?} {after:?}"
            );
        }
        // The kinetic energy of the relative motion became heat.
        assert!(p.e[0] > (1.0 * 2.0 + 3.0 * 0.5) / 4.0);
        assert_eq!(
            p.column(own)[0],
            1.0,
            "an owned column is its plugin's to set"
        );
    }

    #[test]
    fn retain_and_permute_move_plugin_columns_too() {
        let mut p = Particles::default();
        let c = p.add_column("tag", 0.0);
        for k in 0..5 {
            p.push(k as f64, 0.0, 0.0, 0.0, 1.0, 1.0);
            p.column_mut(c)[k] = 10.0 * k as f64;
        }
        p.retain(&[true, false, true, true, false]);
        assert_eq!(p.x, vec![0.0, 2.0, 3.0]);
        assert_eq!(p.column(c), &[0.0, 20.0, 30.0]);
        let mut s = ColumnBuf::new();
        p.permute(&[2usize, 0, 1], &mut s);
        assert_eq!(p.x, vec![3.0, 0.0, 2.0]);
        assert_eq!(p.column(c), &[30.0, 0.0, 20.0]);
    }

    /// A store's columns start at distinct offsets within their pages (see
    /// `ColumnBuf`), and keep distinct ones, the sort's scratch buffer
    /// among them, through sorts, filtering and cloning.
    #[test]
    fn columns_keep_distinct_page_offsets() {
        fn distinct(p: &Particles, scratch: Option<&ColumnBuf>, what: &str) {
            let mut offsets: Vec<usize> = p
                .every_column()
                .chain(scratch)
                .map(|c| c.page_offset())
                .collect();
            let n = offsets.len();
            assert!(offsets.iter().all(|o| o % 64 == 0), "{what}: {offsets:?}");
            offsets.sort_unstable();
            offsets.dedup();
            assert_eq!(offsets.len(), n, "{what}: distinct");
        }
        let mut p = Particles::default();
        for name in ["a", "b", "c"] {
            p.add_column(name, 1.0);
        }
        let n = 5000;
        for k in 0..n {
            p.push(k as f64, 0.0, 0.0, 0.0, 1.0, 1.0);
        }
        distinct(&p, None, "built");
        let order: Vec<u32> = (0..n as u32).rev().collect();
        let mut scratch = ColumnBuf::new();
        for round in 0..3 {
            p.permute(&order, &mut scratch);
            distinct(&p, Some(&scratch), &format!("sort {round}"));
        }
        // A fresh scratch (class 0, which a column has) takes a free class.
        let mut other = ColumnBuf::new();
        p.permute(&order, &mut other);
        distinct(&p, Some(&other), "another scratch");
        // A column added after sorts takes a class no column has; the
        // scratch, which then shares it, is given another at the next sort.
        let late = p.add_column("late", 2.0);
        distinct(&p, None, "a column added late");
        p.permute(&order, &mut other);
        distinct(&p, Some(&other), "sorted after a column was added");
        assert_eq!(p.column(late), &vec![2.0; n][..]);
        let keep: Vec<bool> = (0..n).map(|k| k % 2 == 0).collect();
        p.retain(&keep);
        distinct(&p, None, "filtered");
        distinct(&p.clone(), None, "cloned");
    }

    /// Every column, the plugin columns too, moves as the order says, over
    /// several of the permute's chunks.
    #[test]
    fn permute_moves_every_column_over_several_chunks() {
        let n = 20_000;
        // A scrambled order: k ↦ 7919 k mod n is a bijection (gcd 1).
        let order: Vec<usize> = (0..n).map(|k| k * 7919 % n).collect();
        let mut s = ColumnBuf::new();
        for extra in [0, 3] {
            let mut p = Particles::default();
            let names = ["a", "b", "c", "d", "e", "f"];
            let cols: Vec<_> = names[..extra]
                .iter()
                .map(|q| p.add_column(q, 0.0))
                .collect();
            for k in 0..n {
                let f = k as f64;
                p.push(f, f + 0.1, f + 0.2, f + 0.3, f + 0.4, f + 0.5);
                for (q, &c) in cols.iter().enumerate() {
                    p.column_mut(c)[k] = f + 1.0 + q as f64;
                }
            }
            p.permute(&order, &mut s);
            let want = |off: f64| order.iter().map(|&k| k as f64 + off).collect::<Vec<_>>();
            for (name, got, off) in [
                ("x", &p.x, 0.0),
                ("y", &p.y, 0.1),
                ("u", &p.u, 0.2),
                ("v", &p.v, 0.3),
                ("m", &p.m, 0.4),
                ("e", &p.e, 0.5),
            ] {
                assert_eq!(got, &want(off), "{name}, {extra} extra columns");
            }
            for (q, &c) in cols.iter().enumerate() {
                assert_eq!(
                    p.column(c),
                    &want(1.0 + q as f64)[..],
                    "column {q} of {extra}"
                );
            }
            // The same order in u32 moves the columns alike.
            let mut q = p.clone();
            let mut r = p.clone();
            q.permute(&order, &mut s);
            let order32: Vec<u32> = order.iter().map(|&k| k as u32).collect();
            r.permute(&order32, &mut s);
            assert_eq!(
                (&q.x, &q.e),
                (&r.x, &r.e),
                "u32 order, {extra} extra columns"
            );
            for &c in &cols {
                assert_eq!(q.column(c), r.column(c));
            }
        }
    }
}
