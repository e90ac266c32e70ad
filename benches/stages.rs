//! `cargo bench`: per-stage timings on a jittered lattice of particles (no
//! file I/O, no scene): ns per particle and per neighbour entry for each
//! stage, water and debris, on the current rayon pool (RAYON_NUM_THREADS
//! sets its size; BUILD_ONLY=1 stops after the neighbour build).

use std::time::Instant;

use mpsdf::sim::egashira::Mixture;
use mpsdf::sim::neighbors::{Near, NeighborLists, SearchMethod};
use mpsdf::sim::params::SolverParams;
use mpsdf::sim::particles::{Kind, Particles};
use mpsdf::sim::stages::collision::collision_impulses;
use mpsdf::sim::stages::column::{columns, ColumnInput};
use mpsdf::sim::stages::density::number_density;
use mpsdf::sim::stages::gradient::{pressure_acceleration, GradientForm};
use mpsdf::sim::stages::rheology::{strain_rate, variable_viscous_acceleration, Viscosity};
use mpsdf::sim::stages::transfer::{transfer, TransferInput, TransferScratch};
use mpsdf::sim::stages::viscosity::{viscous_acceleration, Cloud};

fn time(name: &str, reps: usize, per: f64, unit: &str, mut f: impl FnMut()) {
    f();
    // The fastest repetition: on a shared machine the others carry the neighbours' noise.
    let s = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    println!("{name:<22} {:>9.3} ms  {:>7.2} ns/{unit}", s * 1e3, s * 1e9 / per);
}

