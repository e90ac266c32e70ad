//! Neighbour lists: a cell-linked list and the brute-force O(N²) oracle.
//!
//! Both methods produce, for every particle that gathers (fluid and wall),
//! the indices of all other particles closer than `radius + skin` at the
//! positions of the last build, in ascending index order, and a second list
//! of those within `short_radius + skin`, also ascending. Both orders are
//! canonical: they do not depend on the build positions' history, so a sum
//! over the pairs inside a radius visits them in index order whatever list
//! holds them. Stages re-test the exact distance at the positions
//! they use, so a list stays valid while no particle has moved more than
//! `skin / 2` since the build (a Verlet list). Because the order is canonical
//! and the distance is re-tested, the results do not depend on the method, on
//! when the lists were rebuilt, or on the thread count.
//!
//! A gather mask (`skip`) leaves chosen particles without a list of their
//! own (the active set: deep fixed particles, `stages::active`); they still
//! appear in everyone else's lists. A later `ensure` rebuilds whenever a
//! particle that gathers and is not skipped now had no list at the last build.
//! `ensure_moved` tests only the particles its caller names as movers (a
//! step's mobile ones) for displacement, with the same answer.

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::particles::{compact, renumber_indices, Kind};
use super::rows::skipped_by;
use super::slices::{set_len, stretches_mut};

/// How neighbour lists are built.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SearchMethod {
    /// Cell-linked list with cells at least one search radius wide.
    #[default]
    Cells,
    /// Every pair: the test oracle and benchmark baseline.
    Brute,
}

impl SearchMethod {
    pub fn name(self) -> &'static str {
        match self {
            SearchMethod::Cells => "cells",
            SearchMethod::Brute => "brute",
        }
    }
}

/// Whether a particle of this kind needs its own neighbour list.
#[inline]
pub fn gathers(kind: Kind) -> bool {
    matches!(kind, Kind::Fluid | Kind::Wall | Kind::Static)
}

/// The particles a row pass may leave out (`mask`, one entry per
/// particle), and what stands for a whole run of them (`fill`, given the
/// run's outputs).
pub struct Skipped<'a, F> {
    pub mask: Option<&'a [bool]>,
    pub fill: F,
}

/// A row pass that leaves nobody out.
pub fn none_skipped<R>() -> Skipped<'static, impl Fn(&mut [R]) + Sync> {
    Skipped { mask: None, fill: |_: &mut [R]| {} }
}

/// Verlet neighbour lists in compressed rows.
#[derive(Clone, Debug, Default)]
pub struct NeighborLists {
    start: Vec<usize>,
    idx: Vec<u32>,
    short_start: Vec<usize>,
    short_idx: Vec<u32>,
    built_x: Vec<f64>,
    built_y: Vec<f64>,
    radius: f64,
    short_radius: f64,
    skin: f64,
    /// Periodic x: origin (m) and period (m); period 0 means not periodic.
    period_origin: f64,
    period: f64,
    valid: bool,
    /// Which particles got a list at the last build; empty when every
    /// particle that gathers got one.
    listed: Vec<bool>,
    /// The gather mask of the last build (empty without one).
    built_skip: Vec<bool>,
    /// The particles callers of [`NeighborLists::ensure_moved`] named as
    /// movers since the last build, once each (`noted` marks them).
    moved: Vec<u32>,
    noted: Vec<bool>,
    /// Number of builds so far (diagnostics only).
    pub builds: u64,
    /// See [`NeighborLists::version`].
    version: u64,
    /// The build's per-block buffers (scratch).
    chunks: Chunks,
}

const CHUNK: usize = 256;

/// A version no list has had: unique across every `NeighborLists` of the
/// process (a replaced or cloned list never repeats one), never 0.
fn next_version() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

impl NeighborLists {
    /// `radius` (m): the largest influence radius; `short_radius` (m): the
    /// radius of the short part; `skin` (m): extra distance that lets a list
    /// be reused while particles move less than skin/2.
    pub fn new(radius: f64, short_radius: f64, skin: f64) -> Self {
        assert!(short_radius <= radius && skin >= 0.0);
        NeighborLists { radius, short_radius, skin, ..Default::default() }
    }

    /// The same search (radii, skin, period) with no list built yet.
    pub fn empty_like(&self) -> Self {
        NeighborLists {
            period_origin: self.period_origin,
            period: self.period,
            builds: self.builds,
            ..Self::new(self.radius, self.short_radius, self.skin)
        }
    }

    /// Makes x periodic with `period` (m) from `origin` (m): distances take
    /// the nearest image. The period must exceed twice `radius + skin`, so
    /// that image is unique.
    pub fn set_period(&mut self, origin: f64, period: f64) {
        assert!(
            period == 0.0 || period > 2.0 * (self.radius + self.skin),
            "period {period} m too short for the search radius"
        );
        self.period_origin = origin;
        self.period = period;
        self.valid = false;
    }

    /// Neighbours within `short_radius + skin` at the last build.
    #[inline]
    pub fn short(&self, i: usize) -> &[u32] {
        &self.short_idx[self.short_start[i]..self.short_start[i + 1]]
    }

    /// Where particle i's short list starts in the concatenation of all short
    /// lists (`short_offset(n)` is the total), for per-entry scratch arrays.
    #[inline]
    pub fn short_offset(&self, i: usize) -> usize {
        self.short_start[i]
    }

    /// All neighbours within `radius + skin` at the last build.
    #[inline]
    pub fn all(&self, i: usize) -> &[u32] {
        &self.idx[self.start[i]..self.start[i + 1]]
    }

    /// Forces a rebuild at the next [`NeighborLists::ensure`] (after particles
    /// were added or removed).
    pub fn invalidate(&mut self) {
        self.valid = false;
        self.version = next_version();
    }

    /// Changes whenever the rows or who has one may have changed (a build, an
    /// append, a retain, an invalidation): two reads of the same version saw
    /// the same lists, so what is computed from the lists alone can be kept.
    /// 0 for lists that never had a row.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// The same lists after `Particles::retain(keep)`, without a search:
    /// the removed lose their rows and leave every other row, and the rest
    /// are renumbered (`renumber`: `particles::renumbering(keep)`,
    /// increasing, so rows stay in ascending order). That is exactly what a build at the
    /// last build's positions would give the kept particles, and removing
    /// particles moves none, so the lists stay valid as long as they were.
    pub fn retain(&mut self, keep: &[bool], renumber: &[u32]) {
        self.version = next_version();
        if !self.valid || keep.len() != self.built_x.len() {
            self.valid = false;
            return;
        }
        compact_rows(&mut self.start, &mut self.idx, keep, renumber);
        compact_rows(&mut self.short_start, &mut self.short_idx, keep, renumber);
        for v in [&mut self.built_x, &mut self.built_y] {
            compact(v, keep);
        }
        for v in [&mut self.listed, &mut self.built_skip, &mut self.noted] {
            if !v.is_empty() {
                compact(v, keep);
            }
        }
        renumber_indices(&mut self.moved, renumber);
    }

    /// The same lists after particles were appended at the end of the
    /// arrays (`kind`, `x`, `y`: all particles now, m), without a full
    /// build: each new particle gets the list of everyone within
    /// `radius + skin` of it (the others at their last-build positions),
    /// and joins the list of each of them that has one. New indices are the
    /// largest, so rows stay ascending. Valid as long as the lists were:
    /// a pair apart by `radius + skin` or more from positions that each
    /// moved less than skin/2 since is still apart by more than `radius`.
    pub fn append(&mut self, kind: &[Kind], x: &[f64], y: &[f64]) {
        self.version = next_version();
        let old = self.built_x.len();
        if !self.valid || x.len() < old || kind.len() != x.len() || y.len() != x.len() {
            self.valid = false;
            return;
        }
        let n = x.len();
        if n == old {
            return;
        }
        let r_all = self.radius + self.skin;
        let r_short = self.short_radius + self.skin;
        let radii = Radii { all: r_all * r_all, short: r_short * r_short, period: self.period };
        // The old particles near the new ones: inside their box widened by r_all (all of x when periodic).
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for j in old..n {
            (lo[0], hi[0]) = (lo[0].min(x[j] - r_all), hi[0].max(x[j] + r_all));
            (lo[1], hi[1]) = (lo[1].min(y[j] - r_all), hi[1].max(y[j] + r_all));
        }
        if self.period > 0.0 {
            (lo[0], hi[0]) = (f64::NEG_INFINITY, f64::INFINITY);
        }
        let (bx, by) = (&self.built_x, &self.built_y);
        let near: Vec<u32> = (0..old as u32)
            .into_par_iter()
            .with_min_len(4096)
            .filter(|&i| {
                let (px, py) = (bx[i as usize], by[i as usize]);
                px >= lo[0] && px <= hi[0] && py >= lo[1] && py <= hi[1]
            })
            .collect();
        // Each pair (old i, new j) is tested once, so both rows agree.
        let pairs: Vec<(u32, u32, bool)> = near
            .iter()
            .flat_map(|&i| {
                (old..n).filter_map(move |j| {
                    radii.within(x[j] - bx[i as usize], y[j] - by[i as usize]).map(|short| (i, j as u32, short))
                })
            })
            .collect();
        // The old rows gain their new partners at their ends, in place: new
        // indices are above every old one, so each row stays ascending. (A
        // copy of every row into fresh vectors was most of what a column
        // appended at the inflow cost: 5–18 ms at the entrainment state.)
        let (mut gains, mut short_gains) = (Vec::new(), Vec::new());
        for group in pairs.chunk_by(|a, b| a.0 == b.0) {
            let i = group[0].0 as usize;
            if gathers(kind[i]) && self.has_list(i) {
                gains.push((i, group.iter().map(|e| e.1).collect::<Vec<_>>()));
                let short: Vec<u32> = group.iter().filter(|e| e.2).map(|e| e.1).collect();
                if !short.is_empty() {
                    short_gains.push((i, short));
                }
            }
        }
        grow_rows(&mut self.start, &mut self.idx, &gains);
        grow_rows(&mut self.short_start, &mut self.short_idx, &short_gains);
        // The new particles' rows after them: old partners, then new ones.
        for j in old..n {
            if gathers(kind[j]) {
                let old_partners = pairs.iter().filter(|e| e.1 as usize == j).map(|&(i, _, short)| (i, short));
                let new_partners = (old..n)
                    .filter(|&k| k != j)
                    .filter_map(|k| radii.within(x[k] - x[j], y[k] - y[j]).map(|short| (k as u32, short)));
                for (k, short) in old_partners.chain(new_partners) {
                    self.idx.push(k);
                    if short {
                        self.short_idx.push(k);
                    }
                }
            }
            self.start.push(self.idx.len());
            self.short_start.push(self.short_idx.len());
        }
        self.built_x.extend_from_slice(&x[old..]);
        self.built_y.extend_from_slice(&y[old..]);
        self.noted.resize(n, false);
        if !self.listed.is_empty() {
            self.listed.extend(kind[old..].iter().map(|&k| gathers(k)));
        }
        if !self.built_skip.is_empty() {
            self.built_skip.resize(n, false);
        }
    }

