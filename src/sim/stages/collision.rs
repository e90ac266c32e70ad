//! Particle collision model (MODEL.md §1.4): fluid pairs closer than
//! `collision_distance` that approach each other get equal and opposite
//! impulses that leave a normal relative velocity −ε v_n. Positions do not
//! change.
//!
//! Gather form: every particle sums the impulses of all its colliding pairs,
//! evaluated with the velocities before any collision, so the result is
//! independent of visiting order and each pair's impulses are exactly opposite.

use super::viscosity::Cloud;
use crate::sim::neighbors::Near;
use crate::sim::params::SolverParams;
use crate::sim::particles::Kind;
use crate::sim::rows::par_fluid_rows;

/// Velocity changes (m/s) of fluid particles (elsewhere 0 or stale,
/// [`par_fluid_rows`]) from collisions, given velocities `vx, vy` (m/s)
/// and densities `rho` (kg/m³; mass m = ρ V0). The pairs come from `near`
/// (the number density's rows within r_e^n at these positions, filled with
/// the collision distance as their contact distance) when the collision
/// distance is within r_e^n, as scene validation requires, else from the
/// short lists.
#[allow(clippy::too_many_arguments)]
pub fn collision_impulses(
    params: &SolverParams,
    cloud: Cloud,
    near: &Near,
    vx: &[f64],
    vy: &[f64],
    rho: &[f64],
    dvx: &mut [f64],
    dvy: &mut [f64],
) {
    let d2 = params.collision_distance * params.collision_distance;
    let k = 1.0 + params.collision_restitution;
    // r² < d² ≤ r_e^n² puts every colliding pair in `near`.
    let in_near = d2 <= params.re_n * params.re_n;
    par_fluid_rows((dvx, dvy), cloud.kind, |i, (dx_i, dy_i)| {
        *dx_i = 0.0;
        *dy_i = 0.0;
        if cloud.kind[i] != Kind::Fluid {
            return;
        }
        // An untouched row has no pair closer than the collision distance
        // (the number density's r², these bits): no impulse.
        if in_near && !near.touches(i, params.collision_distance) {
            return;
        }
        let (mut sx, mut sy) = (0.0, 0.0);
        let pairs = if in_near { near.row(cloud.lists, i) } else { cloud.lists.short(i) };
        for &j in pairs {
            let j = j as usize;
            if cloud.kind[j] != Kind::Fluid {
                continue;
            }
            let dx = crate::sim::kernel::min_image(cloud.x[j] - cloud.x[i], cloud.period);
            let dy = cloud.y[j] - cloud.y[i];
            let r2 = dx * dx + dy * dy;
            if r2 >= d2 || r2 == 0.0 {
                continue;
            }
            let r = r2.sqrt();
            let (ex, ey) = (dx / r, dy / r);
            // Closing speed along the line of centres (> 0: approaching).
            let vn = (vx[i] - vx[j]) * ex + (vy[i] - vy[j]) * ey;
            if vn > 0.0 {
                let share = k * rho[j] / (rho[i] + rho[j]) * vn;
                sx -= share * ex;
                sy -= share * ey;
            }
        }
        *dx_i = sx;
        *dy_i = sy;
    });
}
