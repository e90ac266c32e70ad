//! The stages of one step as [`super::Simulation::step`] calls them, in
//! the order of MODEL.md §2.2: each gathers its inputs from the state and
//! the workspace, calls the physics in `stages::` and stores its outputs.
//! The physics lives in `stages`; this file owns only the wiring (which
//! buffer feeds which stage, what the active set skips, what is cached).

use super::geometry::{BedProfile, Polyline};
use super::params::{InflowRule, SolverParams};
use super::particles::{Kind, Particles};
use super::stages;
use super::stages::active::Deep;
use super::stages::gradient::GradientForm;
use super::stages::integrate::Motion;
use super::stages::timestep::StepSize;
use super::stages::viscosity::Cloud;
use super::static_bed::{self, StaticBed};
use super::{reduce, BedStresses, State, Workspace};

/// Keeps neighbours close in memory. On a fixed step schedule and from
/// positions alone (cells of r_e^L on a global grid), so the order never
/// depends on the search method, the thread count, the Verlet skin or when
/// lists were rebuilt.
pub(super) fn keep_neighbours_close(params: &SolverParams, state: &mut State, work: &mut Workspace) {
    if params.reorder_interval > 0 && state.step.is_multiple_of(params.reorder_interval) {
        let p = &mut state.particles;
        let order = p.spatial_order([0.0, 0.0], params.re_lap);
        p.permute(&order);
        work.permuted(&order, p, params.l0);
    }
}

/// Step 1: Δt and c_s from state n; with the largest fluid speed (m/s).
pub(super) fn step_size(params: &SolverParams, state: &State) -> (f64, StepSize) {
    let p = &state.particles;
    let u_max = reduce::fluid_max_norm(&p.kind, &p.vx, &p.vy);
    (u_max, stages::timestep::choose(params, u_max, state.accel_max))
}

/// The inflow buffer of this step: it moves rigidly from r^n at the inlet
/// speed (MODEL.md §8.1), whatever the forces do.
pub(super) struct Buffer<'a> {
    pub rule: &'a InflowRule,
    /// Buffer particles, as a mask and as indices with their positions at r^n (m).
    pub mask: Vec<bool>,
    pub idx: Vec<usize>,
    pub from: Vec<[f64; 2]>,
    /// Inlet speed U_in (m/s).
    pub speed: f64,
}

pub(super) fn inflow_buffer<'a>(
    params: &'a SolverParams,
    state: &State,
    fixed: Option<&StaticBed>,
) -> Option<Buffer<'a>> {
    let p = &state.particles;
    params.inflow.as_ref().map(|rule| {
        // Buffer particles are mobile: with the fixed set cached, only the mobile ones are looked at.
        let (mask, idx) = match fixed {
            Some(f) => stages::inflow::buffer_of(p, &state.inflow, &f.mobile),
            None => {
                let mask = stages::inflow::buffer_mask(p, &state.inflow);
                let idx: Vec<usize> = (0..p.len()).filter(|&i| mask[i]).collect();
                (mask, idx)
            }
        };
        let from = idx.iter().map(|&i| [p.x[i], p.y[i]]).collect();
        Buffer { rule, mask, idx, from, speed: rule.speed(state.time, params.l0) }
    })
}

/// What depends only on the fixed particles (strip tops, the fixed
/// particles' no-slip distances, the bed's column keys, the deep test's
/// cells): the cached one while no particle has stopped or started, else
/// built again (STATIC particles do not move in a step).
pub(super) fn fixed_bed(
    params: &SolverParams,
    walls: &[Polyline],
    p: &Particles,
    work: &mut Workspace,
) -> Option<StaticBed> {
    params.keeps_fixed_bed().then(|| match work.static_bed.take() {
        Some(cached) if cached.matches(&p.kind) => cached,
        _ => {
            work.fixed_bed_builds += 1;
            StaticBed::build(p, walls, params.l0, fixed_bed_needs(params))
        }
    })
}

/// The cache of the fixed set after this step's bed transitions changed
/// kinds (`changed`; they move no particle): refreshed from the step's own.
pub(super) fn refresh_fixed_bed(
    params: &SolverParams,
    walls: &[Polyline],
    p: &Particles,
    fixed: Option<StaticBed>,
    changed: bool,
    work: &mut Workspace,
) -> Option<StaticBed> {
    match fixed {
        Some(f) if changed => {
            work.fixed_bed_builds += 1;
            Some(f.refreshed(p, walls, params.l0, fixed_bed_needs(params)))
        }
        other => other,
    }
}

