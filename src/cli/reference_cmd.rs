//! `mpsdf reference uniform-flow`: the steady uniform-flow reference
//! profiles of MODEL.md §5.5 (erodible-bed ODE, or the rigid-bed closed form
//! with `--rigid --c C`), as text or JSON.

use clap::{Args, Subcommand};
use serde_json::{json, Value};

use super::invalid;
use crate::reference::{self, discharge, velocity_scale};
use crate::sim::egashira::Mixture;

/// Gravity (m/s², MODEL.md §0).
const GRAVITY: f64 = 9.81;
/// RK4 steps of the erodible-bed ODE (MODEL.md §5.5 asks for ≥ 2 × 10⁴).
const ODE_STEPS: usize = 20_000;
/// Grain diameter (m) used when none is given: it does not change the
/// dimensionless profiles, only the dimensional velocities.
const DEFAULT_D: f64 = 0.00342;

#[derive(Args, Debug)]
pub struct ReferenceArgs {
    #[command(subcommand)]
    which: Which,
}

#[derive(Subcommand, Debug)]
enum Which {
    /// Steady uniform debris flow on a slope: c(ζ) and u*(ζ) = u/(√(gh) h/d), ζ = z/h.
    #[command(allow_negative_numbers = true)]
    UniformFlow(UniformFlowArgs),
}

