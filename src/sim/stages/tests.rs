//! Operator tests against analytic values (MODEL.md §1.3, §3, §10.6): exact
//! gradients of linear fields and Laplacians of quadratic fields on a perfect
//! lattice, and the momentum property of the CMPS gradient on a random cloud.

use super::collision::collision_impulses;
use super::density::number_density;
use super::gradient::{pressure_acceleration, scalar_gradient, GradientForm};
use super::viscosity::{laplacian, viscous_acceleration, Cloud};
use crate::sim::neighbors::{Near, NeighborLists, SearchMethod};
use crate::sim::params::SolverParams;
use crate::sim::particles::Kind;
use crate::sim::testing::uniform;

const L0: f64 = 0.01;

/// A (2m+1)² square lattice of fluid particles centred on the origin.
fn lattice(m: i64) -> (Vec<Kind>, Vec<f64>, Vec<f64>) {
    let (mut k, mut x, mut y) = (vec![], vec![], vec![]);
    for j in -m..=m {
        for i in -m..=m {
            k.push(Kind::Fluid);
            x.push(i as f64 * L0);
            y.push(j as f64 * L0);
        }
    }
    (k, x, y)
}

fn lists(params: &SolverParams, k: &[Kind], x: &[f64], y: &[f64]) -> NeighborLists {
    let mut l = NeighborLists::new(params.re_lap, params.re_n, params.skin);
    l.build(SearchMethod::Cells, k, x, y);
    l
}

/// The pairs within r_e^n that the number density finds, as a step hands
/// them to the collisions, the pressure and its gradient.
fn near(params: &SolverParams, cloud: Cloud) -> Near {
    let (mut n, mut near) = (vec![0.0; cloud.x.len()], Near::default());
    number_density(params.re_n, params.collision_distance, cloud, None, &mut n, &mut near);
    near
}

/// Interior particles: at least `margin` from the lattice edge.
fn interior(x: &[f64], y: &[f64], m: i64, margin: f64) -> Vec<usize> {
    let edge = m as f64 * L0 - margin;
    (0..x.len()).filter(|&i| x[i].abs() <= edge + 1e-12 && y[i].abs() <= edge + 1e-12).collect()
}

#[test]
fn number_density_on_a_lattice_is_n0() {
    let p = SolverParams::water(L0, 0.1);
    let (k, x, y) = lattice(6);
    let l = lists(&p, &k, &x, &y);
    let mut n = vec![0.0; x.len()];
    number_density(
        p.re_n,
        p.collision_distance,
        Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 },
        None,
        &mut n,
        &mut Near::default(),
    );
    for i in interior(&x, &y, 6, p.re_n) {
        assert!((n[i] - p.n0()).abs() < 1e-12 * p.n0());
    }
}

#[test]
fn gradient_of_a_linear_field_is_exact_on_a_lattice() {
    let p = SolverParams::water(L0, 0.1);
    let (k, x, y) = lattice(6);
    let l = lists(&p, &k, &x, &y);
    let phi: Vec<f64> = (0..x.len()).map(|i| 3.0 * x[i] - 7.5 * y[i] + 2.0).collect();
    let (mut gx, mut gy) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    scalar_gradient(&p, Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 }, &phi, &mut gx, &mut gy);
    for i in interior(&x, &y, 6, p.re_n) {
        assert!((gx[i] - 3.0).abs() < 1e-10 && (gy[i] + 7.5).abs() < 1e-10, "({}, {})", gx[i], gy[i]);
    }
}

