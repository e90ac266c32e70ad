//! `mpsdf bench --project iwata`: the wall time of the seed's full-resolution
//! entrainment case (l0 = 0.25 cm, t = 0–20 s) projected from costs per step
//! measured now, on this machine, at representative states of it.
//!
//! Cost model: a step costs a + b·m, m the mobile particles (the deep bed
//! costs nothing per step, issue 12). a and b come from a least-squares line
//! through measured states: the Iwata scene itself shortly after the start
//! (few mobile particles over the whole 78 000-particle bed: mostly a) and
//! the entrainment state (`campaigns/bench-entrainment.toml`, a 5 m erodible
//! bed under a flowing layer) at three layer depths (b). The steps follow
//! the flow history of a run of the scene (u_max(t) and the mobile count,
//! scaled by (l0_run / l0)² to full resolution): Δt = the solver's own
//! `timestep::choose` at each output interval, at each Courant number asked.
//!
//! Four events add to a step, and the measured states, barely flowing, see
//! them far less often than the run does; their costs are measured at the
//! same states (`bench::StepOverheads`, each a line in m as well), and the
//! builds the timed steps included are taken out of the step's own cost.
//! Their rates are estimates from the history, each capped at one per step:
//! - a neighbour-list build once the fastest particle has moved skin/2
//!   (u_max Δt / (skin/2) per step);
//! - a refresh of the fixed set's cache at the end of a step in which particles
//!   stopped or were mobilised (`StaticBed::refreshed`), one per such transition (counted from the
//!   deposited and eroded sediment volumes as if each particle carried
//!   c* l0²: more where several share a step, fewer where a particle stops
//!   below c*);
//! - a removal at the outflow (arrays compacted, lists and cache
//!   renumbered, no build), at most one per particle removed;
//! - a column appended at the inflow (lists and cache extended, no build),
//!   one per `scene.inflow.columns` particles that entered.

use serde::{Deserialize, Serialize};

use super::{bench, Warmup};
use crate::scene::Case;
use crate::sim::neighbors::SearchMethod;
use crate::sim::stages::timestep;

/// The scenes, built in so the command runs from any directory.
pub const IWATA_SCENE: &str = include_str!("../../campaigns/iwata-2013-entrainment.toml");
pub const ENTRAINMENT_SCENE: &str = include_str!("../../campaigns/bench-entrainment.toml");

/// Layer tops (m) of the entrainment states: 1, 2 and 4 cm over the 10 cm bed.
const LAYER_TOPS: [f64; 3] = [0.11, 0.12, 0.14];

/// The flow of a coarse run of the scene (`campaigns/README.md`), saved
/// with `--save-history`: the projection's default, so that it takes
/// minutes rather than the run's hours. The flow does not depend on the
/// machine; the costs along it are measured on each.
pub const IWATA_HISTORY: &str = include_str!("../../campaigns/iwata-coarse-history.json");
pub const IWATA_HISTORY_NAME: &str = "campaigns/iwata-coarse-history.json (built in)";

/// The flow of a run of the scene, one row per output sample.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct History {
    /// Where it came from (a results file).
    pub source: String,
    /// Particle spacing of that run (m).
    pub spacing: f64,
    /// Sample times (s), the largest fluid speed (m/s) and the mobile particle count.
    pub t: Vec<f64>,
    pub u_max: Vec<f64>,
    pub mobile: Vec<f64>,
    /// Particles that stopped or were mobilised since the previous sample
    /// (at the run's spacing; 0 at the first sample and without a bed).
    pub transitions: Vec<f64>,
    /// Particles added at the inflow and removed at the outflow since the
    /// previous sample (at the run's spacing; 0 at the first sample).
    pub inflow: Vec<f64>,
    pub outflow: Vec<f64>,
}

/// Per-sample increments of a cumulative series (0 at the first sample).
fn increments(v: &[f64]) -> Vec<f64> {
    std::iter::once(0.0).chain(v.windows(2).map(|w| (w[1] - w[0]).max(0.0))).collect()
}

