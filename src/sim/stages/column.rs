//! Column analysis (MODEL.md §4.5): for every fluid particle, the free
//! surface above it, the grain overburden P_e and the driving shear stress
//! τ_drive of the column of particles above it.
//!
//! Strips of width b = l0 along the strip axis (x in a vertical frame, the
//! slope direction in a slope-aligned frame). In each strip the fluid
//! particles are sorted by height, and running sums from the top give, at
//! particle j, `above_j = Σ_{k above j} q_k + ½ q_j` for q = c (overburden)
//! and q = ρ_m (weight). Each particle stands for a thickness l0²/b.
//!
//! Smoothing (MODEL.md §4.5, revised): a particle's sums are the average of
//! its own strip's value and the values of the strips within ±2 b at its
//! height, weighted 1/3, 2/3, 1, 2/3, 1/3; a strip's profile between its
//! particles is linear in height, so a linearly varying layer is reproduced
//! exactly. Cost O(N log N) (one sort per strip); the result depends only on
//! positions and values, not on the particle order (ties sort by index).

use rayon::prelude::*;

use super::MIN_LEN;
use crate::sim::geometry::BedProfile;
use crate::sim::kernel::floor_i64;
use crate::sim::slices::{set_len, stretches_mut};

/// Inputs of the column analysis for one step.
#[derive(Clone, Copy, Debug)]
pub struct ColumnInput<'a> {
    /// Coordinate along the strip axis (m): x, or the along-slope coordinate.
    pub along: &'a [f64],
    /// Height across the strips (m): z, or the bed-normal coordinate.
    pub height: &'a [f64],
    /// Particles that take part (fluid: mobile and static).
    pub member: &'a [bool],
    /// Concentration of each particle.
    pub c: &'a [f64],
    /// Mixture density of each particle (kg/m³).
    pub rho_m: &'a [f64],
    /// Particle spacing l0 (m); the strip width is l0.
    pub l0: f64,
    /// Half-width of the smoothing, in strips (0: none; MODEL.md: 2).
    pub smoothing: usize,
    /// Members whose own results nobody reads (the active set's deep
    /// particles): they still count in every sum and strip profile, but get
    /// zeros instead of their smoothed sums.
    pub skip: Option<&'a [bool]>,
    /// With `skip`: the members it does not skip (any order, each once),
    /// when the caller has them listed; the lowest wanted height of each
    /// strip then comes from them instead of a pass over every particle.
    pub wanted: Option<&'a [u32]>,
}

impl<'a> ColumnInput<'a> {
    /// Every member's results wanted (no `skip`, no `wanted` list).
    pub fn new(
        along: &'a [f64],
        height: &'a [f64],
        member: &'a [bool],
        c: &'a [f64],
        rho_m: &'a [f64],
        l0: f64,
        smoothing: usize,
    ) -> Self {
        ColumnInput { along, height, member, c, rho_m, l0, smoothing, skip: None, wanted: None }
    }
}

/// Per-particle results, indexed like the input (non-members get zeros).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Columns {
    /// Σ_{above} c + ½ c_i, smoothed (dimensionless count of particle volumes).
    pub c_above: Vec<f64>,
    /// Σ_{above} ρ_m + ½ ρ_m,i, smoothed (kg/m³ × particles).
    pub rho_above: Vec<f64>,
    /// Free-surface height above the particle's strip: top particle + l0/2 (m), smoothed.
    pub surface: Vec<f64>,
}

impl Columns {
    /// Grain overburden P_e (Pa) = (σ − ρ) k_n (l0²/b) c_above, with
    /// k_n = g cos²θ (vertical strips) or g cosθ (slope-aligned strips).
    pub fn overburden(&self, i: usize, sigma_minus_rho: f64, k_n: f64, l0: f64) -> f64 {
        sigma_minus_rho * k_n * l0 * self.c_above[i]
    }

    /// Driving shear τ_drive (Pa) = k_t (l0²/b) ρ_above, with k_t = g sinθ cosθ
    /// (vertical strips) or g sinθ (slope-aligned strips).
    pub fn driving_stress(&self, i: usize, k_t: f64, l0: f64) -> f64 {
        k_t * l0 * self.rho_above[i]
    }
}

/// The column analysis' gravity factors at one particle (MODEL.md §4.5),
/// for a bed at angle β (rad, descending toward +x) in a frame whose gravity
/// is `gravity`: the strips run along the frame's y axis, so the normal
/// depth is the strip depth × cos β. With the bed normal n̂ = (sin β, cos β)
/// and tangent t̂ = (cos β, −sin β): k_n = −(g·n̂) cos β, k_t = (g·t̂) cos β.
/// In a vertical frame (β = θ) these are g cos²θ and g sinθ cosθ; in a
/// slope-aligned frame (β = 0) g cosθ and g sinθ, exactly −g_y and g_x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlopeFactors {
    pub normal: [f64; 2],
    /// Normal-stress factor (m/s²) for P_e.
    pub k_n: f64,
    /// Shear-stress factor (m/s²) for τ_drive.
    pub k_t: f64,
}

impl SlopeFactors {
    pub fn new(gravity: [f64; 2], beta: f64) -> Self {
        Self::from_normal(gravity, [beta.sin(), beta.cos()])
    }

    /// The same from the bed normal (sin β, cos β).
    pub fn from_normal(gravity: [f64; 2], normal: [f64; 2]) -> Self {
        let [s, c] = normal;
        let k_n = -(gravity[0] * s + gravity[1] * c) * c;
        let k_t = (gravity[0] * c - gravity[1] * s) * c;
        SlopeFactors { normal, k_n, k_t }
    }
}

/// Dense per-strip storage for strips ⌊x/l0⌋ from `first` on: strip
/// lookups in the per-step loops cost an index, not a tree search.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Strips<T> {
    first: i64,
    l0: f64,
    values: Vec<T>,
}

