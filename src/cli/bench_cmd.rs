//! `mpsdf bench`: solver throughput on a scene.

use clap::Args;

use super::{load_scene, with_threads, SolverArgs};
use crate::bench;

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Built-in scene name or scene file.
    #[arg(long, default_value = "dam-break")]
    scene: String,
    #[command(flatten)]
    solver: SolverArgs,
    /// Rescale l0 so the fluid blocks hold about this many fluid particles.
    #[arg(long)]
    particles: Option<usize>,
    /// Timed steps.
    #[arg(long, default_value_t = 100)]
    steps: u64,
    /// Untimed warm-up steps (after --warmup-time).
    #[arg(long, default_value_t = 20)]
    warmup: u64,
    /// Untimed warm-up in simulated seconds, so the timed steps see a flowing state.
    #[arg(long, default_value_t = 0.05)]
    warmup_time: f64,
    /// Also time a checkpoint of the final state at these zstd levels (e.g. 1,3,9).
    #[arg(long, value_delimiter = ',')]
    checkpoint_levels: Vec<i32>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

pub fn run(a: BenchArgs) -> anyhow::Result<u8> {
    let mut case = load_scene(&a.scene, &a.solver.set)?;
    if let Some(n) = a.particles {
        let mut set = a.solver.set.clone();
        set.push(("scene.spacing".into(), format!("{:e}", bench::spacing_for(&case, n))));
        case = load_scene(&a.scene, &set)?;
    }
    let (report, _) = with_threads(a.solver.threads, || bench::bench(&case, a.steps, bench::Warmup { time: a.warmup_time, steps: a.warmup }, a.solver.neighbor_search.into(), &a.checkpoint_levels))?;
    let r = report.map_err(|d| super::Exit { code: super::EXIT_DIVERGED, message: format!("benchmark scene {d}") })?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(0);
    }
    let s = &r.stage_seconds;
    let total = s.neighbours + s.density + s.pressure + s.forces + s.integrate + s.bed + s.checks;
    let pct = |x: f64| 100.0 * x / total.max(1e-12);
    println!(
        "{}: {} fluid and {} static particles ({} in all, l0 = {:.3e} m), {} steps, {} threads, {} search",
        r.scene, r.particles, r.static_particles, r.total_particles, r.spacing, r.steps, r.threads, r.neighbor_search
    );
    if r.active_set {
        println!("  active set: {:.0} deep STATIC particles skipped per step", r.deep_per_step);
    }
    println!("  {:.3} M (fluid + static) particle-steps/s ({:.3} s), {:.1} neighbours per particle, {:.2} list builds per step", r.particle_steps_per_second / 1e6, r.seconds, r.neighbors_per_particle, r.list_builds_per_step);
    println!(
        "  stages: neighbours {:.1} %, density {:.1} %, pressure {:.1} %, forces {:.1} %, integrate {:.1} %, bed {:.1} %, checks {:.1} %",
        pct(s.neighbours), pct(s.density), pct(s.pressure), pct(s.forces), pct(s.integrate), pct(s.bed), pct(s.checks)
    );
    for c in &r.checkpoints {
        println!(
            "  checkpoint zstd {}: {:.2} MB ({:.0} % of {:.2} MB raw) in {:.1} ms; {:.4} % of wall time at one per 300 s",
            c.zstd_level,
            c.bytes as f64 / 1e6,
            100.0 * c.bytes as f64 / c.raw_bytes as f64,
            c.raw_bytes as f64 / 1e6,
            c.seconds * 1e3,
            100.0 * c.overhead_at_default_cadence
        );
    }
    Ok(0)
}
