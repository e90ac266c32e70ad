//! Dam break (MODEL.md §10.4): surge front Z = x/L against T = t √(2g/L),
//! compared with Martin & Moyce (1952), n² = 2, a = 2.25 in, on the data
//! points with T ≤ 3.0. Particle models lead this experiment by a nearly
//! constant time offset (the gate took time to open), so three figures are
//! reported: the raw error, the error after the best shift ΔT ∈ [−0.4, 0],
//! and the mean front speed dZ/dT over 1.2 ≤ T ≤ 2.5 against the data's.

use serde::Serialize;

use crate::engine::{self, Outcome, RunOptions};
use crate::output::MemorySink;
use crate::scene::Case;
use crate::sim::diagnostics::Divergence;
use crate::sim::neighbors::SearchMethod;

/// Martin & Moyce (1952) data as shipped in campaigns/data (series, T, Z).
pub const MARTIN_MOYCE_CSV: &str = include_str!("../../campaigns/data/martin-moyce-1952-n2-2.csv");
/// Koshizuka & Oka (1996) MPS front (T, Z).
pub const KOSHIZUKA_OKA_CSV: &str = include_str!("../../campaigns/data/koshizuka-oka-1996-mps-front.csv");

/// Front speed of the a = 2.25 in data between T = 1.219 and 2.547 (MODEL.md §10.4).
pub const DATA_FRONT_SPEED: f64 = 1.145;

/// Rows (T, Z) of one series of a reference CSV (`series` None: two columns).
pub fn reference(csv: &str, series: Option<&str>) -> Vec<(f64, f64)> {
    csv.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').map(str::trim).collect();
            let (s, t, z) = match (series, f.len()) {
                (Some(_), 3) => (Some(f[0]), f[1], f[2]),
                (None, 2) => (None, f[0], f[1]),
                _ => return None,
            };
            if series.is_some() && s != series {
                return None;
            }
            Some((t.parse().ok()?, z.parse().ok()?))
        })
        .collect()
}

/// Linear interpolation of samples (x ascending); NaN outside their range.
fn interpolate(x: &[f64], y: &[f64], at: f64) -> f64 {
    crate::reference::interp::linear(x, y, at).unwrap_or(f64::NAN)
}

/// Figures of one dam-break run.
#[derive(Clone, Debug, Serialize)]
pub struct FrontMetrics {
    /// max |Z_sim − Z| / Z over the data points with T ≤ 3.
    pub raw_max_rel_error: f64,
    /// ΔT minimising the shifted error (the simulation's lead is −ΔT).
    pub best_shift: f64,
    /// max |Z_sim(T + ΔT) − Z| / Z at the best ΔT.
    pub shifted_max_rel_error: f64,
    /// Mean dZ/dT of the simulation over the data's window T = 1.219 … 2.547
    /// (the secant, as the data's 1.145 is), and the same after the best shift.
    pub front_speed: f64,
    pub front_speed_rel_error: f64,
    pub front_speed_shifted: f64,
    /// Z ≤ 1 + 2T at every sample (shallow-water bound).
    pub below_shallow_water_bound: bool,
    /// max |Z_sim − Z_KO| / Z_KO against Koshizuka & Oka's MPS curve, T ≤ 3.
    pub koshizuka_oka_max_rel_error: f64,
    /// (T, Z data, Z simulated) at the compared points.
    pub points: Vec<(f64, f64, f64)>,
}

fn max_rel_error(t: &[f64], z: &[f64], data: &[(f64, f64)], shift: f64) -> f64 {
    data.iter().map(|&(tk, zk)| ((interpolate(t, z, tk + shift) - zk) / zk).abs()).fold(0.0, |a, e| {
        if e.is_nan() {
            f64::INFINITY
        } else {
            a.max(e)
        }
    })
}

/// Analyses a dimensionless front series (T ascending).
pub fn analyse(t: &[f64], z: &[f64]) -> FrontMetrics {
    let data: Vec<(f64, f64)> =
        reference(MARTIN_MOYCE_CSV, Some("a=2.25in")).into_iter().filter(|p| p.0 <= 3.0).collect();
    let raw = max_rel_error(t, z, &data, 0.0);
    let (mut best_shift, mut best) = (0.0, raw);
    for k in 0..=400 {
        let shift = -0.001 * k as f64;
        let e = max_rel_error(t, z, &data, shift);
        if e < best {
            (best_shift, best) = (shift, e);
        }
    }
    let (t0, t1) = (1.219, 2.547);
    let secant = |shift: f64| (interpolate(t, z, t1 + shift) - interpolate(t, z, t0 + shift)) / (t1 - t0);
    let slope = secant(0.0);
    let ko: Vec<(f64, f64)> =
        reference(KOSHIZUKA_OKA_CSV, None).into_iter().filter(|p| p.0 > 0.0 && p.0 <= 3.0).collect();
    FrontMetrics {
        raw_max_rel_error: raw,
        best_shift,
        shifted_max_rel_error: best,
        front_speed: slope,
        front_speed_rel_error: (slope - DATA_FRONT_SPEED).abs() / DATA_FRONT_SPEED,
        front_speed_shifted: secant(best_shift),
        below_shallow_water_bound: t.iter().zip(z).all(|(a, b)| !b.is_finite() || *b <= 1.0 + 2.0 * a + 1e-9),
        koshizuka_oka_max_rel_error: max_rel_error(t, z, &ko, 0.0),
        points: data.iter().map(|&(tk, zk)| (tk, zk, interpolate(t, z, tk))).collect(),
    }
}

