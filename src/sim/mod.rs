//! The explicit MPS solver core: pure computation, no I/O.
//!
//! [`Simulation::step`] advances the state by one adaptive time step and
//! reads as the stage list of MODEL.md §2.2.
//!
//! Invariant: the result of a step depends only on [`State`] and
//! [`SolverParams`], never on the thread count, the neighbour search method
//! or when neighbour lists were last rebuilt.

pub mod diagnostics;
pub mod egashira;
pub mod geometry;
pub mod kernel;
pub mod neighbors;
pub mod params;
pub mod particles;
pub mod reduce;
pub mod rows;
pub mod slices;
pub mod stages;
pub mod static_bed;
mod step;
#[cfg(test)]
pub(crate) mod testing;
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
pub mod wide;

use std::time::{Duration, Instant};

use serde::Serialize;

use diagnostics::Divergence;
use geometry::{BedProfile, Polyline};
use neighbors::{Near, NeighborLists};
use params::SolverParams;
use particles::{Kind, Particles};
use stages::timestep::{Limit, StepSize};
use stages::viscosity::Cloud;

/// Steps between the through-wall checks: a particle moves at most about
/// C_u l0 per step (the acoustic limit caps C_u at 0.08), so this lets it
/// travel at most about a quarter spacing unchecked.
pub fn wall_check_interval(courant: f64) -> u64 {
    ((0.25 / courant).floor() as u64).max(1)
}

/// What evolves: the particles, the clock, and the one quantity carried from
/// step to step (the previous step's largest acceleration).
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    pub particles: Particles,
    /// Simulated time (s).
    pub time: f64,
    pub step: u64,
    /// Largest fluid acceleration of the previous step (m/s²), for the body-force limit.
    pub accel_max: f64,
    /// Erosion clock (MODEL.md §7.3): accumulated erosion depth (m) per strip
    /// ⌊x/l0⌋ with a STATIC bed; empty without deposition and erosion.
    pub erosion: std::collections::BTreeMap<i64, f64>,
    /// What has left through the outflow so far (MODEL.md §8.2).
    pub outflow: stages::Carried,
    /// What has entered through the inflow so far, and its generator (MODEL.md §8.1).
    pub inflow: stages::inflow::InflowState,
    /// Sediment that has stopped into the bed and been eroded from it so far.
    pub exchange: stages::bed::Exchange,
}

/// Wall-clock time spent in each group of stages.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct StageTimes {
    pub neighbours: Duration,
    pub density: Duration,
    /// Equation of state and CMPS gradient.
    pub pressure: Duration,
    /// Viscosity, collisions.
    pub forces: Duration,
    /// Time step choice, predictor, corrector.
    pub integrate: Duration,
    /// Deposition and erosion (MOBILE ↔ STATIC).
    pub bed: Duration,
    /// Divergence checks.
    pub checks: Duration,
}

impl StageTimes {
    pub fn total(&self) -> Duration {
        self.neighbours + self.density + self.pressure + self.forces + self.integrate + self.bed + self.checks
    }
}

