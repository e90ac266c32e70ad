//! The active set: which fixed particles (walls, dummies, STATIC bed) lie so
//! far from the flow that no stage of this step needs anything they would
//! compute, so they get no neighbour list of their own and the per-particle
//! stages skip them.
//!
//! A particle is deep when it is fixed (not `Kind::Fluid`) and no mobile
//! particle lies in its own or any of the 8 adjacent cells of a grid of cell
//! size R_a anchored at (0, 0): every point within R_a of the particle lies in
//! that 3×3 block, so at the start of the step every mobile particle is more
//! than R_a away from it (in a periodic domain, by the nearest image). The
//! set has two levels ([`Deep`]): every deep particle skips the pair work
//! (lists, n, P, viscosity, the transfer); the column results (bed frame,
//! P_e, τ_drive) are skipped only for STATIC particles below their strip's
//! top, because the mobilisation reads a top's even with no mobile particle
//! near (see [`keep_strip_tops`]). A finer mask, [`quiet`], adds for the
//! pair stages at r* and rⁿ⁺¹ (n, P, gc_e, the transfer) the walls and STATIC
//! particles in the 3×3 band whose own short list holds no mobile particle:
//! the cells keep a band of R_a to 2 R_a active under the flow, of which only
//! the rows within r_e^n + skin of it have pairs that anyone reads.
//!
//! Why that is enough for bit-identical results (the proof obligation of
//! `Simulation::step`, which relies on it):
//! - Deep particles stay visible as neighbours of everyone else (they stay in
//!   the cell grid and in other particles' lists) and keep their kind,
//!   position, velocity 0 and c, so every sum that *reads* them is unchanged.
//! - What they would *compute* is read only by mobile particles close to
//!   them: their ghost distance from the no-slip line by the strain rate and
//!   the viscous Laplacian at rⁿ (within r_e^n and r_e^L), their pressure by
//!   the pressure gradient at r* (within r_e^n), their equilibrium gradient,
//!   bed frame and limiter factors by the concentration transfer at rⁿ⁺¹
//!   (within r_e^n; pairs of two STATIC particles do not exchange), their
//!   exposure by the mobilisation at rⁿ⁺¹ (a mobile neighbour within r_e^n).
//!   Entries at or beyond r_e have w = 0 exactly and are skipped before any
//!   of those values is read.
//! - R_a = r_e^L + r_e^n + skin. At rⁿ it exceeds r_e^L, the widest of those
//!   radii. During the step mobile particles move to r* and rⁿ⁺¹; as long as
//!   none has moved more than [`margin`] = ½ (R_a − r_e^n) = ½ (r_e^L + skin),
//!   about 2 l0 (a step moves a particle about C_u l0 ≈ 0.05 l0), every one
//!   is still farther than r_e^n from every deep particle. The step checks
//!   that bound with [`moved_beyond`] after the predictor and after
//!   the corrector, and if it ever fails it drops the active set for the rest
//!   of the step (everything is then computed, as with the active set off).
//!   (The design this follows argued from mobilisation: a particle freed
//!   this step had a mobile neighbour within r_e^n, so deep particles stay
//!   farther than r_e^L + skin from it. The mask is recomputed at the start
//!   of every step, after the freed particles have become mobile, so that
//!   case needs no margin; the margin serves the step's own motion.)
//!   Walls and dummies are read the same way: a wall's n and P by the
//!   pressure gradient of a mobile neighbour within r_e^n, its ghost distance
//!   and η within r_e^L; a dummy's n and P are 0 and stay 0.
//! - The top STATIC particle of each strip is the erosion clock's candidate
//!   and the place its rate is read: it needs its column results (the column
//!   analysis, not a pair loop) and its exposure, which with no mobile
//!   particle within r_e^n is "nothing above it in its strip" alone, also a
//!   column fact. So [`Deep::columns`] keeps it (and anything level with it);
//!   its pair work is skipped like any other deep particle's.
//!
//! Deterministic: a pure function of kinds and positions, sorted cell keys,
//! one boolean per particle in gather form, so independent of the thread count.

use rayon::prelude::*;

use super::column::Strips;
use super::MIN_LEN;
use crate::sim::kernel::min_image;
use crate::sim::neighbors::NeighborLists;
use crate::sim::params::SolverParams;
use crate::sim::particles::{compact, gather, renumber_indices, Kind};

/// R_a (m): the cell size of the deep test (module docs).
pub fn radius(params: &SolverParams) -> f64 {
    params.re_lap + params.re_n + params.skin
}

/// How far (m) a mobile particle may move from where the mask was computed
/// before a deep particle's skipped output could be read: half of what
/// separates R_a from r_e^n, the other half absorbing round-off in the cell
/// test and in the distances the stages compute.
pub fn margin(params: &SolverParams) -> f64 {
    0.5 * (radius(params) - params.re_n)
}

/// A periodic x axis: origin and period (m); None where x does not wrap.
pub type Period = Option<(f64, f64)>;

