//! Deposition and erosion (MODEL.md §7.2–7.3): debris particles stop
//! (MOBILE → STATIC) where the column's driving stress falls to the yield
//! stress, and bed particles are mobilised (STATIC → MOBILE) where it
//! exceeds it, at Egashira's finite erosion rate.
//!
//! Both rules read the state at the end of a step and are applied together
//! afterwards (Jacobi style), so a deposit grows at most one row per step and
//! the result does not depend on the particle order or the thread count.
//!
//! The erosion clock (§7.3, revised): each strip ⌊x/l0⌋ with a STATIC top
//! accumulates the erosion depth ∫E dt, E = U tan(θ − θ_e(c̄)) (§9.3), U and c̄
//! the mean along-bed speed and concentration of the mobile particles above
//! the strip's top STATIC particle, θ the bed angle there (choice: the bed
//! angle stands for the flow-surface angle θ_w, exact in uniform flow). The
//! depth is kept in [0, l0]; the top STATIC particle may be mobilised only
//! when it reaches l0, which then is subtracted. (In a vertical frame over a
//! slope a particle is l0 of vertical column, so erosion there runs cos θ
//! slower than E: −3.4 % at 15°; slope-aligned frames are exact.)

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::column::Strips;
use super::viscosity::Cloud;
use super::MIN_LEN;
use crate::sim::egashira::Mixture;
use crate::sim::kernel::min_image;
use crate::sim::particles::Kind;

/// Thresholds of the two rules.
#[derive(Clone, Copy, Debug)]
pub struct Rules<'a> {
    pub mixture: &'a Mixture,
    /// Particle spacing (m).
    pub l0: f64,
    /// u_stop (m/s), §7.2 item 3.
    pub stop_speed: f64,
    /// δ_h, §7.3 item 2.
    pub hysteresis: f64,
    /// Radius (m) within which a mobile neighbour above exposes a bed particle (r_e^g).
    pub exposure_radius: f64,
    /// Erosion at Egashira's rate (per-strip clock) or unlimited.
    pub clock: bool,
}

/// Per-particle inputs at the end of the step.
#[derive(Clone, Copy, Debug)]
pub struct BedInput<'a> {
    /// The mobile (kind Fluid) particles, ascending: the only ones that can
    /// stop, and the flow the erosion clock reads.
    pub mobile: &'a [u32],
    pub vx: &'a [f64],
    pub vy: &'a [f64],
    pub c: &'a [f64],
    /// Strain rate (1/s), grain overburden P_e (Pa), driving stress τ_drive (Pa)
    /// and viscosity cap η_max (Pa s) of the step.
    pub gamma: &'a [f64],
    pub pe: &'a [f64],
    pub tau_drive: &'a [f64],
    pub eta_cap: &'a [f64],
    /// Bed normal (sin β, cos β) in frame coordinates and the full bed angle θ (rad).
    pub normal: &'a [[f64; 2]],
    pub theta: &'a [f64],
}

/// Sediment volume (m², Σ c l0²) that has changed state so far: into the
/// bed by stopping, out of it by mobilisation (for the sediment budget).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Exchange {
    pub deposited: f64,
    pub eroded: f64,
}

impl Exchange {
    /// Adds this step's transitions, in index order.
    pub fn add(&mut self, t: &Transitions, c: &[f64], v0: f64) {
        self.deposited += t.stopped.iter().map(|&i| c[i] * v0).sum::<f64>();
        self.eroded += t.mobilised.iter().map(|&i| c[i] * v0).sum::<f64>();
    }
}

/// Which particles change state this step, ascending indices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Transitions {
    pub stopped: Vec<usize>,
    pub mobilised: Vec<usize>,
}

/// Resisting stress τ_res = (c/c*)^(1/5) P_e tan φs (Pa), c clamped to [0, c*].
fn resisting(m: &Mixture, c: f64, pe: f64) -> f64 {
    m.alpha(c.clamp(0.0, m.c_star)) * pe * m.tan_phi
}