/// Which parts of the fixed set's cache this scene's stages read.
fn fixed_bed_needs(params: &SolverParams) -> static_bed::Needs {
    static_bed::Needs {
        depth: params.rheology,
        columns: params.rheology || params.transfer,
        deep: params.active_set.then(|| (stages::active::radius(params), period_of(params), params.deposition_erosion)),
    }
}

/// Brings the neighbour lists up to date at the current positions for the
/// particles `deep` does not skip. With a fixed bed, only its mobile
/// particles are tested for displacement: they are kind Fluid at the start
/// of the step, and only those move, within a step and between steps (every
/// other change of positions invalidates the lists). Kinds change only in
/// the bed transitions at the end of a step, which run only with the
/// transfer or the bed rules, and both ensure the lists at r^{n+1}, after the
/// step's last motion: so the particles a next step calls mobile include
/// every particle that moved since then.
pub(super) fn ensure_lists(
    params: &SolverParams,
    p: &Particles,
    fixed: Option<&StaticBed>,
    deep: Option<&[bool]>,
    work: &mut Workspace,
) {
    match fixed {
        Some(f) => work.lists.ensure_moved(params.search, &p.kind, &p.x, &p.y, deep, &f.mobile),
        None => work.lists.ensure(params.search, &p.kind, &p.x, &p.y, deep),
    };
}

fn period_of(params: &SolverParams) -> Option<(f64, f64)> {
    (params.period > 0.0).then_some((params.domain_min[0], params.period))
}

/// The active set (`stages::active`): deep fixed particles, decided once
/// at r^n from kinds and positions, get no list of their own and no pair
/// work this step (those below their strip's top no column results either);
/// they stay neighbours of the rest. `None` when it is off or nothing is deep.
pub(super) fn active_set(
    params: &SolverParams,
    p: &Particles,
    fixed: Option<&StaticBed>,
    work: &mut Workspace,
) -> Option<Deep> {
    if !params.active_set {
        return None;
    }
    match fixed {
        Some(f) => {
            let cells = f.deep_cells.as_ref().expect("built with the active set");
            stages::active::mobile_positions(&f.mobile, &p.x, &p.y, &mut work.mobile_start);
            cells.deep(&f.mobile, &p.x, &p.y)
        }
        None => {
            let mobile = stages::active::mobile_indices(&p.kind);
            stages::active::mobile_positions(&mobile, &p.x, &p.y, &mut work.mobile_start);
            // No fixed bed: no mobilisation, whose strip tops would keep their column results.
            let radius = stages::active::radius(params);
            stages::active::deep_set(&p.kind, &mobile, &p.x, &p.y, radius, period_of(params), None)
        }
    }
}

/// The pair mask of the active set.
pub(super) fn pairs(deep: &Option<Deep>) -> Option<&[bool]> {
    deep.as_ref().map(|d| d.pairs.as_slice())
}

/// The pair mask of the stages at the positions the lists were just
/// ensured for (`stages::active::quiet`): the deep particles and the fixed
/// ones no mobile particle is near. None while there is no active set
/// (off, nothing deep, or dropped this step). Give the mask back to
/// `work.quiet` after use, so a step allocates none. With the mask, how
/// many particles are in it.
///
/// The mask is a function of the lists, the kinds and the deep mask alone,
/// so it is kept while none of them changes: the step's two calls, and the
/// steps between list builds and bed transitions, compute it once.
pub(super) fn quiet(deep: Option<&[bool]>, kind: &[Kind], work: &mut Workspace) -> Option<(Vec<bool>, usize)> {
    let deep = deep?;
    let mut mask = std::mem::take(&mut work.quiet);
    let of = &mut work.quiet_of;
    if !(of.lists == work.lists.version() && mask.len() == kind.len() && Kind::same(&of.kind, kind) && of.deep == deep)
    {
        of.count = stages::active::quiet(kind, &work.lists, deep, &mut mask);
        of.lists = work.lists.version();
        of.kind.clear();
        of.kind.extend_from_slice(kind);
        of.deep.clear();
        of.deep.extend_from_slice(deep);
    }
    Some((mask, of.count))
}

/// The inputs of the kept `work.quiet` mask (`quiet`), and its count.
#[derive(Debug, Default)]
pub(super) struct QuietOf {
    lists: u64,
    kind: Vec<Kind>,
    deep: Vec<bool>,
    count: usize,
}