impl<T: Clone> Strips<T> {
    /// Strips covering every finite x in `xs` where `include` holds, all set
    /// to `init`. A range of more than 2²⁴ strips (only a diverging step
    /// spreads particles that far) gives no strips at all, so lookups miss
    /// instead of allocating without bound; the divergence check then reports it.
    pub fn covering(xs: &[f64], include: impl Fn(usize) -> bool, l0: f64, init: T) -> Self {
        let (mut lo, mut hi) = (i64::MAX, i64::MIN);
        for (i, &x) in xs.iter().enumerate() {
            if include(i) && x.is_finite() {
                let k = floor_i64(x / l0);
                lo = lo.min(k);
                hi = hi.max(k);
            }
        }
        let len = if lo <= hi && hi.saturating_sub(lo) < 1 << 24 { (hi - lo + 1) as usize } else { 0 };
        Strips { first: if len > 0 { lo } else { 0 }, l0, values: vec![init; len] }
    }

    /// The strip index of `x`.
    pub fn key(&self, x: f64) -> i64 {
        floor_i64(x / self.l0)
    }

    fn slot(&self, key: i64) -> Option<usize> {
        let k = key.checked_sub(self.first)?;
        (k >= 0 && (k as usize) < self.values.len()).then_some(k as usize)
    }

    pub fn get(&self, key: i64) -> Option<&T> {
        self.slot(key).map(|k| &self.values[k])
    }

    pub fn get_mut(&mut self, key: i64) -> Option<&mut T> {
        self.slot(key).map(|k| &mut self.values[k])
    }

    /// The same strips with values `f(value)`.
    pub fn map<U>(&self, f: impl Fn(&T) -> U) -> Strips<U> {
        Strips { first: self.first, l0: self.l0, values: self.values.iter().map(f).collect() }
    }

    /// (strip index, value) in ascending strip order.
    pub fn iter(&self) -> impl Iterator<Item = (i64, &T)> {
        self.values.iter().enumerate().map(|(k, v)| (self.first + k as i64, v))
    }

    /// Every strip's value, in ascending strip order.
    pub fn values_mut(&mut self) -> impl Iterator<Item = &mut T> {
        self.values.iter_mut()
    }
}

/// The frame the strips live in: its gravity (m/s²), its own slope (rad; 0
/// for a vertical frame) and the beds below the particles.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    pub gravity: [f64; 2],
    pub slope: f64,
    pub bed: &'a BedProfile,
}

/// Per-particle outputs of [`local_stresses`].
pub struct LocalStresses<'a> {
    /// Full bed angle θ_i = frame slope + β_i (rad).
    pub theta: &'a mut [f64],
    /// Bed normal (sin β_i, cos β_i) in frame coordinates.
    pub normal: &'a mut [[f64; 2]],
    /// Grain overburden P_e (Pa) and driving shear τ_drive (Pa).
    pub pe: &'a mut [f64],
    pub tau_drive: &'a mut [f64],
}

/// The local slope and column stresses of every member (MODEL.md §4.5):
/// β_i is the angle of the bed segment vertically below the particle
/// (in frame coordinates), and P_e, τ_drive follow from the strip sums
/// with [`SlopeFactors`]. Non-members get the frame's slope and zeros.
/// `sigma_minus_rho` is σ − ρ (kg/m³). Particles in `skip` (the active set's
/// deep particles, still members of the strips above) keep their outputs;
/// with `skip` and `input.wanted`, so do non-members.
pub fn local_stresses(
    cols: &Columns,
    input: &ColumnInput,
    frame: &Frame,
    sigma_minus_rho: f64,
    skip: Option<&[bool]>,
    scratch: &mut ColumnScratch,
    out: LocalStresses,
) {
    let (x, y, member, l0) = (input.along, input.height, input.member, input.l0);
    let value = |i: usize| {
        if !member[i] {
            return (frame.slope, [0.0, 1.0], 0.0, 0.0);
        }
        let bed = frame.bed.below(x[i], y[i]);
        let f = SlopeFactors::from_normal(frame.gravity, bed.normal);
        (
            frame.slope + bed.angle,
            f.normal,
            cols.overburden(i, sigma_minus_rho, f.k_n, l0),
            cols.driving_stress(i, f.k_t, l0),
        )
    };
    // With the skipped members' complement listed, only those are visited
    // (non-members are not read by anyone and keep what they hold).
    if let (Some(_), Some(wanted)) = (skip, input.wanted) {
        let values = &mut scratch.stresses;
        values.clear();
        values.par_extend(wanted.par_iter().with_min_len(MIN_LEN).map(|&i| value(i as usize)));
        for (&i, &v) in wanted.iter().zip(values.iter()) {
            let i = i as usize;
            (out.theta[i], out.normal[i], out.pe[i], out.tau_drive[i]) = v;
        }
        return;
    }
    (out.theta, out.normal, out.pe, out.tau_drive).into_par_iter().enumerate().with_min_len(MIN_LEN).for_each(
        |(i, (theta, normal, pe, tau))| {
            if !skip.is_some_and(|s| s[i]) {
                (*theta, *normal, *pe, *tau) = value(i);
            }
        },
    );
}

/// A node of a strip profile: a particle's height, its running sums and its own values.
#[derive(Clone, Copy, Debug, Default)]
struct Node {
    z: f64,
    c_above: f64,
    rho_above: f64,
    c: f64,
    rho_m: f64,
    index: usize,
}

/// One strip's profile, ascending height: its nodes are a range of the
/// step's node arena (one allocation for all strips, not one each).
struct Strip<'a> {
    key: i64,
    /// Where `nodes` starts in the arena (and in the smoothed values).
    first: usize,
    nodes: &'a [Node],
    top: f64,
}