/// §7.2: a mobile debris particle stops when it rests on a wall or STATIC
/// particle below it (within 1.5 l0, Δn < −l0/2), its column is below yield
/// (τ_drive ≤ τ_res), and it is quasi-rigid (γ̇ ≤ τ_y/η_max, or |u| ≤ u_stop).
/// Water (c = 0) never stops: it has no yield stress. `freed` (ascending)
/// are the STATIC particles mobilised this step: they support nothing.
pub fn stopping(cloud: Cloud, b: &BedInput, r: &Rules, freed: &[usize]) -> Vec<usize> {
    let m = r.mixture;
    let support2 = (1.5 * r.l0) * (1.5 * r.l0);
    b.mobile
        .par_iter()
        .with_min_len(MIN_LEN)
        .map(|&i| i as usize)
        .filter(|&i| {
            debug_assert_eq!(cloud.kind[i], Kind::Fluid);
            if !(b.c[i] > 0.0) {
                return false;
            }
            let (c, pe) = (b.c[i], b.pe[i]);
            // τ_res ≤ P_e tan φs (α ≤ 1 and rounding is monotone): above that
            // bound the column is above yield without the power (most of the flow).
            if pe >= 0.0 && m.tan_phi >= 0.0 && b.tau_drive[i] > pe * m.tan_phi {
                return false;
            }
            let tau_res = resisting(m, c, pe);
            if b.tau_drive[i] > tau_res {
                return false;
            }
            // τ_y = p_s tan φs is τ_res, bit for bit, where c_eff(c) = c (c ≥ c_min).
            let tau_y = || if c >= m.c_min { tau_res } else { m.p_s(c, pe) * m.tan_phi };
            if !(b.vx[i].hypot(b.vy[i]) <= r.stop_speed || b.gamma[i] * b.eta_cap[i] <= tau_y()) {
                return false;
            }
            let n = b.normal[i];
            cloud.lists.short(i).iter().any(|&j| {
                let j = j as usize;
                if !matches!(cloud.kind[j], Kind::Wall | Kind::Static) || freed.binary_search(&j).is_ok() {
                    return false;
                }
                let (dx, dy) = (min_image(cloud.x[j] - cloud.x[i], cloud.period), cloud.y[j] - cloud.y[i]);
                dx * dx + dy * dy < support2 && dx * n[0] + dy * n[1] < -0.5 * r.l0
            })
        })
        .collect()
}

/// The highest STATIC particle of each strip ⌊x/l0⌋ that has one: (y in m,
/// index). The no-slip line of the rheology (§4.4) and the erosion clock
/// (§7.3) both stand on it; STATIC particles do not move, so one per step serves both.
pub fn static_tops(kind: &[Kind], x: &[f64], y: &[f64], l0: f64) -> Strips<Option<(f64, usize)>> {
    let mut tops = Strips::covering(x, |i| kind[i] == Kind::Static, l0, None);
    for i in (0..kind.len()).filter(|&i| kind[i] == Kind::Static) {
        if let Some(t) = tops.get_mut(tops.key(x[i])) {
            if t.is_none_or(|(top, _)| y[i] > top) {
                *t = Some((y[i], i));
            }
        }
    }
    tops
}

/// A strip's top STATIC particle and the mobile flow above it.
#[derive(Clone, Copy, Debug, Default)]
struct StripFlow {
    top: Option<(f64, usize)>,
    /// Σ u·t̂, Σ c and count of the mobile particles above the top.
    speed: f64,
    c: f64,
    count: usize,
}