/// Scratch space: never part of the state, rebuilt freely.
#[derive(Debug, Default)]
struct Workspace {
    lists: NeighborLists,
    /// The pairs within r_e^n at r*, as the number density found them.
    near: Near,
    visc_x: Vec<f64>,
    visc_y: Vec<f64>,
    press_x: Vec<f64>,
    press_y: Vec<f64>,
    dvx: Vec<f64>,
    dvy: Vec<f64>,
    rho: Vec<f64>,
    /// Debris stages: strain rate (1/s), viscosity (Pa s), grain overburden P_e (Pa),
    /// updated concentrations, column membership.
    gamma: Vec<f64>,
    eta: Vec<f64>,
    c_next: Vec<f64>,
    gce: Vec<f64>,
    eta_face: Vec<f64>,
    /// The transfer's pair fluxes and limiter factors.
    transfer: stages::transfer::TransferScratch,
    /// Distance (m) from the no-slip line: fluid side for fluid particles, behind it for walls.
    wall_depth: Vec<f64>,
    /// Viscosity cap η_max = max(ρ_i ν_max, ρ_i ν) of the step (Pa s).
    eta_cap: Vec<f64>,
    /// What a debris particle's viscosity and gc_e share (α, (1 − c)^(1/3)):
    /// keyed by c for the simulation's one mixture, so a stale entry is never wrong.
    shared: Vec<egashira::Shared>,
    /// Local bed frame and column stresses per column member (MODEL.md §4.5).
    stresses: BedStresses,
    /// The wall segments that are beds, for β_i.
    bed: BedProfile,
    /// What depends only on the fixed particles, kept while they do not change.
    static_bed: Option<static_bed::StaticBed>,
    /// Column members (MOBILE or STATIC), the members that exchange
    /// sediment (not the inflow buffer) and the STATIC flags of this step.
    member: Vec<bool>,
    exchanging: Vec<bool>,
    fixed: Vec<bool>,
    /// Column sort keys of this step's mobile members (the next step sorts from them).
    mobile_keys: Vec<stages::column::SortKey>,
    /// All false between uses: `stages::column::same_particles`'s marks.
    mobile_marks: Vec<bool>,
    /// The mobile particles and their positions (m) at the start of the
    /// step, where the active set was decided (only with `params.active_set`):
    /// nothing else moves in a step.
    mobile_start: Vec<(u32, f64, f64)>,
    /// The pair mask of the stages at one position set (`step::quiet`), kept between uses.
    quiet: Vec<bool>,
    /// What `quiet` was computed from, so that it is recomputed only when that changes.
    quiet_of: step::QuietOf,
    /// Steps whose motion exceeded the active set's margin, so that the rest
    /// of the step ran without it (diagnostics only).
    active_fallbacks: u64,
    /// Builds of `static_bed` so far (diagnostics only).
    fixed_bed_builds: u64,
    times: StageTimes,
}

impl Workspace {
    /// After the state was replaced: lists and the fixed-set cache go.
    fn invalidate(&mut self) {
        self.lists.invalidate();
        self.static_bed = None;
    }

    /// The particles were reordered (`Particles::permute(order)`; `p` as
    /// they are now): the lists are built again at their next use, while the
    /// fixed set's cache and the last step's mobile column keys are
    /// renumbered (each then is what a build after the reorder gives).
    fn permuted(&mut self, order: &[usize], p: &Particles, l0: f64) {
        self.lists.invalidate();
        let renumber = particles::inverse(order);
        if let Some(bed) = &mut self.static_bed {
            bed.permute(order, &renumber, &p.x, &p.y, l0);
        }
        self.renumber_mobile_keys(&renumber);
    }

    /// Particles were removed (`Particles::retain(keep)`, as at the
    /// outflow): the lists and, when only mobile particles went, the fixed
    /// set's cache are renumbered instead of rebuilt (neither changes a bit:
    /// each is what a build would give); so are the last step's mobile
    /// column keys, from which the next step sorts.
    fn removed(&mut self, keep: &[bool]) {
        if keep.iter().all(|&k| k) {
            return;
        }
        let renumber = particles::renumbering(keep);
        self.lists.retain(keep, &renumber);
        if !self.static_bed.as_mut().is_some_and(|bed| bed.retain(keep, &renumber)) {
            self.static_bed = None;
        }
        self.renumber_mobile_keys(&renumber);
    }

    /// The last step's mobile column keys under `renumber` (new index per
    /// old one, `u32::MAX` for a removed particle): the removed go, and so do
    /// keys of an older particle set pointing past the end (the next sort
    /// sees a new set then).
    fn renumber_mobile_keys(&mut self, renumber: &[u32]) {
        self.mobile_keys.retain_mut(|key| match renumber.get(key.2) {
            Some(&i) if i != u32::MAX => {
                key.2 = i as usize;
                true
            }
            _ => false,
        });
    }

    /// Particles were appended (as at the inflow): the lists gain them
    /// without a build (`NeighborLists::append`); the fixed set's cache
    /// stays when they are all mobile (`StaticBed::append`).
    fn appended(&mut self, p: &Particles) {
        self.lists.append(&p.kind, &p.x, &p.y);
        if !self.static_bed.as_mut().is_some_and(|bed| bed.append(&p.kind)) {
            self.static_bed = None;
        }
    }