    /// Calls `f(i, row, out_i)` for every particle i in parallel, with `row`
    /// its stretch of `rows` (one slot per short-list entry, `rows.len()` =
    /// `short_offset(n)`) and `out_i` its entry of `out` (n long): per-entry
    /// scratch written where the particle's own outputs are. Runs of at
    /// most `min_len` consecutive particles go to one task; the split is
    /// by halves, so a step allocates nothing for it.
    ///
    /// `skip` (optional, one entry per particle): where a task's whole run is
    /// in it, `skip.fill(out_run)` stands for the run's calls, so it must write
    /// what `f` writes for a skipped particle (the active set's deep bed is
    /// most of the runs, and a call per deep particle cost a fifth of a step
    /// with 32 mobile particles).
    pub fn par_short_rows<T: Send, R: Send>(
        &self,
        rows: &mut [T],
        out: &mut [R],
        min_len: usize,
        skip: Skipped<'_, impl Fn(&mut [R]) + Sync>,
        f: impl Fn(usize, &mut [T], &mut R) + Sync,
    ) {
        // A Vec of () never allocates.
        let mut none = vec![(); out.len()];
        let skip = Skipped { mask: skip.mask, fill: |o: &mut [R], _: &mut [()]| (skip.fill)(o) };
        self.par_short_rows_2(rows, out, &mut none, min_len, &skip, |i, row, o, _| f(i, row, o));
    }

    /// [`NeighborLists::par_short_rows`] with two outputs per particle.
    fn par_short_rows_2<T: Send, R: Send, E: Send>(
        &self,
        rows: &mut [T],
        out: &mut [R],
        extra: &mut [E],
        min_len: usize,
        skip: &Skipped<'_, impl Fn(&mut [R], &mut [E]) + Sync>,
        f: impl Fn(usize, &mut [T], &mut R, &mut E) + Sync,
    ) {
        assert_eq!(rows.len(), self.short_offset(out.len()), "one slot per short-list entry");
        assert_eq!(out.len(), extra.len(), "one of each output per particle");
        assert!(skip.mask.is_none_or(|m| m.len() == out.len()), "one skip entry per particle");
        self.short_rows_from(0, rows, out, extra, min_len.max(1), skip, &f);
    }

    /// [`NeighborLists::par_short_rows_2`] for particles `start..start + out.len()`.
    #[allow(clippy::too_many_arguments)]
    fn short_rows_from<T: Send, R: Send, E: Send>(
        &self,
        start: usize,
        rows: &mut [T],
        out: &mut [R],
        extra: &mut [E],
        min_len: usize,
        skip: &Skipped<'_, impl Fn(&mut [R], &mut [E]) + Sync>,
        f: &(impl Fn(usize, &mut [T], &mut R, &mut E) + Sync),
    ) {
        // A wholly skipped range is filled at once, at any size (as `rows::par_rows`).
        if skipped_by(skip.mask)(start..start + out.len()) {
            (skip.fill)(out, extra);
            return;
        }
        if out.len() <= min_len {
            let mut rows = rows;
            for (k, (o, e)) in out.iter_mut().zip(extra.iter_mut()).enumerate() {
                let (row, rest) = std::mem::take(&mut rows).split_at_mut(self.short(start + k).len());
                rows = rest;
                f(start + k, row, o, e);
            }
            return;
        }
        let mid = out.len() / 2;
        let (rows_a, rows_b) = rows.split_at_mut(self.short_offset(start + mid) - self.short_offset(start));
        let (out_a, out_b) = out.split_at_mut(mid);
        let (extra_a, extra_b) = extra.split_at_mut(mid);
        rayon::join(
            || self.short_rows_from(start, rows_a, out_a, extra_a, min_len, skip, f),
            || self.short_rows_from(start + mid, rows_b, out_b, extra_b, min_len, skip, f),
        );
    }

    /// Fills `near` in parallel: `f(i, slots, out_i)` for every particle i
    /// writes i's sub-list from the start of `slots` (room for its whole
    /// short list) and returns its length and whether the row has an entry
    /// closer than `contact` (m; see [`Near::touches`]); `out_i` is its
    /// entry of `out` (n long). Runs as [`NeighborLists::par_short_rows`];
    /// a particle in `skip` must get an empty row from `f` and leave its
    /// `out_i` alone, as a whole run of them does.
    pub fn par_near_rows<R: Send>(
        &self,
        near: &mut Near,
        contact: f64,
        out: &mut [R],
        min_len: usize,
        skip: Option<&[bool]>,
        f: impl Fn(usize, &mut [u32], &mut R) -> (usize, bool) + Sync,
    ) {
        near.contact = contact;
        near.idx.resize(self.short_offset(out.len()), 0);
        near.len.resize(out.len(), 0);
        // The stores only where a row was not empty already (a read is cheaper).
        let empty = |_: &mut [R], len: &mut [u32]| {
            if len.iter().fold(0, |any, &l| any | l) != 0 {
                len.fill(0);
            }
        };
        let skip = Skipped { mask: skip, fill: empty };
        self.par_short_rows_2(&mut near.idx, out, &mut near.len, min_len, &skip, |i, slots, o, len| {
            let (kept, touch) = f(i, slots, o);
            assert!(kept <= slots.len() && kept < TOUCH as usize, "a sub-list fits its row");
            *len = kept as u32 | if touch { TOUCH } else { 0 };
        });
    }

    /// List entries summed over all gathering particles (diagnostics only).
    pub fn total_entries(&self) -> usize {
        self.idx.len()
    }

    /// Rebuilds the lists if any particle moved more than skin/2 since the
    /// last build, the particle set changed, or a particle that gathers and
    /// is not in `skip` has no list. Returns true if it rebuilt. `skip`
    /// (optional, one entry per particle): particles that need no list now.
    pub fn ensure(&mut self, method: SearchMethod, kind: &[Kind], x: &[f64], y: &[f64], skip: Option<&[bool]>) -> bool {
        if self.valid && self.built_x.len() == x.len() && !self.missing(kind, skip) && !self.moved_too_far(x, y) {
            return false;
        }
        self.build_with(method, kind, x, y, skip);
        true
    }

    /// [`NeighborLists::ensure`] when the caller knows which particles can
    /// have moved since the previous `ensure` or `ensure_moved`: `movers`
    /// (any order, repeats allowed). Only they and the movers named since
    /// the last build are tested for displacement; every other particle has
    /// not moved since it was last tested or built, so the answer is the
    /// full test's. A step whose motion touches only its mobile particles
    /// tests O(mobile) positions instead of all of them.
    pub fn ensure_moved(
        &mut self,
        method: SearchMethod,
        kind: &[Kind],
        x: &[f64],
        y: &[f64],
        skip: Option<&[bool]>,
        movers: &[u32],
    ) -> bool {
        if self.valid && self.built_x.len() == x.len() && !self.missing(kind, skip) {
            for &i in movers {
                if !std::mem::replace(&mut self.noted[i as usize], true) {
                    self.moved.push(i);
                }
            }
            if !self.moved_too_far_of(&self.moved, x, y) {
                return false;
            }
        }
        self.build_with(method, kind, x, y, skip);
        true
    }

    /// Whether one of `who` moved more than skin/2 since the build.
    fn moved_too_far_of(&self, who: &[u32], x: &[f64], y: &[f64]) -> bool {
        let limit = 0.25 * self.skin * self.skin;
        who.iter()
            .map(|&i| i as usize)
            .any(|i| too_far(x[i] - self.built_x[i], y[i] - self.built_y[i], self.period, limit))
    }