impl History {
    /// A history saved as JSON (`.json`, see [`History::to_json`]) or the
    /// flow of a finished (or running) case from its `results.h5`.
    pub fn read(path: &std::path::Path) -> Result<History, String> {
        if path.extension().is_some_and(|e| e == "json") {
            let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
            return History::from_json(&text, &path.display().to_string());
        }
        History::read_results(path)
    }

    /// A history saved by [`History::to_json`]; `name` says where it came from in messages.
    pub fn from_json(text: &str, name: &str) -> Result<History, String> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let h: History =
            serde_path_to_error::deserialize(de).map_err(|e| format!("{name}: {}: {}", e.path(), e.inner()))?;
        h.check().map_err(|m| format!("{name}: {m}"))?;
        Ok(History { source: format!("{name}, saved from {}", h.source), ..h })
    }

    /// The history as one JSON object, every f64 to the bit.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("plain numbers and a string") + "\n"
    }

    /// What the projection needs of a history: a positive spacing and at
    /// least two samples of increasing, finite times, every series as long as t.
    fn check(&self) -> Result<(), String> {
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return Err(format!("spacing: {} m is not a positive length", self.spacing));
        }
        if self.t.len() < 2 {
            return Err("t: the history needs at least two samples".to_string());
        }
        if let Some(k) = (1..self.t.len()).find(|&k| !(self.t[k].is_finite() && self.t[k] > self.t[k - 1])) {
            return Err(format!("t: sample {k} ({} s) does not follow {} s", self.t[k], self.t[k - 1]));
        }
        let series = [
            ("u_max", &self.u_max),
            ("mobile", &self.mobile),
            ("transitions", &self.transitions),
            ("inflow", &self.inflow),
            ("outflow", &self.outflow),
        ];
        for (name, v) in series {
            if v.len() != self.t.len() {
                return Err(format!("{name}: {} samples, t has {}", v.len(), self.t.len()));
            }
            if let Some(k) = v.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(format!("{name}: sample {k} ({}) is not a finite value ≥ 0", v[k]));
            }
        }
        Ok(())
    }

    /// The flow of a finished (or running) case from its `results.h5`:
    /// `/series/t`, `u_max`, `n_particles` and `/case` `scene.spacing`.
    fn read_results(path: &std::path::Path) -> Result<History, String> {
        use crate::output::hdf5::{case_real, read_series};
        let series = |name: &str| read_series(path, name).map_err(|e| e.to_string());
        let spacing = case_real(path, "scene.spacing")
            .map_err(|e| e.to_string())?
            .ok_or_else(|| format!("{}: no /case attribute scene.spacing", path.display()))?;
        // `mobile` is the series n_particles; `check` below tests the lengths.
        let (t, u_max, mobile) = (series("t")?, series("u_max")?, series("n_particles")?);
        // Series a run without a bed, an inflow or an outflow lacks count nothing.
        let counts = |name: &str| match series(name) {
            Ok(v) if v.len() == t.len() => increments(&v),
            _ => {
                tracing::warn!("{}: no series {name} as long as t; the projection counts none", path.display());
                vec![0.0; t.len()]
            }
        };
        let c_star = case_real(path, "scene.material.packed_concentration").map_err(|e| e.to_string())?;
        let transitions = match c_star {
            Some(c_star) => {
                let per_particle = 1.0 / (c_star * spacing * spacing);
                counts("budget/deposited")
                    .iter()
                    .zip(counts("budget/eroded"))
                    .map(|(d, e)| (d + e) * per_particle)
                    .collect()
            }
            None => vec![0.0; t.len()],
        };
        let (inflow, outflow) = (counts("inflow_particles"), counts("outflow_particles"));
        let h = History { source: path.display().to_string(), spacing, t, u_max, mobile, transitions, inflow, outflow };
        h.check().map_err(|m| format!("{}: {m}", path.display()))?;
        Ok(h)
    }
}

