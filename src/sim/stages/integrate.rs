//! Predictor and corrector of the explicit MPS step (MODEL.md §2.2 items 4
//! and 7). Only fluid particles move.

use rayon::prelude::*;

use super::MIN_LEN;
use crate::sim::particles::Kind;
use crate::sim::rows::par_fluid_rows;

/// Mutable kinematic state: positions (m) and velocities (m/s).
pub struct Motion<'a> {
    pub kind: &'a [Kind],
    pub x: &'a mut [f64],
    pub y: &'a mut [f64],
    pub vx: &'a mut [f64],
    pub vy: &'a mut [f64],
}

/// The largest fluid acceleration |a_visc + g + a_p| (m/s²) of the step, for
/// the next step's body-force limit (a maximum: exact in any order).
pub fn max_acceleration(kind: &[Kind], gravity: [f64; 2], visc: (&[f64], &[f64]), press: (&[f64], &[f64])) -> f64 {
    let ((vx, vy), (px, py)) = (visc, press);
    crate::sim::reduce::fluid_max_norm_by(kind, |i| (vx[i] + gravity[0] + px[i], vy[i] + gravity[1] + py[i]))
}

/// u* = u + Δt (a + g), r* = r + Δt u*.
pub fn predict(m: Motion, dt: f64, gravity: [f64; 2], ax: &[f64], ay: &[f64]) {
    let kind = m.kind;
    par_fluid_rows(((m.x, m.y), (m.vx, m.vy)), kind, |i, ((x, y), (vx, vy))| {
        if kind[i] == Kind::Fluid {
            *vx += dt * (ax[i] + gravity[0]);
            *vy += dt * (ay[i] + gravity[1]);
            *x += dt * *vx;
            *y += dt * *vy;
        }
    });
}

/// Adds velocity increments (m/s) to fluid particles.
pub fn add_velocity(kind: &[Kind], vx: &mut [f64], vy: &mut [f64], dvx: &[f64], dvy: &[f64]) {
    par_fluid_rows((vx, vy), kind, |i, (vx, vy)| {
        if kind[i] == Kind::Fluid {
            *vx += dvx[i];
            *vy += dvy[i];
        }
    });
}

/// u = u* + Δt a, r = r* + Δt² a; then u ← damping·u. Returns nothing: the
/// caller reduces accelerations separately.
pub fn correct(m: Motion, dt: f64, ax: &[f64], ay: &[f64], damping: f64) {
    let kind = m.kind;
    let dt2 = dt * dt;
    par_fluid_rows(((m.x, m.y), (m.vx, m.vy)), kind, |i, ((x, y), (vx, vy))| {
        if kind[i] == Kind::Fluid {
            *vx += dt * ax[i];
            *vy += dt * ay[i];
            *x += dt2 * ax[i];
            *y += dt2 * ay[i];
            if damping != 1.0 {
                *vx *= damping;
                *vy *= damping;
            }
        }
    });
}

/// Puts fluid particles that left a periodic domain [x0, x0 + period) back
/// through the other end.
pub fn wrap_periodic(kind: &[Kind], x: &mut [f64], x0: f64, period: f64) {
    x.par_iter_mut().enumerate().with_min_len(MIN_LEN).for_each(|(i, x)| {
        if kind[i] == Kind::Fluid && !(x0..x0 + period).contains(x) && x.is_finite() {
            *x = x0 + (*x - x0).rem_euclid(period);
        }
    });
}