    /// True when some particle that gathers and is not skipped has no list.
    fn missing(&self, kind: &[Kind], skip: Option<&[bool]>) -> bool {
        if self.listed.is_empty() {
            return false;
        }
        // The mask of the build again (a step's later calls): nobody new wants a list.
        if skip.is_some_and(|s| s == self.built_skip.as_slice()) {
            return false;
        }
        // Whole chunks without an early exit, so the test vectorises.
        let chunks = kind.par_chunks(4096).zip(self.listed.par_chunks(4096)).enumerate();
        chunks.any(|(c, (kind, listed))| {
            let skip = skip.map(|s| &s[c * 4096..(c * 4096 + kind.len()).min(s.len())]);
            let mut missing = false;
            match skip {
                Some(skip) => {
                    for ((&k, &l), &s) in kind.iter().zip(listed).zip(skip) {
                        missing |= gathers(k) && !s && !l;
                    }
                }
                None => {
                    for (&k, &l) in kind.iter().zip(listed) {
                        missing |= gathers(k) && !l;
                    }
                }
            }
            missing
        })
    }

    /// Whether particle i got a list at the last build.
    pub fn has_list(&self, i: usize) -> bool {
        self.listed.get(i).copied().unwrap_or(true)
    }

    fn moved_too_far(&self, x: &[f64], y: &[f64]) -> bool {
        let limit = 0.25 * self.skin * self.skin;
        let period = self.period;
        // Whole chunks without an early exit, so the test vectorises.
        fn at(v: &[f64]) -> rayon::slice::Chunks<'_, f64> {
            v.par_chunks(4096)
        }
        at(x).zip(at(y)).zip(at(&self.built_x).zip(at(&self.built_y))).any(|((x, y), (bx, by))| {
            let mut far = false;
            for k in 0..x.len().min(y.len()).min(bx.len()).min(by.len()) {
                far |= too_far(x[k] - bx[k], y[k] - by[k], period, limit);
            }
            far
        })
    }

    /// Builds the lists from scratch at the given positions, for every particle that gathers.
    pub fn build(&mut self, method: SearchMethod, kind: &[Kind], x: &[f64], y: &[f64]) {
        self.build_with(method, kind, x, y, None);
    }

    /// Builds the lists from scratch for the particles that gather and are
    /// not in `skip`; the others get empty lists (but appear in the lists of the rest).
    pub fn build_with(&mut self, method: SearchMethod, kind: &[Kind], x: &[f64], y: &[f64], skip: Option<&[bool]>) {
        self.version = next_version();
        let n = x.len();
        assert!(n <= MAX_PARTICLES, "{n} particles: a neighbour build indexes at most {MAX_PARTICLES}");
        let wants = |i: usize| gathers(kind[i]) && !skip.is_some_and(|s| s[i]);
        let r_all = self.radius + self.skin;
        let r_short = self.short_radius + self.skin;
        let grid = match method {
            SearchMethod::Cells => Some(CellGrid::new(x, y, self.radius, r_all)),
            SearchMethod::Brute => None,
        };
        let (r2_all, r2_short) = (r_all * r_all, r_short * r_short);
        let (period, x_lo) = (self.period, self.period_origin);
        // Each block of CHUNK particles fills its own buffers, kept from the
        // last build (no fresh pages to fault in), then every block copies
        // into its place in the rows, in parallel too.
        let mut chunks = std::mem::take(&mut self.chunks.0);
        chunks.resize_with(n.div_ceil(CHUNK), Chunk::default);
        chunks.par_iter_mut().enumerate().for_each(|(k, c)| {
            let (first, last) = (k * CHUNK, ((k + 1) * CHUNK).min(n));
            let Chunk { all, short, all_lens, short_lens, near } = c;
            for v in [&mut *all, short, all_lens, short_lens] {
                v.clear();
            }
            for i in first..last {
                near.clear();
                if wants(i) {
                    let radii = Radii { all: r2_all, short: r2_short, period };
                    match &grid {
                        Some(g) => {
                            g.near(i, x[i], x[i], y[i], radii, near);
                            if period > 0.0 {
                                // Images across the periodic ends.
                                if x[i] - x_lo < r_all {
                                    g.near(i, x[i] + period, x[i], y[i], radii, near);
                                }
                                if x_lo + period - x[i] < r_all {
                                    g.near(i, x[i] - period, x[i], y[i], radii, near);
                                }
                            }
                            // The cells are those of the particles' spatial
                            // order, so the candidates arrive nearly sorted:
                            // insertion sort is linear then.
                            insertion_sort(near);
                            if period > 0.0 {
                                // A short period can reach a cell both directly and as an image
                                // (at the same distance, so with the same key).
                                near.dedup();
                            }
                        }
                        None => {
                            for j in 0..n {
                                if j == i {
                                    continue;
                                }
                                if let Some(is_short) = radii.within(x[j] - x[i], y[j] - y[i]) {
                                    near.push(Candidate::key(j as u32, is_short));
                                }
                            }
                        }
                    }
                }
                let (begin, short_begin) = (all.len(), short.len());
                all.extend(near.iter().map(|&key| Candidate::index(key)));
                short.extend(near.iter().filter(|&&key| Candidate::is_short(key)).map(|&key| Candidate::index(key)));
                all_lens.push((all.len() - begin) as u32);
                short_lens.push((short.len() - short_begin) as u32);
            }
        });
        let all: Vec<_> = chunks.iter().map(|c| (c.all.as_slice(), c.all_lens.as_slice())).collect();
        join_rows(&all, &mut self.start, &mut self.idx);
        let short: Vec<_> = chunks.iter().map(|c| (c.short.as_slice(), c.short_lens.as_slice())).collect();
        join_rows(&short, &mut self.short_start, &mut self.short_idx);
        self.chunks.0 = chunks;
        debug_assert_eq!(self.start.len(), n + 1);
        debug_assert_eq!(*self.start.last().unwrap_or(&0), self.idx.len());
        self.built_x.clear();
        self.built_x.extend_from_slice(x);
        self.built_y.clear();
        self.built_y.extend_from_slice(y);
        self.moved.clear();
        self.noted.clear();
        self.noted.resize(n, false);
        self.built_skip.clear();
        self.built_skip.extend_from_slice(skip.unwrap_or(&[]));
        self.listed.clear();
        if skip.is_some_and(|s| (0..n).any(|i| s[i] && gathers(kind[i]))) {
            self.listed.extend((0..n).map(wants));
        }
        self.valid = true;
        self.builds += 1;
    }
}

/// Each particle's short-list entries that one pair stage found inside a
/// radius, in list order, at one set of positions: the stages after it at
/// the same positions read these rows instead of the whole short lists (the
/// skin's entries, about 40 % of a short list, add only +0.0 to their sums).
/// Rows sit where the short lists' rows do, so a `Near` belongs to the lists
/// and positions of its last fill: scratch, never state.
#[derive(Clone, Debug, Default)]
pub struct Near {
    idx: Vec<u32>,
    /// Row lengths, with [`TOUCH`] set where the row touches.
    len: Vec<u32>,
    /// The distance (m) the touch marks of the last fill refer to.
    contact: f64,
}

/// The bit of a [`Near`] row's length that says it touches.
const TOUCH: u32 = 1 << 31;

impl Near {
    /// Particle i's entries at the last fill, with `lists` the lists it was filled from.
    #[inline]
    pub fn row<'a>(&'a self, lists: &NeighborLists, i: usize) -> &'a [u32] {
        debug_assert_eq!(self.idx.len(), lists.short_offset(self.len.len()), "filled from these lists");
        let s = lists.short_offset(i);
        &self.idx[s..s + (self.len[i] & !TOUCH) as usize]
    }

    /// Whether particle i's row may have an entry closer than `d` (m): the
    /// fill marked the rows with one closer than its contact distance (or
    /// at a distance that is not a number); any row may, for a larger `d`.
    /// The number density marks them at the collision distance, so that
    /// the collisions pass over the rest (most rows) without a look.
    #[inline]
    pub fn touches(&self, i: usize, d: f64) -> bool {
        d > self.contact || self.len[i] & TOUCH != 0
    }
}

/// Compressed rows (`start`, `idx`) with `gains` (row, entries; ascending
/// rows) appended to the ends of their rows, in place: the rows between two
/// that gain move up as one run, from the last run down, so that each move
/// reads what no earlier move wrote over.
fn grow_rows(start: &mut [usize], idx: &mut Vec<u32>, gains: &[(usize, Vec<u32>)]) {
    let total: usize = gains.iter().map(|g| g.1.len()).sum();
    if total == 0 {
        return;
    }
    let old_len = idx.len();
    idx.resize(old_len + total, 0);
    let (mut shift, mut end) = (total, old_len);
    for (row, extra) in gains.iter().rev() {
        let from = start[row + 1];
        idx.copy_within(from..end, from + shift);
        shift -= extra.len();
        idx[from + shift..from + shift + extra.len()].copy_from_slice(extra);
        end = from;
    }
    // Each row starts later by what the rows before it gained.
    let (mut before, mut next) = (0, gains.iter().peekable());
    for (i, s) in start.iter_mut().enumerate() {
        *s += before;
        if let Some((_, extra)) = next.next_if(|g| g.0 == i) {
            before += extra.len();
        }
    }
}

