//! Runs one case: the step loop, output cadence and divergence policy. This
//! is where the pure solver meets output; it knows nothing of the CLI.
//!
//! A diverging run stops at the step that failed; every sample up to there is
//! already in the sink, and the sink's `finish` records the divergence and the
//! last particle state.
//!
//! Checkpoints (when asked for) are written at step boundaries on the
//! policy's cadence, on a stop request, and once when the run ends; a run
//! started from a checkpoint ([`start_point`]) continues bit for bit as the
//! uninterrupted run would have.
//!
//! Particle frames (`solver.snapshot_interval`) go to the sink at t = 0 and
//! at the first step reaching each multiple of the interval. They only read
//! the state, so they change no bit of the run; on resume the sink keeps
//! the frames up to the checkpoint's step and the run writes the rest again.

mod course;
pub mod gauges;
pub mod job;
pub mod measure;
pub mod one_d;
pub mod series;

use course::Course;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::Arc;
use std::time::Instant;

use crate::checkpoint::policy::CheckpointPolicy;
use crate::checkpoint::store::{Store, Written};
use crate::checkpoint::{self, Checkpoint, CheckpointError};
use crate::output::{AttrValue, Column, OutputError, Sink};
use crate::scene::Case;
use crate::sim::diagnostics::Divergence;
use crate::sim::neighbors::SearchMethod;

pub use crate::{GIT_COMMIT, VERSION};

/// How the run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Completed,
    Diverged(Divergence),
    /// The 1D model (`scene.model = "1d"`) diverged: the cell and the check.
    DivergedCell(crate::oned::Divergence),
    /// Stopped at a step boundary on request; for an interrupt or a cancel a
    /// checkpoint of that step was written first.
    Stopped(StopReason),
}

/// Why a run was asked to stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// SIGINT/SIGTERM: checkpoint, then stop (the case is queued again).
    Interrupt,
    /// `mpsdf cancel`: checkpoint, then stop.
    Cancel,
    /// The worker lost its lease: stop at once, write nothing more (another
    /// worker may own the case now).
    LeaseLost,
}

/// Stop requests shared between the run and whoever watches it (signal
/// handlers, the heartbeat thread). Checked once per step.
#[derive(Clone, Debug, Default)]
pub struct Control {
    /// Set by the signal handlers.
    pub interrupt: Arc<AtomicBool>,
    other: Arc<AtomicU8>,
}

impl Control {
    /// A control whose interrupt flag is shared with others (one signal
    /// handler stops every case of a worker process).
    pub fn with_interrupt(interrupt: Arc<AtomicBool>) -> Self {
        Control { interrupt, other: Arc::default() }
    }

    pub fn request(&self, reason: StopReason) {
        match reason {
            StopReason::Interrupt => self.interrupt.store(true, Ordering::SeqCst),
            StopReason::Cancel => self.other.store(1, Ordering::SeqCst),
            StopReason::LeaseLost => self.other.store(2, Ordering::SeqCst),
        }
    }

    pub fn requested(&self) -> Option<StopReason> {
        match self.other.load(Ordering::SeqCst) {
            2 => Some(StopReason::LeaseLost),
            1 => Some(StopReason::Cancel),
            _ if self.interrupt.load(Ordering::SeqCst) => Some(StopReason::Interrupt),
            _ => None,
        }
    }
}

/// What a finished (or stopped) run reports.
#[derive(Clone, Debug)]
pub struct RunSummary {
    pub outcome: Outcome,
    pub steps: u64,
    /// Simulated time reached (s).
    pub time: f64,
    /// Wall-clock seconds of this attempt.
    pub wall_seconds: f64,
    /// Wall-clock seconds of all attempts together (resumes add up).
    pub total_wall_seconds: f64,
    pub samples: usize,
    /// The step this attempt resumed from, if it did.
    pub resumed_from: Option<u64>,
    /// Checkpoints this attempt wrote.
    pub checkpoints: Vec<Written>,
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
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("checkpoint {}: {what}; pass --force to resume anyway or --fresh to start over", path.display())]
    Mismatch { path: PathBuf, what: String },
    /// The scene cannot run with the 1D model (validation catches this first).
    #[error("{file}: field `{field}`: {message}")]
    Unmappable { file: String, field: String, message: String },
}

/// Periodic checkpoints of one case.
#[derive(Clone, Debug)]
pub struct Checkpointing {
    pub store: Store,
    pub policy: CheckpointPolicy,
    pub case_id: String,
    /// Canonical resolved parameters (JSON), stored to refuse mismatched resumes.
    pub params: String,
}

