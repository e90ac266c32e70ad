//! `mpsdf bench`: times K steps after a warm-up and reports fluid
//! particle-steps per second and the share of each stage.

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
    /// Fluid particles × steps / seconds.
    pub particle_steps_per_second: f64,
    /// Mean neighbours of a fluid particle within r_e^L.
    pub neighbors_per_particle: f64,
    /// Mean neighbour-list builds per timed step.
    pub list_builds_per_step: f64,
    /// Seconds per stage group over the timed steps.
    pub stage_seconds: StageSeconds,
    /// Simulated time reached (s).
    pub simulated_time: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct StageSeconds {
    pub neighbours: f64,
    pub density: f64,
    pub pressure: f64,
    pub forces: f64,
    pub integrate: f64,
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
pub fn bench(case: &Case, steps: u64, warmup: Warmup, search: SearchMethod) -> Result<BenchReport, crate::sim::diagnostics::Divergence> {
    let mut sim = case.simulation(SearchMethod::Cells);
    while sim.state.time < warmup.time {
        sim.step()?;
    }
    for _ in 0..warmup.steps {
        sim.step()?;
    }
    let warmup_steps = sim.state.step;
    sim.params.search = search;
    sim.invalidate_lists();
    sim.reset_stage_times();
    let builds0 = sim.list_builds();
    let t0 = Instant::now();
    for _ in 0..steps {
        sim.step()?;
    }
    let seconds = t0.elapsed().as_secs_f64();
    let times = sim.stage_times();
    let p = &sim.state.particles;
    let fluid = p.count(Kind::Fluid);
    Ok(BenchReport {
        scene: case.file.scene.name.clone(),
        particles: fluid,
        total_particles: p.len(),
        spacing: sim.params.l0,
        steps,
        warmup_steps,
        threads: rayon::current_num_threads(),
        neighbor_search: search.name(),
        seconds,
        particle_steps_per_second: fluid as f64 * steps as f64 / seconds.max(1e-12),
        neighbors_per_particle: sim.mean_fluid_neighbours(sim.params.re_lap),
        list_builds_per_step: (sim.list_builds() - builds0) as f64 / steps.max(1) as f64,
        stage_seconds: StageSeconds {
            neighbours: times.neighbours.as_secs_f64(),
            density: times.density.as_secs_f64(),
            pressure: times.pressure.as_secs_f64(),
            forces: times.forces.as_secs_f64(),
            integrate: times.integrate.as_secs_f64(),
            checks: times.checks.as_secs_f64(),
        },
        simulated_time: sim.state.time,
    })
}

/// l0 (m) that gives about `particles` fluid particles in the scene's fluid blocks.
pub fn spacing_for(case: &Case, particles: usize) -> f64 {
    let area: f64 = case.file.scene.fluid.iter().map(|b| (b.max[0] - b.min[0]) * (b.max[1] - b.min[1])).sum();
    (area / particles.max(1) as f64).sqrt()
}