/// One measured state.
#[derive(Clone, Debug, Serialize)]
pub struct MeasuredState {
    pub label: String,
    pub mobile: usize,
    pub static_particles: usize,
    pub total: usize,
    pub deep_per_step: f64,
    pub steps: u64,
    /// Wall time per step (ms) and mobile particle-steps per second.
    pub ms_per_step: f64,
    pub mobile_particle_steps_per_second: f64,
    /// `ms_per_step` less the list builds and the one forced refresh that the
    /// timed steps included: the cost of a step with neither (ms).
    pub steady_ms: f64,
    /// What a list build, a fixed-set refresh, a removal and an appended column add to a step (ms).
    pub list_build_ms: f64,
    pub bed_refresh_ms: f64,
    pub removal_ms: f64,
    pub column_ms: f64,
}

/// The projection at one Courant number.
#[derive(Clone, Debug, Serialize)]
pub struct Projected {
    pub courant: f64,
    /// Steps for t = 0 to the history's end, and the projected wall time (h).
    pub steps: f64,
    pub hours: f64,
    /// The parts of `hours` spent in list builds, fixed-set refreshes,
    /// outflow removals and inflow columns (estimates).
    pub hours_list_builds: f64,
    pub hours_bed_refreshes: f64,
    pub hours_removals: f64,
    pub hours_columns: f64,
}

/// A cost in seconds per step, a + b·m for m mobile particles.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Line {
    pub a: f64,
    pub b: f64,
}

impl Line {
    /// The cost at m mobile particles; a line fitted to noisy overheads can
    /// dip below 0 far from its points, and no event saves time.
    pub fn at(&self, m: f64) -> f64 {
        (self.a + self.b * m).max(0.0)
    }
}

/// The fitted costs (s) of a step, and what each event adds to one.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Costs {
    pub step: Line,
    pub list_build: Line,
    pub bed_refresh: Line,
    pub removal: Line,
    pub column: Line,
}

#[derive(Clone, Debug, Serialize)]
pub struct ProjectReport {
    pub threads: usize,
    pub spacing: f64,
    pub states: Vec<MeasuredState>,
    /// Fitted cost per step: a (ms) + b (µs) per mobile particle.
    pub a_ms: f64,
    pub b_us: f64,
    /// All fitted lines (s, s per mobile particle).
    pub costs: Costs,
    pub history: History,
    /// Largest mobile count of the history at full resolution.
    pub peak_mobile: f64,
    pub end_time: f64,
    pub projections: Vec<Projected>,
}

/// Measures one state: warm up `warmup` simulated seconds, time `steps` steps.
fn measure(label: &str, case: &Case, warmup: f64, steps: u64) -> Result<MeasuredState, String> {
    let r = bench(case, steps, Warmup { time: warmup, steps: 3 }, SearchMethod::Cells, &[])
        .map_err(|d| format!("{label}: {d}"))?;
    let o = &r.overheads;
    // The timed steps start from dropped lists and cache (`bench`).
    let steady_ms = r.ms_per_step - r.list_builds_per_step * o.list_build_ms - o.bed_refresh_ms / r.steps.max(1) as f64;
    Ok(MeasuredState {
        label: label.to_string(),
        mobile: r.particles,
        static_particles: r.static_particles,
        total: r.total_particles,
        deep_per_step: r.deep_per_step,
        steps: r.steps,
        ms_per_step: r.ms_per_step,
        mobile_particle_steps_per_second: r.mobile_particle_steps_per_second,
        steady_ms,
        list_build_ms: o.list_build_ms,
        bed_refresh_ms: o.bed_refresh_ms,
        removal_ms: o.removal_ms,
        column_ms: o.column_ms,
    })
}

/// Least-squares line y = a + b x.
pub fn fit_line(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (sx, sy) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mx, my) = (sx / n, sy / n);
    let (sxy, sxx) =
        points.iter().fold((0.0, 0.0), |(a, b), p| (a + (p.0 - mx) * (p.1 - my), b + (p.0 - mx) * (p.0 - mx)));
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (my - b * mx, b)
}