/// Options that change how, not what, is computed.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    pub search: SearchMethod,
    /// Threads of the rayon pool the caller installed (recorded in `/run`).
    pub threads: usize,
    pub checkpoints: Option<Checkpointing>,
    pub control: Control,
}

/// Where a run starts.
#[derive(Clone, Debug)]
pub enum Start {
    Fresh,
    /// From a periodic checkpoint.
    Resume {
        path: PathBuf,
        checkpoint: Box<Checkpoint>,
    },
    /// The newest checkpoint marks the run as ended: nothing to do.
    Finished {
        path: PathBuf,
        checkpoint: Box<Checkpoint>,
    },
}

/// Picks the start of a run from its checkpoint directory: the newest valid
/// checkpoint (damaged ones are skipped with a warning), refused if it was
/// written for other parameters or by another program version unless `force`.
pub fn start_point(c: &Checkpointing, force: bool) -> Result<Start, EngineError> {
    let (found, skipped) = c.store.latest_valid();
    for e in &skipped {
        tracing::warn!("skipping damaged checkpoint: {e}");
    }
    let Some((path, checkpoint)) = found else { return Ok(Start::Fresh) };
    let h = &checkpoint.header;
    if !force {
        if h.case_id != c.case_id || h.run.params != c.params {
            let what = describe_param_change(&h.run.params, &c.params);
            return Err(EngineError::Mismatch {
                path,
                what: format!("written for case {} with other parameters ({what})", h.case_id),
            });
        }
        if h.program_version != VERSION || h.git_commit != GIT_COMMIT {
            return Err(EngineError::Mismatch {
                path,
                what: format!(
                    "written by mpsdf {} ({}), this is {VERSION} ({GIT_COMMIT})",
                    h.program_version, h.git_commit
                ),
            });
        }
    }
    let checkpoint = Box::new(checkpoint);
    Ok(if checkpoint.header.run.finished {
        Start::Finished { path, checkpoint }
    } else {
        Start::Resume { path, checkpoint }
    })
}

/// "solver.courant: 0.05 → 0.1, …" between two canonical parameter objects.
pub fn describe_param_change(old: &str, new: &str) -> String {
    let parse = |s: &str| serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(s).unwrap_or_default();
    let (old, new) = (parse(old), parse(new));
    let mut keys: Vec<&String> = old.keys().chain(new.keys()).collect();
    keys.sort();
    keys.dedup();
    let changes: Vec<String> = keys
        .into_iter()
        .filter(|k| old.get(*k) != new.get(*k))
        .map(|k| {
            let show = |v: Option<&serde_json::Value>| v.map_or("(absent)".to_string(), |v| v.to_string());
            format!("{k}: {} -> {}", show(old.get(k)), show(new.get(k)))
        })
        .collect();
    match changes.len() {
        0 => "parameters differ".into(),
        n if n > 4 => format!("{} and {} more", changes[..4].join(", "), n - 4),
        _ => changes.join(", "),
    }
}

/// The series a case writes, in row order (the model's table in [`series`]).
pub fn columns(case: &Case) -> Vec<Column> {
    if case.file.scene.model == crate::scene::config::Model::OneD {
        return one_d::plan(&case.file).columns().to_vec();
    }
    measure::plan(case).columns().to_vec()
}

/// `/case` attributes: every resolved parameter, the scene text, provenance.
pub fn case_attributes(case: &Case) -> Vec<(String, AttrValue)> {
    let mut a: Vec<(String, AttrValue)> =
        case.flat_parameters().iter().map(|(k, v)| (k.clone(), AttrValue::from_toml(v))).collect();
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
    a.push(("resolved.rho_sediment".into(), AttrValue::Real(p.mixture.sigma)));
    a.push(("program_version".into(), AttrValue::Text(VERSION.into())));
    a.push(("git_commit".into(), AttrValue::Text(GIT_COMMIT.into())));
    a
}