    fn resize(&mut self, n: usize) {
        for v in [
            &mut self.visc_x,
            &mut self.visc_y,
            &mut self.press_x,
            &mut self.press_y,
            &mut self.dvx,
            &mut self.dvy,
            &mut self.rho,
            &mut self.gamma,
            &mut self.eta,
            &mut self.stresses.pe,
            &mut self.c_next,
            &mut self.gce,
            &mut self.eta_face,
            &mut self.wall_depth,
            &mut self.eta_cap,
            &mut self.stresses.theta,
            &mut self.stresses.tau_drive,
        ] {
            v.resize(n, 0.0);
        }
        self.stresses.normal.resize(n, [0.0, 1.0]);
        self.shared.resize(n, egashira::Shared::UNKNOWN);
    }
}

/// A clone starts with empty scratch: lists, caches and buffers are rebuilt
/// at their next use, which changes no bit, so cloning a `Simulation` copies
/// its state and parameters, not megabytes of lists.
impl Clone for Workspace {
    fn clone(&self) -> Self {
        Workspace {
            lists: self.lists.empty_like(),
            bed: self.bed.clone(),
            active_fallbacks: self.active_fallbacks,
            fixed_bed_builds: self.fixed_bed_builds,
            times: self.times,
            ..Default::default()
        }
    }
}

/// The local bed frame per column member: the full bed angle θ_i (rad), the
/// bed normal (sin β_i, cos β_i) in frame coordinates (β_i the bed's angle in
/// the frame), the grain overburden P_e (Pa) and the driving shear τ_drive (Pa).
#[derive(Debug, Default)]
struct BedStresses {
    /// The column analysis behind them and its buffers (scratch, reused).
    columns: stages::column::Columns,
    scratch: stages::column::ColumnScratch,
    theta: Vec<f64>,
    normal: Vec<[f64; 2]>,
    pe: Vec<f64>,
    tau_drive: Vec<f64>,
}

/// Summary of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    pub size: StepSize,
    /// Largest fluid speed at the start of the step (m/s).
    pub u_max: f64,
    /// Debris particles (c > 0) whose viscosity hit the cap, and all of them
    /// (both 0 without the rheology stage).
    pub at_cap: usize,
    pub debris: usize,
    /// Particles that stopped (MOBILE → STATIC) and were mobilised this step.
    pub stopped: usize,
    pub mobilised: usize,
    /// Deep STATIC particles the active set skipped this step (0 with it off,
    /// or when the step had to fall back to computing everything).
    pub deep: usize,
    /// Fixed particles besides the deep ones with no mobile particle in their
    /// short list, whose pair stages at r* were skipped too
    /// (`stages::active::quiet`; 0 where `deep` is).
    pub quiet: usize,
}

/// A running simulation: parameters, wall geometry (for checks), state, scratch.
#[derive(Clone, Debug)]
pub struct Simulation {
    pub params: SolverParams,
    pub walls: Vec<Polyline>,
    /// Read with [`Simulation::state`], replaced with [`Simulation::set_state`]
    /// (which drops what was built for the old one).
    state: State,
    work: Workspace,
}

fn timed<T>(slot: &mut Duration, f: impl FnOnce() -> T) -> T {
    let t0 = Instant::now();
    let out = f();
    *slot += t0.elapsed();
    out
}

impl Simulation {
    pub fn new(params: SolverParams, walls: Vec<Polyline>, particles: Particles) -> Self {
        assert!(particles.is_consistent(), "particle fields differ in length");
        let g = params.gravity[0].hypot(params.gravity[1]);
        let mut lists = NeighborLists::new(params.re_lap, params.re_n.max(params.collision_distance), params.skin);
        if params.period > 0.0 {
            lists.set_period(params.domain_min[0], params.period);
        }
        let work = Workspace { lists, bed: BedProfile::new(&walls), ..Default::default() };
        // Every particle present at the start is older than the inflow buffer.
        let inflow = stages::inflow::InflowState { first_buffer_id: particles.next_id, ..Default::default() };
        let state = State {
            particles,
            time: 0.0,
            step: 0,
            accel_max: g,
            erosion: Default::default(),
            outflow: Default::default(),
            inflow,
            exchange: Default::default(),
        };
        Simulation { params, walls, state, work }
    }

    pub fn stage_times(&self) -> StageTimes {
        self.work.times
    }

    pub fn reset_stage_times(&mut self) {
        self.work.times = StageTimes::default();
    }

