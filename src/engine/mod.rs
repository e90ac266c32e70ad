//! Runs one case: the step loop, output cadence and divergence policy. This
//! is where the pure solver meets output; it knows nothing of the CLI.
//!
//! A diverging run stops at the step that failed; every sample up to there is
//! already in the sink, and the sink's `finish` records the divergence and the
//! last particle state.

pub mod measure;

use std::time::Instant;

use crate::output::{AttrValue, Column, OutputError, Sink};
use crate::scene::Case;
use crate::sim::diagnostics::Divergence;
use crate::sim::neighbors::SearchMethod;
use crate::sim::stages::timestep::Limit;

/// Program version and the git commit it was built from.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
pub const GIT_COMMIT: &str = env!("MPSDF_GIT_COMMIT");

/// How the run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Completed,
    Diverged(Divergence),
}

/// What a finished (or stopped) run reports.
#[derive(Clone, Debug)]
pub struct RunSummary {
    pub outcome: Outcome,
    pub steps: u64,
    /// Simulated time reached (s).
    pub time: f64,
    pub wall_seconds: f64,
    pub samples: usize,
}

/// Progress of a running case, passed to the caller's callback.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    pub time: f64,
    pub end_time: f64,
    pub steps: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// Options that change how, not what, is computed.
#[derive(Clone, Copy, Debug, Default)]
pub struct RunOptions {
    pub search: SearchMethod,
    /// Threads of the rayon pool the caller installed (recorded in `/run`).
    pub threads: usize,
}

/// The series every run writes, then the scene's gauges.
pub fn columns(case: &Case) -> Vec<Column> {
    let mut c = vec![
        Column::real("t", "s", "simulated time"),
        Column::count("step", "time steps taken"),
        Column::real("dt", "s", "time step of the last step"),
        Column::count("dt_limit", "limit that bound the last step: 0 advective, 1 acoustic, 2 viscous, 3 body force, 4 ceiling"),
        Column::real("sound_speed", "m/s", "virtual sound speed c_s of the last step"),
        Column::real("u_max", "m/s", "largest fluid particle speed"),
        Column::count("n_particles", "number of fluid particles"),
        Column::real("total_fluid_volume", "m^2", "fluid volume per unit width (n_particles l0^2)"),
        Column::real("kinetic_energy", "J/m", "fluid kinetic energy per unit width"),
        Column::real("momentum_x", "kg/s", "fluid x momentum per unit width"),
        Column::real("momentum_y", "kg/s", "fluid y momentum per unit width"),
        Column::real("p_max", "Pa", "largest fluid pressure"),
    ];
    for l in Limit::ALL {
        c.push(Column::count(&format!("steps_{}", l.name()), &format!("steps since the previous sample bound by the {} limit", l.name())));
    }
    if case.file.scene.gauges.front.is_some() {
        c.push(Column::real("front_x", "m", "surge front: leading edge distance from the upstream inner wall"));
    }
    c
}

/// `/case` attributes: every resolved parameter, the scene text, provenance.
pub fn case_attributes(case: &Case) -> Vec<(String, AttrValue)> {
    let mut a: Vec<(String, AttrValue)> = case.flat_parameters().iter().map(|(k, v)| (k.clone(), AttrValue::from_toml(v))).collect();
    a.push(("scene_file".into(), AttrValue::Text(case.source_path.clone())));
    a.push(("scene_toml".into(), AttrValue::Text(case.source_text.clone())));
    let set: Vec<String> = case.overrides.iter().map(|(k, v)| format!("{k}={v}")).collect();
    a.push(("overrides".into(), AttrValue::Text(serde_json::to_string(&set).unwrap_or_default())));
    // Values the solver derives from the scene, so the file says what ran.
    let p = crate::scene::build::solver_params(&case.file, SearchMethod::Cells);
    a.push(("resolved.reference_depth".into(), AttrValue::Real(crate::scene::build::reference_depth(&case.file))));
    a.push(("resolved.u_floor".into(), AttrValue::Real(p.u_floor)));
    a.push(("resolved.max_speed".into(), AttrValue::Real(p.max_speed)));
    a.push(("resolved.n0".into(), AttrValue::Real(p.lattice_n.n0)));
    a.push(("resolved.n0_laplacian".into(), AttrValue::Real(p.lattice_lap.n0)));
    a.push(("resolved.lambda".into(), AttrValue::Real(p.lattice_lap.lambda)));
    a.push(("resolved.rho_sediment".into(), AttrValue::Real(p.rho_sediment)));
    a.push(("program_version".into(), AttrValue::Text(VERSION.into())));
    a.push(("git_commit".into(), AttrValue::Text(GIT_COMMIT.into())));
    a
}

