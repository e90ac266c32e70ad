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
    /// The seed's measure instead: wall time for simulated [T, T + span] from
    /// the scene's state at T (s), with cells and brute force on 1 and 2
    /// threads. The state comes from running the scene to T, from
    /// --from-checkpoint on (its time is T when --window-from is not given).
    #[arg(long, value_name = "T")]
    window_from: Option<f64>,
    /// Length of the window (s of simulated time).
    #[arg(long, default_value_t = 0.01)]
    window_span: f64,
    /// Start the window from this checkpoint of the scene (e.g. DIR/checkpoints/ckpt-….zck).
    #[arg(long, value_name = "FILE")]
    from_checkpoint: Option<std::path::PathBuf>,
    /// Instead: project the wall time of a seed scene at full resolution
    /// (`iwata`: l0 = 0.25 cm, t = 0–20 s) from costs per step measured now
    /// at representative states, along the flow history of a run of it.
    /// `--set` takes solver.* fields here (e.g. solver.neighbor_skin=0.12),
    /// applied to every measured state; the Courant numbers are --courants.
    #[arg(long, value_name = "SCENE", value_parser = ["iwata"])]
    project: Option<String>,
    /// With --project: the results.h5 of a run of the scene (any spacing),
    /// or a history saved from one with --save-history (.json), whose
    /// u_max(t) and mobile count set the steps and the particles. Default:
    /// the built-in history of the coarse run in campaigns/README.md.
    #[arg(long, value_name = "FILE", requires = "project")]
    history: Option<std::path::PathBuf>,
    /// With --project: also write the history used to this file (JSON),
    /// before measuring, for a later --history.
    #[arg(long, value_name = "FILE", requires = "project")]
    save_history: Option<std::path::PathBuf>,
    /// With --project: the Courant numbers to project at.
    #[arg(long, value_delimiter = ',', default_values_t = [0.01, 0.05], requires = "project")]
    courants: Vec<f64>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// `--project iwata`: measured costs per step, projected along a run's history.
fn project(a: &BenchArgs) -> anyhow::Result<u8> {
    use bench::project::{History, IWATA_HISTORY, IWATA_HISTORY_NAME};
    let cases = bench::project::projection_cases(&a.solver.set).map_err(super::invalid)?;
    let history = match &a.history {
        Some(path) => History::read(path),
        None => History::from_json(IWATA_HISTORY, IWATA_HISTORY_NAME),
    }
    .map_err(super::invalid)?;
    if let Some(out) = &a.save_history {
        std::fs::write(out, history.to_json()).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", out.display()))?;
    }
    let (report, _) =
        with_threads(a.solver.threads, || bench::project::project_iwata(history, &a.courants, a.steps, cases))?;
    let r = report.map_err(|m| super::Exit { code: super::EXIT_DIVERGED, message: format!("projection: {m}") })?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(0);
    }
    println!(
        "iwata-2013-entrainment at l0 = {:.2} cm, {} threads: cost per step measured at",
        r.spacing * 100.0,
        r.threads
    );
    for s in &r.states {
        println!(
            "  {:28} {:7} mobile / {:7} in all ({:6.0} deep): {:8.3} ms per step, {:.3} M mobile particle-steps/s; +{:.3} ms with a list build, +{:.3} ms with a fixed-set refresh, +{:.3} ms with a removal, +{:.3} ms with a column",
            s.label,
            s.mobile,
            s.total,
            s.deep_per_step,
            s.ms_per_step,
            s.mobile_particle_steps_per_second / 1e6,
            s.list_build_ms,
            s.bed_refresh_ms,
            s.removal_ms,
            s.column_ms
        );
    }
    let c = &r.costs;
    println!(
        "  fit: {:.3} ms + {:.4} µs per mobile particle per step; a list build {:.3} ms + {:.4} µs, a refresh {:.3} ms + {:.4} µs, a removal {:.3} ms + {:.4} µs, a column {:.3} ms + {:.4} µs",
        r.a_ms,
        r.b_us,
        c.list_build.a * 1e3,
        c.list_build.b * 1e6,
        c.bed_refresh.a * 1e3,
        c.bed_refresh.b * 1e6,
        c.removal.a * 1e3,
        c.removal.b * 1e6,
        c.column.a * 1e3,
        c.column.b * 1e6
    );
    println!(
        "history: {} (l0 = {:.3} cm, to t = {:.2} s; up to {:.0} mobile particles at full resolution)",
        r.history.source,
        r.history.spacing * 100.0,
        r.end_time,
        r.peak_mobile
    );
    for p in &r.projections {
        println!(
            "  C_u = {:<5}: {:.3e} steps, projected {:.2} h (of it, estimated: list builds {:.2} h, fixed-set refreshes {:.2} h, outflow removals {:.2} h, inflow columns {:.2} h)",
            p.courant, p.steps, p.hours, p.hours_list_builds, p.hours_bed_refreshes, p.hours_removals, p.hours_columns
        );
    }
    Ok(0)
}

