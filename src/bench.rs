//! `mpsdf bench`: times K steps after a warm-up and reports fluid
//! particle-steps per second and the share of each stage.

pub mod project;

use std::time::Instant;

use serde::Serialize;

use crate::scene::Case;
use crate::sim::neighbors::SearchMethod;
use crate::sim::particles::Kind;

/// Benchmark result (`--json` prints it as is).
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    pub scene: String,
    /// Fluid particles (the count that the rate refers to).
    pub particles: usize,
    /// All particles, walls and dummies included.
    pub total_particles: usize,
    /// Particle spacing l0 (m).
    pub spacing: f64,
    pub steps: u64,
    pub warmup_steps: u64,
    pub threads: usize,
    pub neighbor_search: &'static str,
    /// Wall time of the timed steps (s).
    pub seconds: f64,
    /// CPU time of the process (user + system, all threads) over the timed
    /// steps (s): with one thread, a figure that a loaded machine disturbs
    /// far less than the wall time.
    pub cpu_seconds: f64,
    /// Wall time per timed step (ms).
    pub ms_per_step: f64,
    /// Mobile particles × steps / seconds: the work that flows (issue 12's measure).
    pub mobile_particle_steps_per_second: f64,
    /// STATIC particles at the end (deposits and beds; 0 in water scenes).
    pub static_particles: usize,
    /// `solver.active_set`, and the mean number of deep fixed particles it
    /// skipped per timed step (0 with it off).
    pub active_set: bool,
    pub deep_per_step: f64,
    /// The mean number of other fixed particles with no mobile particle in
    /// their short list, whose pair stages were skipped too (0 with it off).
    pub quiet_per_step: f64,
    /// (Fluid + STATIC) particles × steps / seconds: every particle the
    /// solver stages treat as material.
    pub particle_steps_per_second: f64,
    /// Mean neighbours of a fluid particle within r_e^L.
    pub neighbors_per_particle: f64,
    /// Mean neighbour-list builds per timed step.
    pub list_builds_per_step: f64,
    /// Seconds per stage group over the timed steps.
    pub stage_seconds: StageSeconds,
    /// Simulated time reached (s).
    pub simulated_time: f64,
    /// Cost of a checkpoint of the final state, per zstd level asked for.
    pub checkpoints: Vec<CheckpointCost>,
    /// What a list build and a fixed-set refresh add to a step, measured after the timed steps.
    pub overheads: StepOverheads,
}

/// What the events of a step that the timed steps rarely see add to a
/// step's wall time (ms): a neighbour-list build (a particle moved skin/2),
/// a refresh of the fixed set's cache (a particle stopped or was
/// mobilised), the removal of a particle (the outflow: the arrays
/// compacted, the lists and the cache renumbered) and a column appended
/// (the inflow: the lists and the cache extended). Medians over `samples`
/// rounds of a plain step and a step with each event forced, timed in turn
/// so that a drift of the machine's speed falls on all alike. Differences
/// of medians, so a cost below the machine's noise can come out slightly negative.
#[derive(Clone, Debug, Default, Serialize)]
pub struct StepOverheads {
    pub samples: usize,
    pub plain_ms: f64,
    pub list_build_ms: f64,
    /// Exactly 0 in a scene that keeps no fixed-set cache (not timed there).
    pub bed_refresh_ms: f64,
    /// The removal of the most downstream mobile particle before the step, timed with it.
    pub removal_ms: f64,
    /// [`COLUMN`] mobile particles appended above the highest one before the step, timed with it.
    pub column_ms: f64,
}

/// Particles in the column [`step_overheads`] appends: the Iwata scene's `scene.inflow.columns`.
pub const COLUMN: usize = 4;

/// Rounds of [`step_overheads`] that `bench` runs after its timed steps.
/// With 5, the projection's refreshes ranged 0.008–0.229 h across three
/// runs of one binary; with 11, 0.084–0.113 h (2026-12-25). A round is 5
/// steps, so this adds about a second at the Iwata entrainment states.
pub const OVERHEAD_SAMPLES: usize = 11;