/// Steps and wall time over the history at one Courant number, for the
/// costs `c` (see the module's cost model).
pub fn project(iwata: &Case, history: &History, courant: f64, c: &Costs) -> Projected {
    let mut params = crate::scene::build::solver_params(&iwata.file, SearchMethod::Cells);
    params.courant = courant;
    let g = params.gravity[0].hypot(params.gravity[1]);
    let scale = (history.spacing / params.l0).powi(2);
    // Particles per column the inflow appends, at full resolution.
    let columns = iwata.file.scene.inflow.as_ref().map_or(1.0, |f| f.columns.max(1) as f64);
    let (mut steps, mut seconds) = (0.0, 0.0);
    let (mut builds_s, mut refresh_s, mut removal_s, mut column_s) = (0.0, 0.0, 0.0, 0.0);
    for k in 1..history.t.len() {
        let span = history.t[k] - history.t[k - 1];
        let dt = timestep::choose(&params, history.u_max[k], g).dt;
        let n = span / dt;
        let m = history.mobile[k] * scale;
        let moved = if params.skin > 0.0 { history.u_max[k] * dt / (0.5 * params.skin) } else { 1.0 };
        let (inflow, outflow) = (history.inflow[k] * scale / columns, history.outflow[k] * scale);
        let builds = moved.min(1.0);
        let refreshes = (history.transitions[k] * scale / n).min(1.0);
        let (removals, columns) = ((outflow / n).min(1.0), (inflow / n).min(1.0));
        steps += n;
        builds_s += n * builds * c.list_build.at(m);
        refresh_s += n * refreshes * c.bed_refresh.at(m);
        removal_s += n * removals * c.removal.at(m);
        column_s += n * columns * c.column.at(m);
        seconds += n * c.step.at(m);
    }
    let h = 1.0 / 3600.0;
    Projected {
        courant,
        steps,
        hours: (seconds + builds_s + refresh_s + removal_s + column_s) * h,
        hours_list_builds: builds_s * h,
        hours_bed_refreshes: refresh_s * h,
        hours_removals: removal_s * h,
        hours_columns: column_s * h,
    }
}

/// Least-squares [`Line`] through (mobile, cost in ms) points, in seconds.
fn fit_ms(points: impl Iterator<Item = (usize, f64)>) -> Line {
    let points: Vec<(f64, f64)> = points.map(|(m, ms)| (m as f64, ms * 1e-3)).collect();
    let (a, b) = fit_line(&points);
    Line { a, b }
}

/// The scenes a projection measures: the Iwata scene itself and the
/// entrainment state at each of [`LAYER_TOPS`], labelled, with `solver`
/// overrides (`solver.*` fields only, e.g. the Verlet skin) applied to
/// every one, so that a speed setting is judged on the whole run before a
/// run uses it. The Courant number is not one of them: the projection
/// takes its own (`--courants`).
pub fn projection_cases(solver: &[(String, String)]) -> Result<(Case, Vec<(String, Case)>), String> {
    if let Some((key, _)) = solver.iter().find(|(k, _)| !k.starts_with("solver.")) {
        return Err(format!("--set {key}: a projection takes solver.* overrides only (its scenes are built in)"));
    }
    if solver.iter().any(|(k, _)| k == "solver.courant") {
        return Err("--set solver.courant: a projection takes its Courant numbers from --courants".to_string());
    }
    let iwata = Case::from_text(IWATA_SCENE, "iwata-2013-entrainment (built in)", solver).map_err(|e| e.to_string())?;
    let mut states = vec![];
    for top in LAYER_TOPS {
        let mut set = vec![
            ("scene.fluid.1.max.1".to_string(), format!("{top}")),
            ("solver.reference_depth".to_string(), format!("{top}")),
        ];
        set.extend(solver.iter().cloned());
        let case =
            Case::from_text(ENTRAINMENT_SCENE, "bench-entrainment (built in)", &set).map_err(|e| e.to_string())?;
        states.push((format!("entrainment, layer {:.0} cm", (top - 0.1) * 100.0), case));
    }
    Ok((iwata, states))
}