#[test]
fn cmps_gradient_of_a_hydrostatic_field_is_exact_on_a_lattice() {
    // P = ρ g (H − y) > 0: the (P_i + P_j) form must return a = (0, g)·… = −∇P/ρ = (0, g).
    let p = SolverParams::water(L0, 0.1);
    let (k, x, y) = lattice(6);
    let l = lists(&p, &k, &x, &y);
    let g = 9.81;
    let pr: Vec<f64> = y.iter().map(|y| p.mixture.rho * g * (0.2 - y)).collect();
    let rho = vec![p.mixture.rho; x.len()];
    let (mut ax, mut ay) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    let cloud = Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 };
    pressure_acceleration(&p, GradientForm::Cmps, cloud, &near(&p, cloud), &pr, &rho, &mut ax, &mut ay);
    for i in interior(&x, &y, 6, p.re_n) {
        assert!(ax[i].abs() < 1e-9 && (ay[i] - g).abs() < 1e-9, "({}, {})", ax[i], ay[i]);
    }
}

#[test]
fn laplacian_of_quadratic_fields_is_exact_on_a_lattice() {
    let p = SolverParams::water(L0, 0.1);
    let (k, x, y) = lattice(8);
    let l = lists(&p, &k, &x, &y);
    let cloud = Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 };
    let mut out = vec![0.0; x.len()];
    // ∇²(x² + y²) = 4, ∇²(x²) = 2, ∇²(xy) = 0, ∇²(linear) = 0.
    for (f, expect) in [
        (&(|x: f64, y: f64| x * x + y * y) as &dyn Fn(f64, f64) -> f64, 4.0),
        (&|x: f64, _y: f64| x * x, 2.0),
        (&|x: f64, y: f64| x * y, 0.0),
        (&|x: f64, y: f64| 2.0 * x - y, 0.0),
    ] {
        let phi: Vec<f64> = (0..x.len()).map(|i| f(x[i], y[i])).collect();
        laplacian(&p, cloud, &phi, &mut out);
        for i in interior(&x, &y, 8, p.re_lap) {
            assert!((out[i] - expect).abs() < 1e-9, "{} vs {expect}", out[i]);
        }
    }
    // The viscous stage is the same operator on each velocity component.
    let vx: Vec<f64> = (0..x.len()).map(|i| x[i] * x[i]).collect();
    let vy: Vec<f64> = (0..x.len()).map(|i| x[i] * x[i] + y[i] * y[i]).collect();
    let (mut ax, mut ay) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    viscous_acceleration(&p, 0.5, cloud, &vx, &vy, &mut ax, &mut ay);
    for i in interior(&x, &y, 8, p.re_lap) {
        assert!((ax[i] - 1.0).abs() < 1e-9 && (ay[i] - 2.0).abs() < 1e-9);
    }
}

/// A 30 × 30 water patch with 2 % position jitter and random pressures.
fn random_cloud(seed: u64) -> (Vec<Kind>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut u = uniform(seed);
    let (mut k, mut x, mut y, mut pr) = (vec![], vec![], vec![], vec![]);
    for j in 0..30 {
        for i in 0..30 {
            k.push(Kind::Fluid);
            x.push((i as f64 + 0.02 * (2.0 * u() - 1.0)) * L0);
            y.push((j as f64 + 0.02 * (2.0 * u() - 1.0)) * L0);
            pr.push(1000.0 * u());
        }
    }
    (k, x, y, pr)
}

/// (|Σ F|, Σ |F|, |Σ r × F|, Σ |r × F|) of the pressure forces m a.
fn pressure_force_sums(form: GradientForm, seed: u64) -> (f64, f64, f64, f64) {
    let p = SolverParams::water(L0, 0.1);
    let (k, x, y, pr) = random_cloud(seed);
    let l = lists(&p, &k, &x, &y);
    // Mixture densities vary per particle: they cancel in m a.
    let mut u = uniform(seed + 1);
    let rho: Vec<f64> = (0..x.len()).map(|_| 1000.0 + 1650.0 * 0.6 * u()).collect();
    let (mut ax, mut ay) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    let cloud = Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 };
    pressure_acceleration(&p, form, cloud, &near(&p, cloud), &pr, &rho, &mut ax, &mut ay);
    let v0 = L0 * L0;
    let (cx, cy) = (x.iter().sum::<f64>() / x.len() as f64, y.iter().sum::<f64>() / y.len() as f64);
    let (mut fx, mut fy, mut fabs, mut tq, mut tabs) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..x.len() {
        let (mx, my) = (rho[i] * v0 * ax[i], rho[i] * v0 * ay[i]);
        fx += mx;
        fy += my;
        fabs += mx.hypot(my);
        let t = (x[i] - cx) * my - (y[i] - cy) * mx;
        tq += t;
        tabs += t.abs();
    }
    (fx.hypot(fy), fabs, tq.abs(), tabs)
}

