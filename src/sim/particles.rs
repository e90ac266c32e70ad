//! Particle state as struct-of-arrays (one `Vec` per field).
//!
//! Invariant: every field vector has the same length. Removal happens only
//! through [`Particles::retain`] (the outflow stage of `Simulation::step`,
//! or `Simulation::remove` between steps); ids stay unique.

use serde::{Deserialize, Serialize};

/// What a particle is. Fluid particles move; wall and dummy particles are fixed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Kind {
    /// Water or mixture that moves (MOBILE).
    Fluid = 0,
    /// One layer on the wall surface: gets a pressure, enters every fluid sum.
    Wall = 1,
    /// Layers behind the wall: complete number density and the Laplacian; no pressure.
    Dummy = 2,
    /// Mixture at rest (STATIC, MODEL.md §7.1): fixed, velocity 0, a pressure
    /// from its own density; acts as a wall in the momentum stages and
    /// exchanges sediment with mobile neighbours.
    Static = 3,
}

impl Kind {
    pub fn code(self) -> u8 {
        self as u8
    }

    /// Whether two kind slices are equal: by their codes in a fold, which
    /// runs as wide compares (a slice of an enum compares element by element,
    /// and the step compares the whole particle set's kinds to its caches).
    pub fn same(a: &[Kind], b: &[Kind]) -> bool {
        a.len() == b.len() && a.iter().zip(b).fold(true, |eq, (x, y)| eq & (x.code() == y.code()))
    }

    /// The kind with this [`code`](Kind::code), if there is one.
    pub fn from_code(code: u8) -> Option<Kind> {
        [Kind::Fluid, Kind::Wall, Kind::Dummy, Kind::Static].into_iter().find(|k| k.code() == code)
    }
}

/// All particles of a simulation. Positions in m, velocities in m/s,
/// pressure in Pa, number density dimensionless, concentration a volume fraction.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Particles {
    pub kind: Vec<Kind>,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    /// Pressure (Pa), recomputed every step.
    pub p: Vec<f64>,
    /// Particle number density (–), recomputed every step.
    pub n: Vec<f64>,
    /// Sediment volume concentration c (–); 0 for water.
    pub c: Vec<f64>,
    /// Stable identity: unique, kept through reordering and removal.
    pub id: Vec<u64>,
    /// The id the next pushed particle gets.
    pub next_id: u64,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.kind.len()
    }

    pub fn is_empty(&self) -> bool {
        self.kind.is_empty()
    }

    /// Appends one particle at rest.
    pub fn push(&mut self, kind: Kind, x: f64, y: f64) {
        self.kind.push(kind);
        self.x.push(x);
        self.y.push(y);
        self.vx.push(0.0);
        self.vy.push(0.0);
        self.p.push(0.0);
        self.n.push(0.0);
        self.c.push(0.0);
        self.id.push(self.next_id);
        self.next_id += 1;
    }

    /// True when every field has the same length.
    pub fn is_consistent(&self) -> bool {
        let n = self.kind.len();
        [&self.x, &self.y, &self.vx, &self.vy, &self.p, &self.n, &self.c].iter().all(|v| v.len() == n)
            && self.id.len() == n
    }

    pub fn count(&self, kind: Kind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }

    /// Keeps the particles whose mask entry is true, preserving their order
    /// (old index i becomes `renumbering(keep)[i]`).
    pub fn retain(&mut self, keep: &[bool]) {
        assert_eq!(keep.len(), self.len(), "removal mask length");
        compact(&mut self.kind, keep);
        compact(&mut self.x, keep);
        compact(&mut self.y, keep);
        compact(&mut self.vx, keep);
        compact(&mut self.vy, keep);
        compact(&mut self.p, keep);
        compact(&mut self.n, keep);
        compact(&mut self.c, keep);
        compact(&mut self.id, keep);
        debug_assert!(self.is_consistent());
    }

    /// Reorders the particles: new index k holds old particle `order[k]`.
    /// `order` must be a permutation of 0..len.
    pub fn permute(&mut self, order: &[usize]) {
        assert_eq!(order.len(), self.len(), "permutation length");
        gather(&mut self.kind, order);
        gather(&mut self.x, order);
        gather(&mut self.y, order);
        gather(&mut self.vx, order);
        gather(&mut self.vy, order);
        gather(&mut self.p, order);
        gather(&mut self.n, order);
        gather(&mut self.c, order);
        gather(&mut self.id, order);
    }

    /// Spatial order: particles sorted by the cell (row, then column) of a
    /// grid of `cell` metres anchored at `origin`, ties by current index. Used
    /// to keep neighbours close in memory; depends only on positions.
    pub fn spatial_order(&self, origin: [f64; 2], cell: f64) -> Vec<usize> {
        let key = |i: usize| -> u64 {
            let c = |v: f64, o: f64| {
                let k = ((v - o) / cell).floor() + 2147483648.0;
                // NaN sorts last; positions that far away stop the run anyway.
                if k.is_nan() {
                    u32::MAX as u64
                } else {
                    k.clamp(0.0, (u32::MAX - 1) as f64) as u64
                }
            };
            (c(self.y[i], origin[1]) << 32) | c(self.x[i], origin[0])
        };
        let mut keyed: Vec<(u64, usize)> = (0..self.len()).map(|i| (key(i), i)).collect();
        keyed.sort_unstable();
        keyed.into_iter().map(|(_, i)| i).collect()
    }
}