/// `--window-from`: the seed's Table 2 measure (`bench::window_from`).
fn window(a: &BenchArgs, case: &crate::scene::Case) -> anyhow::Result<u8> {
    let state = match &a.from_checkpoint {
        Some(path) => Some(crate::checkpoint::read(path)?.state),
        None => None,
    };
    let to = a.window_from.unwrap_or(0.0);
    let threads = if a.solver.threads == 0 { rayon::current_num_threads() } else { a.solver.threads };
    let mut bar = crate::cli::progress::CaseBar::new(None, "to the window", to);
    let r = bench::window_from(case, state, to, a.window_span, threads, &mut |p| bar.update(p))
        .map_err(|m| super::Exit { code: super::EXIT_DIVERGED, message: format!("window benchmark: {m}") })?;
    bar.finish();
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(0);
    }
    println!(
        "{}: simulated {:.4}–{:.4} s from {} mobile + {} static particles ({} in all)",
        r.scene,
        r.from,
        r.from + r.span,
        r.fluid_particles,
        r.static_particles,
        r.total_particles
    );
    for w in &r.runs {
        println!(
            "  {:5} {} thread{}: {:.3} s wall, {} steps",
            w.neighbor_search,
            w.threads,
            if w.threads == 1 { " " } else { "s" },
            w.seconds,
            w.steps
        );
    }
    let t = |s: &str, n: usize| {
        r.runs.iter().find(|w| w.neighbor_search == s && w.threads == n).map_or(f64::NAN, |w| w.seconds)
    };
    println!(
        "  brute / cells: {:.1} (1 thread), {:.1} (2 threads); 1 / 2 threads: {:.2} (cells)",
        t("brute", 1) / t("cells", 1),
        t("brute", 2) / t("cells", 2),
        t("cells", 1) / t("cells", 2)
    );
    Ok(0)
}

pub fn run(a: BenchArgs) -> anyhow::Result<u8> {
    if a.project.is_some() {
        return project(&a);
    }
    let mut case = load_scene(&a.scene, &a.solver.set)?;
    if a.window_from.is_some() || a.from_checkpoint.is_some() {
        return window(&a, &case);
    }
    if let Some(n) = a.particles {
        let mut set = a.solver.set.clone();
        set.push(("scene.spacing".into(), format!("{:e}", bench::spacing_for(&case, n))));
        case = load_scene(&a.scene, &set)?;
    }
    let (report, _) = with_threads(a.solver.threads, || {
        bench::bench(
            &case,
            a.steps,
            bench::Warmup { time: a.warmup_time, steps: a.warmup },
            a.solver.neighbor_search.into(),
            &a.checkpoint_levels,
        )
    })?;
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
        println!(
            "  active set: {:.0} deep fixed particles (walls, dummies, bed) skipped per step, and the pair stages of {:.0} more with no mobile particle near",
            r.deep_per_step, r.quiet_per_step
        );
    }
    println!("  {:.3} M (fluid + static) particle-steps/s ({:.3} s), {:.1} neighbours per particle, {:.2} list builds per step", r.particle_steps_per_second / 1e6, r.seconds, r.neighbors_per_particle, r.list_builds_per_step);
    println!(
        "  {:.3} ms per step, {:.3} M mobile particle-steps/s, {:.3} s CPU ({:.3} ms CPU per step)",
        r.ms_per_step,
        r.mobile_particle_steps_per_second / 1e6,
        r.cpu_seconds,
        1e3 * r.cpu_seconds / r.steps.max(1) as f64
    );
    println!(
        "  stages: neighbours {:.1} %, density {:.1} %, pressure {:.1} %, forces {:.1} %, integrate {:.1} %, bed {:.1} %, checks {:.1} %",
        pct(s.neighbours), pct(s.density), pct(s.pressure), pct(s.forces), pct(s.integrate), pct(s.bed), pct(s.checks)
    );
    let o = &r.overheads;
    println!(
        "  a list build adds {:.3} ms to a step, a fixed-set refresh {:.3} ms, a removal {:.3} ms, a column of {} {:.3} ms (medians of {} rounds, against a {:.3} ms step)",
        o.list_build_ms, o.bed_refresh_ms, o.removal_ms, bench::COLUMN, o.column_ms, o.samples, o.plain_ms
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
