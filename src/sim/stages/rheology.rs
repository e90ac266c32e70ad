//! The pair loops of the debris-flow rheology (MODEL.md §4.3–4.4): the
//! strain-rate magnitude from the MPS velocity gradient, and the viscous
//! acceleration with a per-particle viscosity η_i (Pa s) and the harmonic
//! mean pair viscosity η_ij = 2 η_i η_j / (η_i + η_j), which keeps the
//! fluid–fluid pair forces antisymmetric (momentum conserving).
//!
//! No-slip at walls (MODEL.md §4.4, revised): a wall or dummy neighbour j of
//! fluid particle i carries the ghost velocity u_j = −(d_j/d_i) u_i, with d
//! the distance from the no-slip line (the wall surface) and d_j/d_i ≤ 1.5,
//! and its pair viscosity is i's viscosity at the bed face (`eta_face`).
//! Without ghost distances, wall neighbours have velocity 0.

use rayon::prelude::*;

use super::viscosity::Cloud;
use super::MIN_LEN;
use crate::sim::kernel::{pair_block, LANES};
use crate::sim::params::SolverParams;
use crate::sim::particles::Kind;

/// γ̇_i = √(2 D:D), D = ½(∇u + ∇uᵀ), from the MPS gradient over the short
/// lists (r < r_e^n) (MODEL.md §1.3, §4.3), for fluid particles (1/s); 0
/// elsewhere. In 2D, 2 D:D = 2(∂x u)² + 2(∂y v)² + (∂y u + ∂x v)².
pub fn strain_rate(params: &SolverParams, cloud: Cloud, vx: &[f64], vy: &[f64], ghost: Option<&[f64]>, out: &mut [f64]) {
    let re = params.re_n;
    let coef = 2.0 / params.n0();
    out.par_iter_mut().enumerate().with_min_len(MIN_LEN).for_each(|(i, o)| {
        *o = 0.0;
        if cloud.kind[i] != Kind::Fluid {
            return;
        }
        let (xi, yi, ui, vi) = (cloud.x[i], cloud.y[i], vx[i], vy[i]);
        let (mut uxx, mut uxy, mut uyx, mut uyy) = (0.0, 0.0, 0.0, 0.0);
        for js in cloud.lists.short(i).chunks(LANES) {
            let b = pair_block(xi, yi, js, cloud.x, cloud.y, re, cloud.period);
            for (k, &j) in js.iter().enumerate() {
                let (j, w) = (j as usize, b.w[k]);
                if w == 0.0 {
                    continue;
                }
                let (du, dv) = if cloud.kind[j] == Kind::Fluid {
                    (vx[j] - ui, vy[j] - vi)
                } else {
                    let s = 1.0 + ghost_ratio(ghost, i, j);
                    (-s * ui, -s * vi)
                };
                let (dx, dy, f) = (b.dx[k], b.dy[k], w * b.inv_r2[k]);
                uxx += du * dx * f;
                uxy += du * dy * f;
                uyx += dv * dx * f;
                uyy += dv * dy * f;
            }
        }
        let (uxx, uxy, uyx, uyy) = (coef * uxx, coef * uxy, coef * uyx, coef * uyy);
        let shear = uxy + uyx;
        *o = (2.0 * uxx * uxx + 2.0 * uyy * uyy + shear * shear).sqrt();
    });
}

/// d_j/d_i of the ghost velocity, capped at 1.5 (0 without distances).
#[inline]
fn ghost_ratio(ghost: Option<&[f64]>, i: usize, j: usize) -> f64 {
    match ghost {
        Some(d) if d[i] > 0.0 => (d[j] / d[i]).clamp(0.0, 1.5),
        Some(_) => 1.5,
        None => 0.0,
    }
}

/// Viscosities of a step: per particle (Pa s), and per fluid particle its
/// value at the bed face, used with wall and dummy partners.
#[derive(Clone, Copy)]
pub struct Viscosity<'a> {
    pub eta: &'a [f64],
    pub eta_face: &'a [f64],
    /// Distance from the no-slip line (m) for the ghost velocities.
    pub ghost: Option<&'a [f64]>,
}