/// §7.3: advances the erosion clock by `dt` (s) and picks the STATIC
/// particles to mobilise: exposed (a mobile neighbour above within r_e^g, or
/// nothing above it in its strip), above yield with hysteresis
/// (τ_drive > (1 + δ_h) τ_res) and, with the clock, the top STATIC particle of
/// a strip whose accumulated erosion depth has reached l0. `tops` is
/// [`static_tops`] of this step; `erosion` maps strip index → depth (m) and
/// is part of the simulation state.
pub fn mobilisation(
    cloud: Cloud,
    b: &BedInput,
    r: &Rules,
    tops: &Strips<Option<(f64, usize)>>,
    dt: f64,
    erosion: &mut BTreeMap<i64, f64>,
) -> Vec<usize> {
    let m = r.mixture;
    let n = cloud.kind.len();
    let kind = cloud.kind;
    if !kind.contains(&Kind::Static) {
        erosion.clear();
        return Vec::new();
    }
    // Per strip with a STATIC particle: the column top, then the mobile
    // flow above the top STATIC particle; in index order, so the sums do not
    // depend on the thread count.
    // The highest STATIC particle of a strip is its top: only the mobile
    // ones need a look (the bed is most of the particles).
    let mut strips = tops.map(|&top| {
        let column_top = top.map_or(f64::NEG_INFINITY, |(y, _)| y);
        (column_top, StripFlow { top, ..Default::default() })
    });
    for i in b.mobile.iter().map(|&i| i as usize) {
        if let Some((column_top, _)) = strips.get_mut(strips.key(cloud.x[i])) {
            *column_top = column_top.max(cloud.y[i]);
        }
    }
    if r.clock {
        for i in b.mobile.iter().map(|&i| i as usize) {
            let Some((_, s)) = strips.get_mut(strips.key(cloud.x[i])) else { continue };
            if let Some((top_y, top)) = s.top {
                if cloud.y[i] > top_y {
                    let nb = b.normal[top];
                    // Along-bed (downslope) component, t̂ = (cos β, −sin β).
                    s.speed += b.vx[i] * nb[1] - b.vy[i] * nb[0];
                    s.c += b.c[i];
                    s.count += 1;
                }
            }
        }
        // Strips whose bed is gone keep no clock; each strip with a top has
        // one (after the retain the keys are a subset of those strips, so
        // equal counts mean equal sets: a resting bed adds none).
        erosion.retain(|&k, _| strips.get(k).is_some_and(|(_, s)| s.top.is_some()));
        if erosion.len() != strips.iter().filter(|(_, (_, s))| s.top.is_some()).count() {
            for (key, _) in strips.iter().filter(|(_, (_, s))| s.top.is_some()) {
                erosion.entry(key).or_insert(0.0);
            }
        }
        for (key, (_, s)) in strips.iter() {
            let Some((_, top)) = s.top else { continue };
            if s.count > 0 {
                let depth = erosion.get_mut(&key).expect("every strip with a top has a clock");
                // U_c = |U| (MODEL.md §9.3): backflow erodes like forward flow.
                let (u, c_bar) = ((s.speed / s.count as f64).abs(), s.c / s.count as f64);
                let (t, te) = (b.theta[top].tan(), m.tan_theta_equilibrium(c_bar));
                let rate = u * (t - te) / (1.0 + t * te);
                *depth = (*depth + rate * dt).clamp(0.0, r.l0);
            }
        }
    }
    let candidates: Vec<usize> = if r.clock {
        // The clocks are exactly the strips with a top, in the same ascending order.
        erosion
            .iter()
            .filter(|&(_, &d)| d >= r.l0)
            .filter_map(|(&k, _)| strips.get(k).and_then(|(_, s)| s.top.map(|(_, i)| i)))
            .collect()
    } else {
        (0..n).filter(|&i| kind[i] == Kind::Static).collect()
    };
    let re2 = r.exposure_radius * r.exposure_radius;
    let mut chosen: Vec<usize> = candidates
        .into_par_iter()
        .filter(|&i| {
            if !(b.tau_drive[i] > (1.0 + r.hysteresis) * resisting(m, b.c[i], b.pe[i])) {
                return false;
            }
            let on_top = strips.get(strips.key(cloud.x[i])).is_some_and(|(t, _)| *t <= cloud.y[i]);
            let nb = b.normal[i];
            on_top
                || cloud.lists.short(i).iter().any(|&j| {
                    let j = j as usize;
                    if kind[j] != Kind::Fluid {
                        return false;
                    }
                    let (dx, dy) = (min_image(cloud.x[j] - cloud.x[i], cloud.period), cloud.y[j] - cloud.y[i]);
                    dx * dx + dy * dy < re2 && dx * nb[0] + dy * nb[1] > 0.0
                })
        })
        .collect();
    if r.clock {
        for &i in &chosen {
            if let Some(d) = erosion.get_mut(&strips.key(cloud.x[i])) {
                *d -= r.l0;
            }
        }
    }
    chosen.sort_unstable();
    chosen
}