impl Strip<'_> {
    /// Running sums at height `z`: linear between nodes, zero at the surface
    /// (top + l0/2) and above it, and growing below the lowest node at the
    /// lowest particle's rate (one particle per l0 of height).
    fn at(&self, z: f64, l0: f64, cursor: &mut usize) -> (f64, f64) {
        let n = self.nodes;
        let surface = self.top + 0.5 * l0;
        if z >= surface {
            return (0.0, 0.0);
        }
        let last = n[n.len() - 1];
        if z >= last.z {
            let s = (surface - z) / (surface - last.z);
            return (last.c_above * s, last.rho_above * s);
        }
        let first = n[0];
        if z <= first.z {
            let extra = (first.z - z) / l0;
            return (first.c_above + extra * first.c, first.rho_above + extra * first.rho_m);
        }
        // Callers ask at ascending heights: advance the cursor to the first
        // node above z (the same index a binary search would find).
        while *cursor < n.len() && n[*cursor].z <= z {
            *cursor += 1;
        }
        while *cursor > 0 && n[*cursor - 1].z > z {
            *cursor -= 1;
        }
        let k = *cursor;
        let (lo, hi) = (n[k - 1], n[k]);
        let s = (z - lo.z) / (hi.z - lo.z);
        (lo.c_above + s * (hi.c_above - lo.c_above), lo.rho_above + s * (hi.rho_above - lo.rho_above))
    }
}

/// A member's place in the column order: (strip ⌊along/l0⌋, height, index).
pub type SortKey = (i64, f64, usize);

fn key_order(a: &SortKey, b: &SortKey) -> std::cmp::Ordering {
    a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2))
}

/// The sort keys of the particles where `include` holds, in column order
/// (strip, then height, then index: a total order, so any two sorted parts
/// merge into exactly the order of sorting the whole).
pub fn sort_members(along: &[f64], height: &[f64], include: impl Fn(usize) -> bool + Sync, l0: f64) -> Vec<SortKey> {
    let idx: Vec<u32> =
        (0..along.len()).into_par_iter().with_min_len(MIN_LEN).filter(|&i| include(i)).map(|i| i as u32).collect();
    sort_listed(along, height, &idx, l0)
}

/// [`sort_members`] of the particles `idx` (any order): the same keys in
/// the same total order, without a pass over the rest.
pub fn sort_listed(along: &[f64], height: &[f64], idx: &[u32], l0: f64) -> Vec<SortKey> {
    let mut order: Vec<SortKey> = idx.iter().map(|&i| sort_key(along, height, i as usize, l0)).collect();
    order.par_sort_unstable_by(key_order);
    order
}

/// [`sort_members`] from an earlier sort of it, `earlier`: its particles
/// for which `still` holds have not moved since, and `joined` (ascending)
/// are the particles that hold `include` now but were not sorted then. The
/// same keys in the same total order, from one merge: after a bed
/// transition a handful of particles join or leave the 80 000 of a bed,
/// and sorting them all again was most of a refresh of its cache.
pub fn sort_members_after(
    earlier: &[SortKey],
    still: impl Fn(usize) -> bool,
    joined: &[u32],
    along: &[f64],
    height: &[f64],
    l0: f64,
) -> Vec<SortKey> {
    debug_assert!(earlier.iter().all(|k| !still(k.2) || *k == sort_key(along, height, k.2, l0)), "moved since");
    let joined = sort_listed(along, height, joined, l0);
    let kept = earlier.iter().copied().filter(|k| still(k.2));
    crate::sim::slices::merged(kept, joined, |a, b| key_order(a, b).is_lt()).collect()
}

fn sort_key(along: &[f64], height: &[f64], i: usize, l0: f64) -> SortKey {
    (floor_i64(along[i] / l0), height[i], i)
}

/// [`sort_listed`] of the particles of `order` (an earlier order of them),
/// at their positions now, in place. Particles move a small part of l0 in
/// a step, so the old order is nearly the new one and an insertion sort
/// ends in about one pass; past a budget of moves it hands over to the full
/// sort. Keys are a total order, so the result is `sort_listed`'s exactly.
pub fn resort(along: &[f64], height: &[f64], order: &mut [SortKey], l0: f64) {
    for key in order.iter_mut() {
        *key = sort_key(along, height, key.2, l0);
    }
    let budget = 8 * order.len() + 64;
    if !insertion_sort_within(order, budget) {
        order.par_sort_unstable_by(key_order);
    }
}

/// Insertion sort by [`key_order`] that gives up (false; `v` is then still
/// a permutation of itself) once it has moved `budget` elements.
fn insertion_sort_within(v: &mut [SortKey], mut budget: usize) -> bool {
    for k in 1..v.len() {
        let mut j = k;
        while j > 0 && key_order(&v[j - 1], &v[j]).is_gt() {
            if budget == 0 {
                return false;
            }
            budget -= 1;
            v.swap(j - 1, j);
            j -= 1;
        }
    }
    true
}

/// Whether `keys` hold exactly the particles `idx` (distinct indices below
/// `marks.len()`), with `marks` all false before and after.
pub fn same_particles(keys: &[SortKey], idx: &[u32], marks: &mut [bool]) -> bool {
    if keys.len() != idx.len() || idx.iter().any(|&i| i as usize >= marks.len()) {
        return false;
    }
    for &i in idx {
        marks[i as usize] = true;
    }
    let same = keys.iter().all(|&(_, _, i)| marks.get(i).copied().unwrap_or(false));
    for &i in idx {
        marks[i as usize] = false;
    }
    same
}

/// The members in column order as two sorted parts (the cached bed's keys
/// and the step's mobile keys) read as one: the order of sorting them
/// together (keys are a total order), without copying the whole bed every step.
#[derive(Clone, Copy, Debug)]
pub struct Merged<'a> {
    pub a: &'a [SortKey],
    /// `a`'s strips as [`strip_runs`] gives them, when cached.
    pub a_runs: Option<&'a [StripRun]>,
    pub b: &'a [SortKey],
}

/// A strip's run of a sorted list: (strip key, start, end).
pub type StripRun = (i64, usize, usize);

/// The strip runs of a list in column order, ascending.
pub fn strip_runs(order: &[SortKey]) -> Vec<StripRun> {
    let mut runs = Vec::new();
    let mut start = 0;
    while start < order.len() {
        let end = run_end(order, start);
        runs.push((order[start].0, start, end));
        start = end;
    }
    runs
}

/// One strip's members: `a[a.0..a.1]` and `b[b.0..b.1]`.
#[derive(Clone, Copy, Debug)]
struct Run {
    key: i64,
    a: (usize, usize),
    b: (usize, usize),
}