/// Compressed rows (`start`, `idx`) of the kept particles only, with the
/// removed dropped from every row and the rest renumbered. The renumbering
/// runs in parallel and in place (a removed partner becomes `u32::MAX`) on
/// the entries at or above the first removed index, and finds the rows
/// that lose an entry: those of a removed particle's partners, a few dozen
/// per particle at the outflow. The rows between them move down as whole
/// runs; each move lands at or before what it reads. One pass with a lookup and a branch per entry was most of what a
/// removal at the outflow cost (about 4 ms over the 2.8 million entries of
/// the entrainment state's lists).
fn compact_rows(start: &mut Vec<usize>, idx: &mut Vec<u32>, keep: &[bool], renumber: &[u32]) {
    const ROWS: usize = 1024;
    let n = keep.len();
    // Indices below the first removed particle keep their numbers. Rows are
    // ascending, so only the tail of a row from the first at or above it
    // changes: none of most rows of a bed below the outflow's flow (the
    // spatial order numbers it first).
    let first_gone = keep.iter().position(|&k| !k).unwrap_or(n);
    // Per row, whether it keeps all its entries (a kept row that loses none).
    let mut whole = vec![false; n];
    let blocks = (0..n.div_ceil(ROWS)).map(|b| start[((b + 1) * ROWS).min(n)] - start[b * ROWS]);
    let parts = stretches_mut(&mut idx[..start[n]], blocks);
    (parts, whole.par_chunks_mut(ROWS)).into_par_iter().enumerate().for_each(|(b, (entries, whole))| {
        let first = b * ROWS;
        for (k, row_whole) in whole.iter_mut().enumerate() {
            let i = first + k;
            let row = &mut entries[start[i] - start[first]..start[i + 1] - start[first]];
            let changed = row.partition_point(|&j| (j as usize) < first_gone);
            let mut lost = 0;
            for j in &mut row[changed..] {
                *j = renumber[*j as usize];
                lost += usize::from(*j == u32::MAX);
            }
            *row_whole = keep[i] && lost == 0;
        }
    });
    // A pending run of whole rows (source range) and where it goes.
    let (mut run, mut run_to) = (0..0, 0);
    let flush = |idx: &mut Vec<u32>, run: &mut std::ops::Range<usize>, to: usize| {
        if to != run.start {
            idx.copy_within(run.clone(), to);
        }
        *run = 0..0;
    };
    let (mut rows, mut written, mut begin) = (0, 0, 0);
    for i in 0..n {
        let end = start[i + 1];
        if whole[i] {
            if run.is_empty() {
                (run, run_to) = (begin..end, written);
            } else {
                run.end = end;
            }
            written += end - begin;
        } else {
            flush(idx, &mut run, run_to);
            if keep[i] {
                for r in begin..end {
                    let j = idx[r];
                    idx[written] = j;
                    written += usize::from(j != u32::MAX);
                }
            }
        }
        if keep[i] {
            rows += 1;
            start[rows] = written;
        }
        begin = end;
    }
    flush(idx, &mut run, run_to);
    start.truncate(rows + 1);
    idx.truncate(written);
}

/// Whether a displacement (dx, dy) since the build (m) exceeds √`limit`:
/// wrapping across a periodic end is no displacement, and a NaN one counts
/// as too far (it forces a rebuild; the checks then stop the run).
#[inline(always)]
fn too_far(dx: f64, dy: f64, period: f64, limit: f64) -> bool {
    !(squared_offset(dx, dy, period) <= limit)
}

/// |(dx, dy)|² (m²) with dx taken to its nearest periodic image (`period` m, 0: none).
#[inline(always)]
fn squared_offset(dx: f64, dy: f64, period: f64) -> f64 {
    let dx = super::kernel::min_image(dx, period);
    dx * dx + dy * dy
}

/// The squared search radii (m²) and the period of x (m, 0: none) of a build.
#[derive(Clone, Copy)]
struct Radii {
    all: f64,
    short: f64,
    period: f64,
}

impl Radii {
    /// For an offset (dx, dy) (m) to a candidate: `Some(in the short list)`
    /// when it belongs in the lists, else `None`.
    #[inline(always)]
    fn within(self, dx: f64, dy: f64) -> Option<bool> {
        let r2 = self.r2(dx, dy);
        (r2 < self.all).then_some(r2 < self.short)
    }

    #[inline(always)]
    fn r2(self, dx: f64, dy: f64) -> f64 {
        squared_offset(dx, dy, self.period)
    }
}

/// A build's candidate as one `u32` key, `index << 1 | in the short list`:
/// keys sort as their indices do (a row's indices are distinct), and half
/// the bytes of an (index, flag) pair move through the sort.
struct Candidate;

impl Candidate {
    #[inline(always)]
    fn key(j: u32, short: bool) -> u32 {
        (j << 1) | u32::from(short)
    }

    #[inline(always)]
    fn index(key: u32) -> u32 {
        key >> 1
    }

    #[inline(always)]
    fn is_short(key: u32) -> bool {
        key & 1 != 0
    }
}

/// The largest particle count whose indices fit a [`Candidate`] key.
const MAX_PARTICLES: usize = (u32::MAX >> 1) as usize;

fn insertion_sort(v: &mut [u32]) {
    for k in 1..v.len() {
        let item = v[k];
        let mut m = k;
        while m > 0 && v[m - 1] > item {
            v[m] = v[m - 1];
            m -= 1;
        }
        v[m] = item;
    }
}

/// Lists of one block of particles, built in parallel and joined in order.
#[derive(Default)]
struct Chunk {
    all: Vec<u32>,
    short: Vec<u32>,
    /// Each particle's row lengths in `all` and in `short`.
    all_lens: Vec<u32>,
    short_lens: Vec<u32>,
    /// One particle's candidates as [`Candidate`] keys.
    near: Vec<u32>,
}

/// The blocks' buffers, kept between builds. Not part of the lists: a
/// clone starts without them.
#[derive(Default)]
struct Chunks(Vec<Chunk>);

impl Clone for Chunks {
    fn clone(&self) -> Self {
        Chunks::default()
    }
}

impl std::fmt::Debug for Chunks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Chunks({})", self.0.len())
    }
}

/// Joins the blocks' rows, each block's (entries, row lengths), into one
/// compressed-row pair (`start`, `idx`): each block copies its entries and
/// writes its row starts into its own stretch, in parallel, from its
/// offset (a prefix sum over the blocks).
fn join_rows(blocks: &[(&[u32], &[u32])], start: &mut Vec<usize>, idx: &mut Vec<u32>) {
    set_len(start, blocks.iter().map(|b| b.1.len()).sum::<usize>() + 1);
    set_len(idx, blocks.iter().map(|b| b.0.len()).sum());
    start[0] = 0;
    let offsets: Vec<usize> = blocks
        .iter()
        .scan(0, |next, b| {
            let at = *next;
            *next += b.0.len();
            Some(at)
        })
        .collect();
    let starts = stretches_mut(&mut start[1..], blocks.iter().map(|b| b.1.len()));
    let entries = stretches_mut(idx, blocks.iter().map(|b| b.0.len()));
    (starts, entries, blocks, offsets).into_par_iter().for_each(|(starts, entries, &(values, lens), offset)| {
        entries.copy_from_slice(values);
        let mut end = offset;
        for (slot, &len) in starts.iter_mut().zip(lens) {
            end += len as usize;
            *slot = end;
        }
    });
}

/// A uniform grid of square cells over the particles' bounding box, with
/// particle indices sorted by cell (and by index within a cell).
///
/// The cells are r_e^L wide on the global grid, the cells by which
/// `step::keep_neighbours_close` orders the particles (row, then column,
/// then index): a particle's candidates, read cell row by cell row, then
/// come in index order but for what moved since the last reorder. Cells of
/// the search reach instead (r_e^L + skin, the 3×3 block around the
/// particle) straddle those rows and columns, and sorting their candidates
/// was 37 % of a dam-break build. The cells scanned are those the square of
/// the reach around the particle touches: 3×3 most of the time, 3×4 or 4×4 near a cell's edge.
struct CellGrid {
    x0: f64,
    y0: f64,
    inv_size: f64,
    /// The search reach (m): every candidate within it lies in the cells scanned.
    reach: f64,
    nx: usize,
    ny: usize,
    cell_start: Vec<u32>,
    sorted: Vec<u32>,
    /// The positions (m) in `sorted` order: a row of cells is one
    /// contiguous run, read without an indirection per candidate.
    xs: Vec<f64>,
    ys: Vec<f64>,
}

