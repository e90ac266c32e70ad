//! Hydrostatic tank (MODEL.md §10.3): after a damped settling period, the
//! time-averaged pressure of fluid particles should follow ρ g (depth), the
//! fluid should stay at rest, and the floor should carry the fluid's weight.

use serde::Serialize;

use crate::scene::Case;
use crate::sim::diagnostics::Divergence;
use crate::sim::neighbors::SearchMethod;
use crate::sim::particles::Kind;
use crate::sim::Simulation;

/// Figures of the still-water check.
#[derive(Clone, Debug, Serialize)]
pub struct StillWaterReport {
    pub spacing: f64,
    pub fluid_particles: usize,
    /// Initial depth H (m).
    pub depth: f64,
    /// Time-averaged free-surface height (m): top particle row + l0/2.
    pub surface: f64,
    /// Least-squares slope of P̄ against ȳ over particles deeper than 3 l0, over −ρg.
    pub slope_ratio: f64,
    /// Height where the fitted line reaches P = 0, minus the surface, in l0.
    pub zero_level_offset_l0: f64,
    /// max and RMS over particles below the top two rows of |P̄ − ρ g d| / (ρ g d),
    /// with d the mean depth below the top particle row.
    pub max_rel_error: f64,
    pub rms_rel_error: f64,
    /// The same error after averaging each particle row (rows 2 and deeper).
    pub row_max_rel_error: f64,
    /// Row-averaged P̄ / (ρ g d) by row below the top (NaN for rows 0–1, which are not compared).
    pub row_ratios: Vec<f64>,
    /// (H − surface) / H.
    pub surface_drop: f64,
    /// RMS fluid speed over √(gH), averaged over the measuring window, and
    /// the same over its first and last fifth (no growth: last ≤ first).
    pub rms_speed: f64,
    pub rms_speed_first_fifth: f64,
    pub rms_speed_last_fifth: f64,
    /// Largest number of fluid particles behind a wall surface (signed distance < 0) at any step.
    pub max_behind_wall: usize,
    /// Largest change of a particle's time-averaged position between the first
    /// and last fifth of the window, per second, in l0/s: all particles, and
    /// those below the top two rows.
    pub max_drift_l0_per_s: f64,
    pub max_drift_interior_l0_per_s: f64,
    /// Largest instantaneous displacement over the window, in l0.
    pub max_displacement_l0: f64,
    /// Vertical force of the fluid on the floor's wall particles over the fluid weight.
    pub floor_force_ratio: f64,
    /// Measuring window (s).
    pub window: (f64, f64),
    pub steps: u64,
}

/// Vertical force per unit width (N/m) that fluid pressure exerts on wall
/// particles with y below `floor_y`: minus the sum of the CMPS pair forces on
/// the fluid from those wall particles.
pub fn floor_force(sim: &Simulation, floor_y: f64) -> f64 {
    let p = &sim.state().particles;
    let prm = &sim.params;
    let v0 = prm.l0 * prm.l0;
    let coef = prm.gradient_coefficient();
    let re2 = prm.re_n * prm.re_n;
    let floor: Vec<usize> = (0..p.len()).filter(|&j| p.kind[j] == Kind::Wall && p.y[j] < floor_y).collect();
    let mut force = 0.0;
    for i in (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid && p.y[i] < floor_y + prm.re_n) {
        for &j in &floor {
            let (dx, dy) = (p.x[j] - p.x[i], p.y[j] - p.y[i]);
            let r2 = dx * dx + dy * dy;
            if r2 < re2 {
                let w = prm.re_n / r2.sqrt() - 1.0;
                // Force on i from j is −V0 coef (P_i + P_j) r_ij w / r²; the floor feels the opposite.
                force += v0 * coef * (p.p[i] + p.p[j]) * w / r2 * dy;
            }
        }
    }
    -force
}

