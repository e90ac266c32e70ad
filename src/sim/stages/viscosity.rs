//! Newtonian viscous acceleration ν ∇²u with the MPS Laplacian
//! (MODEL.md §1.3, Koshizuka & Oka 1996), and the same operator on any scalar.
//!
//! Wall and dummy particles have zero velocity, so they enter the sum as a
//! no-slip boundary.

use crate::sim::kernel::{for_lanes, min_image, pair_block, weight, LANES};
use crate::sim::neighbors::NeighborLists;
use crate::sim::params::SolverParams;
use crate::sim::particles::Kind;
use crate::sim::rows::par_fluid_rows;

/// Inputs common to the pair loops: kinds, positions (m), and the lists.
#[derive(Clone, Copy)]
pub struct Cloud<'a> {
    pub kind: &'a [Kind],
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub lists: &'a NeighborLists,
    /// Period of x (m) in a periodic domain, 0 otherwise: offsets take the nearest image.
    pub period: f64,
}

/// ⟨∇²φ⟩_i = 2·dim/(λ n0_L) Σ_j (φ_j − φ_i) w(r_ij, r_e^L) for every fluid
/// particle (elsewhere 0 or stale, see [`par_fluid_rows`]), summed over the full lists.
pub fn laplacian(params: &SolverParams, cloud: Cloud, phi: &[f64], out: &mut [f64]) {
    let re = params.re_lap;
    let coef = params.laplacian_coefficient();
    par_fluid_rows(out, cloud.kind, |i, o| {
        *o = 0.0;
        if cloud.kind[i] != Kind::Fluid {
            return;
        }
        let mut sum = 0.0;
        for &j in cloud.lists.all(i) {
            let j = j as usize;
            let r = min_image(cloud.x[j] - cloud.x[i], cloud.period).hypot(cloud.y[j] - cloud.y[i]);
            sum += (phi[j] - phi[i]) * weight(r, re);
        }
        *o = coef * sum;
    });
}

/// Viscous acceleration a = ν ∇²u of fluid particles (m/s²), with `nu` the
/// kinematic viscosity (m²/s). Non-fluid entries are 0 or stale ([`par_fluid_rows`]).
pub fn viscous_acceleration(
    params: &SolverParams,
    nu: f64,
    cloud: Cloud,
    vx: &[f64],
    vy: &[f64],
    ax: &mut [f64],
    ay: &mut [f64],
) {
    let re = params.re_lap;
    let coef = nu * params.laplacian_coefficient();
    // Every per-particle slice at one length, so that the compiler may share their bounds checks.
    let n = cloud.x.len();
    let (vx, vy) = (&vx[..n], &vy[..n]);
    par_fluid_rows((ax, ay), cloud.kind, |i, (ax_i, ay_i)| {
        *ax_i = 0.0;
        *ay_i = 0.0;
        if cloud.kind[i] != Kind::Fluid {
            return;
        }
        let (xi, yi, ui, vi) = (cloud.x[i], cloud.y[i], vx[i], vy[i]);
        let (mut sx, mut sy) = (0.0, 0.0);
        for js in cloud.lists.all(i).chunks(LANES) {
            let b = pair_block(xi, yi, js, cloud.x, cloud.y, re, cloud.period);
            for_lanes!(js, |k, j| {
                sx += (vx[j] - ui) * b.w[k];
                sy += (vy[j] - vi) * b.w[k];
            });
        }
        *ax_i = coef * sx;
        *ay_i = coef * sy;
    });
}
