//! What depends only on the fixed particles (walls, dummies, STATIC bed) and
//! the wall polylines, kept between steps while those do not change.
//!
//! A step's STATIC particles do not move, and walls never do, so the top
//! STATIC particle of each strip, the no-slip distances of every fixed
//! particle and the column sort keys of the bed are the same from one step
//! to the next until a particle stops or is mobilised, or the arrays are
//! reordered, grown or shrunk. Recomputing them every step made a step's
//! cost grow with the whole bed (issue 12); with this cache it grows with
//! what moves. Every cached value is computed by the same function the step
//! used before, from the same inputs, so no bit changes.
//!
//! Validity: `Simulation` drops the cache with a new state; refreshes it
//! after a step's bed transitions, which change kinds and move nothing
//! ([`StaticBed::refreshed`]); renumbers it at a reorder, which moves
//! nothing either ([`StaticBed::permute`]); and keeps it, renumbered or
//! extended, where only mobile particles are removed (outflow) or appended
//! (inflow); [`StaticBed::matches`] also compares the kinds, so a change of
//! the fixed set that slipped past those points is caught.

use rayon::prelude::*;

use super::geometry::Polyline;
use super::particles::{compact, gather, renumber_indices, Kind, Particles};
use super::stages::active::{self, FixedCells, Period};
use super::stages::bed::static_tops;
use super::stages::column::{resort, sort_members, sort_members_after, strip_runs, SortKey, StripRun, Strips};
use super::stages::rheology::no_slip_depth;
use super::stages::MIN_LEN;

/// The cached facts of one fixed set.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StaticBed {
    /// The kinds it was built from (its validity key, with the length).
    kinds: Vec<Kind>,
    /// The top STATIC particle (height, index) of each strip ⌊x/l0⌋.
    pub tops: Strips<Option<(f64, usize)>>,
    /// Distance (m) behind the no-slip line of every wall, dummy and STATIC
    /// particle (`no_slip_depth`); empty without the rheology. Fluid slots hold 0.
    pub fixed_depth: Vec<f64>,
    /// Column sort keys of the STATIC particles, in column order; empty
    /// without a column analysis.
    pub static_keys: Vec<SortKey>,
    /// Their strip runs (`column::strip_runs`).
    pub static_runs: Vec<StripRun>,
    /// The active set's per-particle inputs (`stages::active::FixedCells`);
    /// None without the active set.
    pub deep_cells: Option<FixedCells>,
    /// The mobile particles (kind Fluid), ascending: the complement of the fixed set.
    pub mobile: Vec<u32>,
}

/// Which parts a scene's stages read.
#[derive(Clone, Copy, Debug)]
pub struct Needs {
    pub depth: bool,
    pub columns: bool,
    /// The active set's cell size R_a (m), the periodic x axis, and whether
    /// strip tops keep their column results.
    pub deep: Option<(f64, Period, bool)>,
}

impl StaticBed {
    pub fn build(p: &Particles, walls: &[Polyline], l0: f64, needs: Needs) -> Self {
        Self::build_after(None, p, walls, l0, needs)
    }

    /// What [`StaticBed::build`] gives for these particles right after bed
    /// transitions changed some kinds (none moved, none was added or
    /// removed since this cache was built): the sorts of the bed start from
    /// this cache's orders, and only what joined the fixed set is sorted.
    /// Every step with a transition refreshes (over the Iwata run, by the
    /// projection's count, one step in ten at C_u = 0.01 and one in two at
    /// 0.05), and a build's two sorts of the whole bed were most of its 9–12 ms.
    pub fn refreshed(&self, p: &Particles, walls: &[Polyline], l0: f64, needs: Needs) -> Self {
        Self::build_after((self.kinds.len() == p.len()).then_some(self), p, walls, l0, needs)
    }