/// The mobile particle with the largest `coordinate` (x or y of `p`).
fn furthest_mobile(p: &crate::sim::particles::Particles, coordinate: &[f64]) -> Option<usize> {
    use crate::sim::particles::Kind;
    (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid).max_by(|&a, &b| coordinate[a].total_cmp(&coordinate[b]))
}

/// Removes the mobile particle with the largest x, as the outflow would.
fn remove_downstream(sim: &mut crate::sim::Simulation) {
    let p = &sim.state().particles;
    if let Some(last) = furthest_mobile(p, &p.x) {
        let keep: Vec<bool> = (0..p.len()).map(|i| i != last).collect();
        sim.remove(&keep);
    }
}

/// Appends [`COLUMN`] mobile particles at rest, one l0 apart, from l0 above
/// the highest mobile particle up (free space: a column entering, without
/// disturbing the flow much for one step).
fn append_column(sim: &mut crate::sim::Simulation) {
    let (p, l0) = (&sim.state().particles, sim.params.l0);
    if let Some(top) = furthest_mobile(p, &p.y) {
        let (x, y) = (p.x[top], p.y[top]);
        let at: Vec<[f64; 2]> = (1..=COLUMN).map(|k| [x, y + k as f64 * l0]).collect();
        sim.add_mobile(&at, [0.0, 0.0], p.c[top]);
    }
}

/// Measures [`StepOverheads`] on `samples` × 5 further steps of `sim` (× 4
/// without a fixed-set cache); the removals take `samples` mobile particles
/// and the columns add `COLUMN` × `samples`.
pub fn step_overheads(
    sim: &mut crate::sim::Simulation,
    samples: usize,
) -> Result<StepOverheads, crate::sim::diagnostics::Divergence> {
    use crate::sim::Simulation;
    type Prepare = fn(&mut Simulation);
    let refresh = sim.params.keeps_fixed_bed();
    let events: [Prepare; 5] =
        [|_| (), Simulation::force_list_build, remove_downstream, append_column, Simulation::force_bed_refresh];
    let mut ms = [vec![], vec![], vec![], vec![], vec![]];
    for _ in 0..samples {
        for (prepare, out) in events.iter().zip(&mut ms).take(if refresh { 5 } else { 4 }) {
            let t0 = Instant::now();
            prepare(sim);
            sim.step()?;
            out.push(1e3 * t0.elapsed().as_secs_f64());
        }
    }
    let [plain, build, removal, column, refreshed] = ms.map(median);
    Ok(StepOverheads {
        samples,
        plain_ms: plain,
        list_build_ms: build - plain,
        bed_refresh_ms: if refresh { refreshed - plain } else { 0.0 },
        removal_ms: removal - plain,
        column_ms: column - plain,
    })
}

/// The median of `v` (NaN when empty).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Size and time of one checkpoint write (encode + write + fsync + rename).
#[derive(Clone, Debug, Serialize)]
pub struct CheckpointCost {
    pub zstd_level: i32,
    pub bytes: u64,
    /// Bytes of the particle arrays before compression.
    pub raw_bytes: u64,
    /// Best of three writes (s).
    pub seconds: f64,
    /// Share of wall time at the default cadence (one checkpoint per
    /// `CheckpointPolicy::default().every_secs`).
    pub overhead_at_default_cadence: f64,
}

