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

use serde::Serialize;

use super::{bench, Warmup};
use crate::scene::Case;
use crate::sim::neighbors::SearchMethod;
use crate::sim::stages::timestep;

/// The scenes, built in so the command runs from any directory.
pub const IWATA_SCENE: &str = include_str!("../../campaigns/iwata-2013-entrainment.toml");
pub const ENTRAINMENT_SCENE: &str = include_str!("../../campaigns/bench-entrainment.toml");

/// Layer tops (m) of the entrainment states: 1, 2 and 4 cm over the 10 cm bed.
const LAYER_TOPS: [f64; 3] = [0.11, 0.12, 0.14];

/// The flow of a run of the scene, one row per output sample.
#[derive(Clone, Debug, Default, Serialize)]
pub struct History {
    /// Where it came from (a results file).
    pub source: String,
    /// Particle spacing of that run (m).
    pub spacing: f64,
    /// Sample times (s), the largest fluid speed (m/s) and the mobile particle count.
    pub t: Vec<f64>,
    pub u_max: Vec<f64>,
    pub mobile: Vec<f64>,
}

impl History {
    /// The flow of a finished (or running) case from its `results.h5`:
    /// `/series/t`, `u_max`, `n_particles` and `/case` `scene.spacing`.
    pub fn read(path: &std::path::Path) -> Result<History, String> {
        use crate::output::hdf5::{case_real, read_series};
        let series = |name: &str| read_series(path, name).map_err(|e| e.to_string());
        let spacing = case_real(path, "scene.spacing")
            .map_err(|e| e.to_string())?
            .ok_or_else(|| format!("{}: no /case attribute scene.spacing", path.display()))?;
        let (t, u_max, mobile) = (series("t")?, series("u_max")?, series("n_particles")?);
        if t.len() < 2 || u_max.len() != t.len() || mobile.len() != t.len() {
            return Err(format!(
                "{}: the history needs at least two samples of t, u_max and n_particles",
                path.display()
            ));
        }
        Ok(History { source: path.display().to_string(), spacing, t, u_max, mobile })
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
}

/// The projection at one Courant number.
#[derive(Clone, Debug, Serialize)]
pub struct Projected {
    pub courant: f64,
    /// Steps for t = 0 to the history's end, and the projected wall time (h).
    pub steps: f64,
    pub hours: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct ProjectReport {
    pub threads: usize,
    pub spacing: f64,
    pub states: Vec<MeasuredState>,
    /// Fitted cost per step: a (ms) + b (µs) per mobile particle.
    pub a_ms: f64,
    pub b_us: f64,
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
    Ok(MeasuredState {
        label: label.to_string(),
        mobile: r.particles,
        static_particles: r.static_particles,
        total: r.total_particles,
        deep_per_step: r.deep_per_step,
        steps: r.steps,
        ms_per_step: r.ms_per_step,
        mobile_particle_steps_per_second: r.mobile_particle_steps_per_second,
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

/// Steps and wall time (s) over the history at one Courant number, for a
/// cost per step of a + b·m seconds.
pub fn project(iwata: &Case, history: &History, courant: f64, a: f64, b: f64) -> Projected {
    let mut params = crate::scene::build::solver_params(&iwata.file, SearchMethod::Cells);
    params.courant = courant;
    let g = params.gravity[0].hypot(params.gravity[1]);
    let scale = (history.spacing / params.l0).powi(2);
    let (mut steps, mut seconds) = (0.0, 0.0);
    for k in 1..history.t.len() {
        let span = history.t[k] - history.t[k - 1];
        let dt = timestep::choose(&params, history.u_max[k], g).dt;
        let n = span / dt;
        steps += n;
        seconds += n * (a + b * history.mobile[k] * scale);
    }
    Projected { courant, steps, hours: seconds / 3600.0 }
}

/// Measures the states and projects the Iwata run at each Courant number.
/// `steps` timed steps per state.
pub fn project_iwata(history: History, courants: &[f64], steps: u64) -> Result<ProjectReport, String> {
    let iwata = Case::from_text(IWATA_SCENE, "iwata-2013-entrainment (built in)", &[]).map_err(|e| e.to_string())?;
    let mut states = vec![measure("iwata t = 0.01 s", &iwata, 0.01, steps)?];
    for top in LAYER_TOPS {
        let set = vec![
            ("scene.fluid.1.max.1".to_string(), format!("{top}")),
            ("solver.reference_depth".to_string(), format!("{top}")),
        ];
        let case =
            Case::from_text(ENTRAINMENT_SCENE, "bench-entrainment (built in)", &set).map_err(|e| e.to_string())?;
        let label = format!("entrainment, layer {:.0} cm", (top - 0.1) * 100.0);
        states.push(measure(&label, &case, 0.002, steps)?);
    }
    let points: Vec<(f64, f64)> = states.iter().map(|s| (s.mobile as f64, s.ms_per_step * 1e-3)).collect();
    let (a, b) = fit_line(&points);
    let scale = (history.spacing / iwata.file.scene.spacing).powi(2);
    let peak_mobile = history.mobile.iter().fold(0.0f64, |m, &v| m.max(v * scale));
    let projections = courants.iter().map(|&c| project(&iwata, &history, c, a, b)).collect();
    Ok(ProjectReport {
        threads: rayon::current_num_threads(),
        spacing: iwata.file.scene.spacing,
        states,
        a_ms: a * 1e3,
        b_us: b * 1e6,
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
    fn the_line_fit_recovers_a_line() {
        let (a, b) = fit_line(&[(0.0, 2.0), (10.0, 7.0), (20.0, 12.0)]);
        assert!((a - 2.0).abs() < 1e-12 && (b - 0.5).abs() < 1e-12, "{a} {b}");
    }

    /// A constant flow at the floor speed: steps = T / Δt with Δt = C_u l0 / u_floor,
    /// and the time is steps × (a + b m) with m scaled to full resolution.
    #[test]
    fn a_steady_history_projects_steps_times_cost() {
        let iwata = Case::from_text(IWATA_SCENE, "iwata", &[]).unwrap();
        let params = crate::scene::build::solver_params(&iwata.file, SearchMethod::Cells);
        let t: Vec<f64> = (0..=20).map(|k| k as f64).collect();
        let history = History {
            source: "test".into(),
            spacing: 2.0 * params.l0,
            u_max: vec![0.0; t.len()],
            mobile: vec![100.0; t.len()],
            t,
        };
        let p = project(&iwata, &history, 0.01, 1e-3, 1e-6);
        let dt = timestep::choose(
            &{
                let mut q = params.clone();
                q.courant = 0.01;
                q
            },
            0.0,
            9.81,
        )
        .dt;
        assert!((p.steps - 20.0 / dt).abs() < 1e-6 * p.steps, "{} vs {}", p.steps, 20.0 / dt);
        let cost = 1e-3 + 1e-6 * 400.0;
        assert!((p.hours * 3600.0 - p.steps * cost).abs() < 1e-9 * p.hours * 3600.0);
    }
}