/// The cell of a coordinate; saturates far away (such particles are flagged
/// by the divergence checks anyway).
#[inline]
fn cell(v: f64, inv: f64) -> i64 {
    crate::sim::kernel::floor_i64(v * inv)
}

/// The active set of one step, as two masks over the particles.
#[derive(Clone, Debug, PartialEq)]
pub struct Deep {
    /// Fixed particles (wall, dummy, STATIC) with no mobile particle in their
    /// 3×3 block (module docs): no list of their own and no pair work this step.
    pub pairs: Vec<bool>,
    /// Those of them whose column results nobody reads either: STATIC and
    /// below their strip's top ([`keep_strip_tops`]).
    pub columns: Vec<bool>,
    /// How many are in `pairs`.
    pub count: usize,
    /// The column members (mobile and STATIC) `columns` does not skip, in no
    /// particular order (its readers take minima and scatter).
    pub wanted: Vec<u32>,
}

impl Deep {
    /// From the pair mask with its count, the column rule's candidates
    /// (STATIC, and below the strip top where tops are kept) and the wanted
    /// members; None when nothing is deep.
    fn assemble(pairs: Vec<bool>, count: usize, column_candidate: &[bool], wanted: Vec<u32>) -> Option<Self> {
        let columns = pairs.iter().zip(column_candidate).map(|(&d, &c)| d && c).collect();
        (count > 0).then_some(Deep { pairs, columns, count, wanted })
    }
}

/// `deep[i]`: particle i is fixed (not `Kind::Fluid`) and no mobile particle
/// lies in the 3×3 block of cells of size `radius` (m) around it (module
/// docs). With a period, the images x ± period of particles near either end
/// are tested too. If any mobile position is not finite (a diverged state),
/// nothing is deep.
pub fn deep_fixed(kind: &[Kind], x: &[f64], y: &[f64], radius: f64, period: Period) -> Vec<bool> {
    deep_fixed_of(kind, &mobile_indices(kind), x, y, radius, period)
}

/// [`deep_fixed`] given the mobile particles (ascending).
fn deep_fixed_of(kind: &[Kind], mobile: &[u32], x: &[f64], y: &[f64], radius: f64, period: Period) -> Vec<bool> {
    let inv = 1.0 / radius;
    let Some(near) = cells_near_mobile(mobile, x, y, inv) else { return vec![false; kind.len()] };
    let grid = CellSet::new(&near);
    let free = |i: usize| {
        !grid.contains(cell(x[i], inv), cell(y[i], inv)) && !near_across_ends(&grid, x[i], y[i], radius, period)
    };
    (0..kind.len()).into_par_iter().with_min_len(MIN_LEN).map(|i| kind[i] != Kind::Fluid && free(i)).collect()
}

/// The column rule's candidates: STATIC particles, below their strip's top
/// when `tops` are given ([`keep_strip_tops`]).
pub fn column_candidates(
    kind: &[Kind],
    x: &[f64],
    y: &[f64],
    tops: Option<&Strips<Option<(f64, usize)>>>,
) -> Vec<bool> {
    let mut candidate: Vec<bool> = kind.iter().map(|&k| k == Kind::Static).collect();
    if let Some(tops) = tops {
        keep_strip_tops(&mut candidate, x, y, tops);
    }
    candidate
}

/// [`deep_fixed`] and [`column_candidates`] as one [`Deep`], given the
/// mobile particles (ascending, [`mobile_indices`]); None when nothing is deep.
pub fn deep_set(
    kind: &[Kind],
    mobile: &[u32],
    x: &[f64],
    y: &[f64],
    radius: f64,
    period: Period,
    tops: Option<&Strips<Option<(f64, usize)>>>,
) -> Option<Deep> {
    let pairs = deep_fixed_of(kind, mobile, x, y, radius, period);
    let count = pairs.iter().filter(|&&d| d).count();
    let candidate = column_candidates(kind, x, y, tops);
    let member = |i: usize| matches!(kind[i], Kind::Fluid | Kind::Static);
    let wanted = (0..kind.len() as u32)
        .filter(|&i| member(i as usize) && !(pairs[i as usize] && candidate[i as usize]))
        .collect();
    Deep::assemble(pairs, count, &candidate, wanted)
}

/// What the deep test reads of the fixed particles, unchanged while they are
/// (kept by `sim::static_bed`): the fixed particles grouped by their cell of
/// size R_a, those near a periodic end, and the column rule's candidates.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FixedCells {
    radius: f64,
    period: Period,
    /// `kind != Fluid`, and how many.
    fixed: Vec<bool>,
    fixed_count: usize,
    column_candidate: Vec<bool>,
    /// STATIC particles that are no column candidates (strip tops).
    kept: Vec<u32>,
    /// The occupied cells, sorted; the fixed particles of `cells[k]` are
    /// `members[start[k]..start[k + 1]]`.
    cells: Vec<(i64, i64)>,
    start: Vec<u32>,
    members: Vec<u32>,
    /// Fixed particles within R_a of a periodic end (their images are tested).
    edge: Vec<u32>,
}