    /// Neighbour-list builds so far.
    pub fn list_builds(&self) -> u64 {
        self.work.lists.builds
    }

    /// Builds of the fixed set's cache so far (0 in a scene that keeps none).
    pub fn fixed_bed_builds(&self) -> u64 {
        self.work.fixed_bed_builds
    }

    /// Steps so far in which a mobile particle moved farther than the active
    /// set's margin, so the rest of the step ran without it (diagnostics).
    pub fn active_fallbacks(&self) -> u64 {
        self.work.active_fallbacks
    }

    /// Neighbour list entries per gathering particle (diagnostics).
    pub fn list_entries(&self) -> usize {
        self.work.lists.total_entries()
    }

    /// Largest fluid speed (m/s).
    pub fn u_max(&self) -> f64 {
        let p = &self.state.particles;
        reduce::fluid_max_norm(&p.kind, &p.vx, &p.vy)
    }

    /// Advances one time step: the stage list of MODEL.md §2.2 (steps 1,
    /// 3–7 for water; the column analysis, Egashira's viscosity, the transfer
    /// and the bed rules for debris). The stages are in [`step`].
    pub fn step(&mut self) -> Result<StepReport, Divergence> {
        let Simulation { params, walls, state, work } = self;
        let params = &*params;
        work.resize(state.particles.len());
        let mut times = work.times;
        timed(&mut times.neighbours, || step::keep_neighbours_close(params, state, work));

        // 1. Δt and c_s from state n.
        let (u_max, size) = timed(&mut times.integrate, || step::step_size(params, state));
        let dt = size.dt;
        // Mixture density ρ_i = ρ + (σ − ρ) c_i (ρ for water).
        stages::density::mixture_density(&params.mixture, &state.particles.c, &mut work.rho);
        // What depends only on the fixed particles, the inflow buffer, and the particles this step skips.
        let fixed = step::fixed_bed(params, walls, &state.particles, work);
        let buffer = step::inflow_buffer(params, state, fixed.as_ref());
        let mut deep =
            timed(&mut times.neighbours, || step::active_set(params, &state.particles, fixed.as_ref(), work));
        let deep_count = deep.as_ref().map_or(0, |d| d.count);
        let p = &state.particles;
        timed(&mut times.neighbours, || step::ensure_lists(params, p, fixed.as_ref(), step::pairs(&deep), work));

        // 2. Column analysis and local bed frame at r^n; 3. viscous acceleration at r^n.
        let member = timed(&mut times.forces, || step::bed_frame(params, p, fixed.as_ref(), deep.as_ref(), work));
        let (debris, at_cap) = timed(&mut times.forces, || {
            step::viscous(params, walls, p, fixed.as_ref(), step::pairs(&deep), &size, work)
        });

        // 4. Predictor u*, r*; the pressure at r* must not read a deep particle.
        let p = &mut state.particles;
        timed(&mut times.integrate, || step::predict(params, p, dt, work));
        timed(&mut times.neighbours, || {
            step::guard_active_set(&mut deep, params, p, &member, work);
            step::ensure_lists(params, p, fixed.as_ref(), step::pairs(&deep), work)
        });
        // 6a. Number density at r*, ahead of 5: it reads no velocity, and the
        // pairs it finds within r_e^n serve the collisions and the pressure.
        let quiet = timed(&mut times.neighbours, || step::quiet(step::pairs(&deep), &p.kind, work));
        let quiet_count = quiet.as_ref().map_or(0, |(_, count)| count - deep_count);
        let quiet = quiet.map(|(mask, _)| mask);
        timed(&mut times.density, || step::number_density(params, p, quiet.as_deref(), work));
        // 5. Collisions on u*.
        if params.collision {
            timed(&mut times.forces, || step::collisions(params, p, work));
        }
        // 6b. Pressure at r*; 7. CMPS gradient and corrector.
        timed(&mut times.pressure, || step::pressure(params, &size, p, quiet.as_deref(), work));
        if let Some(mask) = quiet {
            work.quiet = mask;
        }
        timed(&mut times.integrate, || step::correct(params, state, buffer.as_ref(), dt, work));

        // The transfer and the bed rules at r^{n+1} must not read a deep particle either.
        timed(&mut times.neighbours, || step::guard_active_set(&mut deep, params, &state.particles, &member, work));
        // 8. Concentration transfer; 9. MOBILE ↔ STATIC.
        if params.transfer {
            let p = &mut state.particles;
            timed(&mut times.forces, || {
                step::transfer(params, p, fixed.as_ref(), buffer.as_ref(), &member, step::pairs(&deep), work)
            });
        }
        let (mut stopped, mut mobilised) = (0, 0);
        if params.deposition_erosion {
            (stopped, mobilised) = timed(&mut times.bed, || {
                step::bed_transitions(params, state, fixed.as_ref(), buffer.as_ref(), step::pairs(&deep), dt, work)
            });
        }
        // Kinds changed, positions did not: the cache follows.
        let changed = stopped + mobilised > 0;
        work.static_bed =
            timed(&mut times.bed, || step::refresh_fixed_bed(params, walls, &state.particles, fixed, changed, work));
        // 10. Outflow, inflow.
        timed(&mut times.integrate, || step::outflow(params, state, work));
        if let Some(b) = &buffer {
            timed(&mut times.integrate, || step::inflow(params, state, b, dt, work));
        }

        state.time += dt;
        state.step += 1;
        // Through-wall tests cost a distance to every wall segment, so they run
        // on a fixed schedule of step numbers (never tied to list rebuilds, so
        // the step that reports a divergence is deterministic).
        let result = timed(&mut times.checks, || {
            let walls = state.step.is_multiple_of(wall_check_interval(params.courant)).then_some(walls.as_slice());
            // The fixed set's cache, where it survived the step, lists the mobile particles now.
            let mobile = work.static_bed.as_ref().map(|b| b.mobile.as_slice());
            diagnostics::check_mobile(params, &state.particles, walls, state.step, state.time, mobile)
        });
        work.times = times;
        work.member = member;
        let deep = if deep.is_some() { deep_count } else { 0 };
        let quiet = if deep > 0 { quiet_count } else { 0 };
        result.map(|()| StepReport { size, u_max, at_cap, debris, stopped, mobilised, deep, quiet })
    }