/// Keeps the active set for the rest of the step only while no mobile
/// particle has moved more than `stages::active::margin` from where the
/// mask was decided (then no deep particle can be within r_e^n of one, see
/// `stages::active`). Otherwise drops it: the remaining stages compute every
/// particle, the lists gain the missing rows at the next `ensure`, and the
/// bed frame and column stresses skipped at r^n are filled in for the
/// particles that were deep, by the column analysis again at the positions
/// of r^n (c and ρ_m have not changed yet this step), which gives every
/// other particle the values it already has.
pub(super) fn guard_active_set(
    deep: &mut Option<Deep>,
    params: &SolverParams,
    p: &Particles,
    member: &[bool],
    work: &mut Workspace,
) {
    let Some(set) = deep.take() else { return };
    let margin = stages::active::margin(params);
    if !stages::active::moved_beyond(&work.mobile_start, &p.x, &p.y, period_of(params), margin) {
        *deep = Some(set);
        return;
    }
    work.active_fallbacks += 1;
    // The column stage ran iff there are members.
    // Skipping the others changes no value of the deep ones (`stages::column`).
    if !member.is_empty() {
        let only_deep: Vec<bool> = set.columns.iter().map(|&d| !d).collect();
        // r^n: the mobile particles back where they were, the rest never moved.
        let (mut x0, mut y0) = (p.x.clone(), p.y.clone());
        for &(i, x, y) in &work.mobile_start {
            (x0[i as usize], y0[i as usize]) = (x, y);
        }
        let input = column_input(params, &x0, &y0, member, &p.c, &work.rho, Some(&only_deep));
        column_stresses(params, &input, None, &work.bed, &mut work.stresses);
    }
}

/// The column analysis's input at positions (`along`, `height`) (m), for
/// every member not in `skip`.
fn column_input<'a>(
    params: &SolverParams,
    along: &'a [f64],
    height: &'a [f64],
    member: &'a [bool],
    c: &'a [f64],
    rho_m: &'a [f64],
    skip: Option<&'a [bool]>,
) -> stages::column::ColumnInput<'a> {
    stages::column::ColumnInput {
        skip,
        ..stages::column::ColumnInput::new(along, height, member, c, rho_m, params.l0, 2)
    }
}

/// The column analysis and, from it, the local bed frame and stresses
/// (MODEL.md §4.5) of every member `input` does not skip. `order`: the
/// members already in column order (the cached bed's keys and this step's
/// mobile keys, read as one); without it they are sorted here.
fn column_stresses(
    params: &SolverParams,
    input: &stages::column::ColumnInput,
    order: Option<stages::column::Merged>,
    bed: &BedProfile,
    out: &mut BedStresses,
) {
    let BedStresses { columns, scratch, theta, normal, pe, tau_drive } = out;
    match order {
        Some(order) => stages::column::columns_sorted_into(input, order, scratch, columns),
        None => {
            let order = stages::column::sort_members(input.along, input.height, |i| input.member[i], input.l0);
            stages::column::columns_sorted_into(input, stages::column::Merged::one(&order), scratch, columns);
        }
    }
    let frame = stages::column::Frame { gravity: params.gravity, slope: params.slope, bed };
    let out = stages::column::LocalStresses { theta, normal, pe, tau_drive };
    let sigma_minus_rho = params.mixture.sigma - params.mixture.rho;
    stages::column::local_stresses(columns, input, &frame, sigma_minus_rho, input.skip, scratch, out);
}