/// Applies the transitions: stopped particles come to rest, mobilised ones
/// start from rest; concentrations are kept (sediment is conserved).
pub fn apply(t: &Transitions, kind: &mut [Kind], vx: &mut [f64], vy: &mut [f64]) {
    for &i in &t.stopped {
        kind[i] = Kind::Static;
        vx[i] = 0.0;
        vy[i] = 0.0;
    }
    for &i in &t.mobilised {
        kind[i] = Kind::Fluid;
        vx[i] = 0.0;
        vy[i] = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::neighbors::{NeighborLists, SearchMethod};

    const L0: f64 = 0.0025;

    /// A bed of `bed` STATIC rows under `flow` MOBILE rows, `cols` wide, flat
    /// frame, all at concentration `c`.
    struct Scene {
        kind: Vec<Kind>,
        x: Vec<f64>,
        y: Vec<f64>,
        lists: NeighborLists,
    }

    fn scene(cols: usize, bed: usize, flow: usize) -> Scene {
        let (mut kind, mut x, mut y) = (Vec::new(), Vec::new(), Vec::new());
        for row in 0..bed + flow {
            for col in 0..cols {
                kind.push(if row < bed { Kind::Static } else { Kind::Fluid });
                x.push((col as f64 + 0.5) * L0);
                y.push((row as f64 + 0.5) * L0);
            }
        }
        let mut lists = NeighborLists::new(2.1 * L0, 2.1 * L0, 0.0);
        lists.build(SearchMethod::Brute, &kind, &x, &y);
        Scene { kind, x, y, lists }
    }

    struct Fields {
        mobile: Vec<u32>,
        v: Vec<f64>,
        c: Vec<f64>,
        gamma: Vec<f64>,
        pe: Vec<f64>,
        tau: Vec<f64>,
        cap: Vec<f64>,
        normal: Vec<[f64; 2]>,
        theta: Vec<f64>,
    }

    /// Column stresses of a uniform layer at concentration `c` on slope θ,
    /// with the strip sums of §4.5 written out (slope-aligned frame).
    fn fields(s: &Scene, c: f64, theta: f64, speed: f64, m: &Mixture) -> Fields {
        let n = s.kind.len();
        let top = s.y.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + 0.5 * L0;
        let rho_m = m.mixture_density(c);
        let depth: Vec<f64> = s.y.iter().map(|y| top - y).collect();
        Fields {
            mobile: (0..n as u32).filter(|&i| s.kind[i as usize] == Kind::Fluid).collect(),
            v: (0..n).map(|i| if s.kind[i] == Kind::Fluid { speed } else { 0.0 }).collect(),
            c: vec![c; n],
            gamma: vec![0.0; n],
            pe: depth.iter().map(|d| (m.sigma - m.rho) * 9.81 * theta.cos() * c * d).collect(),
            tau: depth.iter().map(|d| 9.81 * theta.sin() * rho_m * d).collect(),
            cap: vec![20.0; n],
            normal: vec![[0.0, 1.0]; n],
            theta: vec![theta; n],
        }
    }

    fn input<'a>(f: &'a Fields, zero: &'a [f64]) -> BedInput<'a> {
        BedInput {
            mobile: &f.mobile,
            vx: &f.v,
            vy: zero,
            c: &f.c,
            gamma: &f.gamma,
            pe: &f.pe,
            tau_drive: &f.tau,
            eta_cap: &f.cap,
            normal: &f.normal,
            theta: &f.theta,
        }
    }

    fn rules(m: &Mixture, clock: bool) -> Rules<'_> {
        Rules {
            mixture: m,
            l0: L0,
            stop_speed: 0.1 * (9.81 * L0).sqrt(),
            hysteresis: 0.02,
            exposure_radius: 2.1 * L0,
            clock,
        }
    }

    fn cloud(s: &Scene) -> Cloud<'_> {
        Cloud { kind: &s.kind, x: &s.x, y: &s.y, lists: &s.lists, period: 0.0 }
    }

    /// §7.1: a saturated layer at c* on 15° is below yield
    /// (tan 15° < tan φs (σ − ρ) c*/ρ_m(c*) ⇔ θ < 21.6°): at rest, only the
    /// row touching the bed stops in one step, and nothing is mobilised.
    #[test]
    fn a_resting_saturated_layer_on_15_degrees_stops_from_the_bed_up() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        let s = scene(6, 2, 4);
        let f = fields(&s, m.c_star, 15f64.to_radians(), 0.0, &m);
        let zero = vec![0.0; s.kind.len()];
        let stopped = stopping(cloud(&s), &input(&f, &zero), &rules(&m, true), &[]);
        let expect: Vec<usize> = (12..18).collect();
        assert_eq!(stopped, expect, "only the first mobile row rests on the bed");
        let mut erosion = BTreeMap::new();
        let tops = static_tops(&s.kind, &s.x, &s.y, L0);
        let mob = mobilisation(cloud(&s), &input(&f, &zero), &rules(&m, false), &tops, 1e-4, &mut erosion);
        assert!(mob.is_empty());
    }

    /// Above the §7.1 bound (25° > 21.6°) the same layer neither stops nor
    /// stays: the exposed top bed row is mobilised once the clock allows it.
    #[test]
    fn past_the_stability_bound_the_bed_erodes_at_the_clock_rate() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        let theta = 25f64.to_radians();
        let s = scene(6, 3, 4);
        // Undersaturated flow (c̄ = 0.1 ≪ c̄_e) moving at 0.5 m/s over the bed.
        let mut f = fields(&s, m.c_star, theta, 0.5, &m);
        for i in 0..s.kind.len() {
            if s.kind[i] == Kind::Fluid {
                f.c[i] = 0.1;
                f.gamma[i] = 100.0;
            }
        }
        let zero = vec![0.0; s.kind.len()];
        assert!(stopping(cloud(&s), &input(&f, &zero), &rules(&m, true), &[]).is_empty(), "a fast flow does not stop");
        let r = rules(&m, true);
        let rate =
            0.5 * (theta.tan() - m.tan_theta_equilibrium(0.1)) / (1.0 + theta.tan() * m.tan_theta_equilibrium(0.1));
        let steps_to_fill = (L0 / (rate * 1e-4)).ceil() as usize;
        let mut erosion = BTreeMap::new();
        for step in 1..=steps_to_fill + 1 {
            let mob = mobilisation(
                cloud(&s),
                &input(&f, &zero),
                &r,
                &static_tops(&s.kind, &s.x, &s.y, L0),
                1e-4,
                &mut erosion,
            );
            if step < steps_to_fill - 1 {
                assert!(mob.is_empty(), "step {step}: eroded before the clock filled");
            }
            if !mob.is_empty() {
                // One particle per strip: the top bed row.
                assert_eq!(mob, (12..18).collect::<Vec<_>>());
                assert!(step + 1 >= steps_to_fill && step <= steps_to_fill + 1, "step {step} vs {steps_to_fill}");
                assert!(erosion.values().all(|&d| d < 1e-3 * L0 + rate * 1e-4));
                return;
            }
        }
        panic!("never eroded in {} steps", steps_to_fill + 1);
    }

    /// Water (c = 0) has no yield stress and never stops, even at rest on a flat bed.
    /// `stopping` skips the power where τ_drive > P_e tan φs: that bound
    /// must hold for every c and P_e ≥ 0, and τ_y must be τ_res from c_min up.
    #[test]
    fn the_resisting_stress_never_exceeds_its_coulomb_bound() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        for k in 0..=6000 {
            let c = m.c_star * k as f64 / 6000.0 * 1.01;
            for pe in [0.0, 1e-9, 0.37, 1.0, 12.5, 333.3, 1e4, 7.7e5] {
                assert!(resisting(&m, c, pe) <= pe * m.tan_phi, "c = {c}, P_e = {pe}");
                if c >= m.c_min {
                    assert_eq!((m.p_s(c, pe) * m.tan_phi).to_bits(), resisting(&m, c, pe).to_bits(), "c = {c}");
                }
            }
        }
    }

    #[test]
    fn water_never_stops() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        let s = scene(4, 1, 3);
        let mut f = fields(&s, 0.0, 0.0, 0.0, &m);
        f.tau.iter_mut().for_each(|t| *t = 0.0);
        let zero = vec![0.0; s.kind.len()];
        assert!(stopping(cloud(&s), &input(&f, &zero), &rules(&m, true), &[]).is_empty());
    }
}