    /// The state: particles, time, step and the running totals.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Replaces the state (a resumed checkpoint, a prepared bench state):
    /// lists and caches built for the old one go with it.
    pub fn set_state(&mut self, state: State) {
        self.state = state;
        self.work.invalidate();
    }

    /// Forces the neighbour lists and the fixed set's cache to be rebuilt at the next use.
    pub fn invalidate_lists(&mut self) {
        self.work.invalidate();
    }

    /// The next step builds the neighbour lists, as when a particle has
    /// moved skin/2 since the last build (`bench` times what that adds).
    pub fn force_list_build(&mut self) {
        self.work.lists.invalidate();
    }

    /// Refreshes the fixed set's cache now, as a step in which a particle
    /// stopped or was mobilised ends (`bench` times what that adds).
    pub fn force_bed_refresh(&mut self) {
        let Simulation { params, walls, state, work } = self;
        let fixed = work.static_bed.take();
        work.static_bed = step::refresh_fixed_bed(params, walls, &state.particles, fixed, true, work);
    }

    /// Removes the particles whose `keep` entry is false; call it between
    /// steps. (The outflow stage of `step` removes its particles the same way.)
    pub fn remove(&mut self, keep: &[bool]) {
        self.state.particles.retain(keep);
        self.work.removed(keep);
    }

    /// Adds mobile particles at `at` (m) with velocity `v` (m/s) and
    /// concentration `c`; call it between steps. (The inflow stage of
    /// `step` adds its columns the same way.)
    pub fn add_mobile(&mut self, at: &[[f64; 2]], v: [f64; 2], c: f64) {
        let p = &mut self.state.particles;
        for &[x, y] in at {
            p.push(Kind::Fluid, x, y);
            let i = p.len() - 1;
            (p.vx[i], p.vy[i], p.c[i]) = (v[0], v[1], c);
        }
        self.work.appended(p);
    }

    /// Full divergence check at the current state, walls included.
    pub fn check(&self) -> Result<(), Divergence> {
        diagnostics::check(&self.params, &self.state.particles, Some(&self.walls), self.state.step, self.state.time)
    }