#[test]
fn cmps_pressure_forces_conserve_momentum_on_a_random_cloud() {
    for seed in [1, 2, 3] {
        let (net, total, torque, torque_total) = pressure_force_sums(GradientForm::Cmps, seed);
        assert!(net < 1e-13 * total, "net force {net:e} of {total:e}");
        assert!(torque < 1e-12 * torque_total, "net torque {torque:e} of {torque_total:e}");
        // Control: the standard (P_j − P_i) form does not conserve momentum.
        let (net_std, total_std, _, _) = pressure_force_sums(GradientForm::Standard, seed);
        assert!(net_std > 1e-3 * total_std, "standard form net {net_std:e} of {total_std:e}");
        assert!(net_std / total_std > 1e8 * (net / total).max(1e-300));
    }
}

#[test]
fn collisions_and_viscosity_conserve_momentum() {
    let p = SolverParams::water(L0, 0.1);
    let (k, mut x, y, _) = random_cloud(7);
    // Squeeze some pairs inside the collision distance.
    for i in (0..x.len()).step_by(5) {
        x[i] += 0.3 * L0;
    }
    let l = lists(&p, &k, &x, &y);
    let mut u = uniform(9);
    let vx: Vec<f64> = (0..x.len()).map(|_| 0.1 * (2.0 * u() - 1.0)).collect();
    let vy: Vec<f64> = (0..x.len()).map(|_| 0.1 * (2.0 * u() - 1.0)).collect();
    let rho = vec![p.mixture.rho; x.len()];
    let cloud = Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 };
    let (mut dx, mut dy) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    collision_impulses(&p, cloud, &near(&p, cloud), &vx, &vy, &rho, &mut dx, &mut dy);
    let hits = dx.iter().filter(|v| **v != 0.0).count();
    assert!(hits > 50, "only {hits} particles collided");
    let (sx, sy, sabs) =
        (dx.iter().sum::<f64>(), dy.iter().sum::<f64>(), dx.iter().zip(&dy).map(|(a, b)| a.hypot(*b)).sum::<f64>());
    assert!(sx.hypot(sy) < 1e-13 * sabs);
    viscous_acceleration(&p, 1e-3, cloud, &vx, &vy, &mut dx, &mut dy);
    let (sx, sy, sabs) =
        (dx.iter().sum::<f64>(), dy.iter().sum::<f64>(), dx.iter().zip(&dy).map(|(a, b)| a.hypot(*b)).sum::<f64>());
    assert!(sx.hypot(sy) < 1e-13 * sabs);
}

#[test]
fn pressure_follows_the_equation_of_state_with_clamp_and_free_surface() {
    use super::pressure::pressure;
    let p = SolverParams::water(L0, 0.1);
    // A lattice compressed by 1 %: interior n > n0, so P = c² ρ / n0 (n − n0).
    let (k, mut x, mut y) = lattice(6);
    x.iter_mut().for_each(|v| *v *= 0.99);
    y.iter_mut().for_each(|v| *v *= 0.99);
    let l = lists(&p, &k, &x, &y);
    let cloud = Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 };
    let (mut n, mut near) = (vec![0.0; x.len()], Near::default());
    number_density(p.re_n, p.collision_distance, cloud, None, &mut n, &mut near);
    let rho = vec![p.mixture.rho; x.len()];
    let mut pr = vec![0.0; x.len()];
    let cs = 10.0;
    pressure(&p, cs, cloud, &near, None, &n, &rho, &mut pr);
    let n0 = p.n0();
    for i in 0..x.len() {
        let expect = if n[i] < p.beta * n0 { 0.0 } else { (cs * cs * p.mixture.rho / n0 * (n[i] - n0)).max(0.0) };
        assert_eq!(pr[i], expect);
    }
    let inner = interior(&x, &y, 6, p.re_n + 0.1 * L0);
    assert!(inner.iter().all(|&i| pr[i] > 0.0));
    // Corner particles see less than β n0: free surface, P = 0.
    assert_eq!(pr[0], 0.0);
}

