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

use super::column::Strips;
use super::viscosity::Cloud;
use super::MIN_LEN;
use crate::sim::egashira::Shared;
use crate::sim::geometry::{signed_distance, Polyline};
use crate::sim::kernel::{for_lanes, harmonic_means, lane_mask, masked, pair_block, LANES};
use crate::sim::params::SolverParams;
use crate::sim::particles::Kind;
use crate::sim::rows::{keep, par_fluid_rows, par_rows, par_rows_count, skipped_by};
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
use crate::sim::wide;

/// The distance d_i (m) of a particle from the no-slip line that its ghost
/// velocities use (MODEL.md §4.4): over a STATIC bed the line is the top
/// STATIC particle of the strip + l0/2, elsewhere the wall surface. On the
/// fluid side for fluid particles, behind the line for the fixed ones; 0
/// where no line is defined (beyond an open wall end, or no walls).
pub fn no_slip_depth(
    kind: Kind,
    x: f64,
    y: f64,
    tops: &Strips<Option<(f64, usize)>>,
    walls: &[Polyline],
    l0: f64,
) -> f64 {
    let s = match tops.get(tops.key(x)) {
        Some(&Some((top, _))) if kind != Kind::Wall && kind != Kind::Dummy => y - (top + 0.5 * l0),
        _ => signed_distance(walls, [x, y]).unwrap_or(f64::NAN),
    };
    let d = if kind == Kind::Fluid { s } else { -s };
    if d.is_finite() {
        d
    } else {
        0.0
    }
}

/// `no_slip_depth` of every particle not in `skip` (deep particles are read
/// by nobody): computed for the fluid, taken from `fixed_depth` (the
/// `StaticBed` cache, the same function) for walls, dummies and the bed.
#[expect(clippy::too_many_arguments, reason = "plain slices in, one slice out, like every stage")]
pub fn no_slip_depths(
    kind: &[Kind],
    x: &[f64],
    y: &[f64],
    tops: &Strips<Option<(f64, usize)>>,
    fixed_depth: &[f64],
    walls: &[Polyline],
    l0: f64,
    skip: Option<&[bool]>,
    out: &mut [f64],
) {
    par_rows(out, MIN_LEN, skipped_by(skip), keep, |i, d| {
        if skip.is_some_and(|s| s[i]) {
            return;
        }
        *d = if kind[i] == Kind::Fluid { no_slip_depth(kind[i], x[i], y[i], tops, walls, l0) } else { fixed_depth[i] };
    });
}

/// Inputs of [`effective_viscosity`], per particle.
#[derive(Clone, Copy)]
pub struct ViscosityInput<'a> {
    pub kind: &'a [Kind],
    pub c: &'a [f64],
    /// Strain rate γ̇ (1/s), grain overburden P_e (Pa), mixture density (kg/m³).
    pub gamma: &'a [f64],
    pub pe: &'a [f64],
    pub rho: &'a [f64],
    /// Distance from the no-slip line (m) and bed normal (sin β, cos β).
    pub depth: &'a [f64],
    pub normal: &'a [[f64; 2]],
    /// Particles whose viscosity nobody reads this step (the active set's deep ones).
    pub skip: Option<&'a [bool]>,
}

/// Outputs of [`effective_viscosity`] (Pa s).
pub struct ViscosityOutput<'a> {
    pub eta: &'a mut [f64],
    pub eta_face: &'a mut [f64],
    pub eta_cap: &'a mut [f64],
    /// α and (1 − c)^(1/3) of each debris particle, for its gc_e (others keep theirs).
    pub shared: &'a mut [Shared],
}

/// The per-particle viscosity of MODEL.md §4.3–4.6: η_eff = α P_e tan φs / γ̇ +
/// ρ f d² γ̇ for debris (c > 0), clamped to [ρ ν, η_max] with
/// η_max = max(ρ ν_max, ρ ν); at the bed face the overburden grows by the
/// extra depth d_i down to the no-slip line. Water and fixed particles get
/// the floor ρ ν (Newtonian, §4.7). `nu` is this step's ν = ν_w + α c_s l0
/// and `nu_max` the cap (m²/s). Returns (debris particles, those at the cap).
pub fn effective_viscosity(
    params: &SolverParams,
    nu: f64,
    nu_max: f64,
    v: ViscosityInput,
    out: ViscosityOutput,
) -> (usize, usize) {
    let m = &params.mixture;
    let outputs = ((out.eta, out.eta_face), (out.eta_cap, out.shared));
    let [debris, at_cap] =
        par_rows_count(outputs, MIN_LEN, skipped_by(v.skip), |i, ((eta, face), (eta_cap, shared))| {
            // STATIC: only their floor would be written, and only mobile particles read η.
            if v.skip.is_some_and(|s| s[i]) {
                return [0, 0];
            }
            let floor = v.rho[i] * nu;
            let cap = (v.rho[i] * nu_max).max(floor);
            *eta_cap = cap;
            if v.kind[i] != Kind::Fluid || v.c[i] <= 0.0 {
                *eta = floor;
                *face = floor;
                return [0, 0];
            }
            // Factors shared by the particle and its bed face.
            *shared = m.shared(v.c[i]);
            let (alpha, dynamic) = m.viscosity_factors_of(shared);
            let g = v.gamma[i].max(crate::sim::egashira::GAMMA_DOT_EPS);
            let yield_per_pe = alpha * m.tan_phi / g;
            let raw = yield_per_pe * v.pe[i] + dynamic * g;
            *eta = raw.clamp(floor, cap);
            let k_n = super::column::SlopeFactors::from_normal(params.gravity, v.normal[i]).k_n;
            let pe_face = v.pe[i] + (m.sigma - m.rho) * k_n * m.c_eff(v.c[i]) * v.depth[i].max(0.0);
            *face = (yield_per_pe * pe_face + dynamic * g).clamp(floor, cap);
            [1, usize::from(raw >= cap)]
        });
    (debris, at_cap)
}