/// A dam-break run and its figures.
#[derive(Clone, Debug, Serialize)]
pub struct DamBreakReport {
    /// Column width L (m) and spacing l0 (m).
    pub column_width: f64,
    pub spacing: f64,
    pub columns_across: f64,
    pub fluid_particles: usize,
    pub artificial_viscosity: f64,
    pub steps: u64,
    pub wall_seconds: f64,
    pub metrics: FrontMetrics,
}

/// Why a dam-break validation could not produce figures.
#[derive(Debug, thiserror::Error)]
pub enum DamBreakError {
    #[error("dam break {0}")]
    Diverged(Divergence),
    #[error(transparent)]
    Engine(#[from] engine::EngineError),
    #[error("the scene has no [scene.gauges.front]")]
    NoFrontGauge,
    #[error("the scene is not a dam break: it has no mobile block in scene.fluid")]
    NoFluidBlock,
}

/// Runs the dam-break case (it must have a front gauge) and analyses it.
pub fn run(case: &Case, search: SearchMethod) -> Result<DamBreakReport, DamBreakError> {
    // An inflow-only scene is valid but has no column to release.
    let block = case.file.scene.fluid.iter().find(|b| !b.is_static).ok_or(DamBreakError::NoFluidBlock)?;
    let width = block.max[0] - block.min[0];
    let g = case.file.scene.gravity[0].hypot(case.file.scene.gravity[1]);
    let mut sink = MemorySink::default();
    let options = RunOptions { search, threads: rayon::current_num_threads(), ..Default::default() };
    let summary = engine::run(case, engine::Start::Fresh, &options, &mut sink, &mut |_| {})?;
    if let Outcome::Diverged(d) = summary.outcome {
        return Err(DamBreakError::Diverged(d));
    }
    let t = sink.series("t").unwrap_or_default();
    let front = sink.series("front_x").ok_or(DamBreakError::NoFrontGauge)?;
    let tt: Vec<f64> = t.iter().map(|t| t * (2.0 * g / width).sqrt()).collect();
    let zz: Vec<f64> = front.iter().map(|x| x / width).collect();
    let fluid = sink.series("n_particles").and_then(|v| v.first().copied()).unwrap_or(0.0) as usize;
    Ok(DamBreakReport {
        column_width: width,
        spacing: case.file.scene.spacing,
        columns_across: width / case.file.scene.spacing,
        fluid_particles: fluid,
        artificial_viscosity: case.file.solver.artificial_viscosity,
        steps: summary.steps,
        wall_seconds: summary.wall_seconds,
        metrics: analyse(&tt, &zz),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_data_parse() {
        let a = reference(MARTIN_MOYCE_CSV, Some("a=2.25in"));
        assert_eq!(a.len(), 9);
        assert_eq!(a[0], (0.832, 1.217));
        assert_eq!(reference(MARTIN_MOYCE_CSV, Some("a=1.125in")).len(), 10);
        assert_eq!(reference(KOSHIZUKA_OKA_CSV, None).len(), 9);
    }

    #[test]
    fn analysis_recovers_a_known_shift_and_speed() {
        // The data curve itself, led by ΔT = 0.2: zero error after the shift.
        let data = reference(MARTIN_MOYCE_CSV, Some("a=2.25in"));
        let (t, z): (Vec<f64>, Vec<f64>) = data.iter().map(|&(t, z)| (t - 0.2, z)).unzip();
        let m = analyse(&t, &z);
        assert!((m.best_shift + 0.2).abs() < 1e-9, "{}", m.best_shift);
        assert!(m.shifted_max_rel_error < 1e-9);
        assert!(m.raw_max_rel_error > 0.05);
        assert!((m.front_speed_shifted - DATA_FRONT_SPEED).abs() < 1e-3, "{}", m.front_speed_shifted);
        assert!((m.front_speed - DATA_FRONT_SPEED).abs() > 1e-3);
        // A straight line Z = 0.5 + 1.1 T has front speed 1.1.
        let t: Vec<f64> = (0..400).map(|k| k as f64 * 0.01).collect();
        let z: Vec<f64> = t.iter().map(|t| 0.5 + 1.1 * t).collect();
        assert!((analyse(&t, &z).front_speed - 1.1).abs() < 1e-9);
    }
}