#[expect(clippy::needless_range_loop, reason = "the plain indexed loop is the baseline this benchmark times")]
fn main() {
    let side: usize = std::env::var("SIDE").ok().and_then(|s| s.parse().ok()).unwrap_or(274);
    let l0 = 0.001;
    let mut p = Particles::default();
    let mut s: u64 = 1;
    for j in 0..side {
        for i in 0..side {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let jitter = ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
                * std::env::var("JITTER").ok().and_then(|s| s.parse().ok()).unwrap_or(0.1)
                * l0;
            p.push(Kind::Fluid, i as f64 * l0 + jitter, j as f64 * l0 - jitter);
        }
    }
    let n = p.len();
    let params0 = SolverParams::water(l0, 0.3);
    // The solver's own order (`step::keep_neighbours_close`: cells of r_e^L), in which a build's candidates arrive sorted.
    let order = p.spatial_order([0.0, 0.0], params0.re_lap);
    p.permute(&order);
    let params = SolverParams::water(l0, 0.3);
    let mut lists = NeighborLists::new(params.re_lap, params.re_n, params.skin);
    println!("{n} particles, {} threads", rayon::current_num_threads());
    time("neighbour build", 5, n as f64, "particle", || lists.build(SearchMethod::Cells, &p.kind, &p.x, &p.y));
    // The build alone, e.g. under `valgrind --tool=callgrind`, whose counts do not move with the machine's load.
    if std::env::var_os("BUILD_ONLY").is_some() {
        return;
    }
    let entries = lists.total_entries() as f64;
    let short: usize = (0..n).map(|i| lists.short(i).len()).sum();
    println!(
        "{:.1} entries per particle in the full lists, {:.1} in the short",
        entries / n as f64,
        short as f64 / n as f64
    );
    let cloud = Cloud { kind: &p.kind, x: &p.x, y: &p.y, lists: &lists, period: 0.0 };
    let (mut ax, mut ay, mut nd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let rho = vec![1000.0; n];
    let pr: Vec<f64> = p.y.iter().map(|y| 1000.0 * 9.81 * (0.3 - y)).collect();
    time("viscosity", 20, entries, "entry", || {
        viscous_acceleration(&params, 1e-6, cloud, &p.vx, &p.vy, &mut ax, &mut ay)
    });
    time("viscosity, plain loop", 20, entries, "entry", || {
        let (re, re2) = (params.re_lap, params.re_lap * params.re_lap);
        for i in 0..n {
            let (xi, yi, ui) = (p.x[i], p.y[i], p.vx[i]);
            let mut s = 0.0;
            for &j in lists.all(i) {
                let j = j as usize;
                let (dx, dy) = (p.x[j] - xi, p.y[j] - yi);
                let r2 = dx * dx + dy * dy;
                if r2 < re2 {
                    s += (p.vx[j] - ui) * (re / r2.sqrt() - 1.0);
                }
            }
            ax[i] = s;
        }
    });
    // Per entry of the short lists; the collisions and the gradient read the density's rows within r_e^n.
    let mut near = Near::default();
    time("number density", 20, short as f64, "entry", || {
        number_density(params.re_n, params.collision_distance, cloud, None, &mut nd, &mut near)
    });
    time("collisions", 20, short as f64, "entry", || {
        collision_impulses(&params, cloud, &near, &p.vx, &p.vy, &rho, &mut ax, &mut ay)
    });
    time("cmps gradient", 20, short as f64, "entry", || {
        pressure_acceleration(&params, GradientForm::Cmps, cloud, &near, &pr, &rho, &mut ax, &mut ay)
    });

    // Debris stages on the same lattice as a c = 0.35 mixture with a shear flow.
    let m = Mixture::seed_defaults(2650.0, 0.00342);
    let c: Vec<f64> = (0..n).map(|i| 0.3 + 0.1 * (i % 7) as f64 / 7.0).collect();
    let rho_m: Vec<f64> = c.iter().map(|&c| m.mixture_density(c)).collect();
    let vx: Vec<f64> = p.y.iter().map(|y| 2.0 * y).collect();
    let member = vec![true; n];
    let input = ColumnInput::new(&p.x, &p.y, &member, &c, &rho_m, l0, 2);
    let mut cols = columns(&input);
    time("columns", 10, n as f64, "particle", || cols = columns(&input));
    let pe: Vec<f64> = (0..n).map(|i| cols.overburden(i, 1650.0, 9.81, l0)).collect();
    let mut gamma = vec![0.0; n];
    time("strain rate", 20, short as f64, "entry", || strain_rate(&params, cloud, &vx, &p.vy, None, &mut gamma));
    let mut eta = vec![0.0; n];
    time("egashira viscosity", 20, n as f64, "particle", || {
        for i in 0..n {
            let (alpha, dynamic) = m.viscosity_factors(c[i]);
            let g = gamma[i].max(1e-6);
            eta[i] = (alpha * m.tan_phi / g * pe[i] + dynamic * g).clamp(1e-3, 20.0);
        }
    });
    let visc = Viscosity { eta: &eta, eta_face: &eta, ghost: None };
    time("variable viscosity", 20, entries, "entry", || {
        variable_viscous_acceleration(&params, cloud, &vx, &p.vy, visc, &rho_m, &mut ax, &mut ay)
    });
    let mut gce = vec![0.0; n];
    let theta = 18f64.to_radians();
    time("equilibrium gradient", 20, n as f64, "particle", || {
        for i in 0..n {
            gce[i] = m.gce(c[i], pe[i], theta, 9.81, l0);
        }
    });
    let fixed = vec![false; n];
    let normal = vec![[0.0, 1.0]; n];
    let t = TransferInput {
        member: &member,
        fixed: &fixed,
        c: &c,
        gce: &gce,
        normal: &normal,
        skip: None,
        k: 5.0,
        n0_z: params.lattice_n.n0_z,
        c_star: 0.6,
        re: params.re_n,
    };
    let (mut scratch, mut c_next) = (TransferScratch::default(), vec![0.0; n]);
    time("transfer", 20, short as f64, "entry", || transfer(cloud, &t, &mut scratch, &mut c_next));

    // The same debris over a STATIC bed (the lower 40 % of the rows): the
    // loops near the bed meet fluid and fixed partners in one list.
    let top = 0.4 * side as f64 * l0;
    let mut kind = p.kind.clone();
    for (k, &y) in kind.iter_mut().zip(&p.y) {
        if y < top {
            *k = Kind::Static;
        }
    }
    let fixed: Vec<bool> = kind.iter().map(|&k| k == Kind::Static).collect();
    let depth: Vec<f64> = p.y.iter().map(|&y| (y - top).abs()).collect();
    let fluid_entries = |list: &dyn Fn(usize) -> usize| (0..n).filter(|&i| !fixed[i]).map(list).sum::<usize>() as f64;
    let (bed_all, bed_short) = (fluid_entries(&|i| lists.all(i).len()), fluid_entries(&|i| lists.short(i).len()));
    let cloud = Cloud { kind: &kind, ..cloud };
    time("strain rate, bed", 20, bed_short, "fluid entry", || {
        strain_rate(&params, cloud, &vx, &p.vy, Some(&depth), &mut gamma)
    });
    let visc = Viscosity { eta: &eta, eta_face: &eta, ghost: Some(&depth) };
    time("variable visc., bed", 20, bed_all, "fluid entry", || {
        variable_viscous_acceleration(&params, cloud, &vx, &p.vy, visc, &rho_m, &mut ax, &mut ay)
    });
    let t = TransferInput { fixed: &fixed, ..t };
    time("transfer, bed", 20, short as f64, "entry", || transfer(cloud, &t, &mut scratch, &mut c_next));
}