#[test]
fn a_head_on_collision_leaves_the_restitution_fraction_of_the_closing_speed() {
    let p = SolverParams::water(L0, 0.1);
    let k = vec![Kind::Fluid, Kind::Fluid];
    let (x, y) = (vec![0.0, 0.8 * L0], vec![0.0, 0.0]);
    let l = lists(&p, &k, &x, &y);
    let (vx, vy) = (vec![0.3, -0.1], vec![0.05, 0.0]);
    // Unequal masses: momentum and the restitution law both hold.
    let rho = vec![1000.0, 2000.0];
    let (mut dvx, mut dvy) = (vec![0.0; 2], vec![0.0; 2]);
    let cloud = Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 };
    collision_impulses(&p, cloud, &near(&p, cloud), &vx, &vy, &rho, &mut dvx, &mut dvy);
    let (u0, u1) = (vx[0] + dvx[0], vx[1] + dvx[1]);
    assert!(((u1 - u0) - 0.2 * (vx[0] - vx[1])).abs() < 1e-15, "separation speed {}", u1 - u0);
    assert!((1000.0 * dvx[0] + 2000.0 * dvx[1]).abs() < 1e-12);
    assert_eq!(dvy, vec![0.0, 0.0], "no tangential impulse");
    // Moving apart: no impulse.
    let (vx, mut dvx2) = (vec![-0.3, 0.1], vec![0.0; 2]);
    let cloud = Cloud { kind: &k, x: &x, y: &y, lists: &l, period: 0.0 };
    collision_impulses(&p, cloud, &near(&p, cloud), &vx, &vy, &rho, &mut dvx2, &mut dvy);
    assert_eq!(dvx2, vec![0.0, 0.0]);
}

#[test]
fn predictor_and_corrector_integrate_exactly() {
    use super::integrate::{correct, predict, Motion};
    let k = vec![Kind::Fluid, Kind::Wall];
    let (mut x, mut y, mut vx, mut vy) = (vec![1.0, 5.0], vec![2.0, 5.0], vec![0.5, 0.0], vec![0.0, 0.0]);
    let dt = 1e-3;
    let g = [0.0, -9.81];
    predict(Motion { kind: &k, x: &mut x, y: &mut y, vx: &mut vx, vy: &mut vy }, dt, g, &[0.25, 0.0], &[0.0, 0.0]);
    // u* = u + dt (a + g), r* = r + dt u*.
    assert_eq!(vx[0], 0.5 + dt * 0.25);
    assert_eq!(vy[0], dt * -9.81);
    assert_eq!(x[0], 1.0 + dt * vx[0]);
    assert_eq!(y[0], 2.0 + dt * vy[0]);
    let (xs, ys, vys) = (x[0], y[0], vy[0]);
    correct(Motion { kind: &k, x: &mut x, y: &mut y, vx: &mut vx, vy: &mut vy }, dt, &[0.0, 0.0], &[9.81, 0.0], 1.0);
    // u = u* + dt a, r = r* + dt² a.
    assert_eq!(vy[0], vys + dt * 9.81);
    assert_eq!(y[0], ys + dt * dt * 9.81);
    assert_eq!(x[0], xs);
    // Walls never move.
    assert_eq!((x[1], y[1], vx[1], vy[1]), (5.0, 5.0, 0.0, 0.0));
}

