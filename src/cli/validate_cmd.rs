//! `mpsdf validate still-water|dam-break|uniform-flow`: runs a verification
//! case and prints its figures (MODEL.md §10.3–10.5).

use clap::{Args, ValueEnum};

use super::{check_threads, invalid, load_scene, with_threads, SolverArgs};
use crate::validate;

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Which {
    StillWater,
    DamBreak,
    /// A slope-aligned periodic scene with a profile gauge (default:
    /// campaigns/uniform-flow-rigid-18.toml), against §5.5.
    UniformFlow,
}

#[derive(Args, Debug)]
pub struct ValidateArgs {
    #[arg(value_enum)]
    case: Which,
    /// Scene file (default: the shipped scene of that name).
    #[arg(long)]
    scene: Option<String>,
    #[command(flatten)]
    solver: SolverArgs,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: ValidateArgs) -> anyhow::Result<u8> {
    let default = match a.case {
        Which::StillWater => "still-water",
        Which::DamBreak => "dam-break",
        Which::UniformFlow => "uniform-flow-rigid-18",
    };
    let case = load_scene(a.scene.as_deref().unwrap_or(default), &a.solver.set)?;
    check_threads("--threads", a.solver.threads, false)?;
    let search = a.solver.neighbor_search.into();
    let (json, text) = match a.case {
        Which::StillWater => {
            let (r, _) = with_threads(a.solver.threads, || validate::still_water::run(&case, search))?;
            let r = r.map_err(|e| match e {
                validate::still_water::StillWaterError::Diverged(d) => {
                    super::Exit { code: super::EXIT_DIVERGED, message: format!("still water {d}") }.into()
                }
                other => invalid(other.to_string()),
            })?;
            let text = format!(
                "still water, l0 = {} m, {} fluid particles, window {:.2}–{:.2} s\n  pressure slope {:.4} ρg, zero level {:+.2} l0 from the surface\n  |P̄ − ρg·depth|/ρg·depth below the top two rows: max {:.2} %, rms {:.2} %, row averages within {:.2} %\n  surface drop {:.2} % of H, rms speed {:.4} √(gH) (first fifth {:.4}, last fifth {:.4}), particles behind a wall: {}\n  drift of mean positions: max {:.4} l0/s, below the top two rows {:.4} l0/s; max displacement {:.3} l0\n  floor force / weight {:.4}",
                r.spacing, r.fluid_particles, r.window.0, r.window.1, r.slope_ratio, r.zero_level_offset_l0,
                100.0 * r.max_rel_error, 100.0 * r.rms_rel_error, 100.0 * r.row_max_rel_error, 100.0 * r.surface_drop, r.rms_speed, r.rms_speed_first_fifth, r.rms_speed_last_fifth, r.max_behind_wall,
                r.max_drift_l0_per_s, r.max_drift_interior_l0_per_s, r.max_displacement_l0, r.floor_force_ratio
            );
            (serde_json::to_value(&r)?, text)
        }
        Which::DamBreak => {
            let (r, _) = with_threads(a.solver.threads, || validate::dam_break::run(&case, search))?;
            let r = r.map_err(|e| match e {
                validate::dam_break::DamBreakError::Diverged(d) => {
                    super::Exit { code: super::EXIT_DIVERGED, message: format!("dam break {d}") }.into()
                }
                e @ (validate::dam_break::DamBreakError::NoFluidBlock
                | validate::dam_break::DamBreakError::NoFrontGauge) => invalid(e.to_string()),
                other => anyhow::Error::from(other),
            })?;
            let m = &r.metrics;
            let mut text = format!(
                "dam break, L/l0 = {:.1}, {} fluid particles, α = {}, {} steps in {:.1} s\n  raw max error {:.2} %; best shift ΔT = {:+.3}, then max error {:.2} %\n  front speed {:.4} (data {:.3}, error {:.2} %; {:.4} after the shift); below 1 + 2T: {}\n  against Koshizuka & Oka's MPS curve: max error {:.2} %\n  T      Z data  Z sim",
                r.columns_across, r.fluid_particles, r.artificial_viscosity, r.steps, r.wall_seconds,
                100.0 * m.raw_max_rel_error, m.best_shift, 100.0 * m.shifted_max_rel_error,
                m.front_speed, validate::dam_break::DATA_FRONT_SPEED, 100.0 * m.front_speed_rel_error, m.front_speed_shifted,
                m.below_shallow_water_bound, 100.0 * m.koshizuka_oka_max_rel_error
            );
            for (t, zd, zs) in &m.points {
                text.push_str(&format!("\n  {t:.3}  {zd:.3}   {zs:.3}"));
            }
            (serde_json::to_value(&r)?, text)
        }
        Which::UniformFlow => {
            let (r, _) = with_threads(a.solver.threads, || validate::uniform_flow::run(&case, search))?;
            let r = r.map_err(|e| match e {
                validate::uniform_flow::UniformFlowError::Diverged(d) => {
                    super::Exit { code: super::EXIT_DIVERGED, message: format!("uniform flow {d}") }.into()
                }
                e @ validate::uniform_flow::UniformFlowError::NotUniformFlow(_) => invalid(e.to_string()),
                other => anyhow::Error::from(other),
            })?;
            let mut text = format!(
                "uniform flow, {} bed, {}°, l0 = {} m, h = {:.4} m ({:.1} rows), {} steps in {:.1} s\n  U {:.4} m/s, reference {:.4} m/s: error {:+.2} %\n  over {:.1} ≤ ζ ≤ {:.1}: max |u error| {:.2} %, max |c − c_ref| {:.4}\n  c̄ {:.4} (reference {:.4}), c_t {:.4} (reference {:.4})\n  mobile sediment {:.6e} → {:.6e} m² ({:+.3} %), all sediment {:+.2e} relative; mobile particles {} → {}\n  ζ      c      c_ref  u (m/s) u_ref",
                r.bed, r.slope_deg, r.spacing, r.depth, r.rows, r.steps, r.wall_seconds,
                r.u_mean, r.u_mean_ref, 100.0 * r.u_mean_error,
                r.window.0, r.window.1, 100.0 * r.u_max_error, r.c_max_error,
                r.c_mean, r.c_mean_ref, r.c_t, r.c_t_ref,
                r.inventory_start, r.inventory_end, 100.0 * r.inventory_change, r.sediment_change, r.mobile_start, r.mobile_end
            );
            for b in &r.bins {
                text.push_str(&format!("\n  {:.3}  {:.4} {:.4} {:.4}  {:.4}", b.zeta, b.c, b.c_ref, b.u, b.u_ref));
            }
            (serde_json::to_value(&r)?, text)
        }
    };
    if a.json {
        println!("{json}");
    } else {
        println!("{text}");
    }
    Ok(0)
}