impl FixedCells {
    /// The cells of the fixed particles, from `earlier` where that is the
    /// cache of the same particles (and radius and period) before some
    /// changed kind, no fixed particle having moved: its members that are
    /// still fixed keep their order, and only the particles fixed since are
    /// sorted and merged in ((cell, index) is a total order, so these are
    /// the cells a sort of all gives), without sorting the whole bed again.
    pub fn new(
        earlier: Option<&FixedCells>,
        kind: &[Kind],
        x: &[f64],
        y: &[f64],
        radius: f64,
        period: Period,
        tops: Option<&Strips<Option<(f64, usize)>>>,
    ) -> Self {
        let inv = 1.0 / radius;
        let fixed: Vec<bool> = kind.iter().map(|&k| k != Kind::Fluid).collect();
        let key = |i: usize| ((cell(x[i], inv), cell(y[i], inv)), i as u32);
        let earlier = earlier.filter(|e| e.fixed.len() == kind.len() && e.radius == radius && e.period == period);
        let (cells, start, members) = match earlier {
            Some(e) => {
                let mut joined: Vec<_> = (0..kind.len()).filter(|&i| fixed[i] && !e.fixed[i]).map(key).collect();
                joined.sort_unstable();
                let kept = (0..e.cells.len())
                    .flat_map(|k| {
                        e.members[e.start[k] as usize..e.start[k + 1] as usize].iter().map(move |&i| (e.cells[k], i))
                    })
                    .filter(|&(_, i)| fixed[i as usize]);
                debug_assert!(kept.clone().all(|(c, i)| (c, i) == key(i as usize)), "moved since");
                grouped(crate::sim::slices::merged(kept, joined, |a, b| a < b), e.members.len())
            }
            None => {
                let mut keyed: Vec<_> =
                    (0..kind.len()).into_par_iter().with_min_len(MIN_LEN).filter(|&i| fixed[i]).map(key).collect();
                keyed.par_sort_unstable();
                let len = keyed.len();
                grouped(keyed.into_iter(), len)
            }
        };
        let edge = match period {
            Some((origin, length)) if length > 0.0 => (0..kind.len() as u32)
                .filter(|&i| {
                    let xi = x[i as usize];
                    fixed[i as usize] && (xi - origin < radius || origin + length - xi < radius)
                })
                .collect(),
            _ => Vec::new(),
        };
        let column_candidate = column_candidates(kind, x, y, tops);
        let kept = (0..kind.len() as u32)
            .filter(|&i| kind[i as usize] == Kind::Static && !column_candidate[i as usize])
            .collect();
        FixedCells {
            radius,
            period,
            fixed_count: members.len(),
            fixed,
            column_candidate,
            kept,
            cells,
            start,
            members,
            edge,
        }
    }

    /// The same facts after `count` mobile particles were appended.
    pub fn append_mobile(&mut self, count: usize) {
        // The appended are no fixed particles: no cell, no edge, not kept.
        self.fixed.resize(self.fixed.len() + count, false);
        self.column_candidate.resize(self.column_candidate.len() + count, false);
    }

    /// The same facts after `Particles::retain(keep)` removed only mobile
    /// particles (`renumber`: `particles::renumbering(keep)`): no cell, edge
    /// or kept entry goes, and each index is renumbered in place (the map
    /// is increasing, so the cells' members stay in index order).
    pub fn retain_mobile(&mut self, keep: &[bool], renumber: &[u32]) {
        compact(&mut self.fixed, keep);
        compact(&mut self.column_candidate, keep);
        for i in self.kept.iter_mut().chain(&mut self.members).chain(&mut self.edge) {
            *i = renumber[*i as usize];
        }
    }

    /// The same facts after `Particles::permute(order)` (new index k holds
    /// old particle `order[k]`; `renumber` is its inverse): nothing moved,
    /// so every cell keeps its particles, which are renumbered and put back
    /// in index order, as are the kept and edge lists.
    pub fn permute(&mut self, order: &[usize], renumber: &[u32]) {
        gather(&mut self.fixed, order);
        gather(&mut self.column_candidate, order);
        for list in [&mut self.kept, &mut self.edge] {
            renumber_indices(list, renumber);
            list.sort_unstable();
        }
        for k in 0..self.cells.len() {
            let members = &mut self.members[self.start[k] as usize..self.start[k + 1] as usize];
            for i in members.iter_mut() {
                *i = renumber[*i as usize];
            }
            members.sort_unstable();
        }
    }