    fn build_after(earlier: Option<&StaticBed>, p: &Particles, walls: &[Polyline], l0: f64, needs: Needs) -> Self {
        let tops = static_tops(&p.kind, &p.x, &p.y, l0);
        let mut fixed_depth = Vec::new();
        if needs.depth {
            fixed_depth = vec![0.0; p.len()];
            // A wall's or dummy's distance is the wall's alone (not the
            // strip tops'), and walls never change kind: kept from `earlier`.
            let kept = earlier.map(|e| (&e.kinds, &e.fixed_depth)).filter(|(_, d)| !d.is_empty());
            fixed_depth.par_iter_mut().enumerate().with_min_len(MIN_LEN).for_each(|(i, d)| match (p.kind[i], kept) {
                (Kind::Fluid, _) => {}
                (k @ (Kind::Wall | Kind::Dummy), Some((kinds, depth))) if kinds[i] == k => *d = depth[i],
                (k, _) => *d = no_slip_depth(k, p.x[i], p.y[i], &tops, walls, l0),
            });
        }
        let is_static = |i: usize| p.kind[i] == Kind::Static;
        let static_keys = match earlier {
            _ if !needs.columns => Vec::new(),
            Some(e) if !e.static_keys.is_empty() || !e.kinds.contains(&Kind::Static) => {
                let joined: Vec<u32> =
                    (0..p.len()).filter(|&i| is_static(i) && e.kinds[i] != Kind::Static).map(|i| i as u32).collect();
                sort_members_after(&e.static_keys, is_static, &joined, &p.x, &p.y, l0)
            }
            _ => sort_members(&p.x, &p.y, is_static, l0),
        };
        let deep_cells = needs.deep.map(|(radius, period, keep_tops)| {
            let earlier = earlier.and_then(|e| e.deep_cells.as_ref());
            FixedCells::new(earlier, &p.kind, &p.x, &p.y, radius, period, keep_tops.then_some(&tops))
        });
        let mobile = active::mobile_indices(&p.kind);
        let static_runs = strip_runs(&static_keys);
        StaticBed { kinds: p.kind.clone(), tops, fixed_depth, static_keys, static_runs, deep_cells, mobile }
    }

    /// Particles were appended (`kind` is the whole new kind array): when all
    /// of them are mobile, the fixed set and every fact of it are unchanged
    /// (indices of the old particles too), and the cache gains their
    /// mobile slots; returns false (the cache no longer describes them) otherwise.
    pub fn append(&mut self, kind: &[Kind]) -> bool {
        let old = self.kinds.len();
        if kind.len() < old || kind[..old] != self.kinds[..] || kind[old..].iter().any(|&k| k != Kind::Fluid) {
            return false;
        }
        let added = kind.len() - old;
        self.kinds.extend_from_slice(&kind[old..]);
        if !self.fixed_depth.is_empty() {
            self.fixed_depth.resize(kind.len(), 0.0);
        }
        if let Some(cells) = &mut self.deep_cells {
            cells.append_mobile(added);
        }
        self.mobile.extend(old as u32..kind.len() as u32);
        true
    }

    /// Particles were removed (`Particles::retain(keep)`): when all of them
    /// were mobile, the fixed set and every fact of it are unchanged but for
    /// the renumbering of indices (`renumber`: `particles::renumbering(keep)`,
    /// increasing, so every order by index holds), which is what a build
    /// after the removal would give; returns false (the cache no longer
    /// describes them) otherwise.
    pub fn retain(&mut self, keep: &[bool], renumber: &[u32]) -> bool {
        if keep.len() != self.kinds.len() || self.kinds.iter().zip(keep).any(|(&k, &kept)| !kept && k != Kind::Fluid) {
            return false;
        }
        compact(&mut self.kinds, keep);
        if !self.fixed_depth.is_empty() {
            compact(&mut self.fixed_depth, keep);
        }
        for (_, i) in self.tops.values_mut().flatten() {
            *i = renumber[*i] as usize;
        }
        // STATIC particles all stay: the keys keep their order and their runs.
        for key in &mut self.static_keys {
            key.2 = renumber[key.2] as usize;
        }
        if let Some(cells) = &mut self.deep_cells {
            cells.retain_mobile(keep, renumber);
        }
        renumber_indices(&mut self.mobile, renumber);
        true
    }