/// Keeps the entries of `v` whose `keep` entry is true, in order (one
/// per-particle array of `Particles::retain`, or of a cache of them).
pub fn compact<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
    // Entries past the end of `keep` go; so does the rest of a longer `keep`.
    v.truncate(keep.len());
    let keep = &keep[..v.len()];
    // Runs of kept entries moved down whole: a removal at the outflow takes
    // a few particles of 10⁵, and a test and a move per entry were most of
    // what compacting the particle arrays cost.
    let (mut written, mut read) = (0, 0);
    while read < v.len() {
        let end = keep[read..].iter().position(|&k| !k).map_or(v.len(), |p| read + p);
        v.copy_within(read..end, written);
        written += end - read;
        read = keep[end..].iter().position(|&k| k).map_or(v.len(), |p| end + p);
    }
    v.truncate(written);
}

/// `v` reordered as `Particles::permute(order)` reorders the particles.
pub fn gather<T: Copy>(v: &mut Vec<T>, order: &[usize]) {
    *v = order.iter().map(|&k| v[k]).collect();
}

/// The new index of each particle after `Particles::permute(order)`: the
/// inverse permutation.
pub fn inverse(order: &[usize]) -> Vec<u32> {
    let mut renumber = vec![u32::MAX; order.len()];
    for (new, &old) in order.iter().enumerate() {
        renumber[old] = new as u32;
    }
    renumber
}

/// The new index of each particle after `Particles::retain(keep)`, and
/// `u32::MAX` for the removed: the kept keep their order, so the map is
/// increasing on them and anything sorted by index stays sorted.
pub fn renumbering(keep: &[bool]) -> Vec<u32> {
    let mut next = 0u32;
    keep.iter()
        .map(|&k| {
            let i = if k { next } else { u32::MAX };
            next += k as u32;
            i
        })
        .collect()
}

/// Indices into the particles after `Particles::retain`: the removed ones
/// go, the rest become their new index (`renumber`: [`renumbering`]), in order.
pub fn renumber_indices(v: &mut Vec<u32>, renumber: &[u32]) {
    v.retain_mut(|i| {
        *i = renumber[*i as usize];
        *i != u32::MAX
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::testing::lcg;

    #[test]
    fn retain_compacts_every_field_in_order() {
        let mut p = Particles::default();
        for i in 0..6 {
            p.push(if i % 2 == 0 { Kind::Fluid } else { Kind::Wall }, i as f64, -(i as f64));
            p.vx[i] = 10.0 + i as f64;
            p.c[i] = 0.1 * i as f64;
        }
        p.retain(&[true, false, true, true, false, true]);
        assert!(p.is_consistent());
        assert_eq!(p.id, vec![0, 2, 3, 5]);
        assert_eq!(p.x, vec![0.0, 2.0, 3.0, 5.0]);
        assert_eq!(p.y, vec![0.0, -2.0, -3.0, -5.0]);
        assert_eq!(p.vx, vec![10.0, 12.0, 13.0, 15.0]);
        assert_eq!(p.kind, vec![Kind::Fluid, Kind::Fluid, Kind::Wall, Kind::Wall]);
        assert_eq!(p.c[3], 0.5);
        p.push(Kind::Dummy, 9.0, 9.0);
        assert_eq!(p.id[4], 6, "ids are never reused");
    }

    /// Compacting by runs keeps what a filter keeps, for masks of single
    /// removals, runs and random ones, and drops what a shorter mask does not name.
    #[test]
    fn compact_keeps_exactly_the_kept_entries_in_order() {
        let mut s = 11u64;
        let mut rnd = move || {
            s = lcg(s);
            s >> 33
        };
        let n = 200;
        let mut masks: Vec<Vec<bool>> = vec![vec![true; n], vec![false; n]];
        masks.extend([0, 1, n / 2, n - 1].map(|r| (0..n).map(|i| i != r).collect::<Vec<_>>()));
        masks.push((0..n).map(|i| !(50..90).contains(&i)).collect());
        masks.extend((0..20).map(|_| (0..n).map(|_| rnd() % 4 != 0).collect::<Vec<_>>()));
        for keep in &masks {
            let mut v: Vec<u64> = (0..n as u64).collect();
            compact(&mut v, keep);
            let want: Vec<u64> = (0..n as u64).filter(|&i| keep[i as usize]).collect();
            assert_eq!(v, want);
        }
        let mut v: Vec<u64> = (0..10).collect();
        compact(&mut v, &[true, false, true]);
        assert_eq!(v, vec![0, 2], "entries past a shorter mask go");
        let mut v: Vec<u64> = (0..3).collect();
        compact(&mut v, &[false, true, true, false, true]);
        assert_eq!(v, vec![1, 2], "a longer mask's rest names nothing");
    }

    #[test]
    fn spatial_order_sorts_by_row_then_column_and_permute_keeps_ids() {
        let mut p = Particles::default();
        for (x, y) in [(0.35, 0.05), (0.05, 0.15), (0.15, 0.05), (0.05, 0.05), (0.07, 0.02)] {
            p.push(Kind::Fluid, x, y);
        }
        let order = p.spatial_order([0.0, 0.0], 0.1);
        assert_eq!(order, vec![3, 4, 2, 0, 1]);
        let mut q = p.clone();
        q.x.iter_mut().for_each(|x| *x -= 1.0);
        assert_eq!(q.spatial_order([0.0, 0.0], 0.1), order, "negative coordinates keep the order");
        p.permute(&order);
        assert!(p.is_consistent());
        assert_eq!(p.id, vec![3, 4, 2, 0, 1]);
        assert_eq!(p.x, vec![0.05, 0.07, 0.15, 0.35, 0.05]);
    }
}