/// Why a still-water validation could not produce figures.
#[derive(Debug, thiserror::Error)]
pub enum StillWaterError {
    #[error("still water {0}")]
    Diverged(#[from] Divergence),
    #[error("the scene is not a still-water tank: it has no mobile block in scene.fluid")]
    NoFluidBlock,
}

/// Runs the tank: settles until `solver.settle_time`, then measures until `solver.end_time`.
pub fn run(case: &Case, search: SearchMethod) -> Result<StillWaterReport, StillWaterError> {
    // An inflow-only scene is valid but has no tank to measure.
    let block = case.file.scene.fluid.iter().find(|b| !b.is_static).ok_or(StillWaterError::NoFluidBlock)?;
    let mut sim = case.simulation(search);
    let settle = case.file.solver.settle_time;
    let end = case.file.solver.end_time;
    let l0 = sim.params.l0;
    let rho = sim.params.mixture.rho;
    let g = sim.params.gravity[0].hypot(sim.params.gravity[1]);
    let depth = block.max[1] - block.min[1];
    let floor_y = block.min[1];
    while sim.state().time < settle {
        sim.step()?;
    }
    // Track particles by id: the solver reorders its arrays for locality.
    let fluid_ids: Vec<u64> = {
        let p = &sim.state().particles;
        (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid).map(|i| p.id[i]).collect()
    };
    let slots = |p: &crate::sim::particles::Particles| -> Vec<usize> {
        let mut index = std::collections::HashMap::with_capacity(p.len());
        for (i, id) in p.id.iter().enumerate() {
            index.insert(*id, i);
        }
        fluid_ids.iter().map(|id| index[id]).collect()
    };
    let mut fluid = slots(&sim.state().particles);
    let n = fluid.len();
    let start: Vec<(f64, f64)> =
        fluid.iter().map(|&i| (sim.state().particles.x[i], sim.state().particles.y[i])).collect();
    let (mut p_sum, mut y_sum) = (vec![0.0; n], vec![0.0; n]);
    let fifth = (end - settle) / 5.0;
    let (mut early, mut late) = (vec![(0.0, 0.0); n], vec![(0.0, 0.0); n]);
    let (mut n_early, mut n_late) = (0usize, 0usize);
    let (mut samples, mut speed2, mut surface_sum, mut force_sum, mut force_samples) = (0usize, 0.0, 0.0, 0.0, 0usize);
    let mut max_disp: f64 = 0.0;
    let (mut speed2_early, mut speed2_late, mut max_behind_wall) = (0.0, 0.0, 0usize);
    let t0 = sim.state().time;
    while sim.state().time < end {
        sim.step()?;
        if fluid.iter().zip(&fluid_ids).any(|(&i, &id)| sim.state().particles.id[i] != id) {
            fluid = slots(&sim.state().particles);
        }
        let t = sim.state().time;
        let p = &sim.state().particles;
        let mut top = f64::MIN;
        for (k, &i) in fluid.iter().enumerate() {
            p_sum[k] += p.p[i];
            y_sum[k] += p.y[i];
            top = top.max(p.y[i]);
            speed2 += p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i];
            max_disp = max_disp.max((p.x[i] - start[k].0).hypot(p.y[i] - start[k].1));
            if t - t0 <= fifth {
                early[k].0 += p.x[i];
                early[k].1 += p.y[i];
            } else if end - t < fifth {
                late[k].0 += p.x[i];
                late[k].1 += p.y[i];
            }
        }
        let step_speed2: f64 = fluid.iter().map(|&i| p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i]).sum();
        if t - t0 <= fifth {
            n_early += 1;
            speed2_early += step_speed2;
        } else if end - t < fifth {
            n_late += 1;
            speed2_late += step_speed2;
        }
        let behind = fluid
            .iter()
            .filter(|&&i| crate::sim::geometry::signed_distance(&sim.walls, [p.x[i], p.y[i]]).is_some_and(|d| d < 0.0))
            .count();
        max_behind_wall = max_behind_wall.max(behind);
        surface_sum += top + 0.5 * l0;
        samples += 1;
        if sim.state().step.is_multiple_of(10) {
            // Pressure at the current positions (output-only recomputation).
            sim.refresh_pressure();
            force_sum += floor_force(&sim, floor_y);
            force_samples += 1;
        }
    }
    let window = (t0, sim.state().time);
    let ns = samples as f64;
    let surface = surface_sum / ns;
    let p_mean: Vec<f64> = p_sum.iter().map(|s| s / ns).collect();
    let y_mean: Vec<f64> = y_sum.iter().map(|s| s / ns).collect();
    let deep: Vec<usize> = (0..n).filter(|&k| surface - y_mean[k] > 3.0 * l0).collect();
    let (my, mp) = (
        deep.iter().map(|&k| y_mean[k]).sum::<f64>() / deep.len() as f64,
        deep.iter().map(|&k| p_mean[k]).sum::<f64>() / deep.len() as f64,
    );
    let slope = deep.iter().map(|&k| (y_mean[k] - my) * (p_mean[k] - mp)).sum::<f64>()
        / deep.iter().map(|&k| (y_mean[k] - my).powi(2)).sum::<f64>();
    let zero_level = my - mp / slope;
    // Depth is measured from the top particle row, where the scheme imposes
    // P = 0 (free-surface particles), so "the top two layers" are rows 0 and 1.
    let top_row = surface - 0.5 * l0;
    let depth_of = |k: usize| top_row - y_mean[k];
    let row_of = |k: usize| (depth_of(k) / l0).round().max(0.0) as usize;
    let below: Vec<usize> = (0..n).filter(|&k| row_of(k) >= 2).collect();
    let errors: Vec<f64> = below
        .iter()
        .map(|&k| {
            let expect = rho * g * depth_of(k);
            ((p_mean[k] - expect) / expect).abs()
        })
        .collect();
    let max_rel_error = errors.iter().cloned().fold(0.0, f64::max);
    let rms_rel_error = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let rows = below.iter().map(|&k| row_of(k)).max().unwrap_or(0);
    let (mut row_p, mut row_expect) = (vec![0.0; rows + 1], vec![0.0; rows + 1]);
    for &k in &below {
        row_p[row_of(k)] += p_mean[k];
        row_expect[row_of(k)] += rho * g * depth_of(k);
    }
    let row_ratios: Vec<f64> =
        (0..=rows).map(|r| if r >= 2 && row_expect[r] > 0.0 { row_p[r] / row_expect[r] } else { f64::NAN }).collect();
    let row_max_rel_error = row_ratios.iter().filter(|r| r.is_finite()).map(|r| (r - 1.0).abs()).fold(0.0, f64::max);
    let span = (window.1 - window.0) * 0.8;
    let drift_of = |k: usize| {
        let (ex, ey) = (early[k].0 / n_early as f64, early[k].1 / n_early as f64);
        let (lx, ly) = (late[k].0 / n_late as f64, late[k].1 / n_late as f64);
        (lx - ex).hypot(ly - ey) / span / l0
    };
    let max_drift = (0..n).map(drift_of).fold(0.0, f64::max);
    let max_drift_interior = below.iter().map(|&k| drift_of(k)).fold(0.0, f64::max);
    let weight = rho * g * n as f64 * l0 * l0;
    Ok(StillWaterReport {
        spacing: l0,
        fluid_particles: n,
        depth,
        surface,
        slope_ratio: slope / (-rho * g),
        zero_level_offset_l0: (zero_level - surface) / l0,
        max_rel_error,
        rms_rel_error,
        row_max_rel_error,
        row_ratios,
        surface_drop: (depth - (surface - floor_y)) / depth,
        rms_speed: (speed2 / (ns * n as f64)).sqrt() / (g * depth).sqrt(),
        rms_speed_first_fifth: (speed2_early / (n_early as f64 * n as f64)).sqrt() / (g * depth).sqrt(),
        rms_speed_last_fifth: (speed2_late / (n_late as f64 * n as f64)).sqrt() / (g * depth).sqrt(),
        max_behind_wall,
        max_drift_l0_per_s: max_drift,
        max_drift_interior_l0_per_s: max_drift_interior,
        max_displacement_l0: max_disp / l0,
        floor_force_ratio: force_sum / force_samples.max(1) as f64 / weight,
        window,
        steps: sim.state().step,
    })
}