impl CellGrid {
    /// Cells at least `cell` (m) wide, for candidates within `reach` (m).
    fn new(x: &[f64], y: &[f64], cell: f64, reach: f64) -> Self {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for i in 0..x.len() {
            if x[i].is_finite() && y[i].is_finite() {
                x0 = x0.min(x[i]);
                x1 = x1.max(x[i]);
                y0 = y0.min(y[i]);
                y1 = y1.max(y[i]);
            }
        }
        if x0 > x1 {
            (x0, y0, x1, y1) = (0.0, 0.0, 0.0, 0.0);
        }
        // Widen the cells if a stray particle would make the grid much larger
        // than the particle count: still correct, only slower.
        let mut size = cell;
        let budget = (4 * x.len() + 64) as f64;
        // Counted in f64: a diverging step can put particles 1e300 m apart,
        // where a usize count would overflow.
        let cells = |size: f64| (((x1 - x0) / size).floor() + 1.0) * (((y1 - y0) / size).floor() + 1.0);
        // NaN (an infinite span over an infinite size) counts as too many.
        let fits = |size: f64| {
            matches!(cells(size).partial_cmp(&budget), Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal))
        };
        while !fits(size) && size.is_finite() {
            size *= 2.0;
        }
        let (x0, y0, inv_size, nx, ny) = if size.is_finite() && fits(size) {
            // Cells sit on a global grid (multiples of the cell size), close to
            // the grid by which the particles are kept in spatial order, so the
            // candidates of a particle arrive nearly in index order.
            let inv_size = 1.0 / size;
            let (x0, y0) = ((x0 * inv_size).floor() * size, (y0 * inv_size).floor() * size);
            (x0, y0, inv_size, ((x1 - x0) * inv_size) as usize + 1, ((y1 - y0) * inv_size) as usize + 1)
        } else {
            // No finite cell size fits (positions spread over an infinite
            // range): one cell holds everything. Correct, only slow, and the
            // step's checks then report the divergence.
            (0.0, 0.0, 0.0, 1, 1)
        };
        let mut grid = CellGrid {
            x0,
            y0,
            inv_size,
            reach,
            nx,
            ny,
            cell_start: vec![0; nx * ny + 1],
            sorted: vec![0; x.len()],
            xs: Vec::new(),
            ys: Vec::new(),
        };
        let cells: Vec<u32> = (0..x.len()).map(|i| grid.cell_of(x[i], y[i]) as u32).collect();
        for &c in &cells {
            grid.cell_start[c as usize + 1] += 1;
        }
        for c in 0..nx * ny {
            grid.cell_start[c + 1] += grid.cell_start[c];
        }
        let mut fill = grid.cell_start.clone();
        for (i, &c) in cells.iter().enumerate() {
            grid.sorted[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
        grid.xs = grid.sorted.iter().map(|&i| x[i as usize]).collect();
        grid.ys = grid.sorted.iter().map(|&i| y[i as usize]).collect();
        grid
    }

    #[inline]
    fn coords(&self, x: f64, y: f64) -> (usize, usize) {
        // NaN casts to 0 and out-of-box values clamp to the edge cells.
        let cx = (((x - self.x0) * self.inv_size) as usize).min(self.nx - 1);
        let cy = (((y - self.y0) * self.inv_size) as usize).min(self.ny - 1);
        (cx, cy)
    }

    #[inline]
    fn cell_of(&self, x: f64, y: f64) -> usize {
        let (cx, cy) = self.coords(x, y);
        cy * self.nx + cx
    }

    /// Appends to `found` every particle other than `i` in the cells within
    /// the reach of (`at_x`, `y`) (m) that is within the radii of (`xi`,
    /// `y`), as [`Candidate`] keys in cell order. `at_x` is `xi` or its periodic image.
    #[inline]
    fn near(&self, i: usize, at_x: f64, xi: f64, y: f64, radii: Radii, found: &mut Vec<u32>) {
        // A kept candidate is within the reach of the rounded offsets; the
        // slack covers the rounding of the offsets and of the cell
        // coordinates (ulps of the coordinates), so no cell holding one is missed.
        let slack = |v: f64| self.reach + 1e-9 * (self.reach + v.abs());
        let (sx, sy) = (slack(at_x), slack(y));
        let (cx0, cy0) = self.coords(at_x - sx, y - sy);
        let (cx1, cy1) = self.coords(at_x + sx, y + sy);
        for gy in cy0..=cy1 {
            let row = gy * self.nx;
            let (first, last) = (row + cx0, row + cx1);
            // Cells of one row are contiguous in `sorted`.
            let (a, b) = (self.cell_start[first] as usize, self.cell_start[last + 1] as usize);
            let segment = Segment { js: &self.sorted[a..b], xs: &self.xs[a..b], ys: &self.ys[a..b] };
            // Every candidate written, the kept ones counted: no branch per
            // candidate. Room for a whole last group of lanes past the end.
            let base = found.len();
            found.resize(base + segment.js.len() + KEEP_LANES, 0);
            let kept = keep_within(segment, i as u32, xi, y, radii, &mut found[base..]);
            found.truncate(base + kept);
        }
    }
}

/// One row of cells of a [`CellGrid`]: indices and positions (m) in cell order.
#[derive(Clone, Copy)]
struct Segment<'a> {
    js: &'a [u32],
    xs: &'a [f64],
    ys: &'a [f64],
}

/// Candidates [`keep_within`] tests per group, and the room it needs past
/// the kept ones in `out`.
const KEEP_LANES: usize = 4;

/// Writes to the front of `out` the [`Candidate`] keys of the segment's
/// particles other than `i` within `radii.all` of (`xi`, `y`) (m), in
/// order, and returns how many. `out` holds at least `KEEP_LANES` more
/// than the segment. Four candidates per group where the CPU has AVX (the
/// scalar loop, one candidate at a time, was 64 % of a build); the same
/// IEEE operations either way, so the same lists (test:
/// `packed_candidate_filter_keeps_what_the_scalar_one_keeps`).
#[inline(always)]
fn keep_within(seg: Segment, i: u32, xi: f64, y: f64, radii: Radii, out: &mut [u32]) -> usize {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    return keep_within_avx(seg, i, xi, y, radii, out);
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    keep_within_scalar(seg, i, xi, y, radii, out, 0, 0)
}

/// [`keep_within`] one candidate at a time, from candidate `from` on, with
/// `kept` keys already at the front of `out`.
#[cfg_attr(all(target_arch = "x86_64", target_feature = "avx"), allow(dead_code))]
#[expect(clippy::too_many_arguments, reason = "the packed filter's state, handed on for its tail")]
#[inline(always)]
fn keep_within_scalar(
    seg: Segment,
    i: u32,
    xi: f64,
    y: f64,
    radii: Radii,
    out: &mut [u32],
    from: usize,
    mut kept: usize,
) -> usize {
    let n = seg.js.len().min(seg.xs.len()).min(seg.ys.len());
    for k in from..n {
        let r2 = radii.r2(seg.xs[k] - xi, seg.ys[k] - y);
        out[kept] = Candidate::key(seg.js[k], r2 < radii.short);
        kept += usize::from(r2 < radii.all && seg.js[k] != i);
    }
    kept
}

/// [`keep_within`] four candidates at a time, in a build for CPUs with AVX:
/// a group's kept keys are moved to the front of its lanes by a byte
/// shuffle from a table, stored together, and counted. From the first
/// group with an x offset of a quarter period or more (a periodic image)
/// or not a number on, the scalar loop takes over; inside a quarter
/// period the nearest image is the offset itself, its square the same bits.
#[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
#[inline(always)]
fn keep_within_avx(seg: Segment, i: u32, xi: f64, y: f64, radii: Radii, out: &mut [u32]) -> usize {
    use std::arch::x86_64::*;
    let n = seg.js.len().min(seg.xs.len()).min(seg.ys.len());
    let groups = n / KEEP_LANES;
    assert!(out.len() >= n + KEEP_LANES, "room for a whole group past the kept keys");
    let quarter = if radii.period > 0.0 { 0.25 * radii.period } else { f64::INFINITY };
    let mut kept = 0;
    // SAFETY: the build enables AVX (this function exists only then; it
    // implies SSSE3 and SSE4.1). Group g reads lanes 4g..4g+3 < n of `js`,
    // `xs` and `ys`, and writes four keys at `kept` ≤ 4g, so below
    // n + KEEP_LANES ≤ out.len() (asserted above).
    unsafe {
        let (xi_v, y_v) = (_mm256_set1_pd(xi), _mm256_set1_pd(y));
        let (all_v, short_v, quarter_v) =
            (_mm256_set1_pd(radii.all), _mm256_set1_pd(radii.short), _mm256_set1_pd(quarter));
        let (i_v, one) = (_mm_set1_epi32(i as i32), _mm_set1_epi32(1));
        let abs_mask = _mm256_castsi256_pd(_mm256_set1_epi64x(i64::MAX));
        for g in 0..groups {
            let k = g * KEEP_LANES;
            let dx = _mm256_sub_pd(_mm256_loadu_pd(seg.xs.as_ptr().add(k)), xi_v);
            let dy = _mm256_sub_pd(_mm256_loadu_pd(seg.ys.as_ptr().add(k)), y_v);
            // Not a number compares false, so such a group goes the scalar way too.
            let near_v = _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_and_pd(dx, abs_mask), quarter_v);
            if _mm256_movemask_pd(near_v) != 0b1111 {
                return keep_within_scalar(seg, i, xi, y, radii, out, k, kept);
            }
            let r2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
            let inside = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r2, all_v)) as usize;
            let short = _mm256_cmp_pd::<_CMP_LT_OQ>(r2, short_v);
            let js = _mm_loadu_si128(seg.js.as_ptr().add(k) as *const __m128i);
            let itself = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(js, i_v))) as usize;
            let keep = inside & !itself;
            // The short compare's 64-bit lanes narrowed to 32-bit ones: 1 where short.
            let short32 = _mm_and_si128(pack_lanes(short), one);
            let keys = _mm_or_si128(_mm_slli_epi32::<1>(js), short32);
            let packed = _mm_shuffle_epi8(keys, _mm_loadu_si128(COMPRESS[keep].as_ptr() as *const __m128i));
            _mm_storeu_si128(out.as_mut_ptr().add(kept) as *mut __m128i, packed);
            kept += keep.count_ones() as usize;
        }
    }
    keep_within_scalar(seg, i, xi, y, radii, out, groups * KEEP_LANES, kept)
}