/// The collisions and the CMPS gradient read only the pairs the number
/// density found within r_e^n (`Near`), not the whole short lists with
/// their skin: the same bits, since every pair they drop has w = 0 and lies
/// beyond the collision distance. On a cloud of fluid, walls and dummies
/// that moved up to skin/2 since the build (so entries cross r_e^n both
/// ways), with a coincident pair, periodic and not.
#[test]
fn near_rows_give_the_short_lists_bits() {
    let p = SolverParams::water(L0, 0.1);
    for period in [0.0, 30.0 * L0] {
        let (mut k, mut x, mut y, pr) = random_cloud(17);
        for (i, kind) in k.iter_mut().enumerate() {
            *kind = match i % 30 {
                0 | 1 => Kind::Dummy,
                2 | 3 => Kind::Wall,
                _ => Kind::Fluid,
            };
        }
        let mut l = NeighborLists::new(p.re_lap, p.re_n, p.skin);
        if period > 0.0 {
            l.set_period(0.0, period);
        }
        l.build(SearchMethod::Cells, &k, &x, &y);
        let mut u = uniform(23);
        for i in 0..x.len() {
            let (a, r) = (std::f64::consts::TAU * u(), 0.49 * p.skin * u());
            x[i] += r * a.cos();
            y[i] += r * a.sin();
        }
        (x[500], y[500]) = (x[501], y[501]);
        let cloud = Cloud { kind: &k, x: &x, y: &y, lists: &l, period };
        let near = near(&p, cloud);
        // Each row: the short list's entries with r² < r_e^n², in list order.
        let (mut kept, mut dropped) = (0, 0);
        for i in 0..x.len() {
            let want: Vec<u32> = l
                .short(i)
                .iter()
                .copied()
                .filter(|&j| {
                    let dx = crate::sim::kernel::min_image(x[j as usize] - x[i], period);
                    let dy = y[j as usize] - y[i];
                    dx * dx + dy * dy < p.re_n * p.re_n
                })
                .collect();
            let expect: &[u32] = if k[i] == Kind::Dummy { &[] } else { &want };
            assert_eq!(near.row(&l, i), expect, "particle {i}");
            kept += expect.len();
            dropped += l.short(i).len() - expect.len();
        }
        assert!(dropped > kept / 4, "the skin must hold entries beyond r_e^n: {kept} kept, {dropped} dropped");
        // The collisions pass over the rows with no entry inside the collision
        // distance: there must be such fluid rows, and rows with one.
        let fluid: Vec<usize> = (0..x.len()).filter(|&i| k[i] == Kind::Fluid).collect();
        let touched = fluid.iter().filter(|&&i| near.touches(i, p.collision_distance)).count();
        assert!(touched > 5 && touched + 5 < fluid.len(), "{touched} of {} fluid rows touch", fluid.len());
        // The whole short lists, as the stages read them before: no contact
        // distance, so every row may touch.
        let mut whole = Near::default();
        l.par_near_rows(&mut whole, 0.0, &mut vec![(); x.len()], 7, None, |i, row, _| {
            row.copy_from_slice(l.short(i));
            (row.len(), false)
        });
        assert!(fluid.iter().all(|&i| whole.touches(i, p.collision_distance)));
        let rho: Vec<f64> = pr.iter().map(|p| 1000.0 + p).collect();
        let bits = |v: &[f64]| v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        let run = |rows: &Near| {
            let (mut ax, mut ay) = (vec![0.0; x.len()], vec![0.0; x.len()]);
            pressure_acceleration(&p, GradientForm::Cmps, cloud, rows, &pr, &rho, &mut ax, &mut ay);
            let vx: Vec<f64> = (0..x.len()).map(|i| (i as f64 * 0.37).sin()).collect();
            let (mut dvx, mut dvy) = (vec![0.0; x.len()], vec![0.0; x.len()]);
            collision_impulses(&p, cloud, rows, &vx, &ax, &rho, &mut dvx, &mut dvy);
            assert!(dvx.iter().filter(|v| **v != 0.0).count() > 5, "some pairs collide");
            (bits(&ax), bits(&ay), bits(&dvx), bits(&dvy))
        };
        assert!(run(&near) == run(&whole), "period {period}");
    }
}