/// Measures the states of [`projection_cases`] (`cases`) and projects the
/// Iwata run at each Courant number; `steps` timed steps per state.
pub fn project_iwata(
    history: History,
    courants: &[f64],
    steps: u64,
    cases: (Case, Vec<(String, Case)>),
) -> Result<ProjectReport, String> {
    let (iwata, entrainment) = cases;
    let mut states = vec![measure("iwata t = 0.01 s", &iwata, 0.01, steps)?];
    for (label, case) in &entrainment {
        states.push(measure(label, case, 0.002, steps)?);
    }
    let costs = Costs {
        step: fit_ms(states.iter().map(|s| (s.mobile, s.steady_ms))),
        list_build: fit_ms(states.iter().map(|s| (s.mobile, s.list_build_ms))),
        bed_refresh: fit_ms(states.iter().map(|s| (s.mobile, s.bed_refresh_ms))),
        removal: fit_ms(states.iter().map(|s| (s.mobile, s.removal_ms))),
        column: fit_ms(states.iter().map(|s| (s.mobile, s.column_ms))),
    };
    let scale = (history.spacing / iwata.file.scene.spacing).powi(2);
    let peak_mobile = history.mobile.iter().fold(0.0f64, |m, &v| m.max(v * scale));
    let projections = courants.iter().map(|&c| project(&iwata, &history, c, &costs)).collect();
    Ok(ProjectReport {
        threads: rayon::current_num_threads(),
        spacing: iwata.file.scene.spacing,
        states,
        a_ms: costs.step.a * 1e3,
        b_us: costs.step.b * 1e6,
        costs,
        end_time: history.t.last().copied().unwrap_or(0.0),
        peak_mobile,
        history,
        projections,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solver_overrides_reach_every_measured_scene_and_others_are_refused() {
        let set = [("solver.neighbor_skin".to_string(), "0.12".to_string())];
        let (iwata, entrainment) = projection_cases(&set).unwrap();
        assert_eq!(entrainment.len(), LAYER_TOPS.len());
        for case in std::iter::once(&iwata).chain(entrainment.iter().map(|(_, c)| c)) {
            assert_eq!(case.file.solver.neighbor_skin, 0.12);
        }
        // The layer tops stay the projection's own.
        let depths: Vec<Option<f64>> = entrainment.iter().map(|(_, c)| c.file.solver.reference_depth).collect();
        assert_eq!(depths, LAYER_TOPS.map(Some));
        let (plain, _) = projection_cases(&[]).unwrap();
        assert_eq!(plain.file.solver.neighbor_skin, 0.4);
        for key in ["scene.spacing", "solver.courant"] {
            let err = projection_cases(&[(key.to_string(), "0.01".to_string())]).unwrap_err();
            assert!(err.contains(key), "{err}");
        }
        let err = projection_cases(&[("solver.neighbor_skin".to_string(), "-1".to_string())]).unwrap_err();
        assert!(err.contains("solver.neighbor_skin"), "{err}");
    }

    #[test]
    fn the_line_fit_recovers_a_line() {
        let (a, b) = fit_line(&[(0.0, 2.0), (10.0, 7.0), (20.0, 12.0)]);
        assert!((a - 2.0).abs() < 1e-12 && (b - 0.5).abs() < 1e-12, "{a} {b}");
    }

    fn iwata_params() -> (Case, crate::sim::params::SolverParams) {
        let iwata = Case::from_text(IWATA_SCENE, "iwata", &[]).unwrap();
        let mut params = crate::scene::build::solver_params(&iwata.file, SearchMethod::Cells);
        params.courant = 0.01;
        (iwata, params)
    }

    fn steady(spacing: f64, u_max: f64, mobile: f64, transitions: f64) -> History {
        let t: Vec<f64> = (0..=20).map(|k| k as f64).collect();
        let n = t.len();
        let mut transitions = vec![transitions; n];
        transitions[0] = 0.0;
        let none = vec![0.0; n];
        History {
            source: "test".into(),
            spacing,
            u_max: vec![u_max; n],
            mobile: vec![mobile; n],
            transitions,
            inflow: none.clone(),
            outflow: none,
            t,
        }
    }

    const COSTS: Costs = Costs {
        step: Line { a: 1e-3, b: 1e-6 },
        list_build: Line { a: 2e-3, b: 3e-6 },
        bed_refresh: Line { a: 5e-3, b: 4e-6 },
        removal: Line { a: 7e-4, b: 2e-7 },
        column: Line { a: 9e-4, b: 3e-7 },
    };

    /// A still flow at the floor speed: steps = T / Δt with Δt = C_u l0 / u_floor,
    /// and the time is steps × (a + b m) with m scaled to full resolution.
    #[test]
    fn a_steady_history_projects_steps_times_cost() {
        let (iwata, params) = iwata_params();
        let history = steady(2.0 * params.l0, 0.0, 100.0, 0.0);
        let p = project(&iwata, &history, 0.01, &COSTS);
        let dt = timestep::choose(&params, 0.0, 9.81).dt;
        assert!((p.steps - 20.0 / dt).abs() < 1e-6 * p.steps, "{} vs {}", p.steps, 20.0 / dt);
        let cost = 1e-3 + 1e-6 * 400.0;
        assert!((p.hours * 3600.0 - p.steps * cost).abs() < 1e-9 * p.hours * 3600.0);
        let events = (p.hours_list_builds, p.hours_bed_refreshes, p.hours_removals, p.hours_columns);
        assert_eq!(events, (0.0, 0.0, 0.0, 0.0), "nothing moves, stops, leaves or enters");
    }

    /// Where the Courant limit binds, the fastest particle moves C_u l0 per
    /// step, so with the scene's skin of 0.4 l0 a list is built every
    /// 0.2 / 0.01 = 20 steps; and T transitions per sample (at the run's
    /// spacing, 4 T at full resolution) cost at most 4 T refreshes.
    #[test]
    fn list_builds_follow_the_skin_and_refreshes_the_transitions() {
        let (iwata, params) = iwata_params();
        assert!((params.skin / params.l0 - 0.4).abs() < 1e-12, "the scene's skin is 0.4 l0");
        let u = 2.0;
        let dt = timestep::choose(&params, u, 9.81).dt;
        assert!((u * dt - 0.01 * params.l0).abs() < 1e-9 * params.l0, "the Courant limit binds at {u} m/s");
        let steps_per_sample = 1.0 / dt;
        let transitions = 0.1 * steps_per_sample / 4.0;
        let p = project(&iwata, &steady(2.0 * params.l0, u, 100.0, transitions), 0.01, &COSTS);
        let m = 400.0;
        let want_builds = p.steps / 20.0 * (2e-3 + 3e-6 * m) / 3600.0;
        assert!(
            (p.hours_list_builds - want_builds).abs() < 1e-9 * want_builds,
            "{} vs {want_builds}",
            p.hours_list_builds
        );
        let want_refresh = 0.1 * p.steps * (5e-3 + 4e-6 * m) / 3600.0;
        assert!((p.hours_bed_refreshes - want_refresh).abs() < 1e-9 * want_refresh);
        let plain = p.steps * (1e-3 + 1e-6 * m) / 3600.0;
        assert!((p.hours - plain - want_builds - want_refresh).abs() < 1e-9 * p.hours);
    }

    /// Each inflow column (`scene.inflow.columns` particles at full
    /// resolution) is one appended column and each particle removed at the
    /// outflow at most one removal, and neither a build or a refresh; a
    /// zero skin builds every step; and no rate exceeds one per step.
    #[test]
    fn inflow_columns_and_outflow_removals_are_counted_and_no_rate_exceeds_one_per_step() {
        let (iwata, params) = iwata_params();
        let columns = iwata.file.scene.inflow.as_ref().unwrap().columns as f64;
        assert_eq!(columns, 4.0, "the shipped scene's inflow column");
        let dt = timestep::choose(&params, 0.0, 9.81).dt;
        let n = 1.0 / dt; // steps per 1 s sample
        let mut h = steady(2.0 * params.l0, 0.0, 100.0, 0.0);
        // 0.1 n columns in and 0.05 n particles out per sample, at full resolution (scale 4).
        h.inflow = vec![0.1 * n * columns / 4.0; h.t.len()];
        h.outflow = vec![0.05 * n / 4.0; h.t.len()];
        let p = project(&iwata, &h, 0.01, &COSTS);
        let m = 400.0;
        assert_eq!(
            (p.hours_list_builds, p.hours_bed_refreshes),
            (0.0, 0.0),
            "lists and cache are extended and renumbered"
        );
        let want_columns = 0.1 * p.steps * (9e-4 + 3e-7 * m) / 3600.0;
        assert!((p.hours_columns - want_columns).abs() < 1e-9 * want_columns, "{} vs {want_columns}", p.hours_columns);
        let want_removals = 0.05 * p.steps * (7e-4 + 2e-7 * m) / 3600.0;
        assert!((p.hours_removals - want_removals).abs() < 1e-9 * want_removals);
        let plain = p.steps * (1e-3 + 1e-6 * m) / 3600.0;
        assert!((p.hours - plain - want_columns - want_removals).abs() < 1e-9 * p.hours);
        // Far more events than steps: one of each per step.
        h.inflow = vec![10.0 * n; h.t.len()];
        h.outflow = vec![10.0 * n; h.t.len()];
        h.transitions = vec![10.0 * n; h.t.len()];
        let p = project(&iwata, &h, 0.01, &COSTS);
        let once = p.steps / 3600.0;
        assert!((p.hours_columns - once * (9e-4 + 3e-7 * m)).abs() < 1e-9 * p.hours);
        assert!((p.hours_bed_refreshes - once * (5e-3 + 4e-6 * m)).abs() < 1e-9 * p.hours);
        assert!((p.hours_removals - once * (7e-4 + 2e-7 * m)).abs() < 1e-9 * p.hours);
        // No skin: every step builds.
        let mut iwata = iwata;
        iwata.file.solver.neighbor_skin = 0.0;
        let p = project(&iwata, &steady(2.0 * params.l0, 0.0, 100.0, 0.0), 0.01, &COSTS);
        assert!((p.hours_list_builds - p.steps / 3600.0 * (2e-3 + 3e-6 * m)).abs() < 1e-9 * p.hours);
    }

    /// A fitted overhead line that dips below zero costs nothing there.
    #[test]
    fn a_negative_overhead_line_costs_nothing() {
        assert_eq!(Line { a: -1e-3, b: 1e-9 }.at(100.0), 0.0);
        assert_eq!(Line { a: 1e-3, b: 1e-6 }.at(1000.0), 2e-3);
    }

    /// The history counts a transition per c* l0² of sediment volume
    /// deposited or eroded since the previous sample.
    #[test]
    fn the_history_counts_transitions_from_the_budget() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("results.h5");
        let (l0, c_star) = (0.01, 0.6);
        let v = c_star * l0 * l0;
        {
            let f = hdf5::File::create(&path).unwrap();
            let case = f.create_group("case").unwrap();
            for (name, value) in [("scene.spacing", l0), ("scene.material.packed_concentration", c_star)] {
                case.new_attr::<f64>().create(name).unwrap().write_scalar(&value).unwrap();
            }
            f.create_group("series").unwrap().create_group("budget").unwrap();
            for (name, values) in [
                ("t", [0.0, 1.0, 2.0]),
                ("u_max", [0.0, 1.0, 1.0]),
                ("n_particles", [10.0, 10.0, 10.0]),
                ("budget/deposited", [0.0, 2.0 * v, 2.0 * v]),
                ("budget/eroded", [0.0, 3.0 * v, 10.0 * v]),
            ] {
                f.new_dataset_builder().with_data(&values).create(format!("series/{name}").as_str()).unwrap();
            }
        }
        let h = History::read(&path).unwrap();
        assert_eq!(h.transitions.len(), 3);
        for (got, want) in h.transitions.iter().zip([0.0, 5.0, 7.0]) {
            assert!((got - want).abs() < 1e-9, "{:?}", h.transitions);
        }
        // No inflow or outflow series in this file: none counted.
        assert_eq!((h.inflow.clone(), h.outflow.clone()), (vec![0.0; 3], vec![0.0; 3]));
        // Saved and read back (`--save-history`, `--history FILE.json`): the same history, to the bit.
        let saved = dir.path().join("history.json");
        std::fs::write(&saved, h.to_json()).unwrap();
        let back = History::read(&saved).unwrap();
        assert_eq!(back.source, format!("{}, saved from {}", saved.display(), path.display()));
        assert_eq!(History { source: h.source.clone(), ..back }, h);
    }

    /// A saved history that the projection cannot use is refused, naming the field.
    #[test]
    fn a_bad_saved_history_names_its_field() {
        let good = steady(0.01, 1.0, 10.0, 0.0);
        let with = |edit: &dyn Fn(&mut History)| {
            let mut h = good.clone();
            edit(&mut h);
            History::from_json(&h.to_json(), "h.json").unwrap_err()
        };
        for (err, field) in [
            (with(&|h| h.spacing = 0.0), "spacing"),
            (with(&|h| h.t[3] = h.t[2]), "t: sample 3"),
            (with(&|h| h.t.truncate(1)), "t:"),
            (
                with(&|h| {
                    h.mobile.pop();
                }),
                "mobile",
            ),
            (with(&|h| h.outflow[2] = f64::NAN), "outflow[2]"),
            (with(&|h| h.transitions[2] = -0.5), "transitions: sample 2"),
            (with(&|h| h.u_max[1] = -1.0), "u_max: sample 1"),
        ] {
            assert!(err.starts_with("h.json: ") && err.contains(field), "{err} (want {field})");
        }
        let text = good.to_json().replace("\"inflow\"", "\"inflows\"");
        let err = History::from_json(&text, "h.json").unwrap_err();
        assert!(err.contains("inflows"), "{err}");
        let err =
            History::from_json(&good.to_json().replace("\"u_max\":[1.0", "\"u_max\":[\"fast\""), "h.json").unwrap_err();
        assert!(err.contains("u_max"), "{err}");
    }

    /// The built-in history is the coarse run of the shipped scene to t = 20 s
    /// (`campaigns/README.md`), and the projection along it is finite.
    #[test]
    fn the_built_in_history_is_the_coarse_run_to_20_s() {
        let h = History::from_json(IWATA_HISTORY, IWATA_HISTORY_NAME).unwrap();
        assert_eq!(h.spacing, 0.00625);
        assert!(*h.t.last().unwrap() >= 19.99, "to t = {}", h.t.last().unwrap());
        let peak = h.mobile.iter().fold(0.0f64, |m, &v| m.max(v));
        assert!(peak > 1000.0 && h.inflow.iter().sum::<f64>() > 0.0 && h.outflow.iter().sum::<f64>() > 0.0);
        assert!(h.transitions.iter().sum::<f64>() > 0.0, "the bed deposits and erodes");
        let (iwata, _) = iwata_params();
        let p = project(&iwata, &h, 0.01, &COSTS);
        assert!(p.hours.is_finite() && p.hours > 0.0 && p.steps > 1e6, "{p:?}");
    }
}