    /// The particles were reordered (`Particles::permute(order)`, the
    /// keeping of neighbours close; `renumber` is its inverse): nothing
    /// moved and no kind changed, so every fact stays and only indices
    /// change. Where an order breaks ties by index (the bed's column keys
    /// among equal heights, the cells' members, the index lists) it is
    /// restored, so this is what a build after the reorder gives, without
    /// its two sorts of the whole bed (a full build every reorder was 16 %
    /// of a step with 32 mobile particles among 90,000). `x` and `y` are the
    /// reordered positions (m).
    pub fn permute(&mut self, order: &[usize], renumber: &[u32], x: &[f64], y: &[f64], l0: f64) {
        gather(&mut self.kinds, order);
        if !self.fixed_depth.is_empty() {
            gather(&mut self.fixed_depth, order);
        }
        // A strip's top is its first STATIC particle by index among the
        // highest: with ties, the renumbering may pick another, so they are found again.
        self.tops = static_tops(&self.kinds, x, y, l0);
        for key in &mut self.static_keys {
            key.2 = renumber[key.2] as usize;
        }
        // Only ties in height within a strip can be out of order: the runs stay.
        resort(x, y, &mut self.static_keys, l0);
        if let Some(cells) = &mut self.deep_cells {
            cells.permute(order, renumber);
        }
        self.mobile = active::mobile_indices(&self.kinds);
    }