/// a_i = (1/ρ_i) · 2·dim/(λ n0_L) Σ_j η_ij (u_j − u_i) w(r_ij, r_e^L) (m/s²)
/// for fluid particles; 0 elsewhere.
#[allow(clippy::too_many_arguments)]
pub fn variable_viscous_acceleration(
    params: &SolverParams,
    cloud: Cloud,
    vx: &[f64],
    vy: &[f64],
    visc: Viscosity,
    rho: &[f64],
    ax: &mut [f64],
    ay: &mut [f64],
) {
    let eta = visc.eta;
    let re = params.re_lap;
    let coef = params.laplacian_coefficient();
    ax.par_iter_mut().zip(ay.par_iter_mut()).enumerate().with_min_len(MIN_LEN).for_each(|(i, (ax_i, ay_i))| {
        *ax_i = 0.0;
        *ay_i = 0.0;
        if cloud.kind[i] != Kind::Fluid {
            return;
        }
        let (xi, yi, ui, vi, ei) = (cloud.x[i], cloud.y[i], vx[i], vy[i], eta[i]);
        let (mut sx, mut sy) = (0.0, 0.0);
        for js in cloud.lists.all(i).chunks(LANES) {
            let b = pair_block(xi, yi, js, cloud.x, cloud.y, re, cloud.period);
            for (k, &j) in js.iter().enumerate() {
                let (j, w) = (j as usize, b.w[k]);
                if w == 0.0 {
                    continue;
                }
                let (eij, du, dv) = if cloud.kind[j] == Kind::Fluid {
                    let ej = eta[j];
                    (2.0 * ei * ej / (ei + ej), vx[j] - ui, vy[j] - vi)
                } else {
                    let s = 1.0 + ghost_ratio(visc.ghost, i, j);
                    (visc.eta_face[i], -s * ui, -s * vi)
                };
                sx += eij * du * w;
                sy += eij * dv * w;
            }
        }
        *ax_i = coef * sx / rho[i];
        *ay_i = coef * sy / rho[i];
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::neighbors::{NeighborLists, SearchMethod};
    use crate::sim::stages::viscosity::viscous_acceleration;

    const L0: f64 = 0.01;

    fn lattice(m: i64, jitter: f64, seed: u64) -> (Vec<Kind>, Vec<f64>, Vec<f64>) {
        let mut s = seed;
        let mut rnd = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let (mut k, mut x, mut y) = (vec![], vec![], vec![]);
        for j in -m..=m {
            for i in -m..=m {
                k.push(Kind::Fluid);
                x.push(i as f64 * L0 + jitter * L0 * rnd());
                y.push(j as f64 * L0 + jitter * L0 * rnd());
            }
        }
        (k, x, y)
    }

    fn lists(p: &SolverParams, k: &[Kind], x: &[f64], y: &[f64]) -> NeighborLists {
        let mut l = NeighborLists::new(p.re_lap, p.re_n, p.skin);
        l.build(SearchMethod::Cells, k, x, y);
        l
    }

    #[test]
    fn strain_rate_of_simple_shear_and_of_pure_strain_is_exact_on_a_lattice() {
        let p = SolverParams::water(L0, 0.1);
        let (k, x, y) = lattice(6, 0.0, 1);
        let l = lists(&p, &k, &x, &y);
        let cloud = Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 };
        let mut g = vec![0.0; x.len()];
        let interior: Vec<usize> = (0..x.len()).filter(|&i| x[i].abs() < 3.5 * L0 && y[i].abs() < 3.5 * L0).collect();
        // u = (a y, 0): γ̇ = |a|.
        let a = 37.0;
        let vx: Vec<f64> = y.iter().map(|y| a * y).collect();
        strain_rate(&p, cloud, &vx, &vec![0.0; x.len()], None, &mut g);
        for &i in &interior {
            assert!((g[i] - a).abs() < 1e-9 * a, "{} vs {a}", g[i]);
        }
        // u = (b x, −b y) (pure strain): D = diag(b, −b), γ̇ = √(2·2b²) = 2|b|.
        let b = 5.0;
        let vx: Vec<f64> = x.iter().map(|x| b * x).collect();
        let vy: Vec<f64> = y.iter().map(|y| -b * y).collect();
        strain_rate(&p, cloud, &vx, &vy, None, &mut g);
        for &i in &interior {
            assert!((g[i] - 2.0 * b).abs() < 1e-9 * b, "{} vs {}", g[i], 2.0 * b);
        }
        // Rigid rotation u = ω(−y, x): no strain.
        let vx: Vec<f64> = y.iter().map(|y| -3.0 * y).collect();
        let vy: Vec<f64> = x.iter().map(|x| 3.0 * x).collect();
        strain_rate(&p, cloud, &vx, &vy, None, &mut g);
        for &i in &interior {
            assert!(g[i].abs() < 1e-9, "{}", g[i]);
        }
    }

    #[test]
    fn constant_viscosity_reduces_to_the_newtonian_laplacian() {
        let p = SolverParams::water(L0, 0.1);
        let (k, x, y) = lattice(5, 0.2, 7);
        let l = lists(&p, &k, &x, &y);
        let cloud = Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 };
        let vx: Vec<f64> = x.iter().zip(&y).map(|(x, y)| (30.0 * x).sin() + y * y * 40.0).collect();
        let vy: Vec<f64> = x.iter().map(|x| (20.0 * x).cos()).collect();
        let (eta, rho) = (0.8, 1600.0);
        let n = x.len();
        let (mut ax, mut ay, mut bx, mut by) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let etas = vec![eta; n];
        variable_viscous_acceleration(&p, cloud, &vx, &vy, Viscosity { eta: &etas, eta_face: &etas, ghost: None }, &vec![rho; n], &mut ax, &mut ay);
        viscous_acceleration(&p, eta / rho, cloud, &vx, &vy, &mut bx, &mut by);
        for i in 0..n {
            assert!((ax[i] - bx[i]).abs() <= 1e-12 * bx[i].abs().max(1.0), "{} vs {}", ax[i], bx[i]);
            assert!((ay[i] - by[i]).abs() <= 1e-12 * by[i].abs().max(1.0));
        }
    }

    #[test]
    fn harmonic_pair_viscosity_conserves_momentum_on_a_random_cloud() {
        let p = SolverParams::water(L0, 0.1);
        let (k, x, y) = lattice(8, 0.3, 11);
        let l = lists(&p, &k, &x, &y);
        let cloud = Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 };
        let n = x.len();
        let mut s = 99u64;
        let mut rnd = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let vx: Vec<f64> = (0..n).map(|_| rnd() - 0.5).collect();
        let vy: Vec<f64> = (0..n).map(|_| rnd() - 0.5).collect();
        let eta: Vec<f64> = (0..n).map(|_| 1e-3 * 10f64.powf(4.0 * rnd())).collect(); // 1e-3 … 10 Pa s
        let rho: Vec<f64> = (0..n).map(|_| 1000.0 + 990.0 * rnd()).collect();
        let (mut ax, mut ay) = (vec![0.0; n], vec![0.0; n]);
        variable_viscous_acceleration(&p, cloud, &vx, &vy, Viscosity { eta: &eta, eta_face: &eta, ghost: None }, &rho, &mut ax, &mut ay);
        // Σ m a with m = ρ V0: zero up to round-off relative to Σ |m a|.
        let (mut fx, mut fy, mut scale) = (0.0, 0.0, 0.0);
        for i in 0..n {
            fx += rho[i] * ax[i];
            fy += rho[i] * ay[i];
            scale += rho[i] * ax[i].hypot(ay[i]);
        }
        assert!(fx.abs() < 1e-12 * scale && fy.abs() < 1e-12 * scale, "net force ({fx}, {fy}) vs {scale}");
    }
}