    /// [`deep_set`] from the cached cells, given the mobile particles
    /// (ascending indices): the same masks, with work per mobile cell and a
    /// copy of the candidates instead of a cell test per fixed particle.
    pub fn deep(&self, mobile: &[u32], x: &[f64], y: &[f64]) -> Option<Deep> {
        let (radius, inv) = (self.radius, 1.0 / self.radius);
        let near = cells_near_mobile(mobile, x, y, inv)?;
        let mut pairs = self.fixed.clone();
        let mut count = self.fixed_count;
        // The column members kept: the mobile ones, the strip tops, and the
        // column candidates near the flow, found as they are cleared.
        let mut wanted: Vec<u32> = mobile.iter().chain(&self.kept).copied().collect();
        for c in &near {
            if let Ok(k) = self.cells.binary_search(c) {
                let members = &self.members[self.start[k] as usize..self.start[k + 1] as usize];
                for &i in members {
                    pairs[i as usize] = false;
                }
                wanted.extend(members.iter().filter(|&&i| self.column_candidate[i as usize]));
                count -= members.len();
            }
        }
        if !self.edge.is_empty() {
            let grid = CellSet::new(&near);
            for &i in &self.edge {
                let k = i as usize;
                if pairs[k] && near_across_ends(&grid, x[k], y[k], radius, self.period) {
                    pairs[k] = false;
                    count -= 1;
                    if self.column_candidate[k] {
                        wanted.push(i);
                    }
                }
            }
        }
        Deep::assemble(pairs, count, &self.column_candidate, wanted)
    }
}

/// Sorted (cell, index) keys as the occupied cells, each cell's first
/// member in `start` (one more entry at the end), and the members.
fn grouped(keyed: impl Iterator<Item = ((i64, i64), u32)>, len: usize) -> (Vec<(i64, i64)>, Vec<u32>, Vec<u32>) {
    let (mut cells, mut start, mut members) = (Vec::new(), Vec::new(), Vec::with_capacity(len));
    for (c, i) in keyed {
        if cells.last() != Some(&c) {
            cells.push(c);
            start.push(members.len() as u32);
        }
        members.push(i);
    }
    start.push(members.len() as u32);
    (cells, start, members)
}

/// The cells next to (or holding) a mobile particle, sorted and unique: the
/// occupied cells grown by one in each direction. None when a mobile
/// position is not finite.
fn cells_near_mobile(mobile: &[u32], x: &[f64], y: &[f64], inv: f64) -> Option<Vec<(i64, i64)>> {
    let at = |i: u32| (x[i as usize], y[i as usize]);
    if mobile.iter().any(|&i| !(at(i).0.is_finite() && at(i).1.is_finite())) {
        return None;
    }
    let mut cells: Vec<(i64, i64)> = mobile.iter().map(|&i| (cell(at(i).0, inv), cell(at(i).1, inv))).collect();
    // Particles are kept in cell order, so runs share a cell: fewer to mark or sort.
    cells.dedup();
    Some(grown_on_grid(&cells).unwrap_or_else(|| grown_by_sorting(cells)))
}

/// The cells grown by one in each direction, sorted and unique, marked on
/// a grid over their bounding box (sorting them cost as much as the rest
/// of the active set's test); None where that box is large (a stray
/// particle far away), or its edges overflow.
fn grown_on_grid(cells: &[(i64, i64)]) -> Option<Vec<(i64, i64)>> {
    let (&first, rest) = cells.split_first()?;
    let (lo, hi) = rest
        .iter()
        .fold((first, first), |(lo, hi), c| ((lo.0.min(c.0), lo.1.min(c.1)), (hi.0.max(c.0), hi.1.max(c.1))));
    // The box grown by one each side (None where an edge would overflow).
    let (x0, y0, x1, y1) = (lo.0.checked_sub(1)?, lo.1.checked_sub(1)?, hi.0.checked_add(1)?, hi.1.checked_add(1)?);
    let width = usize::try_from(i128::from(x1) - i128::from(x0) + 1).ok()?;
    let height = usize::try_from(i128::from(y1) - i128::from(y0) + 1).ok()?;
    if width.checked_mul(height)? > (1 << 22).max(64 * cells.len()) {
        return None;
    }
    // Column-major, so that reading it out gives (x, y) order.
    let mut marked = vec![false; width * height];
    for &(cx, cy) in cells {
        let (a, b) = ((cx - x0) as usize, (cy - y0) as usize);
        for column in a - 1..=a + 1 {
            marked[column * height + b - 1..=column * height + b + 1].fill(true);
        }
    }
    let at = |k: usize| (x0 + (k / height) as i64, y0 + (k % height) as i64);
    Some(marked.iter().enumerate().filter(|(_, &m)| m).map(|(k, _)| at(k)).collect())
}

/// [`grown_on_grid`] by sorting, for cells spread too far for a grid.
fn grown_by_sorting(mut cells: Vec<(i64, i64)>) -> Vec<(i64, i64)> {
    cells.par_sort_unstable();
    cells.dedup();
    let mut near: Vec<(i64, i64)> = cells
        .iter()
        .flat_map(|&(cx, cy)| {
            (-1i64..=1).flat_map(move |dx| (-1i64..=1).map(move |dy| (cx.saturating_add(dx), cy.saturating_add(dy))))
        })
        .collect();
    near.par_sort_unstable();
    near.dedup();
    near
}

