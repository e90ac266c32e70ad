//! Steady uniform flow on a slope (MODEL.md §10.5): runs a slope-aligned
//! periodic scene with a `[scene.gauges.profile]` and compares the
//! time-averaged profile with the closed form (rigid bed, uniform c) or the
//! equilibrium ODE profile (erodible bed of STATIC particles) of §5.5.

use serde::Serialize;

use crate::engine::{self, Outcome, RunOptions};
use crate::output::{AttrValue, MemorySink, Results};
use crate::reference::interp::linear_held;
use crate::reference::uniform_flow::{erodible_bed, rigid_bed, velocity_scale, ReferenceError};
use crate::scene::Case;
use crate::sim::diagnostics::Divergence;
use crate::sim::neighbors::SearchMethod;

/// One profile bin next to the reference.
#[derive(Clone, Debug, Serialize)]
pub struct Bin {
    /// ζ = z/h (bed-normal height over depth).
    pub zeta: f64,
    pub c: f64,
    pub c_ref: f64,
    /// Along-slope velocity (m/s).
    pub u: f64,
    pub u_ref: f64,
}

/// The figures of §10.5 for one run.
#[derive(Clone, Debug, Serialize)]
pub struct UniformFlowReport {
    /// "rigid" (closed form, uniform c) or "erodible" (ODE profile).
    pub bed: &'static str,
    pub slope_deg: f64,
    /// l0 (m), flow depth h (m) = mobile rows × l0, and h/l0.
    pub spacing: f64,
    pub depth: f64,
    pub rows: f64,
    pub steps: u64,
    pub wall_seconds: f64,
    /// Layer-mean velocity U (m/s), simulated and reference, and the relative error.
    pub u_mean: f64,
    pub u_mean_ref: f64,
    pub u_mean_error: f64,
    /// Largest relative u error and largest |c − c_ref| over the checked ζ window.
    pub window: (f64, f64),
    pub u_max_error: f64,
    pub c_max_error: f64,
    /// Depth-averaged concentration c̄ and transport concentration
    /// c_t = ∫cu/∫u of the profile, and the reference values.
    pub c_mean: f64,
    pub c_mean_ref: f64,
    pub c_t: f64,
    pub c_t_ref: f64,
    /// Sediment in mobile particles, first and last sample (m²), and the relative change.
    pub inventory_start: f64,
    pub inventory_end: f64,
    pub inventory_change: f64,
    /// Relative change of all sediment (mobile and static).
    pub sediment_change: f64,
    /// Mobile particles at the first and last sample (deposition/erosion shows here).
    pub mobile_start: f64,
    pub mobile_end: f64,
    pub bins: Vec<Bin>,
}