impl Run {
    /// How many members the strip has.
    fn len(&self) -> usize {
        (self.a.1 - self.a.0) + (self.b.1 - self.b.0)
    }
}

impl<'a> Merged<'a> {
    /// One sorted list.
    pub fn one(order: &'a [SortKey]) -> Self {
        Merged { a: order, a_runs: None, b: &[] }
    }

    /// The strips in ascending key order.
    fn runs(&self) -> Vec<Run> {
        let computed;
        let a_runs = match self.a_runs {
            Some(r) => r,
            None => {
                computed = strip_runs(self.a);
                &computed
            }
        };
        let b = self.b;
        let (mut k, mut j) = (0, 0);
        let mut runs = Vec::with_capacity(a_runs.len());
        while k < a_runs.len() || j < b.len() {
            let key = match (a_runs.get(k), b.get(j)) {
                (Some(x), Some(y)) => x.0.min(y.0),
                (Some(x), None) => x.0,
                (None, Some(y)) => y.0,
                (None, None) => break,
            };
            // Where `a` stands: the start of its next run, or its end.
            let at = a_runs.get(k).map_or(self.a.len(), |r| r.1);
            let a = match a_runs.get(k) {
                Some(&(ka, s, e)) if ka == key => {
                    k += 1;
                    (s, e)
                }
                _ => (at, at),
            };
            let end_b = if b.get(j).is_some_and(|e| e.0 == key) { run_end(b, j) } else { j };
            runs.push(Run { key, a, b: (j, end_b) });
            j = end_b;
        }
        runs
    }

    /// A strip's members, ascending (`up`) or descending in column order.
    fn members(&self, run: Run, up: bool) -> impl Iterator<Item = &'a SortKey> {
        let (mut a, mut b) = (&self.a[run.a.0..run.a.1], &self.b[run.b.0..run.b.1]);
        std::iter::from_fn(move || {
            let take_a = match (up, a.first(), b.first(), a.last(), b.last()) {
                (true, Some(x), Some(y), ..) => key_order(x, y).is_le(),
                (false, .., Some(x), Some(y)) => key_order(x, y).is_gt(),
                _ => !a.is_empty(),
            };
            let side = if take_a { &mut a } else { &mut b };
            let (item, rest) = if up { side.split_first()? } else { side.split_last()? };
            *side = rest;
            Some(item)
        })
    }
}

/// Per strip range of `order`: the lowest height of a member whose own
/// results are wanted (∞ if none). Without skips that is the strip's first
/// member; with them, one pass over the particles in index order (a deep
/// bed sits at the bottom of its strips, so scanning strips from the
/// bottom would walk through all of it).
fn lowest_wanted(input: &ColumnInput, order: &Merged, ranges: &[Run]) -> Vec<f64> {
    let lowest = |run: Run| order.members(run, true).next().map_or(f64::INFINITY, |e| e.1);
    let Some(skip) = input.skip else {
        return ranges.iter().map(|&run| lowest(run)).collect();
    };
    let wanted = |low: &mut [f64], first: i64| {
        let mut lower = |i: usize| {
            let k = (floor_i64(input.along[i] / input.l0) - first) as usize;
            low[k] = low[k].min(input.height[i]);
        };
        match input.wanted {
            Some(list) => list.iter().for_each(|&i| lower(i as usize)),
            None => (0..input.along.len()).filter(|&i| input.member[i] && !skip[i]).for_each(lower),
        }
    };
    let (Some(first), Some(last)) = (ranges.first(), ranges.last()) else {
        return Vec::new();
    };
    let span = last.key.saturating_sub(first.key);
    if !(0..1 << 24).contains(&span) {
        return ranges
            .iter()
            .map(|&run| order.members(run, true).find(|e| !skip[e.2]).map_or(f64::INFINITY, |e| e.1))
            .collect();
    }
    let mut low = vec![f64::INFINITY; span as usize + 1];
    wanted(&mut low, first.key);
    ranges.iter().map(|run| low[(run.key - first.key) as usize]).collect()
}

/// The end of the run of strip key `order[start].0` that starts at
/// `start`. A gallop from `start`: a strip is a few dozen members of an
/// order of 10⁵, and a binary search over the whole rest cost a cache miss
/// per halving for every strip (80 % of the column analysis at the seed's
/// t = 0 state).
fn run_end(order: &[SortKey], start: usize) -> usize {
    let key = order[start].0;
    let (mut last, mut stride) = (start, 1);
    while last + stride < order.len() && order[last + stride].0 == key {
        last += stride;
        stride *= 2;
    }
    let bound = (last + stride).min(order.len());
    last + 1 + order[last + 1..bound].partition_point(|e| e.0 == key)
}

/// Runs the column analysis.
pub fn columns(input: &ColumnInput) -> Columns {
    let order = sort_members(input.along, input.height, |i| input.member[i], input.l0);
    columns_sorted(input, &order)
}

/// The column analysis over members already in column order (`order`, from
/// [`sort_members`]: exactly the members of `input`).
pub fn columns_sorted(input: &ColumnInput, order: &[SortKey]) -> Columns {
    let mut out = Columns::default();
    columns_sorted_into(input, Merged::one(order), &mut ColumnScratch::default(), &mut out);
    out
}

/// Strips per parallel task of the column analysis: a strip's work is a
/// few dozen nodes, too little to be a task of its own.
const STRIPS_PER_TASK: usize = 32;

/// The column analysis' buffers, kept between steps so that a step
/// allocates none of its large arrays (grown by pushes or collected, they
/// were reallocated, copied and, after a build or a refresh, faulted in).
#[derive(Debug, Default)]
pub struct ColumnScratch {
    /// Every strip's profile nodes, ascending height, each strip in a
    /// stretch as long as its members (strip by strip; what a strip did not
    /// fill is stale and never read).
    arena: Vec<Node>,
    /// Per arena node, its smoothed (c_above, rho_above, surface): the arena's stretches.
    smoothed: Vec<(f64, f64, f64)>,
    /// [`local_stresses`]' per wanted member (θ, n̂, P_e, τ_drive).
    stresses: Vec<(f64, [f64; 2], f64, f64)>,
}