/// Column analysis at r^n (MODEL.md §4.5): the grain overburden P_e and the
/// local bed frame of every column member (MOBILE or STATIC: they make up
/// the columns and exchange sediment) into `work.stresses`. Returns the
/// membership mask (the workspace's buffer, handed back at the end of the
/// step; empty without the debris stages).
pub(super) fn bed_frame(
    params: &SolverParams,
    p: &Particles,
    fixed: Option<&StaticBed>,
    deep: Option<&Deep>,
    work: &mut Workspace,
) -> Vec<bool> {
    let mut member = std::mem::take(&mut work.member);
    member.clear();
    if !(params.rheology || params.transfer) {
        return member;
    }
    member.extend(p.kind.iter().map(|&k| matches!(k, Kind::Fluid | Kind::Static)));
    // Deep particles stay members: they count in the overburden of any
    // particle above them in their strip, and in the strip profiles the
    // smoothing interpolates (a neighbouring strip's deep region can start
    // higher); only their own results are skipped.
    let (skip, wanted) = (deep.map(|d| d.columns.as_slice()), deep.map(|d| d.wanted.as_slice()));
    let input =
        stages::column::ColumnInput { wanted, ..column_input(params, &p.x, &p.y, &member, &p.c, &work.rho, skip) };
    // Only the mobile members need sorting: the bed's keys are cached in
    // column order, and the two are read as one.
    // From the last step's order when it holds the same particles (nearly sorted).
    if let Some(f) = fixed {
        work.mobile_marks.resize(p.len(), false);
        if stages::column::same_particles(&work.mobile_keys, &f.mobile, &mut work.mobile_marks) {
            stages::column::resort(&p.x, &p.y, &mut work.mobile_keys, params.l0);
        } else {
            work.mobile_keys = stages::column::sort_listed(&p.x, &p.y, &f.mobile, params.l0);
        }
    }
    let order =
        fixed.map(|f| stages::column::Merged { a: &f.static_keys, a_runs: Some(&f.static_runs), b: &work.mobile_keys });
    column_stresses(params, &input, order, &work.bed, &mut work.stresses);
    member
}

/// Step 3: the viscous acceleration at r^n into `work.visc_{x,y}`: with the
/// rheology, Egashira's viscosity (MODEL.md §4) with ghost velocities behind
/// the no-slip line, else the constant one. Returns the debris particles at
/// the viscosity cap and all debris particles (both 0 without the rheology).
pub(super) fn viscous(
    params: &SolverParams,
    walls: &[Polyline],
    p: &Particles,
    fixed: Option<&StaticBed>,
    deep: Option<&[bool]>,
    size: &StepSize,
    work: &mut Workspace,
) -> (usize, usize) {
    let cloud = Cloud { kind: &p.kind, x: &p.x, y: &p.y, lists: &work.lists, period: params.period };
    if !params.rheology {
        let (vx, vy) = (&mut work.visc_x, &mut work.visc_y);
        stages::viscosity::viscous_acceleration(params, size.viscosity, cloud, &p.vx, &p.vy, vx, vy);
        return (0, 0);
    }
    // The viscosity cap slaved to this step (MODEL.md §4.6), or the fixed one.
    let nu_max = params.nu_max.unwrap_or(params.viscous_number * params.l0 * params.l0 / size.dt);
    // Distances from the no-slip line for the ghost velocities: over a
    // STATIC bed the top static particle of the strip + l0/2 (MODEL.md
    // §4.4), else the wall surface.
    let fixed = fixed.expect("built with the rheology");
    stages::rheology::no_slip_depths(
        &p.kind,
        &p.x,
        &p.y,
        &fixed.tops,
        &fixed.fixed_depth,
        walls,
        params.l0,
        deep,
        &mut work.wall_depth,
    );
    stages::rheology::strain_rate(params, cloud, &p.vx, &p.vy, Some(&work.wall_depth), &mut work.gamma);
    let input = stages::rheology::ViscosityInput {
        kind: &p.kind,
        c: &p.c,
        gamma: &work.gamma,
        pe: &work.stresses.pe,
        rho: &work.rho,
        depth: &work.wall_depth,
        normal: &work.stresses.normal,
        skip: deep,
    };
    let out = stages::rheology::ViscosityOutput {
        eta: &mut work.eta,
        eta_face: &mut work.eta_face,
        eta_cap: &mut work.eta_cap,
        shared: &mut work.shared,
    };
    let counts = stages::rheology::effective_viscosity(params, size.viscosity, nu_max, input, out);
    let visc = stages::rheology::Viscosity { eta: &work.eta, eta_face: &work.eta_face, ghost: Some(&work.wall_depth) };
    let (vx, vy) = (&mut work.visc_x, &mut work.visc_y);
    stages::rheology::variable_viscous_acceleration(params, cloud, &p.vx, &p.vy, visc, &work.rho, vx, vy);
    counts
}

/// Step 4: the predictor u*, r*.
pub(super) fn predict(params: &SolverParams, p: &mut Particles, dt: f64, work: &Workspace) {
    let m = Motion { kind: &p.kind, x: &mut p.x, y: &mut p.y, vx: &mut p.vx, vy: &mut p.vy };
    stages::integrate::predict(m, dt, params.gravity, &work.visc_x, &work.visc_y);
}