#[derive(Debug, thiserror::Error)]
pub enum UniformFlowError {
    #[error("uniform flow {0}")]
    Diverged(Divergence),
    #[error(transparent)]
    Engine(#[from] engine::EngineError),
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    #[error("the scene is not a uniform-flow scene: {0}")]
    NotUniformFlow(String),
}

fn attr(attrs: &[(String, AttrValue)], key: &str) -> Option<f64> {
    match attrs.iter().find(|a| a.0 == key).map(|a| &a.1) {
        Some(AttrValue::Real(v)) => Some(*v),
        _ => None,
    }
}

/// Runs the case and compares it with its reference.
pub fn run(case: &Case, search: SearchMethod) -> Result<UniformFlowReport, UniformFlowError> {
    check_scene(case)?;
    let mut sink = MemorySink::default();
    let options = RunOptions { search, threads: rayon::current_num_threads(), ..Default::default() };
    let summary = engine::run(case, engine::Start::Fresh, &options, &mut sink, &mut |_| {})?;
    if let Outcome::Diverged(d) = summary.outcome {
        return Err(UniformFlowError::Diverged(d));
    }
    compare(case, &Results::from_memory(&sink), summary.steps, summary.wall_seconds)
}

fn check_scene(case: &Case) -> Result<(), UniformFlowError> {
    let not = |m: &str| UniformFlowError::NotUniformFlow(m.into());
    let s = &case.file.scene;
    s.slope_deg.ok_or_else(|| not("no scene.slope_deg (a slope-aligned frame)"))?;
    if s.gauges.profile.is_none() {
        return Err(not("no [scene.gauges.profile]"));
    }
    s.fluid.iter().find(|b| !b.is_static).ok_or_else(|| not("no mobile fluid block"))?;
    Ok(())
}

/// Compares a finished run's steady profile (`/profiles/steady`) with the
/// reference of §5.5.
pub fn compare(
    case: &Case,
    results: &Results,
    steps: u64,
    wall_seconds: f64,
) -> Result<UniformFlowReport, UniformFlowError> {
    check_scene(case)?;
    let not = |m: &str| UniformFlowError::NotUniformFlow(m.into());
    let s = &case.file.scene;
    let theta_deg = s.slope_deg.unwrap_or_default();
    let flowing = s.fluid.iter().find(|b| !b.is_static).ok_or_else(|| not("no mobile fluid block"))?;
    let erodible = s.fluid.iter().any(|b| b.is_static);
    let profile = results
        .profiles
        .get("steady")
        .ok_or_else(|| not("no steady profile was written (start_time after end_time?)"))?;
    let col = |k: &str| profile.dataset(k).map(<[f64]>::to_vec).unwrap_or_default();
    let attrs = &profile.attributes;
    let depth = attr(attrs, "depth").ok_or_else(|| not("profile without a depth"))?;
    let u_mean = attr(attrs, "mean_velocity").unwrap_or(f64::NAN);
    let m = crate::scene::build::solver_params(&case.file, SearchMethod::Cells).mixture; // the search method does not touch the mixture
    let g = s.gravity[0].hypot(s.gravity[1]);
    let theta = theta_deg.to_radians();
    let scale = velocity_scale(depth, m.d, g);
    let (z, c, u) = (col("z"), col("c"), col("u"));
    let zeta: Vec<f64> = z.iter().map(|z| z / depth).collect();
    let (c_ref, u_ref, u_mean_ref, c_mean_ref, c_t_ref, window): (Vec<f64>, Vec<f64>, f64, f64, f64, (f64, f64)) =
        if erodible {
            let r = erodible_bed(&m, theta, 20_000)?;
            let c_ref = zeta.iter().map(|&x| linear_held(&r.zeta, &r.c, x)).collect();
            let u_ref = zeta.iter().map(|&x| linear_held(&r.zeta, &r.u_star, x) * scale).collect();
            (c_ref, u_ref, r.int_u_star * scale, r.c_mean, r.c_t, (0.1, 0.9))
        } else {
            let c0 = flowing.concentration;
            let r = rigid_bed(&m, theta, c0, &zeta.iter().map(|x| x.clamp(0.0, 1.0)).collect::<Vec<_>>())?;
            (
                vec![c0; zeta.len()],
                r.u_star.iter().map(|v| v * scale).collect(),
                r.u_mean_star * scale,
                c0,
                c0,
                (0.2, 0.9),
            )
        };
    let inside = |x: f64| (window.0..=window.1).contains(&x);
    let mut u_max_error: f64 = 0.0;
    let mut c_max_error: f64 = 0.0;
    for k in (0..zeta.len()).filter(|&k| inside(zeta[k])) {
        u_max_error = u_max_error.max(((u[k] - u_ref[k]) / u_ref[k]).abs());
        c_max_error = c_max_error.max((c[k] - c_ref[k]).abs());
    }
    // Depth averages over the bins inside the layer (bins are equal in z).
    let layer: Vec<usize> =
        (0..zeta.len()).filter(|&k| (0.0..=1.0).contains(&zeta[k]) && c[k].is_finite() && u[k].is_finite()).collect();
    let c_mean = layer.iter().map(|&k| c[k]).sum::<f64>() / layer.len().max(1) as f64;
    let c_t = layer.iter().map(|&k| c[k] * u[k]).sum::<f64>() / layer.iter().map(|&k| u[k]).sum::<f64>();
    let series = |k: &str| results.series(k).map(<[f64]>::to_vec).unwrap_or_default();
    let (mobile_sed, all_sed, count) =
        (series("mobile_sediment_volume"), series("sediment_volume"), series("n_particles"));
    let first_last = |v: &[f64]| (v.first().copied().unwrap_or(f64::NAN), v.last().copied().unwrap_or(f64::NAN));
    let (inventory_start, inventory_end) = first_last(&mobile_sed);
    let (all_start, all_end) = first_last(&all_sed);
    let (mobile_start, mobile_end) = first_last(&count);
    Ok(UniformFlowReport {
        bed: if erodible { "erodible" } else { "rigid" },
        slope_deg: theta_deg,
        spacing: s.spacing,
        depth,
        rows: depth / s.spacing,
        steps,
        wall_seconds,
        u_mean,
        u_mean_ref,
        u_mean_error: (u_mean - u_mean_ref) / u_mean_ref,
        window,
        u_max_error,
        c_max_error,
        c_mean,
        c_mean_ref,
        c_t,
        c_t_ref,
        inventory_start,
        inventory_end,
        inventory_change: (inventory_end - inventory_start) / inventory_start,
        sediment_change: (all_end - all_start) / all_start,
        mobile_start,
        mobile_end,
        bins: (0..zeta.len())
            .map(|k| Bin { zeta: zeta[k], c: c[k], c_ref: c_ref[k], u: u[k], u_ref: u_ref[k] })
            .collect(),
    })
}