/// As in the neighbour search: near an end of a periodic domain, the images
/// across it.
#[inline]
fn near_across_ends(grid: &CellSet, x: f64, y: f64, radius: f64, period: Period) -> bool {
    match period {
        Some((origin, length)) if length > 0.0 => {
            let inv = 1.0 / radius;
            let occupied_near = |px: f64, py: f64| grid.contains(cell(px, inv), cell(py, inv));
            (x - origin < radius && occupied_near(x + length, y))
                || (origin + length - x < radius && occupied_near(x - length, y))
        }
        _ => false,
    }
}

/// A set of cells: a bitmap over their bounding box where that is small
/// (a lookup per particle costs an index, not a binary search), else the
/// sorted list itself (a stray particle far away would make the box huge).
enum CellSet<'a> {
    Dense { x0: i64, y0: i64, width: i64, height: i64, bits: Vec<bool> },
    Sorted(&'a [(i64, i64)]),
}

impl<'a> CellSet<'a> {
    fn new(cells: &'a [(i64, i64)]) -> Self {
        let (Some(x0), Some(x1)) = (cells.iter().map(|c| c.0).min(), cells.iter().map(|c| c.0).max()) else {
            return CellSet::Sorted(cells);
        };
        let (y0, y1) = (cells.iter().map(|c| c.1).min().unwrap_or(0), cells.iter().map(|c| c.1).max().unwrap_or(0));
        let (width, height) = (x1.saturating_sub(x0).saturating_add(1), y1.saturating_sub(y0).saturating_add(1));
        if width.saturating_mul(height) > (1 << 22).max(64 * cells.len() as i64) {
            return CellSet::Sorted(cells);
        }
        let mut bits = vec![false; (width * height) as usize];
        for &(cx, cy) in cells {
            bits[((cy - y0) * width + (cx - x0)) as usize] = true;
        }
        CellSet::Dense { x0, y0, width, height, bits }
    }

    #[inline]
    fn contains(&self, cx: i64, cy: i64) -> bool {
        match self {
            CellSet::Dense { x0, y0, width, height, bits } => {
                let (dx, dy) = (cx.wrapping_sub(*x0), cy.wrapping_sub(*y0));
                (0..*width).contains(&dx) && (0..*height).contains(&dy) && bits[(dy * width + dx) as usize]
            }
            CellSet::Sorted(cells) => cells.binary_search(&(cx, cy)).is_ok(),
        }
    }
}

/// Clears `deep` for every STATIC particle at or above the top STATIC
/// particle of its strip (`tops`, from `bed::static_tops`). The mobilisation
/// reads the bed frame and stresses of a strip's top and may free it even
/// with no mobile particle near (a bare bed above yield, or an erosion clock
/// filled by flow far above); anything level with the top is "the top of its
/// column" to that rule. Every other STATIC particle has one above it, so it
/// can be freed only when exposed by a mobile neighbour within r_e^n, which a
/// deep particle does not have.
pub fn keep_strip_tops(deep: &mut [bool], x: &[f64], y: &[f64], tops: &Strips<Option<(f64, usize)>>) {
    deep.par_iter_mut().enumerate().with_min_len(MIN_LEN).for_each(|(i, d)| {
        if *d {
            let top = tops.get(tops.key(x[i])).copied().flatten();
            // A candidate is STATIC, so its strip has a top; otherwise keep it active.
            *d = top.is_some_and(|(top_y, _)| y[i] < top_y);
        }
    });
}

/// The mobile particles `mobile` (ascending indices) with their positions
/// (m) now: only they move within a step (the predictor, corrector, inflow
/// drive and periodic wrap touch kind Fluid alone), so this is all of r^n
/// that can change.
pub fn mobile_positions(mobile: &[u32], x: &[f64], y: &[f64], out: &mut Vec<(u32, f64, f64)>) {
    out.clear();
    out.extend(mobile.iter().map(|&i| (i, x[i as usize], y[i as usize])));
}

/// The pair mask of one position set: the deep particles (`deep`), and the
/// walls and STATIC particles with a list of their own none of whose
/// short-list partners is mobile. `lists` must be valid at the positions
/// the mask serves (ensured there: no particle has moved skin/2 since the
/// build). Then a mobile particle outside such a particle's short list was
/// at least r_short + skin from it at the build and is still at least
/// r_short ≥ r_e^n from it, so nothing such a particle computes from its
/// pairs (n, P, gc_e, limiter factors) is read by anyone, exactly as for a
/// deep particle (module docs); the bed band under the flow that the 3×3
/// cells keep active costs no pair work beyond the rows that touch it.
/// Returns how many are in the mask.
pub fn quiet(kind: &[Kind], lists: &NeighborLists, deep: &[bool], out: &mut Vec<bool>) -> usize {
    out.resize(kind.len(), false);
    out.par_iter_mut()
        .enumerate()
        .with_min_len(MIN_LEN)
        .map(|(i, q)| {
            *q = deep[i]
                || (matches!(kind[i], Kind::Wall | Kind::Static)
                    && lists.has_list(i)
                    && lists.short(i).iter().all(|&j| kind[j as usize] != Kind::Fluid));
            usize::from(*q)
        })
        .sum()
}