/// The low 32 bits of each 64-bit lane of a compare mask, as four 32-bit lanes.
#[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
#[inline(always)]
unsafe fn pack_lanes(m: std::arch::x86_64::__m256d) -> std::arch::x86_64::__m128i {
    use std::arch::x86_64::*;
    let (lo, hi) = (_mm256_castpd256_pd128(m), _mm256_extractf128_pd::<1>(m));
    _mm_castps_si128(_mm_shuffle_ps::<0b10_00_10_00>(_mm_castpd_ps(lo), _mm_castpd_ps(hi)))
}

/// Per 4-bit keep mask, the byte shuffle that moves the kept 32-bit lanes
/// to the front in order (the rest of the lanes are don't-care).
#[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
static COMPRESS: [[u8; 16]; 16] = {
    let mut table = [[0x80u8; 16]; 16];
    let mut mask = 0;
    while mask < 16 {
        let mut to = 0;
        let mut lane = 0;
        while lane < 4 {
            if mask & (1 << lane) != 0 {
                let mut b = 0;
                while b < 4 {
                    table[mask][4 * to + b] = (4 * lane + b) as u8;
                    b += 1;
                }
                to += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::particles::renumbering;
    use crate::sim::testing::uniform;

    /// A deterministic pseudo-random cloud (no dependency on an RNG crate).
    fn cloud(n: usize, seed: u64) -> (Vec<Kind>, Vec<f64>, Vec<f64>) {
        let mut next = uniform(seed);
        let (mut kind, mut x, mut y) = (vec![], vec![], vec![]);
        for i in 0..n {
            kind.push(match i % 7 {
                0 => Kind::Wall,
                1 => Kind::Dummy,
                _ => Kind::Fluid,
            });
            x.push(next() * 0.3 - 0.1);
            y.push(next() * 0.1);
        }
        (kind, x, y)
    }

    /// A diverging step can fling particles to ±1e300 m or ±f64::MAX: the
    /// cell grid must not overflow its size (it used to panic), and the
    /// lists must still match brute force.
    #[test]
    fn cells_survive_particles_flung_to_huge_coordinates() {
        for far in [1e300, f64::MAX] {
            let (kind, mut x, mut y) = cloud(300, 9);
            x[5] = far;
            y[5] = -far;
            x[9] = -far;
            x[10] = -far; // next to particle 9 at the far end
            y[10] = y[9] + 0.001;
            let mut a = NeighborLists::new(0.02, 0.0105, 0.002);
            let mut b = a.clone();
            a.build(SearchMethod::Cells, &kind, &x, &y);
            b.build(SearchMethod::Brute, &kind, &x, &y);
            for i in 0..x.len() {
                assert_eq!(a.all(i), b.all(i), "far = {far:e}, particle {i}");
            }
        }
    }

    /// Every particle gets its own stretch of the per-entry rows and its own
    /// output, whatever the split (runs of 1, 3, 64 and all particles).
    #[test]
    fn par_short_rows_hands_each_particle_its_own_row() {
        let (kind, x, y) = cloud(400, 5);
        let mut lists = NeighborLists::new(0.02, 0.0105, 0.002);
        lists.build(SearchMethod::Cells, &kind, &x, &y);
        let n = x.len();
        let total = lists.short_offset(n);
        assert!(total > n, "the cloud must have short-list entries");
        for min_len in [1, 3, 64, n] {
            let mut rows = vec![(usize::MAX, usize::MAX); total];
            let mut out = vec![usize::MAX; n];
            lists.par_short_rows(&mut rows, &mut out, min_len, none_skipped(), |i, row, o| {
                assert_eq!(row.len(), lists.short(i).len(), "particle {i}");
                for (k, slot) in row.iter_mut().enumerate() {
                    *slot = (i, k);
                }
                *o = i;
            });
            assert!(out.iter().enumerate().all(|(i, &o)| o == i), "min_len {min_len}: outputs");
            for i in 0..n {
                let row = &rows[lists.short_offset(i)..lists.short_offset(i + 1)];
                assert!(row.iter().enumerate().all(|(k, &s)| s == (i, k)), "min_len {min_len}: row of {i}");
            }
        }
    }

    /// A skip mask leaves the calls out where a whole task's run is in it,
    /// and only there: with `fill` writing what `f` writes for a skipped
    /// particle, the outputs are those of the pass that calls `f` for all.
    #[test]
    fn par_short_rows_fills_the_runs_it_skips() {
        use std::sync::atomic::AtomicUsize;
        let (kind, x, y) = cloud(3000, 7);
        let mut lists = NeighborLists::new(0.02, 0.0105, 0.002);
        lists.build(SearchMethod::Cells, &kind, &x, &y);
        let n = x.len();
        // A deep block (most of the particles, in one stretch) and a few scattered.
        let skip: Vec<bool> = (0..n).map(|i| (300..2600).contains(&i) && i != 1500 || i % 7 == 3).collect();
        let f = |i: usize, row: &mut [usize], o: &mut (usize, usize)| {
            *o = if skip[i] { (0, 1) } else { (i, row.len()) };
            row.iter_mut().for_each(|slot| *slot = i);
        };
        let total = lists.short_offset(n);
        let (mut rows_all, mut out_all) = (vec![usize::MAX; total], vec![(9, 9); n]);
        lists.par_short_rows(&mut rows_all, &mut out_all, 64, none_skipped(), f);
        let calls = AtomicUsize::new(0);
        let (mut rows, mut out) = (vec![usize::MAX; total], vec![(9, 9); n]);
        let skipped = Skipped { mask: Some(&skip), fill: |o: &mut [(usize, usize)]| o.fill((0, 1)) };
        lists.par_short_rows(&mut rows, &mut out, 64, skipped, |i, row, o| {
            calls.fetch_add(1, Ordering::Relaxed);
            f(i, row, o);
        });
        assert_eq!(out, out_all, "the outputs of every particle");
        let calls = calls.into_inner();
        assert!(calls < n / 2 && calls > n - 2300, "the deep block's runs are left out, the rest not: {calls} calls");
        for i in (0..n).filter(|&i| !skip[i]) {
            let (a, b) = (lists.short_offset(i), lists.short_offset(i + 1));
            assert_eq!(rows[a..b], rows_all[a..b], "the row of {i}");
        }
    }

    /// A build reuses the last build's buffers: one set of lists rebuilt
    /// over clouds that grow and shrink holds, row for row and in its
    /// totals, what a fresh build of each gives, with either method.
    #[test]
    fn rebuilding_over_other_clouds_gives_what_a_fresh_build_does() {
        for method in [SearchMethod::Cells, SearchMethod::Brute] {
            let mut reused = NeighborLists::new(0.02, 0.0105, 0.002);
            for (n, seed) in [(700, 2), (2500, 3), (50, 1), (1200, 4), (1200, 5)] {
                let (kind, x, y) = cloud(n, seed);
                reused.build(method, &kind, &x, &y);
                let mut fresh = NeighborLists::new(0.02, 0.0105, 0.002);
                fresh.build(method, &kind, &x, &y);
                assert_eq!(reused.total_entries(), fresh.total_entries(), "{n} particles");
                assert_eq!(reused.short_offset(n), fresh.short_offset(n), "{n} particles");
                for i in 0..n {
                    assert_eq!(reused.all(i), fresh.all(i), "{n} particles, particle {i}");
                    assert_eq!(reused.short(i), fresh.short(i), "{n} particles, particle {i}");
                }
            }
        }
    }

    /// The grid's cells are those of the spatial order
    /// (`Particles::spatial_order` with cells of the list radius, as
    /// `step::keep_neighbours_close` orders the particles): on a cloud in
    /// that order every particle's candidates arrive in index order, and the
    /// build's insertion sort moves nothing. With cells of the reach
    /// (r_e^L + skin) most rows arrive unsorted, which made the sort 37 % of
    /// a dam-break build.
    #[test]
    fn candidates_of_a_cloud_in_spatial_order_arrive_sorted() {
        use crate::sim::particles::Particles;
        let (kind, x, y) = cloud(3000, 11);
        let mut p = Particles::default();
        for i in 0..x.len() {
            p.push(kind[i], x[i], y[i]);
        }
        let (radius, reach) = (0.02, 0.022);
        p.permute(&p.spatial_order([0.0, 0.0], radius));
        let radii = Radii { all: reach * reach, short: 0.0125 * 0.0125, period: 0.0 };
        let unsorted = |cell: f64| {
            let grid = CellGrid::new(&p.x, &p.y, cell, reach);
            let (mut unsorted, mut found, mut total) = (0, vec![], 0);
            for i in 0..p.len() {
                found.clear();
                grid.near(i, p.x[i], p.x[i], p.y[i], radii, &mut found);
                unsorted += usize::from(!found.is_sorted());
                total += found.len();
            }
            assert!(total > 20 * p.len(), "the cloud must have candidates: {total}");
            unsorted
        };
        assert_eq!(unsorted(radius), 0, "rows out of index order with the spatial order's cells");
        assert!(unsorted(reach) > p.len() / 2, "cells of the reach straddle the order's cells");
    }

    #[test]
    fn cells_match_brute_force_on_random_clouds() {
        for (n, seed) in [(50, 1), (700, 2), (2500, 3)] {
            let (kind, x, y) = cloud(n, seed);
            let mut a = NeighborLists::new(0.02, 0.0105, 0.002);
            let mut b = a.clone();
            a.build(SearchMethod::Cells, &kind, &x, &y);
            b.build(SearchMethod::Brute, &kind, &x, &y);
            for i in 0..n {
                assert_eq!(a.all(i), b.all(i), "particle {i}");
                assert_eq!(a.short(i), b.short(i), "particle {i}");
                if !gathers(kind[i]) {
                    assert!(a.all(i).is_empty());
                }
            }
            // The oracle itself: every listed pair is within the radius and none is missed.
            for i in (0..n).filter(|&i| gathers(kind[i])) {
                let listed: Vec<usize> = b.all(i).iter().map(|&j| j as usize).collect();
                let expect: Vec<usize> =
                    (0..n).filter(|&j| j != i && (x[j] - x[i]).hypot(y[j] - y[i]) < 0.022 * (1.0 - 1e-12)).collect();
                for j in &expect {
                    assert!(listed.contains(j));
                }
                for &j in b.short(i) {
                    assert!((x[j as usize] - x[i]).hypot(y[j as usize] - y[i]) < 0.0125 + 1e-12);
                }
            }
        }
    }

    /// The packed candidate filter keeps exactly the keys, in the order, of
    /// the scalar one: for segments of every length mod 4, candidates on the
    /// radii to the bit (r² = all or short exactly), the particle itself,
    /// offsets that are not numbers, and periodic images (a quarter period
    /// or more away), which the packed filter hands to the scalar loop.
    #[test]
    fn packed_candidate_filter_keeps_what_the_scalar_one_keeps() {
        let mut unit = uniform(7u64);
        let (xi, y) = (0.5, 0.25);
        // Candidates at r ≈ 0.03 and 0.02 along x, whose r² are the radii² below bit for bit.
        let (on_all, on_short) = (xi + 0.03, xi + 0.02);
        for period in [0.0, 0.4, 1.0] {
            let (all, short) = ((on_all - xi) * (on_all - xi), (on_short - xi) * (on_short - xi));
            let radii = Radii { all, short, period };
            for len in 0..40 {
                let js: Vec<u32> = (0..len as u32).map(|k| 3 * k + 1).collect();
                let mut xs: Vec<f64> = (0..len).map(|_| xi + 0.08 * (unit() - 0.5)).collect();
                let mut ys: Vec<f64> = (0..len).map(|_| y + 0.08 * (unit() - 0.5)).collect();
                for (k, (xk, yk)) in xs.iter_mut().zip(&mut ys).enumerate() {
                    match k % 11 {
                        3 => (*xk, *yk) = (on_all, y),
                        5 => (*xk, *yk) = (on_short, y),
                        7 if period > 0.0 => *xk -= period,
                        9 if len > 20 => *xk = f64::NAN,
                        _ => {}
                    }
                }
                let seg = Segment { js: &js, xs: &xs, ys: &ys };
                let itself = js.last().copied().unwrap_or(0);
                let (mut packed, mut scalar) = (vec![0; len + KEEP_LANES], vec![0; len + KEEP_LANES]);
                let a = keep_within(seg, itself, xi, y, radii, &mut packed);
                let b = keep_within_scalar(seg, itself, xi, y, radii, &mut scalar, 0, 0);
                assert_eq!(packed[..a], scalar[..b], "period {period}, {len} candidates");
                assert!(scalar[..b].iter().all(|&key| Candidate::index(key) != itself));
                if len > 6 {
                    // The one exactly on the outer radius is out, the one on the short radius is in but not short.
                    assert!(!scalar[..b].iter().any(|&key| Candidate::index(key) == js[3]));
                    assert!(scalar[..b].contains(&Candidate::key(js[5], false)));
                }
            }
        }
    }

    /// Removing particles renumbers the lists into exactly those a build at
    /// the same positions gives the kept particles, with and without a
    /// gather mask, and keeps the movers named since the build.
    #[test]
    fn removing_particles_gives_the_lists_a_build_would() {
        let (kind, x, y) = cloud(700, 4);
        let n = x.len();
        // Many removed (the first among them), then as at the outflow: one
        // in the middle, the last, a run, and all but one.
        let masks: Vec<Vec<bool>> = vec![
            (0..n).map(|i| i % 5 != 2 && i != 0).collect(),
            (0..n).map(|i| i != n / 2).collect(),
            (0..n).map(|i| i != n - 1).collect(),
            (0..n).map(|i| !(300..340).contains(&i)).collect(),
            (0..n).map(|i| i == 7).collect(),
        ];
        for (case, keep) in masks.iter().enumerate() {
            removing_gives_a_build(&kind, &x, &y, keep, case == 0);
        }
    }

    fn removing_gives_a_build(kind: &[Kind], x: &[f64], y: &[f64], keep: &[bool], named_movers: bool) {
        let kept = |v: &[f64]| -> Vec<f64> { (0..v.len()).filter(|&i| keep[i]).map(|i| v[i]).collect() };
        let kept_kind: Vec<Kind> = (0..x.len()).filter(|&i| keep[i]).map(|i| kind[i]).collect();
        let skip: Vec<bool> = (0..x.len()).map(|i| i % 3 == 0).collect();
        let kept_skip: Vec<bool> = (0..x.len()).filter(|&i| keep[i]).map(|i| skip[i]).collect();
        for mask in [None, Some(&skip)] {
            let mut lists = NeighborLists::new(0.02, 0.0105, 0.004);
            lists.build_with(SearchMethod::Cells, kind, x, y, mask.map(|m| m.as_slice()));
            let mut moved_x = x.to_vec();
            moved_x[3] += 0.0015;
            let movers = [3u32, 5];
            assert!(!lists.ensure_moved(SearchMethod::Cells, kind, &moved_x, y, mask.map(|m| m.as_slice()), &movers));
            lists.retain(keep, &renumbering(keep));
            let kept_mask = mask.map(|_| kept_skip.as_slice());
            let mut fresh = NeighborLists::new(0.02, 0.0105, 0.004);
            fresh.build_with(SearchMethod::Cells, &kept_kind, &kept(x), &kept(y), kept_mask);
            assert_eq!(lists.start, fresh.start);
            assert_eq!(lists.idx, fresh.idx);
            assert_eq!(lists.short_start, fresh.short_start);
            assert_eq!(lists.short_idx, fresh.short_idx);
            assert_eq!((&lists.built_x, &lists.built_y), (&fresh.built_x, &fresh.built_y));
            // `listed` may stay spelled out where a build leaves it empty (every
            // particle listed); the same particles have lists either way.
            let has = |l: &NeighborLists| (0..kept_kind.len()).map(|i| l.has_list(i)).collect::<Vec<_>>();
            assert_eq!((has(&lists), &lists.built_skip), (has(&fresh), &fresh.built_skip));
            if !named_movers {
                continue;
            }
            // Particle 3 (now 1: 0 and 2 went) is still a named mover: moved past skin/2 it rebuilds.
            assert_eq!(lists.moved, vec![1, 3]);
            let mut far = kept(&moved_x);
            far[1] += 0.001;
            assert!(lists.ensure_moved(SearchMethod::Cells, &kept_kind, &far, &kept(y), kept_mask, &[]));
        }
    }

    /// Appending particles gives exactly the lists a build at the same
    /// positions gives, with and without a gather mask and across a
    /// periodic end; after the old particles moved (less than skin/2), the
    /// lists still hold every pair within the radius.
    #[test]
    fn every_change_of_the_rows_gives_a_new_version() {
        let (kind, x, y) = cloud(300, 8);
        let mut lists = NeighborLists::new(0.02, 0.0105, 0.004);
        let mut seen = vec![lists.version()];
        let mut changed = |lists: &NeighborLists, what: &str| {
            assert!(!seen.contains(&lists.version()), "{what}: version {} again", lists.version());
            seen.push(lists.version());
        };
        lists.build(SearchMethod::Cells, &kind, &x, &y);
        changed(&lists, "build");
        let copy = lists.clone();
        assert_eq!(copy.version(), lists.version(), "a clone has the same rows");
        assert!(!lists.ensure(SearchMethod::Cells, &kind, &x, &y, None));
        assert_eq!(copy.version(), lists.version(), "an ensure that keeps the lists keeps the version");
        let (mut more_kind, mut more_x, mut more_y) = (kind.clone(), x.clone(), y.clone());
        more_kind.push(Kind::Fluid);
        more_x.push(0.05);
        more_y.push(0.05);
        lists.append(&more_kind, &more_x, &more_y);
        changed(&lists, "append");
        let keep: Vec<bool> = (0..more_x.len()).map(|i| i % 5 != 0).collect();
        lists.retain(&keep, &renumbering(&keep));
        changed(&lists, "retain");
        lists.invalidate();
        changed(&lists, "invalidate");
        let mut other = copy.empty_like();
        other.build(SearchMethod::Cells, &kind, &x, &y);
        changed(&other, "another list's build");
    }

    #[test]
    fn appending_particles_gives_the_lists_a_build_would() {
        let (kind, x, y) = cloud(700, 6);
        let skip: Vec<bool> = (0..x.len()).map(|i| i % 3 == 0).collect();
        for (period, mask) in [(0.0, None), (0.0, Some(&skip)), (0.3, None)] {
            let (mut all_kind, mut all_x, mut all_y) = (kind.clone(), x.clone(), y.clone());
            // A column of four entering at the left end, and two more inside.
            for (k, (px, py)) in [(-0.1, 0.01), (-0.1, 0.02), (-0.099, 0.03), (-0.1, 0.04), (0.05, 0.05), (0.051, 0.05)]
                .into_iter()
                .enumerate()
            {
                all_kind.push(if k == 5 { Kind::Dummy } else { Kind::Fluid });
                all_x.push(px);
                all_y.push(py);
            }
            let mut lists = NeighborLists::new(0.02, 0.0105, 0.004);
            let mut fresh = lists.clone();
            if period > 0.0 {
                lists.set_period(-0.1, period);
                fresh.set_period(-0.1, period);
            }
            lists.build_with(SearchMethod::Cells, &kind, &x, &y, mask.map(|m| m.as_slice()));
            lists.append(&all_kind, &all_x, &all_y);
            let all_skip: Vec<bool> = skip.iter().copied().chain([false; 6]).collect();
            let all_mask = mask.map(|_| all_skip.as_slice());
            fresh.build_with(SearchMethod::Cells, &all_kind, &all_x, &all_y, all_mask);
            assert!(lists.valid, "period {period}");
            assert!((x.len()..all_x.len() - 1).all(|j| !lists.all(j).is_empty()), "the new fluid particles have rows");
            assert_eq!(lists.start, fresh.start, "period {period}, mask {}", mask.is_some());
            assert_eq!(lists.idx, fresh.idx);
            assert_eq!(lists.short_start, fresh.short_start);
            assert_eq!(lists.short_idx, fresh.short_idx);
            assert_eq!((&lists.built_x, &lists.built_y), (&fresh.built_x, &fresh.built_y));
            assert_eq!((&lists.listed, &lists.built_skip), (&fresh.listed, &fresh.built_skip));
            assert!(!lists.ensure(SearchMethod::Cells, &all_kind, &all_x, &all_y, all_mask), "no rebuild");
        }
        // Moved first: appended to the lists of the last build, every pair within the radius is still listed.
        let mut lists = NeighborLists::new(0.02, 0.0105, 0.004);
        lists.build(SearchMethod::Cells, &kind, &x, &y);
        let (mut all_kind, mut all_x, mut all_y) = (kind.clone(), x.clone(), y.clone());
        for (i, xi) in all_x.iter_mut().enumerate() {
            *xi += 0.0019 * ((i % 5) as f64 - 2.0) / 2.0;
        }
        for k in 0..8 {
            all_kind.push(Kind::Fluid);
            all_x.push(0.02 * k as f64 - 0.05);
            all_y.push(0.05);
        }
        assert!(!lists.ensure(SearchMethod::Cells, &kind, &all_x[..x.len()], &all_y[..x.len()], None));
        lists.append(&all_kind, &all_x, &all_y);
        assert!(!lists.ensure(SearchMethod::Cells, &all_kind, &all_x, &all_y, None), "still valid");
        for i in (0..all_x.len()).filter(|&i| gathers(all_kind[i])) {
            let row = lists.all(i);
            assert!(row.windows(2).all(|w| w[0] < w[1]), "row {i} ascending");
            for j in (0..all_x.len()).filter(|&j| j != i) {
                if (all_x[j] - all_x[i]).hypot(all_y[j] - all_y[i]) < 0.02 {
                    assert!(row.contains(&(j as u32)), "pair ({i}, {j}) within the radius is listed");
                }
            }
        }
    }

    #[test]
    fn lists_are_reused_until_a_particle_moves_half_the_skin() {
        let (kind, mut x, y) = cloud(300, 9);
        let mut lists = NeighborLists::new(0.02, 0.01, 0.004);
        assert!(lists.ensure(SearchMethod::Cells, &kind, &x, &y, None));
        x[5] += 0.0019;
        assert!(!lists.ensure(SearchMethod::Cells, &kind, &x, &y, None));
        x[5] += 0.0002;
        assert!(lists.ensure(SearchMethod::Cells, &kind, &x, &y, None));
    }

    /// Told which particles moved since the previous call, the lists rebuild
    /// exactly when the full test would, over a run of moves of changing
    /// subsets, a move between calls that later stops, and a full `ensure`
    /// in between.
    #[test]
    fn named_movers_rebuild_exactly_when_the_full_test_does() {
        let (kind, mut x, mut y) = cloud(400, 4);
        let mut full = NeighborLists::new(0.02, 0.01, 0.004);
        let mut named = full.clone();
        let mut next = uniform(11u64);
        let mut rebuilds = 0;
        for call in 0..400 {
            // A changing subset moves: some particles move for a while and then rest.
            let movers: Vec<u32> =
                (0..x.len() as u32).filter(|&i| (i as usize + call / 20).is_multiple_of(7)).collect();
            for &i in &movers {
                x[i as usize] += 6e-4 * (next() - 0.3);
                y[i as usize] += 6e-4 * (next() - 0.5);
            }
            let a = full.ensure(SearchMethod::Cells, &kind, &x, &y, None);
            let b = if call % 37 == 5 {
                named.ensure(SearchMethod::Cells, &kind, &x, &y, None)
            } else {
                named.ensure_moved(SearchMethod::Cells, &kind, &x, &y, None, &movers)
            };
            assert_eq!(a, b, "call {call}");
            rebuilds += a as usize;
        }
        assert!(rebuilds > 5, "{rebuilds} rebuilds: the test must exercise them");
    }

    #[test]
    fn a_gather_mask_leaves_skipped_particles_listless_but_listed_by_the_rest() {
        let (kind, x, y) = cloud(1500, 8);
        let skip: Vec<bool> = (0..x.len()).map(|i| i % 3 == 2).collect();
        let mut full = NeighborLists::new(0.02, 0.0105, 0.002);
        full.build(SearchMethod::Cells, &kind, &x, &y);
        for method in [SearchMethod::Cells, SearchMethod::Brute] {
            let mut masked = NeighborLists::new(0.02, 0.0105, 0.002);
            masked.build_with(method, &kind, &x, &y, Some(&skip));
            for i in 0..x.len() {
                if skip[i] {
                    assert!(masked.all(i).is_empty() && masked.short(i).is_empty());
                    assert!(!masked.has_list(i) || !gathers(kind[i]));
                } else {
                    assert_eq!(masked.all(i), full.all(i), "particle {i}");
                    assert_eq!(masked.short(i), full.short(i), "particle {i}");
                }
            }
            assert!(
                skip.iter().enumerate().any(|(j, &s)| s && masked.all(0).contains(&(j as u32))),
                "skipped particles are still neighbours"
            );
        }
        // Skipping more needs no rebuild; needing a list that was not built does.
        let mut lists = NeighborLists::new(0.02, 0.0105, 0.002);
        assert!(lists.ensure(SearchMethod::Cells, &kind, &x, &y, Some(&skip)));
        let more: Vec<bool> = (0..x.len()).map(|i| i % 3 != 0).collect();
        assert!(!lists.ensure(SearchMethod::Cells, &kind, &x, &y, Some(&more)));
        let mut fewer = skip.clone();
        let k = (0..x.len()).find(|&i| skip[i] && gathers(kind[i])).unwrap();
        fewer[k] = false;
        assert!(lists.ensure(SearchMethod::Cells, &kind, &x, &y, Some(&fewer)));
        assert!(lists.has_list(k));
        assert!(
            lists.ensure(SearchMethod::Cells, &kind, &x, &y, None),
            "no mask: every particle that gathers needs a list"
        );
        assert!(!lists.ensure(SearchMethod::Cells, &kind, &x, &y, Some(&skip)), "complete lists serve any mask");
    }

    #[test]
    fn a_far_stray_particle_does_not_blow_up_the_grid() {
        let (kind, mut x, y) = cloud(400, 4);
        x[3] = 1.0e9;
        let mut a = NeighborLists::new(0.02, 0.01, 0.0);
        let mut b = a.clone();
        a.build(SearchMethod::Cells, &kind, &x, &y);
        b.build(SearchMethod::Brute, &kind, &x, &y);
        for i in 0..400 {
            assert_eq!(a.all(i), b.all(i));
        }
    }

    #[test]
    fn periodic_lists_find_neighbours_across_the_ends_and_match_brute_force() {
        // x in [-0.1, 0.2): period 0.3 m.
        for (n, seed, period) in [(700, 5, 0.3), (2500, 6, 0.3)] {
            let (kind, x, y) = cloud(n, seed);
            let mut a = NeighborLists::new(0.02, 0.0105, 0.002);
            a.set_period(-0.1, period);
            let mut b = a.clone();
            a.build(SearchMethod::Cells, &kind, &x, &y);
            b.build(SearchMethod::Brute, &kind, &x, &y);
            let mut across = 0;
            for i in 0..n {
                assert_eq!(a.all(i), b.all(i), "particle {i}");
                assert_eq!(a.short(i), b.short(i), "particle {i}");
                if !gathers(kind[i]) {
                    continue;
                }
                // Oracle by explicit images x ± period.
                let expect: Vec<u32> = (0..n)
                    .filter(|&j| {
                        j != i
                            && [-period, 0.0, period]
                                .iter()
                                .any(|s| (x[j] + s - x[i]).hypot(y[j] - y[i]) < 0.022 * (1.0 - 1e-12))
                    })
                    .map(|j| j as u32)
                    .collect();
                for j in &expect {
                    assert!(a.all(i).contains(j), "{i} misses {j}");
                }
                across += a.all(i).iter().filter(|&&j| (x[j as usize] - x[i]).abs() > 0.15).count();
            }
            assert!(across > 0, "some pairs are neighbours only across the periodic ends");
        }
    }
}
