//! Pressure gradient: the CMPS momentum-conserving form of Khayyer & Gotoh
//! (2008) with pair factor (P_i + P_j) (MODEL.md §3, as revised), and the
//! plain MPS gradient of a scalar (MODEL.md §1.3).
//!
//! The CMPS pair force −V0 dim/n0 (P_i+P_j)/r² r_ij w_ij is symmetric in
//! magnitude and central, so the pressure forces of fluid pairs cancel
//! exactly (Newton's third law): only walls exchange momentum with the fluid.

use super::viscosity::Cloud;
use crate::sim::kernel::{for_lanes, pair_block, LANES};
use crate::sim::neighbors::Near;
use crate::sim::params::SolverParams;
use crate::sim::particles::Kind;
use crate::sim::rows::par_fluid_rows;

/// Pair factor of the pressure gradient.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GradientForm {
    /// (P_i + P_j): conserves linear and angular momentum (the default).
    Cmps,
    /// (P_j − P_i): the standard form, kept as the control that shows the drift.
    Standard,
}

/// Pressure acceleration a_i = −⟨∇P⟩_i / ρ_i (m/s²) of fluid particles, over
/// fluid and wall neighbours within r_e^n (dummies have no pressure): those
/// in `near`, as the number density filled it at these positions. Non-fluid
/// entries are 0 or stale ([`par_fluid_rows`]).
#[allow(clippy::too_many_arguments)]
pub fn pressure_acceleration(
    params: &SolverParams,
    form: GradientForm,
    cloud: Cloud,
    near: &Near,
    p: &[f64],
    rho: &[f64],
    ax: &mut [f64],
    ay: &mut [f64],
) {
    // One loop per form, so the form is not read back and tested per pair.
    match form {
        GradientForm::Cmps => cmps_or_standard::<true>(params, cloud, near, p, rho, ax, ay),
        GradientForm::Standard => cmps_or_standard::<false>(params, cloud, near, p, rho, ax, ay),
    }
}

/// [`pressure_acceleration`] with pair factor P_i + P_j (`CMPS`) or P_j − P_i.
fn cmps_or_standard<const CMPS: bool>(
    params: &SolverParams,
    cloud: Cloud,
    near: &Near,
    p: &[f64],
    rho: &[f64],
    ax: &mut [f64],
    ay: &mut [f64],
) {
    let re = params.re_n;
    let coef = params.gradient_coefficient();
    // Every per-particle slice at one length, so that the compiler may share their bounds checks.
    let n = cloud.x.len();
    let (kind, p) = (&cloud.kind[..n], &p[..n]);
    par_fluid_rows((ax, ay), cloud.kind, |i, (ax_i, ay_i)| {
        *ax_i = 0.0;
        *ay_i = 0.0;
        if cloud.kind[i] != Kind::Fluid {
            return;
        }
        let (xi, yi, pi) = (cloud.x[i], cloud.y[i], p[i]);
        let (mut gx, mut gy) = (0.0, 0.0);
        // The short list's entries outside r_e would add only +0.0 (w = 0).
        for js in near.row(cloud.lists, i).chunks(LANES) {
            let b = pair_block(xi, yi, js, cloud.x, cloud.y, re, cloud.period);
            // The block's terms, then their sums in list order (see `PairBlock`).
            // Dummies carry no pressure and a coincident pair has w = 0:
            // both add +0.0.
            let (mut tx, mut ty) = ([0.0; LANES], [0.0; LANES]);
            for_lanes!(js, |k, j| {
                let pair = if CMPS { pi + p[j] } else { p[j] - pi };
                let f = pair * b.w[k] * b.inv_r2[k];
                let counts = kind[j] != Kind::Dummy && b.w[k] != 0.0;
                tx[k] = if counts { f * b.dx[k] } else { 0.0 };
                ty[k] = if counts { f * b.dy[k] } else { 0.0 };
            });
            for k in 0..LANES {
                gx += tx[k];
                gy += ty[k];
            }
        }
        let scale = -coef / rho[i];
        *ax_i = scale * gx;
        *ay_i = scale * gy;
    });
}

/// Plain MPS gradient ⟨∇φ⟩_i = dim/n0 Σ_j (φ_j − φ_i) r_ij w / r² for fluid
/// particles, over all neighbours within r_e^n.
pub fn scalar_gradient(params: &SolverParams, cloud: Cloud, phi: &[f64], gx: &mut [f64], gy: &mut [f64]) {
    let re = params.re_n;
    let re2 = re * re;
    let coef = params.gradient_coefficient();
    par_fluid_rows((gx, gy), cloud.kind, |i, (gx_i, gy_i)| {
        *gx_i = 0.0;
        *gy_i = 0.0;
        if cloud.kind[i] != Kind::Fluid {
            return;
        }
        let (mut sx, mut sy) = (0.0, 0.0);
        for &j in cloud.lists.short(i) {
            let j = j as usize;
            let dx = crate::sim::kernel::min_image(cloud.x[j] - cloud.x[i], cloud.period);
            let dy = cloud.y[j] - cloud.y[i];
            let r2 = dx * dx + dy * dy;
            if r2 < re2 {
                let f = (phi[j] - phi[i]) * (re / r2.sqrt() - 1.0) / r2;
                sx += f * dx;
                sy += f * dy;
            }
        }
        *gx_i = coef * sx;
        *gy_i = coef * sy;
    });
}