/// Runs `case` from `start` to its end time (or divergence, or a stop
/// request), writing to `sink`. On resume the sink is rebuilt from the
/// checkpoint's rows, so rows written after that checkpoint are dropped.
pub fn run(
    case: &Case,
    start: Start,
    options: &RunOptions,
    sink: &mut dyn Sink,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunSummary, EngineError> {
    if case.file.scene.model == crate::scene::config::Model::OneD {
        return one_d::run(case, start, options, sink, progress);
    }
    let started = Instant::now();
    let mut sim = case.simulation(options.search);
    let h_ref = crate::scene::build::reference_depth(&case.file);
    // STATIC blocks (beds) do not flow, so they are not compressed by their own motion.
    let tallest =
        case.file.scene.fluid.iter().filter(|b| !b.is_static).map(|b| b.max[1] - b.min[1]).fold(0.0, f64::max);
    if tallest > h_ref * (1.0 + 1e-9) {
        // MODEL.md §2.4: the sound-speed floor no longer bounds their compression.
        tracing::warn!("fluid {tallest} m deep lies deeper than solver.reference_depth = {h_ref} m: compression there exceeds 1/50");
    }
    let (k, cu) = (case.file.solver.relaxation_k, case.file.solver.courant);
    if case.file.scene.physics.transfer && k >= 1.0 / (2.0 * cu) {
        // Seed eq. S6: the local-equilibrium assumption needs T = K Δt below l0 / (2 u_max).
        tracing::warn!("solver.relaxation_k = {k} ≥ 1/(2 C_u) = {}: the relaxation time exceeds the seed's local-equilibrium bound", 1.0 / (2.0 * cu));
    }
    let plan = measure::plan(case);
    let columns = plan.columns();
    sink.begin(columns, &case_attributes(case))?;
    // Frames are due at the multiples k·Δ of the snapshot interval, within
    // the same relative tolerance as samples.
    let snapshot = case.file.solver.snapshot_interval;
    let frame_due = |t: f64, k: u64| snapshot.is_some_and(|dt| t >= k as f64 * dt - 1e-9 * dt);
    // The first multiple not yet due at t: the next frame after a step at t.
    // It depends on t alone, so a resume finds it without the checkpoint
    // recording it.
    let first_frame_after = |t: f64| {
        let mut k = snapshot.map_or(0, |dt| ((t / dt).floor().max(0.0) as u64).saturating_sub(1));
        while frame_due(t, k) {
            k += 1;
        }
        k
    };

    let mut recorder = measure::Recorder::new(case);
    let mut course = Course::new(case, options, columns.len(), started);
    let end_time = course.end_time();
    let mut outcome = Outcome::Completed;
    match start {
        Start::Fresh => {
            sink.keep_frames(None)?;
            if let Err(d) = sim.check() {
                outcome = Outcome::Diverged(d);
            } else {
                sim.refresh_pressure();
                course.write(sink, plan.sample(&mut recorder, &sim))?;
                if frame_due(sim.state().time, 0) {
                    sink.frame(sim.state().time, sim.state().step, &sim.state().particles)?;
                }
            }
        }
        Start::Resume { path, checkpoint } | Start::Finished { path, checkpoint } => {
            let finished = checkpoint.header.run.finished;
            let Checkpoint { header, state, oned, series } = *checkpoint;
            if oned.is_some() {
                return Err(EngineError::Mismatch {
                    path,
                    what: "holds a 1D model state, this case runs the particle model".into(),
                });
            }
            if header.run.columns as usize != columns.len() {
                return Err(EngineError::Mismatch {
                    path,
                    what: format!("holds {} series, this case writes {}", header.run.columns, columns.len()),
                });
            }
            tracing::info!("resuming from {} (step {}, t = {} s)", path.display(), header.step, header.time);
            course.resume(sink, &header, series)?;
            recorder.restore(&header.run.limit_counts, header.run.last_step, &header.run.accumulators);
            sink.keep_frames(Some(header.step))?;
            sim.set_state(state);
            if finished {
                // Checkpoints do not hold n and P; the ended run wrote them
                // as of its last sample, and the rebuilt file must match.
                sim.refresh_pressure();
            }
        }
    }
    let mut next_frame = first_frame_after(sim.state().time);
    let save = |sim: &crate::sim::Simulation,
                recorder: &measure::Recorder,
                course: &Course,
                end: Option<&Outcome>|
     -> Result<Option<Written>, EngineError> {
        let Some(c) = &options.checkpoints else { return Ok(None) };
        let t0 = Instant::now();
        let end = end.map(|o| match o {
            Outcome::Diverged(d) => d.to_string(),
            _ => "completed".into(),
        });
        let position = course.position(c, recorder.save(), end);
        let bytes = checkpoint::encode(sim.state(), &position, &course.rows, &c.case_id, c.policy.zstd_level);
        let written = c.store.write(sim.state().step, &bytes, c.policy.keep, t0)?;
        tracing::debug!("checkpoint {} ({} bytes, {:.3} s)", written.path.display(), written.bytes, written.seconds);
        Ok(Some(written))
    };

    while outcome == Outcome::Completed && !course.at_end(sim.state().time) {
        match sim.step() {
            Ok(report) => recorder.note_step(&report, &sim),
            Err(d) => {
                tracing::info!("{d}");
                outcome = Outcome::Diverged(d);
                break;
            }
        }
        let t = sim.state().time;
        if course.sample_due(t) {
            // Every sampled state passes every check, walls included.
            if let Err(d) = sim.check() {
                tracing::info!("{d}");
                outcome = Outcome::Diverged(d);
                break;
            }
            sim.refresh_pressure();
            course.sampled(sink, plan.sample(&mut recorder, &sim), t)?;
            progress(Progress { time: t, end_time, steps: sim.state().step });
        }
        // Before any checkpoint of this step, so a checkpoint's frames are on disk.
        if frame_due(t, next_frame) {
            sink.frame(t, sim.state().step, &sim.state().particles)?;
            next_frame = first_frame_after(t);
        }
        if let Some(reason) = options.control.requested() {
            if reason != StopReason::LeaseLost {
                let written = save(&sim, &recorder, &course, None)?;
                course.checkpointed(written, sim.state().step, false);
            }
            outcome = Outcome::Stopped(reason);
            break;
        }
        if course.checkpoint_due(sim.state().step, t) {
            let written = save(&sim, &recorder, &course, None)?;
            course.checkpointed(written, sim.state().step, true);
        }
    }

    if let Outcome::Stopped(reason) = outcome {
        if reason != StopReason::LeaseLost {
            // n and P as every output has them (MODEL.md §2.2 item 11): the
            // step leaves them at r*, and the active set leaves deep ones stale.
            sim.refresh_pressure();
            sink.finish(&Course::interrupted(sim.state().step, sim.state().time), &sim.state().particles)?;
        }
        return Ok(course.summary(outcome, sim.state().step, sim.state().time));
    }
    if matches!(outcome, Outcome::Diverged(_)) && sim.state().step > 0 && course.resumed_from != Some(sim.state().step)
    {
        // The failed state as a last row, so the series show how it went.
        sim.refresh_pressure();
        course.write(sink, plan.sample(&mut recorder, &sim))?;
    }
    // The ended run, so that running it again finds nothing to do.
    let written = save(&sim, &recorder, &course, Some(&outcome))?;
    course.checkpointed(written, sim.state().step, false);
    let mut run = course.ended(matches!(outcome, Outcome::Diverged(_)), sim.state().step, sim.state().time);
    run.push(("neighbor_search".into(), AttrValue::Text(options.search.name().into())));
    run.push(("resumed".into(), AttrValue::Int(course.resumed_from.is_some() as i64)));
    if let Outcome::Diverged(d) = &outcome {
        run.push(("message".into(), AttrValue::Text(d.to_string())));
        run.push(("diverged_check".into(), AttrValue::Text(d.check.code().into())));
        run.push(("diverged_step".into(), AttrValue::Int(d.step as i64)));
        run.push(("diverged_time".into(), AttrValue::Real(d.time)));
        run.push(("diverged_particle".into(), AttrValue::Int(d.particle as i64)));
        run.push(("diverged_particle_id".into(), AttrValue::Int(d.id as i64)));
    }
    if let Some((attrs, data)) = recorder.profile_output(&sim) {
        sink.profile("steady", &attrs, &data)?;
    }
    for (name, attrs, data) in recorder.gauges().profiles() {
        sink.profile(&name, &attrs, &data)?;
    }
    run.extend(recorder.gauges().run_attributes());
    sink.finish(&run, &sim.state().particles)?;
    Ok(course.summary(outcome, sim.state().step, sim.state().time))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::MemorySink;

    fn case(sets: &[(&str, &str)]) -> Case {
        let sets: Vec<(String, String)> = sets.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        Case::from_text(include_str!("../../campaigns/dam-break.toml"), "dam-break.toml", &sets).unwrap()
    }

    fn checkpointing(dir: &std::path::Path, c: &Case, every_steps: u64) -> Checkpointing {
        Checkpointing {
            store: Store::open(dir).unwrap(),
            policy: CheckpointPolicy { every_steps, every_secs: 0.0, ..Default::default() },
            case_id: crate::campaign::case_id(&c.file),
            params: crate::campaign::canonical_params(&c.file).to_string(),
        }
    }

    #[test]
    fn resume_refuses_other_parameters_and_other_program_versions_unless_forced() {
        let dir = tempfile::tempdir().unwrap();
        let c = case(&[("scene.spacing", "0.0146"), ("solver.end_time", "0.02")]);
        let ck = checkpointing(dir.path(), &c, 30);
        let options = RunOptions { checkpoints: Some(ck.clone()), ..Default::default() };
        run(&c, Start::Fresh, &options, &mut MemorySink::default(), &mut |_| {}).unwrap();
        assert!(matches!(start_point(&ck, false).unwrap(), Start::Finished { .. }));

        // Other parameters: the message names what changed.
        let other = case(&[("scene.spacing", "0.0146"), ("solver.end_time", "0.02"), ("solver.courant", "0.04")]);
        let err = start_point(&checkpointing(dir.path(), &other, 30), false).unwrap_err().to_string();
        assert!(err.contains("solver.courant: 0.05 -> 0.04"), "{err}");
        assert!(start_point(&checkpointing(dir.path(), &other, 30), true).is_ok(), "--force");

        // Another program version wrote the newest checkpoint.
        let newest = ck.store.list().pop().unwrap();
        let mut old = crate::checkpoint::read(&newest.path).unwrap();
        old.header.program_version = "0.0.9".into();
        std::fs::write(&newest.path, crate::checkpoint::reencode(&old, 3)).unwrap();
        let err = start_point(&ck, false).unwrap_err().to_string();
        assert!(err.contains("written by mpsdf 0.0.9"), "{err}");
        assert!(start_point(&ck, true).is_ok());
    }

    /// A fresh run with checkpoints that is asked to stop (`reason`) at its n-th sample.
    fn stop_after_samples(c: &Case, ck: &Checkpointing, n: usize, reason: StopReason) -> (RunSummary, MemorySink) {
        let control = Control::default();
        let options = RunOptions { checkpoints: Some(ck.clone()), control: control.clone(), ..Default::default() };
        let mut sink = MemorySink::default();
        let mut samples = 0;
        let s = run(c, Start::Fresh, &options, &mut sink, &mut |_| {
            samples += 1;
            if samples == n {
                control.request(reason);
            }
        })
        .unwrap();
        (s, sink)
    }

    #[test]
    fn resumed_run_equals_the_straight_run_in_every_row() {
        let c = case(&[("scene.spacing", "0.0146"), ("solver.end_time", "0.05")]);
        let mut straight = MemorySink::default();
        run(&c, Start::Fresh, &RunOptions::default(), &mut straight, &mut |_| {}).unwrap();

        let dir = tempfile::tempdir().unwrap();
        let ck = checkpointing(dir.path(), &c, 23);
        // Stop after the first checkpoint via the control, as a signal would.
        let (s, _) = stop_after_samples(&c, &ck, 3, StopReason::Interrupt);
        assert_eq!(s.outcome, Outcome::Stopped(StopReason::Interrupt));
        let start = start_point(&ck, false).unwrap();
        assert!(matches!(start, Start::Resume { .. }));
        let mut resumed = MemorySink::default();
        let options = RunOptions { checkpoints: Some(ck), ..Default::default() };
        let s = run(&c, start, &options, &mut resumed, &mut |_| {}).unwrap();
        assert!(s.resumed_from.is_some());
        assert_eq!(resumed.rows.len(), straight.rows.len());
        assert_eq!(bits(&resumed.rows), bits(&straight.rows));
    }

    /// The profile gauge's bins and sample count travel in the checkpoint's
    /// typed accumulators: a run stopped while the profile is averaging
    /// resumes to the same rows and the same `/profiles/steady`.
    #[test]
    fn a_resume_while_the_profile_gauge_averages_gives_the_same_profile() {
        let sets: Vec<(String, String)> = [
            ("solver.end_time", "0.06"),
            ("solver.output_interval", "0.01"),
            ("scene.gauges.profile.start_time", "0.015"),
        ]
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
        let text = include_str!("../../campaigns/uniform-flow-rigid-18.toml");
        let c = Case::from_text(text, "uniform-flow-rigid-18.toml", &sets).unwrap();
        let mut straight = MemorySink::default();
        run(&c, Start::Fresh, &RunOptions::default(), &mut straight, &mut |_| {}).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let ck = checkpointing(dir.path(), &c, 7);
        // Stopped at the fourth sample (t = 0.03 s): two samples are in the profile.
        let (s, _) = stop_after_samples(&c, &ck, 4, StopReason::Interrupt);
        assert_eq!(s.outcome, Outcome::Stopped(StopReason::Interrupt));
        let start = start_point(&ck, false).unwrap();
        let Start::Resume { checkpoint, .. } = &start else { panic!("a checkpoint to resume from") };
        let saved = checkpoint.header.run.accumulators.profile.as_ref().expect("the profile's sums are saved");
        assert!(saved.samples > 0 && !saved.bins.is_empty(), "{saved:?}");
        let mut resumed = MemorySink::default();
        run(&c, start, &RunOptions { checkpoints: Some(ck), ..Default::default() }, &mut resumed, &mut |_| {}).unwrap();
        assert_eq!(bits(&resumed.rows), bits(&straight.rows));
        let profile = |sink: &MemorySink| {
            let (_, attrs, data) = sink.profiles.iter().find(|p| p.0 == "steady").expect("/profiles/steady").clone();
            let data: Vec<Vec<u64>> = data.iter().map(|d| d.2.iter().map(|v| v.to_bits()).collect()).collect();
            (format!("{attrs:?}"), data)
        };
        assert_eq!(profile(&resumed), profile(&straight));
    }

    /// Every value of every row, as bits.
    fn bits(rows: &[Vec<f64>]) -> Vec<u64> {
        rows.iter().flatten().map(|v| v.to_bits()).collect()
    }

    /// Every field of every frame, as bits.
    fn frame_bits(frames: &[(f64, u64, crate::sim::particles::Particles)]) -> Vec<(u64, u64, Vec<u64>)> {
        frames
            .iter()
            .map(|(t, step, p)| {
                let mut b: Vec<u64> =
                    [&p.x, &p.y, &p.vx, &p.vy, &p.c].iter().flat_map(|v| v.iter().map(|x| x.to_bits())).collect();
                b.extend(p.id.iter().copied());
                b.extend(p.kind.iter().map(|k| k.code() as u64));
                (t.to_bits(), *step, b)
            })
            .collect()
    }

    #[test]
    fn frames_come_at_the_multiples_of_the_interval_and_a_resume_rewrites_the_lost_ones() {
        let c =
            case(&[("scene.spacing", "0.0146"), ("solver.end_time", "0.05"), ("solver.snapshot_interval", "0.0125")]);
        let mut straight = MemorySink::default();
        run(&c, Start::Fresh, &RunOptions::default(), &mut straight, &mut |_| {}).unwrap();
        let times: Vec<f64> = straight.frames.iter().map(|f| f.0).collect();
        assert_eq!(times.len(), 5, "t = 0 and 4 multiples of 0.0125 s: {times:?}");
        assert_eq!(times[0], 0.0);
        for (k, t) in times.iter().enumerate().skip(1) {
            let at = k as f64 * 0.0125;
            assert!(*t >= at - 1e-11 && *t < at + 2e-3, "frame {k} at {t} s");
        }
        // Frames read the state only: the series are those of a run without them.
        let mut plain = MemorySink::default();
        run(
            &case(&[("scene.spacing", "0.0146"), ("solver.end_time", "0.05")]),
            Start::Fresh,
            &RunOptions::default(),
            &mut plain,
            &mut |_| {},
        )
        .unwrap();
        assert_eq!(plain.rows, straight.rows);
        assert!(plain.frames.is_empty());

        // Lose the lease after periodic checkpoints: frames written after
        // the last checkpoint must be dropped and written again.
        let dir = tempfile::tempdir().unwrap();
        let ck = checkpointing(dir.path(), &c, 23);
        // The sample at t = 0.025 s: frame 2 follows in the same step, then the stop.
        let (s, first) = stop_after_samples(&c, &ck, 5, StopReason::LeaseLost);
        assert_eq!(s.outcome, Outcome::Stopped(StopReason::LeaseLost));
        let start = start_point(&ck, false).unwrap();
        let Start::Resume { checkpoint, .. } = &start else { panic!("a checkpoint to resume from") };
        let at = checkpoint.header.step;
        assert!(first.frames.iter().any(|f| f.1 > at), "some frames came after the checkpoint (step {at})");
        let mut resumed = MemorySink { frames: first.frames.clone(), ..Default::default() };
        run(&c, start, &RunOptions { checkpoints: Some(ck), ..Default::default() }, &mut resumed, &mut |_| {}).unwrap();
        assert_eq!(frame_bits(&resumed.frames), frame_bits(&straight.frames));
    }
}