/// Runs `case` to its end time (or divergence), writing to `sink`.
pub fn run(case: &Case, options: RunOptions, sink: &mut dyn Sink, progress: &mut dyn FnMut(Progress)) -> Result<RunSummary, EngineError> {
    let started = Instant::now();
    let mut sim = case.simulation(options.search);
    let h_ref = crate::scene::build::reference_depth(&case.file);
    let tallest = case.file.scene.fluid.iter().map(|b| b.max[1] - b.min[1]).fold(0.0, f64::max);
    if tallest > h_ref * (1.0 + 1e-9) {
        // MODEL.md §2.4: the sound-speed floor no longer bounds their compression.
        tracing::warn!("fluid {tallest} m deep lies deeper than solver.reference_depth = {h_ref} m: compression there exceeds 1/50");
    }
    let end_time = case.file.solver.end_time;
    let interval = case.file.solver.output_interval;
    let columns = columns(case);
    sink.begin(&columns, &case_attributes(case))?;

    let mut recorder = measure::Recorder::new(case);
    let mut samples = 0usize;
    let mut outcome = sim.check().err().map(Outcome::Diverged).unwrap_or(Outcome::Completed);
    if outcome == Outcome::Completed {
        sim.refresh_pressure();
        sink.sample(&recorder.sample(&sim))?;
        samples += 1;
    }
    let mut next_output = interval;
    // A sample is due when t reaches the next multiple of the interval; the
    // tolerance keeps float round-off from skipping or doubling a sample.
    let due = |t: f64, at: f64| t >= at - 1e-9 * interval;
    while outcome == Outcome::Completed && !due(sim.state.time, end_time) {
        match sim.step() {
            Ok(report) => recorder.note_step(&report),
            Err(d) => {
                tracing::info!("{d}");
                outcome = Outcome::Diverged(d);
                break;
            }
        }
        let t = sim.state.time;
        if due(t, next_output) || due(t, end_time) {
            // Every sampled state passes every check, walls included.
            if let Err(d) = sim.check() {
                tracing::info!("{d}");
                outcome = Outcome::Diverged(d);
                break;
            }
            sim.refresh_pressure();
            sink.sample(&recorder.sample(&sim))?;
            samples += 1;
            while due(t, next_output) {
                next_output += interval;
            }
            progress(Progress { time: t, end_time, steps: sim.state.step });
        }
    }

    if matches!(outcome, Outcome::Diverged(_)) && sim.state.step > 0 {
        // The failed state as a last row, so the series show how it went.
        sim.refresh_pressure();
        sink.sample(&recorder.sample(&sim))?;
        samples += 1;
    }
    let wall_seconds = started.elapsed().as_secs_f64();
    let mut run = vec![
        ("status".to_string(), AttrValue::Text(match &outcome { Outcome::Completed => "completed".into(), Outcome::Diverged(_) => "diverged".into() })),
        ("steps".into(), AttrValue::Int(sim.state.step as i64)),
        ("time".into(), AttrValue::Real(sim.state.time)),
        ("wall_seconds".into(), AttrValue::Real(wall_seconds)),
        ("threads".into(), AttrValue::Int(options.threads as i64)),
        ("neighbor_search".into(), AttrValue::Text(options.search.name().into())),
    ];
    if let Outcome::Diverged(d) = &outcome {
        run.push(("message".into(), AttrValue::Text(d.to_string())));
        run.push(("diverged_check".into(), AttrValue::Text(d.check.code().into())));
        run.push(("diverged_step".into(), AttrValue::Int(d.step as i64)));
        run.push(("diverged_time".into(), AttrValue::Real(d.time)));
        run.push(("diverged_particle".into(), AttrValue::Int(d.particle as i64)));
        run.push(("diverged_particle_id".into(), AttrValue::Int(d.id as i64)));
    }
    sink.finish(&run, &sim.state.particles)?;
    Ok(RunSummary { outcome, steps: sim.state.step, time: sim.state.time, wall_seconds, samples })
}