    /// Recomputes number density and pressure at the current positions for
    /// output (MODEL.md §2.2 step 11), with the sound speed of the next step.
    pub fn refresh_pressure(&mut self) {
        let params = &self.params;
        let p = &mut self.state.particles;
        let work = &mut self.work;
        work.resize(p.len());
        let u_max = reduce::fluid_max_norm(&p.kind, &p.vx, &p.vy);
        let size = stages::timestep::choose(params, u_max, self.state.accel_max);
        stages::density::mixture_density(&params.mixture, &p.c, &mut work.rho);
        // Every particle, deep ones included (the step leaves theirs stale):
        // this needs a list for each, so it rebuilds lists built with the active set.
        work.lists.ensure(params.search, &p.kind, &p.x, &p.y, None);
        let cloud = Cloud { kind: &p.kind, x: &p.x, y: &p.y, lists: &work.lists, period: params.period };
        stages::density::number_density(params.re_n, params.collision_distance, cloud, None, &mut p.n, &mut work.near);
        stages::pressure::pressure(params, size.sound_speed, cloud, &work.near, None, &p.n, &work.rho, &mut p.p);
    }

    /// Counts fluid neighbours of particle `i` within r_e^n at the current
    /// positions (used by the surge-front filter). Needs fresh lists.
    pub fn fluid_neighbours_within(&self, i: usize, radius: f64) -> usize {
        let p = &self.state.particles;
        let r2 = radius * radius;
        (0..p.len())
            .filter(|&j| j != i && p.kind[j] == Kind::Fluid)
            .filter(|&j| {
                let dx = kernel::min_image(p.x[j] - p.x[i], self.params.period);
                let dy = p.y[j] - p.y[i];
                dx * dx + dy * dy < r2
            })
            .count()
    }

    /// Mean number of neighbours of fluid particles within `radius` (m) at
    /// the current positions, from the lists (call after a step or
    /// [`Simulation::refresh_pressure`] so they are valid).
    pub fn mean_fluid_neighbours(&self, radius: f64) -> f64 {
        let p = &self.state.particles;
        let r2 = radius * radius;
        let (mut pairs, mut count) = (0usize, 0usize);
        for i in (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid) {
            count += 1;
            pairs += self
                .work
                .lists
                .all(i)
                .iter()
                .filter(|&&j| {
                    let j = j as usize;
                    let dx = kernel::min_image(p.x[j] - p.x[i], self.params.period);
                    let dy = p.y[j] - p.y[i];
                    dx * dx + dy * dy < r2
                })
                .count();
        }
        if count == 0 {
            0.0
        } else {
            pairs as f64 / count as f64
        }
    }