/// Step 5: collision impulses on u*, from the pairs the number density
/// found within r_e^n (it reads positions only, so it runs first).
pub(super) fn collisions(params: &SolverParams, p: &mut Particles, work: &mut Workspace) {
    let cloud = Cloud { kind: &p.kind, x: &p.x, y: &p.y, lists: &work.lists, period: params.period };
    let (vx, vy, near) = (&p.vx, &p.vy, &work.near);
    stages::collision::collision_impulses(params, cloud, near, vx, vy, &work.rho, &mut work.dvx, &mut work.dvy);
    stages::integrate::add_velocity(&p.kind, &mut p.vx, &mut p.vy, &work.dvx, &work.dvy);
}

/// Step 6a: the particle number density at r*, with the pairs within r_e^n
/// that the collisions, the pressure and its gradient read at r*.
pub(super) fn number_density(params: &SolverParams, p: &mut Particles, deep: Option<&[bool]>, work: &mut Workspace) {
    let cloud = Cloud { kind: &p.kind, x: &p.x, y: &p.y, lists: &work.lists, period: params.period };
    stages::density::number_density(params.re_n, params.collision_distance, cloud, deep, &mut p.n, &mut work.near);
}

/// Steps 6b–7a: the pressure at r* and its CMPS gradient. Deep particles keep
/// their (stale) n and P: no mobile particle is within r_e^n of them at r*,
/// so nobody reads their P, and `refresh_pressure` recomputes both for
/// every output.
pub(super) fn pressure(
    params: &SolverParams,
    size: &StepSize,
    p: &mut Particles,
    deep: Option<&[bool]>,
    work: &mut Workspace,
) {
    let cloud = Cloud { kind: &p.kind, x: &p.x, y: &p.y, lists: &work.lists, period: params.period };
    let near = &work.near;
    stages::pressure::pressure(params, size.sound_speed, cloud, near, deep, &p.n, &work.rho, &mut p.p);
    let (ax, ay) = (&mut work.press_x, &mut work.press_y);
    stages::gradient::pressure_acceleration(params, GradientForm::Cmps, cloud, near, &p.p, &work.rho, ax, ay);
}

/// Step 7: the corrector (with the settling damping), the inflow buffer
/// driven rigidly, the periodic wrap; records the largest acceleration for
/// the next step's body-force limit.
pub(super) fn correct(params: &SolverParams, state: &mut State, buffer: Option<&Buffer>, dt: f64, work: &Workspace) {
    let damping = if state.time < params.settle_time { params.settle_damping } else { 1.0 };
    let p = &mut state.particles;
    let m = Motion { kind: &p.kind, x: &mut p.x, y: &mut p.y, vx: &mut p.vx, vy: &mut p.vy };
    stages::integrate::correct(m, dt, &work.press_x, &work.press_y, damping);
    if let Some(b) = buffer {
        stages::inflow::drive(p, &b.idx, &b.from, b.rule, b.speed, dt);
    }
    if params.period > 0.0 {
        stages::integrate::wrap_periodic(&p.kind, &mut p.x, params.domain_min[0], params.period);
    }
    state.accel_max = stages::integrate::max_acceleration(
        &p.kind,
        params.gravity,
        (&work.visc_x, &work.visc_y),
        (&work.press_x, &work.press_y),
    );
}

/// Concentration transfer toward the equilibrium gradient (MODEL.md §6) at
/// r^{n+1}, between column members; buffer particles keep c_in (they are
/// columns for the overburden but exchange nothing).
pub(super) fn transfer(
    params: &SolverParams,
    p: &mut Particles,
    fixed: Option<&StaticBed>,
    buffer: Option<&Buffer>,
    member: &[bool],
    deep: Option<&[bool]>,
    work: &mut Workspace,
) {
    ensure_lists(params, p, fixed, deep, work);
    let quiet = quiet(deep, &p.kind, work).map(|(mask, _)| mask);
    let skip = quiet.as_deref();
    let m = &params.mixture;
    let g = params.gravity[0].hypot(params.gravity[1]);
    let member: &[bool] = match buffer {
        Some(b) => {
            work.exchanging.clear();
            work.exchanging.extend(member.iter().zip(&b.mask).map(|(&m, &b)| m && !b));
            &work.exchanging
        }
        None => member,
    };
    let (pe, theta) = (&work.stresses.pe, &work.stresses.theta);
    let known = &work.shared;
    stages::transfer::equilibrium_gradients(m, member, known, &p.c, pe, theta, g, params.l0, skip, &mut work.gce);
    work.fixed.clear();
    work.fixed.extend(p.kind.iter().map(|&k| k == Kind::Static));
    let input = stages::transfer::TransferInput {
        member,
        fixed: &work.fixed,
        c: &p.c,
        gce: &work.gce,
        normal: &work.stresses.normal,
        skip,
        k: params.relaxation_k,
        n0_z: params.lattice_n.n0_z,
        c_star: m.c_star,
        re: params.re_n,
    };
    let cloud = Cloud { kind: &p.kind, x: &p.x, y: &p.y, lists: &work.lists, period: params.period };
    stages::transfer::transfer(cloud, &input, &mut work.transfer, &mut work.c_next);
    std::mem::swap(&mut p.c, &mut work.c_next);
    if let Some(mask) = quiet {
        work.quiet = mask;
    }
    debug_assert!(p.c.iter().all(|&c| (-1e-12..=m.c_star + 1e-12).contains(&c)), "0 ≤ c ≤ c*");
}

