//! Explicit (weakly compressible) pressure, seed eq. S1 (MODEL.md §2.3):
//! P_i = max(0, c_s² ρ_i / n0 · (n_i − n0)), and P_i = 0 at the free surface
//! (n_i < β n0). Wall particles use the mean density of their fluid
//! neighbours; dummies carry no pressure.

use super::viscosity::Cloud;
use super::MIN_LEN;
use crate::sim::neighbors::Near;
use crate::sim::params::SolverParams;
use crate::sim::particles::Kind;
use crate::sim::rows::{keep, par_rows, skipped_by};

/// Writes P (Pa) from the number density `n`, the particle densities `rho`
/// (kg/m³) and the sound speed `sound_speed` (m/s). Particles in `skip` (the
/// active set's deep particles) keep their P. A wall's neighbours within
/// r_e^n are its row of `near`, as the number density filled it with `skip`.
#[allow(clippy::too_many_arguments)]
pub fn pressure(
    params: &SolverParams,
    sound_speed: f64,
    cloud: Cloud,
    near: &Near,
    skip: Option<&[bool]>,
    n: &[f64],
    rho: &[f64],
    p: &mut [f64],
) {
    let n0 = params.n0();
    let stiffness = sound_speed * sound_speed / n0;
    let surface = params.beta * n0;
    par_rows(p, MIN_LEN, skipped_by(skip), keep, |i, p_i| {
        if skip.is_some_and(|s| s[i]) {
            return;
        }
        *p_i = 0.0;
        let density = match cloud.kind[i] {
            Kind::Dummy => return,
            Kind::Fluid | Kind::Static => rho[i],
            Kind::Wall => {
                let (mut sum, mut count) = (0.0, 0u32);
                for &j in near.row(cloud.lists, i) {
                    let j = j as usize;
                    if cloud.kind[j] == Kind::Fluid {
                        sum += rho[j];
                        count += 1;
                    }
                }
                if count == 0 {
                    params.mixture.rho
                } else {
                    sum / count as f64
                }
            }
        };
        if n[i] >= surface {
            *p_i = (stiffness * density * (n[i] - n0)).max(0.0);
        }
    });
}

/// Marks fluid particles at the free surface (n_i < β n0).
pub fn is_surface(params: &SolverParams, kind: Kind, n: f64) -> bool {
    kind == Kind::Fluid && n < params.beta * params.n0()
}