/// [`columns_sorted`] into `out`'s buffers, with `scratch`'s (a step reuses
/// both: no allocation, no fresh pages to fault in). With `input.skip`, the
/// entries of skipped members and of non-members keep what they held
/// (nobody reads them: `local_stresses` skips the same particles); without
/// it they are zeros.
pub fn columns_sorted_into(input: &ColumnInput, order: Merged, scratch: &mut ColumnScratch, out: &mut Columns) {
    let n = input.along.len();
    let l0 = input.l0;
    // Strips as runs of `order`, and the lowest member of each whose own
    // results are wanted (not skipped).
    let ranges = order.runs();
    let lowest = lowest_wanted(input, &order, &ranges);
    // Each strip's nodes, top down, into its own stretch of one arena, as
    // long as its members (it may stop short; reversed in place below).
    let ColumnScratch { arena, smoothed, .. } = scratch;
    let total: usize = ranges.iter().map(Run::len).sum();
    set_len(arena, total);
    let parts = stretches_mut(arena, ranges.iter().map(Run::len));
    let built: Vec<(usize, f64)> = parts
        .into_par_iter()
        .enumerate()
        .with_min_len(STRIPS_PER_TASK)
        .map(|(s, part)| {
            let run = ranges[s];
            // Heights below `need` are asked of this strip by nobody: not by its
            // own wanted members, not by the smoothing of the strips around. The
            // profile there is never read, so building it can stop once the node
            // that brackets `need` from below (and any tied with it) and one more
            // are in: every value read is the one the whole strip would give
            // (running sums from the top, the same bracketing node; deep beds
            // cost nothing here).
            let need = (s.saturating_sub(input.smoothing)..(s + input.smoothing + 1).min(ranges.len()))
                .filter(|&t| ranges[t].key.abs_diff(run.key) as usize <= input.smoothing)
                .map(|t| lowest[t])
                .fold(f64::INFINITY, f64::min);
            let need = if need.is_nan() { f64::NEG_INFINITY } else { need };
            let (mut sum_c, mut sum_r) = (0.0, 0.0);
            let mut bracket: Option<f64> = None;
            let mut used = 0;
            // Running sums from the top, in a fixed (height) order.
            let mut members = order.members(run, false).peekable();
            let top = members.peek().map_or(f64::NEG_INFINITY, |e| e.1);
            for &(_, z, i) in members {
                let (c, rho_m) = (input.c[i], input.rho_m[i]);
                part[used] = Node { z, c_above: sum_c + 0.5 * c, rho_above: sum_r + 0.5 * rho_m, c, rho_m, index: i };
                used += 1;
                match bracket {
                    None if !(z > need) => bracket = Some(z),
                    // One node below the bracket, then stop.
                    Some(zb) if z != zb => break,
                    _ => {}
                }
                sum_c += c;
                sum_r += rho_m;
            }
            part[..used].reverse();
            (used, top)
        })
        .collect();
    // A strip's nodes: the first `used` of its stretch.
    let mut first = 0;
    let strips: Vec<Strip> = (ranges.iter().zip(&built))
        .map(|(run, &(used, top))| {
            let strip = Strip { key: run.key, top, first, nodes: &arena[first..first + used] };
            first += run.len();
            strip
        })
        .collect();

    for v in [&mut out.c_above, &mut out.rho_above, &mut out.surface] {
        if input.skip.is_none() {
            v.clear();
        }
        v.resize(n, 0.0);
    }
    let weight = |d: usize| 1.0 - d as f64 / (input.smoothing as f64 + 1.0);
    let skipped = |node: &Node| input.skip.is_some_and(|s| s[node.index]);
    // Gather per strip, each into its own stretch of `smoothed` (the arena's
    // order): each particle reads the strips around its own.
    set_len(smoothed, total);
    let parts = stretches_mut(smoothed, ranges.iter().map(Run::len));
    // The strips around and their cursors go in buffers kept per task: a
    // strip is a few nodes, and two allocations each were 30 % of the column
    // analysis' instructions over the seed's bed (4000 strips).
    let buffers = || (Vec::<(&Strip, f64)>::new(), Vec::<usize>::new());
    parts.into_par_iter().enumerate().with_min_len(STRIPS_PER_TASK).for_each_init(
        buffers,
        |(near, cursors), (s, part)| {
            let strip = &strips[s];
            near.clear();
            near.extend((s.saturating_sub(input.smoothing)..(s + input.smoothing + 1).min(strips.len())).filter_map(
                |t| {
                    let d = strips[t].key.abs_diff(strip.key) as usize;
                    (d <= input.smoothing && t != s).then(|| (&strips[t], weight(d)))
                },
            ));
            cursors.clear();
            cursors.resize(near.len(), 0);
            // The cursors find the same node from any start, so skipping some changes no value.
            for (node, slot) in strip.nodes.iter().zip(part.iter_mut()).filter(|(node, _)| !skipped(node)) {
                let (mut wc, mut wr, mut ws, mut wsum) = (node.c_above, node.rho_above, strip.top + 0.5 * l0, 1.0);
                for ((other, w), cursor) in near.iter().zip(cursors.iter_mut()) {
                    let (c, r) = other.at(node.z, l0, cursor);
                    wc += w * c;
                    wr += w * r;
                    ws += w * (other.top + 0.5 * l0);
                    wsum += w;
                }
                *slot = (wc / wsum, wr / wsum, ws / wsum);
            }
        },
    );
    for strip in &strips {
        for (node, &(c, r, z)) in strip.nodes.iter().zip(&smoothed[strip.first..]).filter(|(node, _)| !skipped(node)) {
            out.c_above[node.index] = c;
            out.rho_above[node.index] = r;
            out.surface[node.index] = z;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::testing::uniform;

    /// Sorting from an earlier order of the same particles, after small and
    /// after large moves (past the insertion budget), gives the full sort's
    /// keys exactly; `same_particles` tells the same set from another.
    #[test]
    fn resorting_from_an_old_order_is_the_full_sort() {
        let mut rnd = uniform(3u64);
        let l0 = 0.01;
        let n = 3000;
        let mut x: Vec<f64> = (0..n).map(|_| rnd()).collect();
        let mut y: Vec<f64> = (0..n).map(|_| 0.2 * rnd()).collect();
        y[7] = f64::NAN;
        y[8] = y[9]; // ties in height fall back on the index
        x[8] = x[9];
        let idx: Vec<u32> = (0..n as u32).filter(|i| i % 3 != 0).collect();
        let mut old = sort_listed(&x, &y, &idx, l0);
        for step in [0.001, 0.3, 0.0, 5.0] {
            for k in 0..n {
                x[k] += step * l0 * (rnd() - 0.5);
                y[k] += step * l0 * (rnd() - 0.5);
            }
            let fresh = sort_listed(&x, &y, &idx, l0);
            let mut again = old.clone();
            resort(&x, &y, &mut again, l0);
            assert_eq!(format!("{again:?}"), format!("{fresh:?}"), "moves of {step} l0");
            old = again;
        }
        let mut marks = vec![false; n];
        assert!(same_particles(&old, &idx, &mut marks));
        assert!(marks.iter().all(|&m| !m));
        let mut other = idx.clone();
        other[5] = 0;
        assert!(!same_particles(&old, &other, &mut marks));
        assert!(!same_particles(&old, &idx[1..], &mut marks));
        assert!(!same_particles(&old, &[n as u32 + 4], &mut marks[..1]));
        assert!(marks.iter().all(|&m| !m));
    }

    /// The gallop finds every run's end where a binary search over the rest does.
    #[test]
    fn run_end_is_the_end_of_each_strip_run() {
        for lengths in [vec![1], vec![1, 1, 1], vec![3, 1, 7, 64, 2, 1, 33, 128, 5], vec![1000]] {
            let order: Vec<SortKey> = lengths
                .iter()
                .enumerate()
                .flat_map(|(k, &len)| (0..len).map(move |j| (k as i64 * 3 - 7, j as f64, j)))
                .collect();
            let mut start = 0;
            let mut ends = Vec::new();
            while start < order.len() {
                let end = run_end(&order, start);
                let key = order[start].0;
                assert_eq!(end, start + order[start..].partition_point(|e| e.0 == key));
                ends.push(end - start);
                start = end;
            }
            assert_eq!(ends, lengths);
        }
    }

    /// A lattice layer: columns × rows, bottom row at y = l0/2, surface
    /// heights given per column.
    fn layer(l0: f64, rows_per_column: &[usize], c: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let (mut x, mut y, mut cs) = (Vec::new(), Vec::new(), Vec::new());
        for (col, &rows) in rows_per_column.iter().enumerate() {
            for r in (0..rows).rev() {
                x.push((col as f64 + 0.5) * l0);
                y.push((r as f64 + 0.5) * l0);
                cs.push(c);
            }
        }
        (x, y, cs)
    }

    fn run(x: &[f64], y: &[f64], c: &[f64], l0: f64, smoothing: usize) -> Columns {
        let member = vec![true; x.len()];
        let rho_m: Vec<f64> = c.iter().map(|c| 1000.0 + 1650.0 * c).collect();
        columns(&ColumnInput::new(x, y, &member, c, &rho_m, l0, smoothing))
    }

    #[test]
    fn uniform_layer_gives_the_hydrostatic_overburden_exactly() {
        let l0 = 0.0025;
        let (x, y, c) = layer(l0, &[8; 12], 0.4);
        for smoothing in [0, 2] {
            let col = run(&x, &y, &c, l0, smoothing);
            for (i, &yi) in y.iter().enumerate() {
                let depth_rows = (8.0 * l0 - yi) / l0; // rows above the centre, + ½ for itself
                let expect = 0.4 * depth_rows;
                assert!((col.c_above[i] - expect).abs() < 1e-12, "particle {i}: {} vs {expect}", col.c_above[i]);
                assert!((col.rho_above[i] - (1000.0 + 1650.0 * 0.4) * depth_rows).abs() < 1e-9);
                assert!((col.surface[i] - 8.0 * l0).abs() < 1e-15);
                // P_e = (σ−ρ) g cos²θ ∫ c dz over the depth above the particle centre.
                let theta = 18f64.to_radians();
                let k_n = 9.81 * theta.cos().powi(2);
                let pe = col.overburden(i, 1650.0, k_n, l0);
                assert!((pe - 1650.0 * k_n * 0.4 * (8.0 * l0 - yi)).abs() < 1e-9 * pe.max(1.0));
            }
        }
    }

    #[test]
    fn smoothing_reproduces_a_linear_surface_and_damps_a_single_notch() {
        let l0 = 0.01;
        // Depth grows by one row per strip: linear surface.
        let rows: Vec<usize> = (4..14).collect();
        let (x, y, c) = layer(l0, &rows, 0.3);
        let raw = run(&x, &y, &c, l0, 0);
        let smooth = run(&x, &y, &c, l0, 2);
        for i in 0..x.len() {
            let strip = (x[i] / l0).floor() as usize;
            if (2..rows.len() - 2).contains(&strip) && y[i] < 3.0 * l0 {
                assert!((smooth.c_above[i] - raw.c_above[i]).abs() < 1e-12, "interior of a linear layer is unchanged");
                assert!((smooth.surface[i] - raw.surface[i]).abs() < 1e-12);
            }
        }
        // One strip a row deeper than its neighbours: smoothing spreads the notch.
        let mut rows = vec![6; 9];
        rows[4] = 7;
        let (x, y, c) = layer(l0, &rows, 0.3);
        let raw = run(&x, &y, &c, l0, 0);
        let smooth = run(&x, &y, &c, l0, 2);
        let bottom = |col: &Columns, strip: usize| {
            let i = (0..x.len()).find(|&i| (x[i] / l0).floor() as usize == strip && y[i] < l0).unwrap();
            col.c_above[i]
        };
        assert!((bottom(&raw, 4) - bottom(&raw, 3) - 0.3).abs() < 1e-12);
        let jump = bottom(&smooth, 4) - bottom(&smooth, 3);
        assert!(jump > 0.0 && jump < 0.3 / 2.0, "smoothed jump {jump}");
    }

    /// MODEL.md §4.5: vertical strips over a bed at θ need g cos²θ for the
    /// normal stress and g sinθ cosθ for the shear; strips in a slope-aligned
    /// frame need g cosθ and g sinθ, and those are the frame's −g_y and g_x bit for bit.
    #[test]
    fn slope_factors_in_vertical_and_slope_aligned_frames() {
        let (g, theta) = (9.81, 18f64.to_radians());
        let vertical = SlopeFactors::new([0.0, -g], theta);
        assert!((vertical.k_n - g * theta.cos().powi(2)).abs() < 1e-12);
        assert!((vertical.k_t - g * theta.sin() * theta.cos()).abs() < 1e-12);
        let frame = [g * theta.sin(), -g * theta.cos()];
        let aligned = SlopeFactors::new(frame, 0.0);
        assert_eq!(aligned.k_n.to_bits(), (-frame[1]).to_bits());
        assert_eq!(aligned.k_t.to_bits(), frame[0].to_bits());
        assert_eq!(aligned.normal, [0.0, 1.0]);
        // Flat bed, vertical frame: no driving stress.
        assert_eq!(SlopeFactors::new([0.0, -g], 0.0).k_t, 0.0);
    }

    /// §4.5 in a vertical frame over an 18° polyline bed, with a layer whose
    /// surface parallels the bed (a staircase on the lattice): each particle
    /// gets θ = 18°, P_e = (σ − ρ) g cos²θ c D_v and τ_drive = g sinθ cosθ ρ_m D_v
    /// with D_v its vertical depth below its strip's surface. The same layer
    /// in a slope-aligned frame (flat bed, rotated gravity) has the bed-normal
    /// depth D_n = D_v cosθ and P_e = (σ − ρ) g cosθ c D_n: the same stresses.
    #[test]
    fn sloped_bed_in_a_vertical_frame_gives_the_slope_parallel_stresses() {
        use crate::sim::geometry::{Polyline, Side};
        let (l0, g, theta, c) = (0.0025, 9.81, 18f64.to_radians(), 0.4);
        let t = theta.tan();
        let bed =
            BedProfile::new(&[Polyline { points: vec![[-0.1, 0.1 * t], [0.2, -0.2 * t]], fluid_side: Side::Left }]);
        // Lattice points between the bed and a parallel surface 8 l0 above it (vertically).
        let (mut x, mut y, mut top) = (Vec::new(), Vec::new(), Vec::new());
        for col in 0..40 {
            let xc = (col as f64 + 0.5) * l0;
            let floor = -xc * t;
            let rows: Vec<f64> =
                (-200..200).map(|r| (r as f64 + 0.5) * l0).filter(|&yc| yc > floor && yc < floor + 8.0 * l0).collect();
            let surface = rows.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + 0.5 * l0;
            for yc in rows {
                x.push(xc);
                y.push(yc);
                top.push(surface);
            }
        }
        let n = x.len();
        let (member, cs) = (vec![true; n], vec![c; n]);
        let rho_m: Vec<f64> = cs.iter().map(|c| 1000.0 + 1650.0 * c).collect();
        let input = ColumnInput::new(&x, &y, &member, &cs, &rho_m, l0, 0);
        let cols = columns(&input);
        let (mut th, mut nrm, mut pe, mut tau) = (vec![0.0; n], vec![[0.0; 2]; n], vec![0.0; n], vec![0.0; n]);
        let frame = Frame { gravity: [0.0, -g], slope: 0.0, bed: &bed };
        local_stresses(
            &cols,
            &input,
            &frame,
            1650.0,
            None,
            &mut ColumnScratch::default(),
            LocalStresses { theta: &mut th, normal: &mut nrm, pe: &mut pe, tau_drive: &mut tau },
        );
        for i in 0..n {
            let dv = top[i] - y[i];
            assert!((th[i] - theta).abs() < 1e-12);
            assert!((nrm[i][0] - theta.sin()).abs() < 1e-12 && (nrm[i][1] - theta.cos()).abs() < 1e-12);
            let pe_ref = 1650.0 * g * theta.cos().powi(2) * c * dv;
            let tau_ref = g * theta.sin() * theta.cos() * rho_m[i] * dv;
            assert!((pe[i] - pe_ref).abs() < 1e-9 * pe_ref, "P_e {} vs {pe_ref}", pe[i]);
            assert!((tau[i] - tau_ref).abs() < 1e-9 * tau_ref);
        }
        // The same layer in a slope-aligned frame: a flat bed, gravity rotated,
        // 8 rows of normal thickness l0 cos θ... i.e. the lattice is the frame's,
        // so row k sits at normal depth D_n = (8 − k − ½) l0. At the same
        // normal depth the vertical frame's D_v = D_n / cos θ gives equal stresses.
        let flat = BedProfile::new(&[Polyline { points: vec![[-0.1, 0.0], [0.2, 0.0]], fluid_side: Side::Left }]);
        let (mut xa, mut ya) = (Vec::new(), Vec::new());
        for col in 0..40 {
            for row in 0..8 {
                xa.push((col as f64 + 0.5) * l0);
                ya.push((row as f64 + 0.5) * l0);
            }
        }
        let na = xa.len();
        let (member, cs) = (vec![true; na], vec![c; na]);
        let rho_a: Vec<f64> = cs.iter().map(|c| 1000.0 + 1650.0 * c).collect();
        let input = ColumnInput::new(&xa, &ya, &member, &cs, &rho_a, l0, 2);
        let cols = columns(&input);
        let (mut th, mut nrm, mut pe, mut tau) = (vec![0.0; na], vec![[0.0; 2]; na], vec![0.0; na], vec![0.0; na]);
        let frame = Frame { gravity: [g * theta.sin(), -g * theta.cos()], slope: theta, bed: &flat };
        local_stresses(
            &cols,
            &input,
            &frame,
            1650.0,
            None,
            &mut ColumnScratch::default(),
            LocalStresses { theta: &mut th, normal: &mut nrm, pe: &mut pe, tau_drive: &mut tau },
        );
        for i in 0..na {
            let dn = 8.0 * l0 - ya[i];
            let dv = dn / theta.cos();
            assert_eq!(th[i], theta);
            assert_eq!(nrm[i], [0.0, 1.0]);
            let pe_vertical = 1650.0 * g * theta.cos().powi(2) * c * dv;
            let tau_vertical = g * theta.sin() * theta.cos() * rho_a[i] * dv;
            assert!((pe[i] - pe_vertical).abs() < 1e-9 * pe_vertical, "P_e {} vs {pe_vertical}", pe[i]);
            assert!((tau[i] - tau_vertical).abs() < 1e-9 * tau_vertical);
        }
    }

    /// A diverging step can put particles at ±∞ or very far away: the strip
    /// storage must neither panic nor allocate without bound (the divergence
    /// check reports the step afterwards).
    #[test]
    fn strips_survive_particles_at_infinity_or_far_away() {
        let mut s = Strips::covering(&[0.001, 0.006], |_| true, 0.0025, 0u32);
        assert_eq!(s.iter().map(|(k, _)| k).collect::<Vec<_>>(), vec![0, 1, 2]);
        *s.get_mut(2).unwrap() = 7;
        assert_eq!(s.get(s.key(0.006)), Some(&7));
        assert_eq!(s.get(3), None);
        let far = Strips::covering(&[0.0, f64::INFINITY, f64::NAN, 1e9], |_| true, 0.0025, 0u32);
        assert_eq!(far.get(far.key(1e9)), None);
        assert_eq!(far.get(far.key(f64::INFINITY)), None);
    }

    /// Two sorted parts read as one give the bits of the one sorted list,
    /// with parts that share strips, parts alone in a strip and an empty part.
    #[test]
    fn two_sorted_parts_give_the_columns_of_one_list() {
        let l0 = 0.01;
        let (x, y, c) = layer(l0, &[9, 12, 7, 10, 11, 8, 3], 0.35);
        let member = vec![true; x.len()];
        let rho_m: Vec<f64> = c.iter().map(|c| 1000.0 + 1650.0 * c).collect();
        let input = ColumnInput::new(&x, &y, &member, &c, &rho_m, l0, 2);
        let whole = columns(&input);
        // One scratch for every call: what an earlier call left in it changes no result.
        let mut scratch = ColumnScratch::default();
        for split in [|i: usize| i.is_multiple_of(3), |i: usize| i < 20, |_: usize| true] {
            let a = sort_members(&x, &y, split, l0);
            let b = sort_members(&x, &y, |i| !split(i), l0);
            for (a, b) in [(&a, &b), (&b, &a)] {
                let mut got = Columns::default();
                columns_sorted_into(&input, Merged { a, a_runs: None, b }, &mut scratch, &mut got);
                assert_eq!(got, whole);
                let runs = strip_runs(a);
                columns_sorted_into(&input, Merged { a, a_runs: Some(&runs), b }, &mut scratch, &mut got);
                assert_eq!(got, whole, "with the runs of a cached");
            }
        }
    }

    /// The active set's skip: skipped members still count in every sum and
    /// profile, so the others' results are the same bits; theirs are zeros.
    #[test]
    fn skipped_members_still_count_for_the_others() {
        let l0 = 0.01;
        let (x, y, c) = layer(l0, &[9, 12, 7, 10, 11, 8], 0.35);
        let member = vec![true; x.len()];
        let rho_m: Vec<f64> = c.iter().map(|c| 1000.0 + 1650.0 * c).collect();
        // Skip the lowest rows, deeper in some strips than in others.
        let skip: Vec<bool> = (0..x.len()).map(|i| y[i] < l0 * (2.0 + (x[i] / l0).floor() % 3.0)).collect();
        let input = ColumnInput::new(&x, &y, &member, &c, &rho_m, l0, 2);
        let all = columns(&input);
        let some = columns(&ColumnInput { skip: Some(&skip), ..input });
        // The wanted members listed (in reverse, any order serves) give the same bits.
        let wanted: Vec<u32> = (0..x.len() as u32).rev().filter(|&i| !skip[i as usize]).collect();
        assert_eq!(columns(&ColumnInput { skip: Some(&skip), wanted: Some(&wanted), ..input }), some);
        assert!(skip.iter().any(|&s| s) && skip.iter().any(|&s| !s));
        for (i, &skipped) in skip.iter().enumerate() {
            if skipped {
                assert_eq!((some.c_above[i], some.rho_above[i], some.surface[i]), (0.0, 0.0, 0.0));
            } else {
                assert_eq!(some.c_above[i].to_bits(), all.c_above[i].to_bits(), "{i}");
                assert_eq!(some.rho_above[i].to_bits(), all.rho_above[i].to_bits(), "{i}");
                assert_eq!(some.surface[i].to_bits(), all.surface[i].to_bits(), "{i}");
            }
        }
    }

    #[test]
    fn result_does_not_depend_on_particle_order() {
        let l0 = 0.01;
        let (x, y, c) = layer(l0, &[5, 6, 7, 6, 5], 0.2);
        let a = run(&x, &y, &c, l0, 2);
        let mut idx: Vec<usize> = (0..x.len()).collect();
        idx.reverse();
        let (xr, yr, cr): (Vec<f64>, Vec<f64>, Vec<f64>) = (
            idx.iter().map(|&i| x[i]).collect(),
            idx.iter().map(|&i| y[i]).collect(),
            idx.iter().map(|&i| c[i]).collect(),
        );
        let b = run(&xr, &yr, &cr, l0, 2);
        for (k, &i) in idx.iter().enumerate() {
            assert_eq!(a.c_above[i].to_bits(), b.c_above[k].to_bits());
            assert_eq!(a.rho_above[i].to_bits(), b.rho_above[k].to_bits());
        }
    }
}