/// Writes checkpoints of `state` at each zstd level into a temporary
/// directory and times them.
pub fn checkpoint_costs(state: &crate::sim::State, levels: &[i32]) -> std::io::Result<Vec<CheckpointCost>> {
    use crate::checkpoint::{encode, policy::CheckpointPolicy, store::Store, RunPosition};
    let dir = std::env::temp_dir().join(format!("mpsdf-bench-{}", std::process::id()));
    let store = Store::open(&dir).map_err(|e| std::io::Error::other(e.to_string()))?;
    let cadence = CheckpointPolicy::default().every_secs;
    let raw_bytes = state.particles.len() as u64 * (1 + 8 * 6);
    let mut out = Vec::new();
    for &level in levels {
        let mut best = f64::INFINITY;
        let mut bytes = 0;
        for _ in 0..3 {
            let t0 = Instant::now();
            let encoded = encode(state, &RunPosition::default(), &[], "bench", level);
            let w = store.write(state.step, &encoded, 1, t0).map_err(|e| std::io::Error::other(e.to_string()))?;
            best = best.min(w.seconds);
            bytes = w.bytes;
        }
        out.push(CheckpointCost {
            zstd_level: level,
            bytes,
            raw_bytes,
            seconds: best,
            overhead_at_default_cadence: best / cadence,
        });
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(out)
}

#[derive(Clone, Debug, Serialize)]
pub struct StageSeconds {
    pub neighbours: f64,
    pub density: f64,
    pub pressure: f64,
    pub forces: f64,
    pub integrate: f64,
    pub bed: f64,
    pub checks: f64,
}

/// Untimed warm-up: until `time` simulated seconds, then at least `steps` more.
#[derive(Clone, Copy, Debug)]
pub struct Warmup {
    pub time: f64,
    pub steps: u64,
}

/// Warms up with the cell list (results are the same with either method, and
/// a flowing state is what a benchmark should time), then times `steps`
/// steps with `search`. Stops with the divergence if the scene diverges.
pub fn bench(
    case: &Case,
    steps: u64,
    warmup: Warmup,
    search: SearchMethod,
    checkpoint_levels: &[i32],
) -> Result<BenchReport, crate::sim::diagnostics::Divergence> {
    let mut sim = case.simulation(SearchMethod::Cells);
    while sim.state().time < warmup.time {
        sim.step()?;
    }
    for _ in 0..warmup.steps {
        sim.step()?;
    }
    let warmup_steps = sim.state().step;
    sim.params.search = search;
    sim.invalidate_lists();
    sim.reset_stage_times();
    let builds0 = sim.list_builds();
    let (mut deep, mut quiet) = (0usize, 0usize);
    let mut mobile = 0usize;
    let cpu0 = process_cpu_seconds();
    let t0 = Instant::now();
    for _ in 0..steps {
        mobile += sim.state().particles.count(Kind::Fluid);
        let r = sim.step()?;
        (deep, quiet) = (deep + r.deep, quiet + r.quiet);
    }
    let seconds = t0.elapsed().as_secs_f64();
    let cpu_seconds = process_cpu_seconds() - cpu0;
    let times = sim.stage_times();
    let builds = sim.list_builds() - builds0;
    let (simulated_time, neighbors_per_particle) = (sim.state().time, sim.mean_fluid_neighbours(sim.params.re_lap));
    let checkpoints = checkpoint_costs(sim.state(), checkpoint_levels).unwrap_or_else(|e| {
        tracing::warn!("checkpoint timing failed: {e}");
        Vec::new()
    });
    let p = &sim.state().particles;
    let (fluid, fixed, total) = (p.count(Kind::Fluid), p.count(Kind::Static), p.len());
    let overheads = step_overheads(&mut sim, OVERHEAD_SAMPLES)?;
    Ok(BenchReport {
        scene: case.file.scene.name.clone(),
        particles: fluid,
        total_particles: total,
        spacing: sim.params.l0,
        steps,
        warmup_steps,
        threads: rayon::current_num_threads(),
        neighbor_search: search.name(),
        seconds,
        cpu_seconds,
        ms_per_step: 1e3 * seconds / steps.max(1) as f64,
        mobile_particle_steps_per_second: mobile as f64 / seconds.max(1e-12),
        static_particles: fixed,
        active_set: sim.params.active_set,
        deep_per_step: deep as f64 / steps.max(1) as f64,
        quiet_per_step: quiet as f64 / steps.max(1) as f64,
        particle_steps_per_second: (fluid + fixed) as f64 * steps as f64 / seconds.max(1e-12),
        neighbors_per_particle,
        list_builds_per_step: builds as f64 / steps.max(1) as f64,
        stage_seconds: StageSeconds {
            neighbours: times.neighbours.as_secs_f64(),
            density: times.density.as_secs_f64(),
            pressure: times.pressure.as_secs_f64(),
            forces: times.forces.as_secs_f64(),
            integrate: times.integrate.as_secs_f64(),
            bed: times.bed.as_secs_f64(),
            checks: times.checks.as_secs_f64(),
        },
        simulated_time,
        checkpoints,
        overheads,
    })
}

/// User + system CPU time of this process so far (s).
pub fn process_cpu_seconds() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return f64::NAN;
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + 1e-6 * t.tv_usec as f64;
    secs(usage.ru_utime) + secs(usage.ru_stime)
}