/// γ̇_i = √(2 D:D), D = ½(∇u + ∇uᵀ), from the MPS gradient over the short
/// lists (r < r_e^n) (MODEL.md §1.3, §4.3), for fluid particles (1/s);
/// elsewhere 0 or stale ([`par_fluid_rows`]). In 2D, 2 D:D = 2(∂x u)² + 2(∂y v)² + (∂y u + ∂x v)².
pub fn strain_rate(
    params: &SolverParams,
    cloud: Cloud,
    vx: &[f64],
    vy: &[f64],
    ghost: Option<&[f64]>,
    out: &mut [f64],
) {
    let re = params.re_n;
    let coef = 2.0 / params.n0();
    // Every per-particle slice at one length, so that the compiler may share their bounds checks.
    let n = cloud.x.len();
    let (kind, vx, vy) = (&cloud.kind[..n], &vx[..n], &vy[..n]);
    par_fluid_rows(out, cloud.kind, |i, o| {
        *o = 0.0;
        if cloud.kind[i] != Kind::Fluid {
            return;
        }
        let (xi, yi, ui, vi) = (cloud.x[i], cloud.y[i], vx[i], vy[i]);
        let (mut uxx, mut uxy, mut uyx, mut uyy) = (0.0, 0.0, 0.0, 0.0);
        for js in cloud.lists.short(i).chunks(LANES) {
            // A full block of fluid partners in registers where the CPU has AVX2 (`sim::wide`).
            #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
            {
                let full = &wide::padded(js, i);
                let fields = [cloud.x, cloud.y, vx, vy];
                if let Some([xx, xy, yx, yy]) =
                    wide::strain_terms((xi, yi, ui, vi), full, kind, fields, re, cloud.period)
                {
                    for k in 0..LANES {
                        uxx += xx[k];
                        uxy += xy[k];
                        uyx += yx[k];
                        uyy += yy[k];
                    }
                    continue;
                }
            }
            let b = pair_block(xi, yi, js, cloud.x, cloud.y, re, cloud.period);
            // The block's terms, then their sums in list order (see `PairBlock`).
            let mut t = [[0.0; 4]; LANES];
            for_lanes!(js, |k, j| {
                let w = b.w[k];
                if w == 0.0 {
                    continue;
                }
                let (du, dv) = if kind[j] == Kind::Fluid {
                    (vx[j] - ui, vy[j] - vi)
                } else {
                    let s = 1.0 + ghost_ratio(ghost, i, j);
                    (-s * ui, -s * vi)
                };
                let (dx, dy, f) = (b.dx[k], b.dy[k], w * b.inv_r2[k]);
                t[k] = [du * dx * f, du * dy * f, dv * dx * f, dv * dy * f];
            });
            for [xx, xy, yx, yy] in t {
                uxx += xx;
                uxy += xy;
                uyx += yx;
                uyy += yy;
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

/// The term of fixed partner j (wall, dummy or bed) of fluid particle i
/// with velocity (ui, vi) and weight w: the ghost velocity −(d_j/d_i) u_i
/// with i's viscosity at the bed face.
#[inline]
fn ghost_term(visc: Viscosity, i: usize, j: usize, (ui, vi): (f64, f64), w: f64) -> (f64, f64) {
    let s = 1.0 + ghost_ratio(visc.ghost, i, j);
    let eij = visc.eta_face[i];
    (eij * (-s * ui) * w, eij * (-s * vi) * w)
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
/// for fluid particles; elsewhere 0 or stale ([`par_fluid_rows`]).
///
/// Every pair is evaluated from both ends. Evaluating each fluid–fluid pair
/// once and negating its term at the other end keeps the bits (w and η_ij
/// are symmetric bit for bit), but when tried it made the entrainment step
/// 1.13–1.19× slower: only 28 % of the list entries there are such pairs (a
/// quarter are bed partners), and storing each term and finding the
/// partner's cost more than the square roots and divisions it saved. The
/// same scheme for the water Laplacian made the dam break 1.29× slower.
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
    let re = params.re_lap;
    let coef = params.laplacian_coefficient();
    // Every per-particle slice at one length, so that the compiler may share their bounds checks.
    let n = cloud.x.len();
    let (kind, vx, vy, eta) = (&cloud.kind[..n], &vx[..n], &vy[..n], &visc.eta[..n]);
    par_fluid_rows((ax, ay), cloud.kind, |i, (ax_i, ay_i)| {
        *ax_i = 0.0;
        *ay_i = 0.0;
        if cloud.kind[i] != Kind::Fluid {
            return;
        }
        let (xi, yi, ui, vi, ei) = (cloud.x[i], cloud.y[i], vx[i], vy[i], eta[i]);
        let (mut sx, mut sy) = (0.0, 0.0);
        for js in cloud.lists.all(i).chunks(LANES) {
            // A full block in registers where the CPU has AVX2 (`sim::wide`),
            // then the ghost terms of its fixed partners as below.
            #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
            {
                let full = &wide::padded(js, i);
                let fields = [cloud.x, cloud.y, vx, vy, eta];
                let me = (xi, yi, ui, vi, ei);
                if let Some(mut t) = wide::variable_viscosity_terms(me, full, kind, fields, re, cloud.period) {
                    if t.fixed != 0 {
                        for (k, &j) in full.iter().enumerate() {
                            let w = t.w[k];
                            if t.fixed & 1 << k != 0 && w != 0.0 {
                                (t.x[k], t.y[k]) = ghost_term(visc, i, j as usize, (ui, vi), w);
                            }
                        }
                    }
                    for k in 0..LANES {
                        sx += t.x[k];
                        sy += t.y[k];
                    }
                    continue;
                }
            }
            let b = pair_block(xi, yi, js, cloud.x, cloud.y, re, cloud.period);
            // Fluid partners first, without a branch per pair (a branch on
            // the partner's kind and on w per pair cost 1.15–1.24× in the
            // stage bench). Terms are +0.0 outside r_e, for padding and,
            // until the next loop, for wall and dummy partners.
            let (mut fluid, mut ej, mut du, mut dv) = ([0u64; LANES], [ei; LANES], [0.0; LANES], [0.0; LANES]);
            for_lanes!(js, |k, j| {
                (fluid[k], ej[k], du[k], dv[k]) = (lane_mask(kind[j] == Kind::Fluid), eta[j], vx[j] - ui, vy[j] - vi);
            });
            let eij = harmonic_means(ei, &ej);
            let (mut tx, mut ty) = ([0.0; LANES], [0.0; LANES]);
            for k in 0..LANES {
                let w = b.w[k];
                let counts = fluid[k] & lane_mask(w != 0.0);
                tx[k] = masked(eij[k] * du[k] * w, counts);
                ty[k] = masked(eij[k] * dv[k] * w, counts);
            }
            // Wall and dummy partners (rare away from the bed): the ghost
            // velocity with i's viscosity at the bed face. A block whose
            // partners are all fluid skips the loop (padding lanes are not
            // looked at).
            if !fluid[..js.len()].iter().all(|&m| m != 0) {
                for_lanes!(js, |k, j| {
                    let w = b.w[k];
                    if fluid[k] == 0 && w != 0.0 {
                        (tx[k], ty[k]) = ghost_term(visc, i, j, (ui, vi), w);
                    }
                });
            }
            for k in 0..LANES {
                sx += tx[k];
                sy += ty[k];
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
    use crate::sim::testing::{lcg, uniform, unit};

    const L0: f64 = 0.01;

    fn lattice(m: i64, jitter: f64, seed: u64) -> (Vec<Kind>, Vec<f64>, Vec<f64>) {
        let mut s = seed;
        let mut rnd = move || {
            s = lcg(s);
            unit(s) - 0.5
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
        variable_viscous_acceleration(
            &p,
            cloud,
            &vx,
            &vy,
            Viscosity { eta: &etas, eta_face: &etas, ghost: None },
            &vec![rho; n],
            &mut ax,
            &mut ay,
        );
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
        let mut rnd = uniform(99u64);
        let vx: Vec<f64> = (0..n).map(|_| rnd() - 0.5).collect();
        let vy: Vec<f64> = (0..n).map(|_| rnd() - 0.5).collect();
        let eta: Vec<f64> = (0..n).map(|_| 1e-3 * 10f64.powf(4.0 * rnd())).collect(); // 1e-3 … 10 Pa s
        let rho: Vec<f64> = (0..n).map(|_| 1000.0 + 990.0 * rnd()).collect();
        let (mut ax, mut ay) = (vec![0.0; n], vec![0.0; n]);
        variable_viscous_acceleration(
            &p,
            cloud,
            &vx,
            &vy,
            Viscosity { eta: &eta, eta_face: &eta, ghost: None },
            &rho,
            &mut ax,
            &mut ay,
        );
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