/// The mobile (`Kind::Fluid`) particles, ascending.
pub fn mobile_indices(kind: &[Kind]) -> Vec<u32> {
    (0..kind.len() as u32).filter(|&i| kind[i as usize] == Kind::Fluid).collect()
}

/// Whether a mobile particle moved farther than `limit` (m) from where
/// `start` ([`mobile_positions`]) saw it to (x, y), by the nearest image in
/// a periodic domain; a NaN position counts as infinitely far. Squared
/// distances: a `hypot` per mobile particle was most of this test's cost,
/// and which side of the limit a move falls changes no value of the step
/// (past it, the step drops the active set, which gives the same bits).
pub fn moved_beyond(start: &[(u32, f64, f64)], x: &[f64], y: &[f64], period: Period, limit: f64) -> bool {
    let length = period.map_or(0.0, |p| p.1);
    let limit2 = limit * limit;
    // Whole chunks without an early exit, so the test vectorises.
    start.par_chunks(4096).any(|chunk| {
        chunk.iter().fold(false, |far, &(i, x0, y0)| {
            let i = i as usize;
            let (dx, dy) = (min_image(x[i] - x0, length), y[i] - y0);
            far | !(dx * dx + dy * dy <= limit2)
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::testing::{lcg, uniform};

    /// The oracle: STATIC and no mobile particle within `r` (nearest image).
    fn within(kind: &[Kind], x: &[f64], y: &[f64], i: usize, r: f64, length: f64) -> bool {
        (0..kind.len()).any(|j| kind[j] == Kind::Fluid && min_image(x[j] - x[i], length).hypot(y[j] - y[i]) <= r)
    }

    /// A bed of `rows` STATIC rows under `flow` mobile rows, `cols` wide, on a
    /// lattice of spacing l0 offset so that it does not line up with the cells.
    fn bed(cols: usize, rows: usize, flow: usize, l0: f64) -> (Vec<Kind>, Vec<f64>, Vec<f64>) {
        let (mut k, mut x, mut y) = (vec![], vec![], vec![]);
        for r in 0..rows + flow {
            for c in 0..cols {
                k.push(if r < rows { Kind::Static } else { Kind::Fluid });
                x.push(-0.37 * l0 + (c as f64 + 0.5) * l0);
                y.push(-0.73 * l0 + (r as f64 + 0.5) * l0);
            }
        }
        (k, x, y)
    }

    /// Quiet: deep, or a wall or STATIC particle with a list and no mobile
    /// particle within the short list's radius r_short + skin, by the
    /// distance oracle; and with the particles moved up to skin/2 (the lists
    /// still valid), none of them has a mobile particle within r_short.
    #[test]
    fn quiet_particles_are_the_deep_and_those_no_mobile_particle_is_within_the_short_radius_plus_skin_of() {
        let (l0, re_l, re_n, skin) = (0.01, 0.04, 0.021, 0.004);
        let (mut k, mut x, mut y) = bed(30, 20, 4, l0);
        k[0] = Kind::Wall;
        k[1] = Kind::Dummy;
        let deep = deep_fixed(&k, &x, &y, re_l + re_n + skin, None);
        let mut lists = NeighborLists::new(re_l, re_n, skin);
        lists.build_with(crate::sim::neighbors::SearchMethod::Cells, &k, &x, &y, Some(&deep));
        let mut quiet_mask = vec![];
        let count = quiet(&k, &lists, &deep, &mut quiet_mask);
        assert_eq!(count, quiet_mask.iter().filter(|&&q| q).count());
        let near = |x: &[f64], y: &[f64], i: usize, r: f64| {
            (0..k.len()).any(|j| k[j] == Kind::Fluid && (x[j] - x[i]).hypot(y[j] - y[i]) < r)
        };
        let mut band = 0;
        for i in 0..k.len() {
            let want = deep[i] || (matches!(k[i], Kind::Wall | Kind::Static) && !near(&x, &y, i, re_n + skin));
            assert_eq!(quiet_mask[i], want, "particle {i} ({:?} at y = {})", k[i], y[i]);
            band += usize::from(quiet_mask[i] && !deep[i]);
        }
        assert!(band >= 60, "not vacuous: {band} quiet particles in the band the cells keep active");
        // The mobile particles move by just under skin/2, toward the bed.
        for i in (0..k.len()).filter(|&i| k[i] == Kind::Fluid) {
            (x[i], y[i]) = (x[i] + 0.3 * skin, y[i] - 0.39 * skin);
        }
        assert!(!lists.ensure(crate::sim::neighbors::SearchMethod::Cells, &k, &x, &y, Some(&deep)), "still valid");
        for i in (0..k.len()).filter(|&i| quiet_mask[i]) {
            assert!(!near(&x, &y, i, re_n), "quiet particle {i} has a mobile particle within r_e^n");
        }
    }

    #[test]
    fn deep_particles_have_no_mobile_particle_within_the_radius_and_the_test_is_tight_to_two_cells() {
        let l0 = 0.01;
        let r = 6.5 * l0;
        let (mut k, x, y) = bed(30, 40, 6, l0);
        // Walls and dummies far from the flow are deep like the bed.
        k[0] = Kind::Wall;
        k[1] = Kind::Dummy;
        let deep = deep_fixed(&k, &x, &y, r, None);
        let top_bed = y[39 * 30];
        let mut count = 0;
        for i in 0..k.len() {
            if deep[i] {
                count += 1;
                assert_ne!(k[i], Kind::Fluid);
                assert!(!within(&k, &x, &y, i, r, 0.0), "deep particle {i} has a mobile particle within R_a");
            } else if k[i] != Kind::Fluid {
                // Conservative, but by at most the 3×3 block: a mobile particle within 2 cells.
                assert!(
                    within(&k, &x, &y, i, 2.0 * r * 2f64.sqrt(), 0.0),
                    "particle {i} at depth {} is active for nothing",
                    top_bed - y[i]
                );
            }
        }
        assert!(count > 20 * 30, "{count} deep particles");
        assert!(deep[0] && deep[1], "the wall and the dummy at the bottom are deep");
    }

    #[test]
    fn the_mask_depends_on_positions_not_on_the_order_or_the_thread_count() {
        let l0 = 0.01;
        let (k, x, y) = bed(25, 30, 5, l0);
        let a = deep_fixed(&k, &x, &y, 6.5 * l0, None);
        let idx: Vec<usize> = (0..k.len()).rev().collect();
        let (kr, xr, yr): (Vec<Kind>, Vec<f64>, Vec<f64>) = (
            idx.iter().map(|&i| k[i]).collect(),
            idx.iter().map(|&i| x[i]).collect(),
            idx.iter().map(|&i| y[i]).collect(),
        );
        let b = deep_fixed(&kr, &xr, &yr, 6.5 * l0, None);
        for (m, &i) in idx.iter().enumerate() {
            assert_eq!(a[i], b[m]);
        }
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        assert_eq!(one.install(|| deep_fixed(&k, &x, &y, 6.5 * l0, None)), a);
    }

    #[test]
    fn a_periodic_domain_sees_mobile_particles_across_its_ends() {
        let l0 = 0.01;
        let r = 6.5 * l0;
        // A deep bed 40 l0 long; one mobile particle just inside the right end,
        // at the bed's height: its images make the left end's bed active.
        let (mut k, mut x, mut y) = bed(40, 30, 0, l0);
        let length = 40.0 * l0;
        let origin = -0.37 * l0;
        k.push(Kind::Fluid);
        x.push(origin + length - 0.2 * l0);
        y.push(15.0 * l0);
        let open = deep_fixed(&k, &x, &y, r, None);
        let wrapped = deep_fixed(&k, &x, &y, r, Some((origin, length)));
        let mut changed = 0;
        for i in 0..k.len() {
            if wrapped[i] {
                assert!(open[i]);
                assert!(!within(&k, &x, &y, i, r, length), "{i}");
            }
            changed += (open[i] && !wrapped[i]) as usize;
        }
        assert!(changed > 0, "the images across the ends count");
        // Some of the newly active ones are at the left end, only near by the image.
        assert!((0..k.len()).any(|i| open[i] && !wrapped[i] && x[i] < origin + 0.5 * length));
    }

    #[test]
    fn a_diverged_mobile_particle_turns_the_active_set_off() {
        let l0 = 0.01;
        let (k, mut x, y) = bed(10, 20, 1, l0);
        assert!(deep_fixed(&k, &x, &y, 6.5 * l0, None).iter().any(|&d| d));
        let last = x.len() - 1;
        let cells = FixedCells::new(None, &k, &x, &y, 6.5 * l0, None, None);
        assert!(cells.deep(&mobile_indices(&k), &x, &y).is_some());
        x[last] = f64::NAN;
        assert!(deep_fixed(&k, &x, &y, 6.5 * l0, None).iter().all(|&d| !d));
        assert!(cells.deep(&mobile_indices(&k), &x, &y).is_none());
    }

    /// The cached form gives the masks of `deep_set` bit for bit, on a
    /// ragged bed with mobile particles scattered over it and near the ends
    /// of a periodic domain, with and without tops.
    #[test]
    fn the_cached_deep_test_gives_the_same_masks() {
        let l0 = 0.01;
        let (mut k, mut x, mut y) = bed(60, 40, 0, l0);
        // A ragged top: some columns lose their upper rows; a wall row.
        for (i, k) in k.iter_mut().enumerate() {
            let (c, r) = (i % 60, i / 60);
            if r >= 34 + (c * 7) % 6 {
                *k = Kind::Dummy;
            }
            if r == 0 {
                *k = Kind::Wall;
            }
        }
        let mut next = uniform(7u64);
        for _ in 0..8 {
            k.push(Kind::Fluid);
            x.push(next() * 0.6);
            y.push(0.36 + next() * 0.1);
        }
        let tops = super::super::bed::static_tops(&k, &x, &y, l0);
        let mobile = mobile_indices(&k);
        for period in [None, Some((0.0, 0.6))] {
            for with_tops in [false, true] {
                let r = 6.5 * l0;
                let tops = with_tops.then_some(&tops);
                let want = deep_set(&k, &mobile, &x, &y, r, period, tops).expect("some are deep");
                let cells = FixedCells::new(None, &k, &x, &y, r, period, tops);
                let mut got = cells.deep(&mobile, &x, &y).expect("some are deep");
                got.wanted.sort_unstable(); // in no particular order
                assert!(want.pairs.contains(&false) && want.columns.contains(&false));
                assert_eq!(want.count, want.pairs.iter().filter(|&&d| d).count());
                assert!(got == want, "period {period:?}, tops {with_tops}");
            }
        }
    }

    #[test]
    fn strip_tops_skip_the_pair_work_and_keep_their_column_results() {
        let l0 = 0.01;
        // No mobile particle at all: every STATIC particle is deep, but the
        // top row keeps its column results.
        let (k, x, y) = bed(8, 12, 0, l0);
        let tops = super::super::bed::static_tops(&k, &x, &y, l0);
        let deep = deep_set(&k, &[], &x, &y, 6.5 * l0, None, Some(&tops)).expect("all deep");
        assert!(deep.pairs.iter().all(|&d| d));
        assert_eq!(deep.count, 8 * 12);
        for (i, &d) in deep.columns.iter().enumerate() {
            assert_eq!(d, i < 11 * 8, "{i}");
        }
        // Without tops (no mobilisation), the column mask is the pair mask.
        assert!(deep_set(&k, &[], &x, &y, 6.5 * l0, None, None).is_some_and(|d| d.columns == d.pairs));
    }

    /// The grid gives the sort's cells, and leaves far-spread or
    /// overflowing cells to the sort.
    #[test]
    fn growing_cells_on_a_grid_is_growing_them_by_sorting() {
        let mut s = 11u64;
        let mut rnd = move |n: i64| {
            s = lcg(s);
            ((s >> 33) % n as u64) as i64
        };
        for (count, spread) in [(1, 1), (5, 3), (200, 40), (3000, 400), (50, 2)] {
            let mut cells: Vec<(i64, i64)> = (0..count).map(|_| (rnd(spread) - 7, rnd(spread / 2 + 1) - 3)).collect();
            cells.dedup();
            assert_eq!(grown_on_grid(&cells), Some(grown_by_sorting(cells.clone())), "{count} cells over {spread}");
        }
        let stray = vec![(0, 0), (1 << 40, 5)];
        assert_eq!(grown_on_grid(&stray), None);
        assert_eq!(grown_by_sorting(stray).len(), 18);
        for edge in [vec![(i64::MAX, 0)], vec![(0, i64::MIN)], vec![(i64::MIN, 0), (i64::MIN + 1, 0)]] {
            assert_eq!(grown_on_grid(&edge), None, "{edge:?}");
        }
        assert_eq!(grown_on_grid(&[]), None);
    }

    #[test]
    fn a_move_beyond_the_limit_is_found_by_the_nearest_image() {
        let k = [Kind::Fluid, Kind::Static, Kind::Fluid, Kind::Wall];
        let x0 = [0.0, 0.0, 0.99, 0.0];
        let y0 = [0.0; 4];
        let x = [0.003, 5.0, 0.005, 7.0];
        let y = [0.004, 0.0, 0.0, 0.0];
        let mut start = Vec::new();
        mobile_positions(&mobile_indices(&k), &x0, &y0, &mut start);
        assert_eq!(start, [(0, 0.0, 0.0), (2, 0.99, 0.0)], "the mobile ones only");
        // Not periodic: particle 2 moved 0.985 m; periodic with length 1: 0.015 m.
        assert!(moved_beyond(&start, &x, &y, None, 0.98) && !moved_beyond(&start, &x, &y, None, 0.99));
        let period = Some((0.0, 1.0));
        assert!(moved_beyond(&start, &x, &y, period, 0.0149) && !moved_beyond(&start, &x, &y, period, 0.0151));
        // Particle 0 moved 0.625 m exactly (3-4-5, binary fractions): at the limit is not beyond it.
        let (far_x, far_y) = ([0.375, 5.0, 0.99, 7.0], [0.5, 0.0, 0.0, 0.0]);
        assert!(!moved_beyond(&start, &far_x, &far_y, None, 0.625));
        assert!(moved_beyond(&start, &far_x, &far_y, None, 0.624));
        let xn = [f64::NAN, 0.0, 0.99, 0.0];
        assert!(moved_beyond(&start, &xn, &y, None, f64::MAX));
    }
}