#[derive(Args, Debug)]
struct UniformFlowArgs {
    /// Bed slope θ in degrees, in (0, φs = 38.5).
    #[arg(long)]
    slope: f64,
    /// Grain density σ (kg/m³).
    #[arg(long, default_value_t = 2650.0)]
    sigma: f64,
    /// Water density ρ (kg/m³).
    #[arg(long, default_value_t = 1000.0)]
    rho: f64,
    /// Rigid bed with uniform concentration (closed form) instead of the erodible-bed equilibrium.
    #[arg(long)]
    rigid: bool,
    /// Uniform concentration for --rigid, in (0, c* = 0.6].
    #[arg(long)]
    c: Option<f64>,
    /// Number of output points ζ = 0, 1/(N−1), …, 1.
    #[arg(long, default_value_t = 21)]
    points: usize,
    /// Flow depth h (m): with --diameter, also print u (m/s) and q (m²/s).
    #[arg(long)]
    depth: Option<f64>,
    /// Grain diameter d (m): with --depth, also print u (m/s) and q (m²/s).
    #[arg(long)]
    diameter: Option<f64>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(a: ReferenceArgs) -> anyhow::Result<u8> {
    match a.which {
        Which::UniformFlow(u) => uniform_flow(u),
    }
}

/// The profile to print, whichever bed it came from.
struct Profile {
    zeta: Vec<f64>,
    c: Vec<f64>,
    u_star: Vec<f64>,
    c_mean: f64,
    c_t: f64,
    int_u_star: f64,
    u_star_surf: f64,
    /// Rigid only: (U*, K', f, α).
    rigid: Option<(f64, f64, f64, f64)>,
}

fn uniform_flow(a: UniformFlowArgs) -> anyhow::Result<u8> {
    let m0 = Mixture::seed_defaults(a.sigma, a.diameter.unwrap_or(DEFAULT_D));
    let phi_deg = m0.tan_phi.atan().to_degrees();
    if !(a.slope > 0.0 && a.slope < phi_deg) {
        return Err(invalid(format!(
            "--slope {} is outside (0, {phi_deg:.1}) degrees (φs, the internal friction angle)",
            a.slope
        )));
    }
    if !(a.rho.is_finite() && a.rho > 0.0) {
        return Err(invalid(format!("--rho {} must be a positive density (kg/m³)", a.rho)));
    }
    if !(a.sigma.is_finite() && a.sigma > a.rho) {
        return Err(invalid(format!("--sigma {} must be a density above --rho {} (kg/m³)", a.sigma, a.rho)));
    }
    if a.points < 2 {
        return Err(invalid(format!("--points {} must be at least 2", a.points)));
    }
    let dims = match (a.depth, a.diameter) {
        (Some(h), Some(d)) if h.is_finite() && h > 0.0 && d.is_finite() && d > 0.0 => Some((h, d)),
        (None, None) => None,
        (Some(_), Some(_)) => return Err(invalid("--depth and --diameter must be positive lengths (m)")),
        _ => return Err(invalid("--depth and --diameter go together (both in m)")),
    };
    let m = Mixture { rho: a.rho, ..m0 };
    let theta = a.slope.to_radians();
    let zeta: Vec<f64> = (0..a.points).map(|k| k as f64 / (a.points - 1) as f64).collect();

    let p = if a.rigid {
        let c = a.c.ok_or_else(|| invalid("--rigid needs --c (the uniform concentration)"))?;
        if !(c > 0.0 && c <= m.c_star) {
            return Err(invalid(format!("--c {c} is outside (0, c* = {}]", m.c_star)));
        }
        let r = reference::rigid_bed(&m, theta, c, &zeta)
            .map_err(|e| invalid(format!("--slope {} --c {c}: {e}", a.slope)))?;
        Profile {
            c: vec![c; zeta.len()],
            zeta,
            u_star: r.u_star,
            c_mean: c,
            c_t: c,
            int_u_star: r.u_mean_star,
            u_star_surf: r.u_surf_star,
            rigid: Some((r.u_mean_star, r.k_prime, r.f, r.alpha)),
        }
    } else {
        if a.c.is_some() {
            return Err(invalid("--c applies only with --rigid (the erodible bed sets its own concentration)"));
        }
        let e =
            reference::erodible_bed(&m, theta, ODE_STEPS).map_err(|e| invalid(format!("--slope {}: {e}", a.slope)))?;
        Profile {
            c: zeta.iter().map(|z| e.c_at(*z)).collect(),
            u_star: zeta.iter().map(|z| e.u_star_at(*z)).collect(),
            zeta,
            c_mean: e.c_mean,
            c_t: e.c_t,
            int_u_star: e.int_u_star,
            u_star_surf: e.u_star_surf,
            rigid: None,
        }
    };
    let dimensional = dims.map(|(h, d)| {
        let s = velocity_scale(h, d, GRAVITY);
        (h, d, p.u_star.iter().map(|u| u * s).collect::<Vec<f64>>(), discharge(p.int_u_star, h, d, GRAVITY))
    });

    if a.json {
        let mut o = json!({
            "slope_deg": a.slope, "sigma": a.sigma, "rho": a.rho, "rigid": a.rigid,
            "c_mean": p.c_mean, "c_t": p.c_t, "int_u_star": p.int_u_star, "u_star_surf": p.u_star_surf,
            "zeta": p.zeta, "c": p.c, "u_star": p.u_star,
        });
        if let (Some((u_mean_star, k_prime, f, alpha)), Value::Object(map)) = (p.rigid, &mut o) {
            map.insert("u_mean_star".into(), json!(u_mean_star));
            map.insert("k_prime".into(), json!(k_prime));
            map.insert("f".into(), json!(f));
            map.insert("alpha".into(), json!(alpha));
        }
        if let (Some((h, d, u, q)), Value::Object(map)) = (&dimensional, &mut o) {
            map.insert("depth".into(), json!(h));
            map.insert("diameter".into(), json!(d));
            map.insert("u".into(), json!(u));
            map.insert("q".into(), json!(q));
            map.insert("u_mean".into(), json!(q / h));
        }
        println!("{o}");
        return Ok(0);
    }

    let bed = if a.rigid {
        "rigid bed, uniform c (closed form, MODEL.md §5.5)"
    } else {
        "erodible bed in equilibrium (ODE, MODEL.md §5.5)"
    };
    println!("uniform flow, {bed}");
    println!("  slope {}°, σ = {} kg/m³, ρ = {} kg/m³, σ/ρ = {:.4}", a.slope, a.sigma, a.rho, a.sigma / a.rho);
    println!("  c_mean {:.4}, c_t {:.4}, ∫u* dζ {:.4}, u*_surf {:.4}", p.c_mean, p.c_t, p.int_u_star, p.u_star_surf);
    if let Some((u_mean_star, k_prime, f, alpha)) = p.rigid {
        println!("  U* {u_mean_star:.5}, K' {k_prime:.6}, f {f:.6}, α {alpha:.6}");
    }
    if let Some((h, d, _, q)) = &dimensional {
        println!(
            "  h = {h} m, d = {d} m: q = {q:.6} m²/s, U = {:.4} m/s, u_surf = {:.4} m/s",
            q / h,
            p.u_star_surf * velocity_scale(*h, *d, GRAVITY)
        );
    }
    println!("  u* = u/(√(gh) h/d), ζ = z/h");
    match &dimensional {
        Some((_, _, u, _)) => {
            println!("  ζ       c       u*       u (m/s)");
            for (k, u) in u.iter().enumerate() {
                println!("  {:.4}  {:.4}  {:.5}  {u:.4}", p.zeta[k], p.c[k], p.u_star[k]);
            }
        }
        None => {
            println!("  ζ       c       u*");
            for k in 0..p.zeta.len() {
                println!("  {:.4}  {:.4}  {:.5}", p.zeta[k], p.c[k], p.u_star[k]);
            }
        }
    }
    Ok(0)
}