/// l0 (m) that gives about `particles` fluid particles in the scene's fluid blocks.
pub fn spacing_for(case: &Case, particles: usize) -> f64 {
    let area: f64 = case.file.scene.fluid.iter().map(|b| (b.max[0] - b.min[0]) * (b.max[1] - b.min[1])).sum();
    (area / particles.max(1) as f64).sqrt()
}

/// One configuration of a window benchmark.
#[derive(Clone, Debug, Serialize)]
pub struct WindowRun {
    pub neighbor_search: &'static str,
    pub threads: usize,
    /// Steps and wall time (s) from `from` to `from + span` of simulated time.
    pub steps: u64,
    pub seconds: f64,
}

/// The seed's measure (its Table 2): the wall time for a fixed span of
/// simulated time from one state, per search method and thread count.
#[derive(Clone, Debug, Serialize)]
pub struct WindowReport {
    pub scene: String,
    /// Simulated time (s) the window starts at, and its length (s).
    pub from: f64,
    pub span: f64,
    /// Mobile, STATIC and all particles at `from`.
    pub fluid_particles: usize,
    pub static_particles: usize,
    pub total_particles: usize,
    pub runs: Vec<WindowRun>,
}

/// The configurations the seed's Table 2 compares: both search methods on 1 and 2 threads.
pub const WINDOW_CONFIGS: [(SearchMethod, usize); 4] =
    [(SearchMethod::Cells, 1), (SearchMethod::Cells, 2), (SearchMethod::Brute, 1), (SearchMethod::Brute, 2)];

/// The seed's Table 2 measure (`mpsdf bench --window-from T`): from `state`
/// (a checkpoint's) or the scene at t = 0, advanced on `threads` threads to
/// `to` (s) when that is later (`progress` sees each 100th step), then
/// [`window`] over `span` (s) in every [`WINDOW_CONFIGS`] configuration.
pub fn window_from(
    case: &Case,
    state: Option<crate::sim::State>,
    to: f64,
    span: f64,
    threads: usize,
    progress: &mut (dyn FnMut(crate::engine::Progress) + Send),
) -> Result<WindowReport, String> {
    let mut sim = case.simulation(SearchMethod::Cells);
    if let Some(state) = state {
        sim.set_state(state);
    }
    if sim.state().time < to {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|e| e.to_string())?;
        pool.install(|| {
            while sim.state().time < to {
                sim.step().map_err(|d| format!("on the way to the window: {d}"))?;
                let s = sim.state();
                if s.step.is_multiple_of(100) {
                    progress(crate::engine::Progress { time: s.time, end_time: to, steps: s.step });
                }
            }
            Ok::<_, String>(())
        })?;
    }
    window(case, &sim, span, &WINDOW_CONFIGS)
}

/// Times `span` simulated seconds from the state `start` once per
/// (search, threads) configuration; every run starts from a clone of the
/// same state, so they do the same work (and give the same bits).
pub fn window(
    case: &Case,
    start: &crate::sim::Simulation,
    span: f64,
    configs: &[(SearchMethod, usize)],
) -> Result<WindowReport, String> {
    let p = &start.state().particles;
    let from = start.state().time;
    let mut runs = Vec::new();
    for &(search, threads) in configs {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|e| e.to_string())?;
        let mut sim = start.clone();
        sim.params.search = search;
        sim.invalidate_lists();
        let (steps, seconds) = pool.install(|| {
            let t0 = Instant::now();
            let mut steps = 0;
            while sim.state().time < from + span {
                sim.step().map_err(|d| d.to_string())?;
                steps += 1;
            }
            Ok::<_, String>((steps, t0.elapsed().as_secs_f64()))
        })?;
        runs.push(WindowRun { neighbor_search: search.name(), threads: pool.current_num_threads(), steps, seconds });
    }
    Ok(WindowReport {
        scene: case.file.scene.name.clone(),
        from,
        span,
        fluid_particles: p.count(Kind::Fluid),
        static_particles: p.count(Kind::Static),
        total_particles: p.len(),
        runs,
    })
}