    /// True while it still describes these particles' fixed set.
    pub fn matches(&self, kind: &[Kind]) -> bool {
        Kind::same(&self.kinds, kind)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::Side;
    use crate::sim::particles::renumbering;
    use crate::sim::testing::lcg;

    /// A wall row, a ragged STATIC bed and a few mobile particles; `extra`
    /// more mobile particles appended.
    fn scene(extra: usize) -> Particles {
        let l0 = 0.01;
        let mut p = Particles::default();
        for c in 0..30 {
            let x = (c as f64 + 0.5) * l0;
            p.push(Kind::Wall, x, -0.5 * l0);
            for r in 0..(8 + c % 3) {
                p.push(Kind::Static, x, (r as f64 + 0.5) * l0);
            }
        }
        for k in 0..5 + extra {
            p.push(Kind::Fluid, (k as f64 * 2.3 + 0.4) * l0, 0.12 + 0.01 * (k % 2) as f64);
        }
        p
    }

    /// Appending mobile particles keeps the cache equal to one built from
    /// scratch; anything else appended is refused.
    #[test]
    fn appending_mobile_particles_keeps_the_cache_a_fresh_build_gives() {
        let l0 = 0.01;
        for period in [None, Some((0.0, 0.3))] {
            let needs = Needs { depth: true, columns: true, deep: Some((0.065, period, true)) };
            let mut bed = StaticBed::build(&scene(0), &[], l0, needs);
            let grown = scene(7);
            assert!(bed.append(&grown.kind));
            assert_eq!(bed, StaticBed::build(&grown, &[], l0, needs), "period {period:?}");
            let mut more = grown.clone();
            more.push(Kind::Static, 0.05, 0.3);
            assert!(!bed.clone().append(&more.kind), "a fixed particle changes the fixed set");
            assert!(!bed.append(&scene(3).kind), "fewer particles are no append");
        }
    }

    /// Bed transitions (STATIC ↔ mobile, nothing moved): the refreshed
    /// cache is the one built from scratch, strip tops and orders included,
    /// and a cache of other particles is built again.
    #[test]
    fn a_refresh_after_transitions_is_a_fresh_build() {
        let l0 = 0.01;
        for period in [None, Some((0.0, 0.3))] {
            let needs = Needs { depth: true, columns: true, deep: Some((0.065, period, true)) };
            let mut p = scene(9);
            let order: Vec<usize> = (0..p.len()).rev().collect();
            p.permute(&order);
            // A sloping wall below the bed, so that walls have distances of their own.
            let walls = [Polyline { points: vec![[-0.1, -0.004], [0.4, 0.001]], fluid_side: Side::Left }];
            let mut bed = StaticBed::build(&p, &walls, l0, needs);
            assert!(bed.fixed_depth.iter().zip(&p.kind).any(|(&d, &k)| k == Kind::Wall && d != 0.0));
            let mut s = 5u64;
            for round in 0..6 {
                // Some STATIC particles mobilised (strip tops among them), some mobile ones stopped.
                for i in 0..p.len() {
                    s = lcg(s);
                    let roll = (s >> 33) % 100;
                    match p.kind[i] {
                        Kind::Static if roll < 8 => p.kind[i] = Kind::Fluid,
                        Kind::Fluid if roll < 30 => p.kind[i] = Kind::Static,
                        _ => {}
                    }
                }
                bed = bed.refreshed(&p, &walls, l0, needs);
                assert_eq!(bed, StaticBed::build(&p, &walls, l0, needs), "period {period:?}, round {round}");
            }
            let other = scene(2);
            assert_eq!(bed.refreshed(&other, &walls, l0, needs), StaticBed::build(&other, &walls, l0, needs));
        }
    }

    /// Reordering the particles keeps the cache equal to one built from
    /// scratch after the reorder: random permutations, with and without a
    /// period, a sloping wall, and strips whose top is tied in height (so
    /// that which tied particle is the top follows the new indices), and
    /// STATIC particles tied in height within a strip (their column keys' order).
    #[test]
    fn reordering_keeps_the_cache_a_fresh_build_gives() {
        let l0 = 0.01;
        let walls = [Polyline { points: vec![[-0.1, -0.004], [0.4, 0.001]], fluid_side: Side::Left }];
        for period in [None, Some((0.0, 0.3))] {
            let needs = Needs { depth: true, columns: true, deep: Some((0.065, period, true)) };
            let mut p = scene(9);
            // Ties: a second particle level with a strip's top, and one level with a particle below it.
            p.push(Kind::Static, 3.3 * l0, 7.5 * l0);
            p.push(Kind::Static, 7.2 * l0, 2.5 * l0);
            let mut bed = StaticBed::build(&p, &walls, l0, needs);
            let mut s = 9u64;
            for round in 0..5 {
                let mut order: Vec<usize> = (0..p.len()).collect();
                for k in (1..order.len()).rev() {
                    s = lcg(s);
                    order.swap(k, (s >> 33) as usize % (k + 1));
                }
                p.permute(&order);
                bed.permute(&order, &crate::sim::particles::inverse(&order), &p.x, &p.y, l0);
                assert_eq!(bed, StaticBed::build(&p, &walls, l0, needs), "period {period:?}, round {round}");
            }
        }
    }

    /// Removing mobile particles keeps the cache equal to one built from
    /// scratch, with fluid particles interleaved with the bed so that the
    /// bed's indices are renumbered; removing a fixed particle is refused.
    #[test]
    fn removing_mobile_particles_keeps_the_cache_a_fresh_build_gives() {
        let l0 = 0.01;
        for period in [None, Some((0.0, 0.3))] {
            let needs = Needs { depth: true, columns: true, deep: Some((0.065, period, true)) };
            let mut p = scene(7);
            // Reversed, the fluid particles come first and every index of the bed moves.
            let order: Vec<usize> = (0..p.len()).rev().collect();
            p.permute(&order);
            let mut bed = StaticBed::build(&p, &[], l0, needs);
            let fluid: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid).collect();
            let mut keep = vec![true; p.len()];
            for &i in fluid.iter().step_by(2) {
                keep[i] = false;
            }
            let mut fixed_gone = keep.clone();
            fixed_gone[fluid.len() + 3] = false;
            assert_ne!(p.kind[fluid.len() + 3], Kind::Fluid);
            assert!(
                !bed.clone().retain(&fixed_gone, &renumbering(&fixed_gone)),
                "a fixed particle changes the fixed set"
            );
            assert!(bed.retain(&keep, &renumbering(&keep)));
            p.retain(&keep);
            assert_eq!(bed, StaticBed::build(&p, &[], l0, needs), "period {period:?}");
        }
    }
}