/// Deposition and erosion (MODEL.md §7) at r^{n+1}, from this step's
/// stresses: mobilisation first (a particle freed this step supports
/// nothing), then stopping; the exchanged sediment is booked. Returns the
/// numbers stopped and mobilised.
pub(super) fn bed_transitions(
    params: &SolverParams,
    state: &mut State,
    fixed: Option<&StaticBed>,
    buffer: Option<&Buffer>,
    deep: Option<&[bool]>,
    dt: f64,
    work: &mut Workspace,
) -> (usize, usize) {
    let p = &mut state.particles;
    // The transfer changed no position or kind: its lists serve.
    if !params.transfer {
        ensure_lists(params, p, fixed, deep, work);
    }
    let fixed = fixed.expect("built with deposition and erosion");
    let input = stages::bed::BedInput {
        mobile: &fixed.mobile,
        vx: &p.vx,
        vy: &p.vy,
        c: &p.c,
        gamma: &work.gamma,
        pe: &work.stresses.pe,
        tau_drive: &work.stresses.tau_drive,
        // The rheology stage set the caps (deposition needs it: scene validation).
        eta_cap: &work.eta_cap,
        normal: &work.stresses.normal,
        theta: &work.stresses.theta,
    };
    let rules = stages::bed::Rules {
        mixture: &params.mixture,
        l0: params.l0,
        stop_speed: params.stop_speed,
        hysteresis: params.erosion_hysteresis,
        exposure_radius: params.re_n,
        clock: params.erosion_clock,
    };
    let cloud = Cloud { kind: &p.kind, x: &p.x, y: &p.y, lists: &work.lists, period: params.period };
    let tops = &fixed.tops;
    let freed = stages::bed::mobilisation(cloud, &input, &rules, tops, dt, &mut state.erosion);
    let mut stopping = stages::bed::stopping(cloud, &input, &rules, &freed);
    if let Some(b) = buffer {
        stopping.retain(|&i| !b.mask[i]); // the buffer is driven, it never rests
    }
    let t = stages::bed::Transitions { stopped: stopping, mobilised: freed };
    state.exchange.add(&t, &p.c, params.l0 * params.l0);
    stages::bed::apply(&t, &mut p.kind, &mut p.vx, &mut p.vy);
    (t.stopped.len(), t.mobilised.len())
}

/// Free overfall (MODEL.md §8.2): particles past the end leave, with their totals.
pub(super) fn outflow(params: &SolverParams, state: &mut State, work: &mut Workspace) {
    let Some(rule) = &params.outflow else { return };
    let p = &mut state.particles;
    // The fixed set's cache, where it survived the step, lists the mobile particles now.
    let mobile = work.static_bed.as_ref().map(|b| b.mobile.as_slice());
    if let Some(keep) = stages::outflow::leaving(p, rule, params.l0, &params.mixture, &mut state.outflow, mobile) {
        p.retain(&keep);
        work.removed(&keep);
    }
}

/// Inflow (MODEL.md §8.1): release what has crossed the buffer's face, then
/// add the columns that are due.
pub(super) fn inflow(params: &SolverParams, state: &mut State, buffer: &Buffer, dt: f64, work: &mut Workspace) {
    let p = &mut state.particles;
    stages::inflow::release(p, buffer.rule, &mut state.inflow);
    let mass = params.mixture.mixture_density(buffer.rule.concentration) * params.l0 * params.l0;
    if stages::inflow::generate(p, buffer.rule, &mut state.inflow, buffer.speed, dt, params.l0, mass) > 0 {
        work.appended(p);
    }
}