    /// Which limit names exist, for output metadata.
    pub fn limit_names() -> Vec<&'static str> {
        Limit::ALL.iter().map(|l| l.name()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::testing::uniform;

    #[test]
    fn removing_particles_between_steps_keeps_the_simulation_consistent() {
        let l0 = 0.01;
        let mut p = Particles::default();
        for j in 0..12 {
            for i in 0..12 {
                p.push(Kind::Fluid, i as f64 * l0, j as f64 * l0);
            }
        }
        let mut sim = Simulation::new(SolverParams::water(l0, 0.12), vec![], p);
        for _ in 0..5 {
            sim.step().unwrap();
        }
        let keep: Vec<bool> = (0..sim.state.particles.len()).map(|i| i % 3 != 0).collect();
        let ids: Vec<u64> = sim.state.particles.id.iter().zip(&keep).filter(|(_, k)| **k).map(|(id, _)| *id).collect();
        sim.remove(&keep);
        assert_eq!(sim.state.particles.len(), 96);
        assert_eq!(sim.state.particles.id, ids);
        for _ in 0..5 {
            sim.step().unwrap();
        }
        assert!(sim.state.particles.is_consistent());
    }

    fn state_bits(sim: &Simulation) -> Vec<u64> {
        let q = &sim.state.particles;
        let mut bits: Vec<u64> = q.kind.iter().map(|&k| k.code() as u64).collect();
        for v in [&q.x, &q.y, &q.vx, &q.vy, &q.c] {
            bits.extend(v.iter().map(|x| x.to_bits()));
        }
        bits.push(sim.state.time.to_bits());
        bits
    }

    /// A falling water block whose lists must follow the motion.
    fn falling_block() -> Simulation {
        let l0 = 0.01;
        let mut p = Particles::default();
        for j in 0..14 {
            for i in 0..10 {
                p.push(Kind::Fluid, i as f64 * l0, (j as f64 + 3.0) * l0);
            }
        }
        let mut params = SolverParams::water(l0, 0.14);
        params.max_speed = f64::INFINITY;
        Simulation::new(params, vec![], p)
    }

    /// A clone carries state and parameters but no lists, and steps on to
    /// the same bits as the original.
    #[test]
    fn a_clone_starts_with_empty_scratch_and_steps_to_the_same_bits() {
        let mut sim = falling_block();
        for _ in 0..20 {
            sim.step().unwrap();
        }
        assert!(sim.list_entries() > 0);
        let mut twin = sim.clone();
        assert_eq!(twin.list_entries(), 0, "the clone has no lists");
        for _ in 0..40 {
            sim.step().unwrap();
            twin.step().unwrap();
        }
        assert!(state_bits(&sim) == state_bits(&twin), "the clone diverged");
    }

    /// `set_state` to an earlier state drops the lists built for the later
    /// one: stepping on repeats the first run's bits. (Assigning the state
    /// without it kept lists whose rows no longer matched the particles.)
    #[test]
    fn set_state_invalidates_what_was_built_for_the_old_state() {
        let mut sim = falling_block();
        for _ in 0..10 {
            sim.step().unwrap();
        }
        let early = sim.state.clone();
        for _ in 0..30 {
            sim.step().unwrap();
        }
        let want = state_bits(&sim);
        // Even a state equal to the current one gets fresh lists: the new
        // state's rows cannot be told from the old ones by looking.
        let builds = sim.list_builds();
        sim.set_state(sim.state.clone());
        sim.refresh_pressure();
        assert_eq!(sim.list_builds(), builds + 1, "set_state left the old lists valid");
        sim.set_state(early);
        for _ in 0..30 {
            sim.step().unwrap();
        }
        assert!(state_bits(&sim) == want, "stepping from the restored state gave other bits");
    }

    /// The active set's guard (`stages::active`): a step that moves mobile
    /// particles farther than the margin drops the active set for the rest of
    /// the step, so the bits stay those of a run without it. Here three water
    /// particles 11 l0 above a STATIC block (all of it deep) fall 16 l0 into it
    /// in one step, the body-force limit and the speed floor relaxed for the test.
    #[test]
    fn a_step_that_moves_too_far_drops_the_active_set_and_changes_no_bit() {
        let l0 = 0.01;
        let mut p = Particles::default();
        for j in 0..24 {
            for i in 0..24 {
                p.push(Kind::Static, (i as f64 + 0.5) * l0, (j as f64 + 0.5) * l0);
                let k = p.len() - 1;
                p.c[k] = 0.6;
            }
        }
        for i in 10..13 {
            p.push(Kind::Fluid, i as f64 * l0, 34.2 * l0);
        }
        let mut params = SolverParams::water(l0, 0.1);
        params.u_floor = 1e-6;
        params.body_force_number = 4.0;
        params.dt_max = 1.0;
        params.max_speed = f64::INFINITY;
        params.rheology = true;
        params.transfer = true;
        let run = |active: bool| {
            let mut params = params.clone();
            params.active_set = active;
            let mut sim = Simulation::new(params, vec![], p.clone());
            // One step: the next would start from water overlapping the bed.
            let deep = sim.step().expect("the step completes").deep;
            sim.refresh_pressure();
            let q = &sim.state.particles;
            let lowest =
                (0..q.len()).filter(|&i| q.kind[i] == Kind::Fluid).map(|i| q.y[i]).fold(f64::INFINITY, f64::min);
            let mut bits: Vec<u64> = q.kind.iter().map(|&k| k.code() as u64).collect();
            for v in [&q.x, &q.y, &q.vx, &q.vy, &q.c, &q.n, &q.p] {
                bits.extend(v.iter().map(|x| x.to_bits()));
            }
            (bits, deep, sim.active_fallbacks(), lowest)
        };
        let (off, _, _, lowest) = run(false);
        let (on, deep, fallbacks, _) = run(true);
        assert!(lowest < 20.0 * l0, "the water fell into the bed (lowest at {:.1} l0)", lowest / l0);
        assert!(fallbacks >= 1, "the guard fired");
        assert_eq!(deep, 0, "the step that fell back reports no deep particles");
        assert!(on == off, "the guarded step changed some bits");
    }

    /// MODEL.md §10.6: zero gravity, no walls, a 30 × 30 water patch with a
    /// random velocity field and 2 % jitter, viscosity and collisions on:
    /// total momentum is conserved to round-off over 1000 steps.
    /// A 30 × 30 patch at spacing `l0` with 2 % jitter, random velocities
    /// (|u| ≤ 0.1 m/s per component) and, with `debris`, random c in [0.05, 0.5].
    fn random_patch(l0: f64, seed: u64, debris: bool) -> Particles {
        let mut u = uniform(seed);
        let mut p = Particles::default();
        for j in 0..30 {
            for i in 0..30 {
                p.push(
                    Kind::Fluid,
                    (i as f64 + 0.02 * (2.0 * u() - 1.0)) * l0,
                    (j as f64 + 0.02 * (2.0 * u() - 1.0)) * l0,
                );
                let k = p.len() - 1;
                p.vx[k] = 0.1 * (2.0 * u() - 1.0);
                p.vy[k] = 0.1 * (2.0 * u() - 1.0);
                if debris {
                    p.c[k] = 0.05 + 0.45 * u();
                }
            }
        }
        p
    }

    #[test]
    fn a_free_patch_conserves_momentum_over_1000_steps() {
        let l0 = 0.01;
        let p = random_patch(l0, 42, false);
        let mut params = SolverParams::water(l0, 0.3);
        params.gravity = [0.0, 0.0];
        let momentum = |p: &Particles| {
            let m = params.mixture.rho * l0 * l0;
            let mx: f64 = p.vx.iter().map(|v| m * v).sum();
            let my: f64 = p.vy.iter().map(|v| m * v).sum();
            let scale: f64 = p.vx.iter().zip(&p.vy).map(|(a, b)| m * a.hypot(*b)).sum();
            (mx, my, scale)
        };
        let (mx0, my0, scale) = momentum(&p);
        let mut sim = Simulation::new(params.clone(), vec![], p);
        for _ in 0..1000 {
            sim.step().unwrap();
        }
        let (mx, my, _) = momentum(&sim.state.particles);
        let drift = (mx - mx0).hypot(my - my0);
        assert!(drift <= 1e-12 * scale, "momentum drift {drift:e} of {scale:e}");
        assert!(sim.list_builds() > 1, "lists were never rebuilt");
    }

    /// Issue 4 item 4: the same free patch with the debris stages on (the
    /// Egashira viscosity with its harmonic-mean pair viscosity, the column
    /// analysis, deposition/erosion; transfer off) and a different mixture
    /// density per particle: momentum Σ ρ_m,i V0 u_i is still conserved to
    /// round-off, because every pair force is antisymmetric.
    #[test]
    fn a_free_debris_patch_conserves_momentum_over_1000_steps() {
        let l0 = 0.01;
        let p = random_patch(l0, 7, true);
        let mut params = SolverParams::water(l0, 0.3);
        params.gravity = [0.0, 0.0];
        params.rheology = true;
        params.deposition_erosion = true;
        let momentum = |p: &Particles| {
            let (mut mx, mut my, mut scale) = (0.0, 0.0, 0.0);
            for i in 0..p.len() {
                let m = params.mixture.mixture_density(p.c[i]) * l0 * l0;
                mx += m * p.vx[i];
                my += m * p.vy[i];
                scale += m * p.vx[i].hypot(p.vy[i]);
            }
            (mx, my, scale)
        };
        let (mx0, my0, scale) = momentum(&p);
        let mut sim = Simulation::new(params.clone(), vec![], p);
        let mut debris = 0;
        for _ in 0..1000 {
            debris += sim.step().unwrap().debris;
        }
        assert!(debris > 0, "the Egashira viscosity ran");
        let (mx, my, _) = momentum(&sim.state.particles);
        let drift = (mx - mx0).hypot(my - my0);
        assert!(drift <= 1e-12 * scale, "momentum drift {drift:e} of {scale:e}");
        assert!(sim.state.particles.kind.iter().all(|&k| k == Kind::Fluid), "nothing to rest on, nothing stops");
    }
}
