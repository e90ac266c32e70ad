//! The 1D depth-averaged comparison model ("1d-sim", MODEL.md §9): depth h,
//! sediment c̄h and erodible thickness η at cell centres, the depth-averaged
//! velocity U at faces, on a staggered grid along the frame x.
//!
//! Like `sim`, this module is pure: no I/O, nothing outside `sim`'s
//! constitutive functions. It is sequential, so a step's result depends on
//! the state and the parameters only (any thread count gives the same bits).
//!
//! One step (MODEL.md §9.5, first order):
//! 1. Δt from the wave speed |U| + √(g h cos θ0) (and the inflow's critical speed).
//! 2. Face fluxes q = h_up U, q_s = c_t,up q (donor cell); a cell's outgoing
//!    fluxes are scaled down if they would take more than it holds, so h
//!    and c̄h stay non-negative without clipping.
//! 3. Cells: continuity of mixture and sediment, then erosion/deposition
//!    E (§9.3), limited by E Δt ≤ η and, for deposition, by c̄h/c* and h.
//! 4. Faces: momentum with Stelling & Duinmeijer's momentum-conservative
//!    upwind advection, the surface gradient, yield (holds a flow at rest)
//!    and semi-implicit friction and entrainment drag, with 1/h
//!    desingularised as h → 0.
//! 5. Checks: a NaN, or a negative h, c̄h or η beyond round-off, is a
//!    divergence naming the cell; round-off negatives and c̄ above c* by
//!    round-off are set to the bound and counted ([`Clips`]).
//!
//! Choice (deviation from §9.5 item 3 as written): the advection term
//! A = U_{i+1/2}[(h_f U)_{i+1/2} − (h_f U)_{i−1/2}]/Δx in the update of h_f U
//! is U ∂x(hU), which, with continuity, cancels the advection U ∂x U
//! altogether; Ritter's dam break then runs far too slow. The
//! momentum-conservative form used here (Stelling & Duinmeijer 2003) is the
//! standard first-order staggered scheme for the same equation.

pub mod closure;

use serde::Serialize;

use crate::sim::egashira::Mixture;
use crate::sim::params::InflowRule;

/// Fixed for a run: grid, bed, material and switches. SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    /// Cell size Δx along the frame x (m).
    pub dx: f64,
    /// Frame x of the upstream face of cell 0 (m).
    pub x0: f64,
    /// Fixed bed b at the cell centres (m, frame y).
    pub bed: Vec<f64>,
    /// Inclination θ0 of the frame's x axis (rad); 0 in a vertical frame.
    pub theta0: f64,
    /// |g| (m/s²).
    pub g: f64,
    pub mixture: Mixture,
    /// Egashira's bed shear and yield (MODEL.md §9.2); off: clear water.
    pub rheology: bool,
    /// Bed resistance on (off: frictionless, for the dam-break references).
    pub friction: bool,
    /// Erosion and deposition (MODEL.md §9.3).
    pub erosion: bool,
    /// θ_w of the erosion velocity from the bed surface b + η instead of the
    /// flow surface (MODEL.md §12 item 7: which one Egashira uses is open).
    pub bed_slope_erosion: bool,
    /// C_1D of Δt = C_1D Δx / max(|U| + √(g h cos θ0)).
    pub courant: f64,
    /// h_dry (m): a face between two cells shallower than this carries no flow.
    pub dry_depth: f64,
    /// Ceiling on Δt (s).
    pub max_dt: f64,
    /// |U| above this (m/s) is a divergence.
    pub max_speed: f64,
    /// Inflow through the upstream face (q(t), c_in); none: a closed end.
    pub inflow: Option<InflowRule>,
    /// Free outflow (zero gradient) through the downstream face; false: a closed end.
    pub outflow: bool,
}

impl Params {
    pub fn cells(&self) -> usize {
        self.bed.len()
    }

    /// Frame x of the centre of cell i (m).
    pub fn centre(&self, i: usize) -> f64 {
        self.x0 + (i as f64 + 0.5) * self.dx
    }
}

/// Cumulative exchanges across the ends and with the bed (m² per unit width).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Totals {
    pub inflow_volume: f64,
    pub inflow_sediment: f64,
    pub outflow_volume: f64,
    pub outflow_sediment: f64,
    /// Bulk bed volume eroded (η lost) and deposited (η gained).
    pub eroded: f64,
    pub deposited: f64,
}

/// Round-off corrections MODEL.md §9.5 allows, counted per kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Clips {
    /// h or η below zero by round-off, set to 0.
    pub depth: u64,
    /// c̄h below zero, or left on a cell of zero depth, by round-off, set to 0.
    pub sediment: u64,
    /// c̄ above c* by round-off, set to c*.
    pub concentration: u64,
}

/// What evolves. Every field goes into checkpoints.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct State {
    /// Depth h per cell (m, normal to the frame axis).
    pub h: Vec<f64>,
    /// Sediment c̄h per cell (m).
    pub ch: Vec<f64>,
    /// Erodible / deposited thickness η per cell (m).
    pub eta: Vec<f64>,
    /// U per face (m/s), `cells + 1` faces: 0 upstream, `cells` downstream.
    pub u: Vec<f64>,
    /// The last step's face fluxes q and q_s (m²/s), read by the gauges.
    pub q: Vec<f64>,
    pub qs: Vec<f64>,
    pub time: f64,
    pub step: u64,
    pub totals: Totals,
    pub clips: Clips,
}

/// Values of the last step for the series.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    pub dt: f64,
}

/// Which check stopped the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Check {
    NonFinite,
    NegativeDepth,
    NegativeSediment,
    NegativeBed,
    SpeedLimit,
}

impl Check {
    pub fn code(self) -> &'static str {
        match self {
            Check::NonFinite => "non_finite",
            Check::NegativeDepth => "negative_depth",
            Check::NegativeSediment => "negative_sediment",
            Check::NegativeBed => "negative_bed",
            Check::SpeedLimit => "speed_limit",
        }
    }
}

/// A stopped 1D run: the first offending cell (or face, for U).
#[derive(Clone, Debug, PartialEq, Serialize, thiserror::Error)]
#[error("diverged at step {step}, t = {time:.6} s: {} in cell {cell} at x = {x:.6} m (h = {h:e} m, c̄h = {ch:e} m, η = {eta:e} m, U = {u:e} m/s)", check.code())]
pub struct Divergence {
    pub step: u64,
    pub time: f64,
    pub cell: usize,
    pub check: Check,
    /// Frame x of the cell centre (m).
    pub x: f64,
    pub h: f64,
    pub ch: f64,
    pub eta: f64,
    pub u: f64,
}

/// Values below zero by at most this (m) are round-off of the conservative
/// updates, not a failure of the scheme.
pub const ROUND_OFF: f64 = 1e-12;

/// 1/h, desingularised (Kurganov & Petrova 2007): √2 h / √(h⁴ + max(h⁴, ε⁴)),
/// exactly 1/h for h ≥ ε and going to 0 with h below it.
pub fn inv_depth(h: f64, eps: f64) -> f64 {
    let h4 = h * h * h * h;
    std::f64::consts::SQRT_2 * h / (h4 + h4.max(eps.powi(4))).sqrt()
}

/// The 1D model: parameters, state and per-step scratch.
#[derive(Clone, Debug)]
pub struct OneD {
    pub params: Params,
    pub state: State,
    /// Per-step scratch, never part of the state: E per cell (m/s), c_t
    /// per cell, the old depth, and the old and new face velocities.
    rate: Vec<f64>,
    ct: Vec<f64>,
    old_h: Vec<f64>,
    u_old: Vec<f64>,
    u_new: Vec<f64>,
    two_layer: closure::TwoLayer,
}

impl OneD {
    pub fn new(params: Params, state: State) -> Self {
        let n = params.cells();
        let two_layer = closure::TwoLayer::new(&params.mixture);
        OneD {
            params,
            state,
            rate: vec![0.0; n],
            ct: vec![0.0; n],
            old_h: vec![0.0; n],
            u_old: vec![0.0; n + 1],
            u_new: vec![0.0; n + 1],
            two_layer,
        }
    }

    /// Depth-averaged concentration of cell i (0 where dry).
    pub fn c_bar(&self, i: usize) -> f64 {
        let h = self.state.h[i];
        if h > 0.0 {
            self.state.ch[i] / h
        } else {
            0.0
        }
    }

    /// Velocity at the centre of cell i (m/s): the mean of its two faces.
    pub fn centre_velocity(&self, i: usize) -> f64 {
        0.5 * (self.state.u[i] + self.state.u[i + 1])
    }

    /// Largest |U| over the faces (m/s).
    pub fn u_max(&self) -> f64 {
        self.state.u.iter().fold(0.0, |m, u| m.max(u.abs()))
    }

    /// Frame x (m) of the downstream face of the last cell deeper than
    /// h_dry; NaN when every cell is dry.
    pub fn front(&self) -> f64 {
        let p = &self.params;
        match self.state.h.iter().rposition(|&h| h >= p.dry_depth) {
            Some(i) => p.x0 + (i + 1) as f64 * p.dx,
            None => f64::NAN,
        }
    }

    /// The time step of the next step (s).
    pub fn time_step(&self) -> f64 {
        let (p, s) = (&self.params, &self.state);
        let gc = p.g * p.theta0.cos();
        let mut speed = 0.0f64;
        for i in 0..p.cells() {
            let u = s.u[i].abs().max(s.u[i + 1].abs());
            speed = speed.max(u + (gc * s.h[i].max(0.0)).sqrt());
        }
        if let Some(r) = &p.inflow {
            // Twice the critical velocity (g q)^{1/3} of the inflow, so a
            // dry inlet cell does not take a step of max_dt.
            speed = speed.max(2.0 * (gc * r.discharge(s.time).abs()).cbrt());
        }
        if speed > 0.0 {
            (p.courant * p.dx / speed).min(p.max_dt)
        } else {
            p.max_dt
        }
    }

    /// Advances one step.
    pub fn step(&mut self) -> Result<StepReport, Divergence> {
        let dt = self.time_step();
        let n = self.params.cells();
        let p = &self.params;
        let s = &mut self.state;
        let m = &p.mixture;
        let r = dt / p.dx;
        let dry = p.dry_depth;
        let c_bar = |h: f64, ch: f64| if h > 0.0 { ch / h } else { 0.0 };

        // 1. Face fluxes from the old state, donor cell by the sign of U.
        let ct = &mut self.ct;
        for ((c, &h), &ch) in ct.iter_mut().zip(&s.h).zip(&s.ch) {
            *c = self.two_layer.transport_concentration(c_bar(h, ch), h);
        }
        let mut q = std::mem::take(&mut s.q);
        q.iter_mut().for_each(|v| *v = 0.0);
        let (q_in, c_in) = p.inflow.as_ref().map_or((0.0, 0.0), |f| (f.discharge(s.time), f.concentration));
        q[0] = q_in;
        for (k, qk) in q.iter_mut().enumerate().take(n).skip(1) {
            let u = s.u[k];
            *qk = if u >= 0.0 { s.h[k - 1] * u } else { s.h[k] * u };
        }
        if p.outflow {
            q[n] = s.h[n - 1] * s.u[n].max(0.0);
        }
        // Positivity: scale a cell's outgoing fluxes so it cannot give more than it holds.
        for i in 0..n {
            let out = r * (q[i + 1].max(0.0) + (-q[i]).max(0.0));
            if out > s.h[i] {
                let f = if out > 0.0 { s.h[i] / out } else { 0.0 };
                if q[i + 1] > 0.0 {
                    q[i + 1] *= f;
                }
                if q[i] < 0.0 && i > 0 {
                    q[i] *= f;
                }
            }
        }
        let mut qs = std::mem::take(&mut s.qs);
        qs.iter_mut().for_each(|v| *v = 0.0);
        qs[0] = c_in * q[0];
        for k in 1..=n {
            let donor = if q[k] >= 0.0 { k - 1 } else { k };
            if donor < n {
                qs[k] = ct[donor] * q[k];
            }
        }
        let old_h = &mut self.old_h;
        old_h.copy_from_slice(&s.h);
        for i in 0..n {
            s.h[i] += r * (q[i] - q[i + 1]);
            s.ch[i] += r * (qs[i] - qs[i + 1]);
        }
        s.totals.inflow_volume += dt * q[0];
        s.totals.inflow_sediment += dt * qs[0];
        s.totals.outflow_volume += dt * q[n];
        s.totals.outflow_sediment += dt * qs[n];

        // 2. Erosion and deposition (MODEL.md §9.3) on the fluxed cells.
        let surface = |s: &State, i: usize| p.bed[i] + s.eta[i] + s.h[i];
        for i in 0..n {
            self.rate[i] = 0.0;
            if !p.erosion || s.h[i] < dry {
                continue;
            }
            // The flow-surface slope from the wet neighbours only: at the
            // front the surface drops to a dry bed within one cell, and that
            // drop is not a surface angle. Without wet neighbours, the bed's.
            let wet = |j: usize| s.h[j] >= dry;
            let (a, b) = match (i > 0 && wet(i - 1), i + 1 < n && wet(i + 1)) {
                (true, true) => (i - 1, i + 1),
                (true, false) => (i - 1, i),
                (false, true) => (i, i + 1),
                (false, false) => (i, i),
            };
            let slope = if a == b || p.bed_slope_erosion {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                (p.bed[b] + s.eta[b] - p.bed[a] - s.eta[a]) / ((b - a) as f64 * p.dx)
            } else {
                (surface(s, b) - surface(s, a)) / ((b - a) as f64 * p.dx)
            };
            // Choice: θ_w within ±φs, so E stays finite (1 + tan θ_w tan θ_e > 0).
            let phi = m.tan_phi.atan();
            let tan_w = (p.theta0 - slope.atan()).clamp(-phi, phi).tan();
            let speed = (0.5 * (s.u[i] + s.u[i + 1])).abs();
            let e = closure::erosion_velocity(speed, tan_w, c_bar(s.h[i], s.ch[i]), m);
            // Bulk thickness exchanged this step: at most η (the fixed bed
            // does not erode), and a deposit at c* may take at most the
            // cell's sediment and depth.
            let mut a_ex = e * dt;
            if a_ex > s.eta[i] {
                a_ex = s.eta[i];
            }
            if a_ex < 0.0 {
                a_ex = a_ex.max(-(s.ch[i].max(0.0) / m.c_star)).max(-s.h[i].max(0.0));
            }
            if a_ex == 0.0 {
                continue;
            }
            s.h[i] += a_ex;
            s.ch[i] += m.c_star * a_ex;
            s.eta[i] -= a_ex;
            if a_ex > 0.0 {
                s.totals.eroded += a_ex;
            } else {
                s.totals.deposited -= a_ex;
            }
            self.rate[i] = a_ex / dt;
        }
        let rate = &self.rate;

        // 3. Momentum at the interior faces (and the outflow face by extrapolation).
        let g_cos = p.g * p.theta0.cos();
        let g_sin = p.g * p.theta0.sin();
        let u_new = &mut self.u_new;
        u_new.copy_from_slice(&s.u);
        // The inflow's velocity in cell 0, the upwind value of face 1's advection.
        let u_old = &mut self.u_old;
        u_old.copy_from_slice(&s.u);
        u_old[0] = q[0] * inv_depth(old_h[0], dry);
        for k in 1..n {
            let (l, rr) = (k - 1, k);
            let (hl, hr) = (s.h[l], s.h[rr]);
            let (zl, zr) = (p.bed[l] + s.eta[l], p.bed[rr] + s.eta[rr]);
            if hl < dry && hr < dry {
                u_new[k] = 0.0;
                continue;
            }
            // A dry bank above the other side's surface is a wall.
            if (hr < dry && zr >= zl + hl) || (hl < dry && zl >= zr + hr) {
                u_new[k] = 0.0;
                continue;
            }
            let hf = 0.5 * (hl + hr);
            let inv = inv_depth(hf, dry);
            let qbar_l = 0.5 * (q[k - 1] + q[k]);
            let qbar_r = 0.5 * (q[k] + q[k + 1]);
            let us_l = if qbar_l > 0.0 { u_old[k - 1] } else { u_old[k] };
            let us_r = if qbar_r > 0.0 { u_old[k] } else { u_old[k + 1] };
            let adv = inv * ((qbar_r * us_r - qbar_l * us_l) - u_old[k] * (qbar_r - qbar_l)) / p.dx;
            let drive = g_sin - g_cos * ((zr + hr) - (zl + hl)) / p.dx - adv;
            let cf = (s.ch[l] + s.ch[rr]) / (hl + hr);
            let rho_m = m.mixture_density(cf.clamp(0.0, m.c_star));
            let bed_cos = (p.theta0 - ((zr - zl) / p.dx).atan()).cos();
            let ty = if p.rheology { closure::yield_acceleration(cf, p.g * bed_cos, m) } else { 0.0 };
            let u0 = u_old[k];
            let fb = if p.friction { closure::bed_friction(cf, hf, m, p.rheology) } else { 0.0 };
            // Semi-implicit friction ρ f_b |Uⁿ| Uⁿ⁺¹ / (ρ_m h) and entrainment
            // drag E Uⁿ⁺¹ / h (the entrained bed enters at rest).
            let entrain = 0.5 * (rate[l].max(0.0) + rate[rr].max(0.0));
            let implicit = 1.0 + dt * inv * (m.rho * fb * u0.abs() / rho_m + entrain);
            u_new[k] = if ty > 0.0 {
                if u0 == 0.0 && drive.abs() <= ty {
                    0.0 // yield holds the flow at rest
                } else {
                    let sign = if u0 != 0.0 { u0.signum() } else { drive.signum() };
                    let un = (u0 + dt * (drive - sign * ty)) / implicit;
                    if un * sign > 0.0 {
                        un
                    } else {
                        0.0 // the yield stress stopped it within the step
                    }
                }
            } else {
                (u0 + dt * drive) / implicit
            };
        }
        u_new[0] = q[0] * inv_depth(s.h[0], dry);
        u_new[n] = if p.outflow { u_new[n - 1].max(0.0) } else { 0.0 };
        std::mem::swap(&mut s.u, u_new);
        s.q = q;
        s.qs = qs;
        s.time += dt;
        s.step += 1;
        self.check()?;
        Ok(StepReport { dt })
    }

    /// Bounds after a step: round-off is set to the bound and counted,
    /// anything larger is a divergence naming the cell.
    fn check(&mut self) -> Result<(), Divergence> {
        let n = self.params.cells();
        let c_star = self.params.mixture.c_star;
        let fail = |s: &State, i: usize, check: Check| Divergence {
            step: s.step,
            time: s.time,
            cell: i,
            check,
            x: self.params.centre(i),
            h: s.h[i],
            ch: s.ch[i],
            eta: s.eta[i],
            u: s.u[i],
        };
        let s = &mut self.state;
        for i in 0..n {
            if !(s.h[i].is_finite()
                && s.ch[i].is_finite()
                && s.eta[i].is_finite()
                && s.u[i].is_finite()
                && s.u[i + 1].is_finite())
            {
                return Err(fail(s, i, Check::NonFinite));
            }
            if s.h[i] < 0.0 {
                if s.h[i] < -ROUND_OFF {
                    return Err(fail(s, i, Check::NegativeDepth));
                }
                s.h[i] = 0.0;
                s.clips.depth += 1;
            }
            if s.eta[i] < 0.0 {
                if s.eta[i] < -ROUND_OFF {
                    return Err(fail(s, i, Check::NegativeBed));
                }
                s.eta[i] = 0.0;
                s.clips.depth += 1;
            }
            if s.ch[i] < 0.0 || (s.h[i] == 0.0 && s.ch[i] != 0.0) {
                if s.ch[i] < -ROUND_OFF || s.ch[i] > ROUND_OFF {
                    return Err(fail(s, i, Check::NegativeSediment));
                }
                s.ch[i] = 0.0;
                s.clips.sediment += 1;
            }
            if s.ch[i] > c_star * s.h[i] {
                if s.ch[i] > c_star * s.h[i] + ROUND_OFF {
                    return Err(fail(s, i, Check::NegativeSediment));
                }
                s.ch[i] = c_star * s.h[i];
                s.clips.concentration += 1;
            }
        }
        let max = self.params.max_speed;
        if let Some(k) = s.u.iter().position(|u| u.abs() > max) {
            let i = k.min(n - 1);
            return Err(fail(s, i, Check::SpeedLimit));
        }
        Ok(())
    }

    /// Mixture volume in the domain, Σ h Δx (m²).
    pub fn volume(&self) -> f64 {
        self.state.h.iter().sum::<f64>() * self.params.dx
    }

    /// Sediment volume in the flow, Σ c̄h Δx (m²).
    pub fn mobile_sediment(&self) -> f64 {
        self.state.ch.iter().sum::<f64>() * self.params.dx
    }

    /// Sediment volume in the erodible bed and deposits, c* Σ η Δx (m²).
    pub fn bed_sediment(&self) -> f64 {
        self.params.mixture.c_star * self.state.eta.iter().sum::<f64>() * self.params.dx
    }
}

impl State {
    /// A still state: depth, sediment and bed per cell, U = 0.
    pub fn at_rest(h: Vec<f64>, ch: Vec<f64>, eta: Vec<f64>) -> State {
        let faces = h.len() + 1;
        State { h, ch, eta, u: vec![0.0; faces], q: vec![0.0; faces], qs: vec![0.0; faces], ..Default::default() }
    }

    /// Every value as one f64 array (for checkpoints): cells, time, step,
    /// totals, clips, then h, c̄h, η per cell and U, q, q_s per face.
    /// Integers below 2^53 are exact in f64.
    pub fn to_flat(&self) -> Vec<f64> {
        let t = &self.totals;
        let c = &self.clips;
        let mut v = vec![self.h.len() as f64, self.time, self.step as f64];
        v.extend([t.inflow_volume, t.inflow_sediment, t.outflow_volume, t.outflow_sediment, t.eroded, t.deposited]);
        v.extend([c.depth as f64, c.sediment as f64, c.concentration as f64]);
        for a in [&self.h, &self.ch, &self.eta, &self.u, &self.q, &self.qs] {
            v.extend(a.iter());
        }
        v
    }

    /// The inverse of [`State::to_flat`]; `None` if the lengths do not fit.
    pub fn from_flat(v: &[f64]) -> Option<State> {
        const HEAD: usize = 12;
        let n = *v.first()? as usize;
        if v.len() != HEAD + 3 * n + 3 * (n + 1) {
            return None;
        }
        let arr = |k: usize, len: usize| v[k..k + len].to_vec();
        let (cells, faces) = (HEAD, HEAD + 3 * n);
        Some(State {
            h: arr(cells, n),
            ch: arr(cells + n, n),
            eta: arr(cells + 2 * n, n),
            u: arr(faces, n + 1),
            q: arr(faces + n + 1, n + 1),
            qs: arr(faces + 2 * (n + 1), n + 1),
            time: v[1],
            step: v[2] as u64,
            totals: Totals {
                inflow_volume: v[3],
                inflow_sediment: v[4],
                outflow_volume: v[5],
                outflow_sediment: v[6],
                eroded: v[7],
                deposited: v[8],
            },
            clips: Clips { depth: v[9] as u64, sediment: v[10] as u64, concentration: v[11] as u64 },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn water(n: usize, dx: f64) -> Params {
        Params {
            dx,
            x0: 0.0,
            bed: vec![0.0; n],
            theta0: 0.0,
            g: 9.81,
            mixture: Mixture::seed_defaults(2650.0, 0.00342),
            rheology: false,
            friction: false,
            erosion: false,
            bed_slope_erosion: false,
            courant: 0.2,
            dry_depth: 1e-6,
            max_dt: 1e-2,
            max_speed: 100.0,
            inflow: None,
            outflow: false,
        }
    }

    #[test]
    fn desingularised_inverse_depth_is_exact_above_eps_and_vanishes_at_zero() {
        assert_eq!(inv_depth(0.5, 1e-3), 2.0);
        assert_eq!(inv_depth(0.0, 1e-3), 0.0);
        assert!(inv_depth(1e-5, 1e-3) < 20.0);
    }

    #[test]
    fn flat_state_round_trips_bit_for_bit() {
        let mut m = OneD::new(
            water(50, 0.01),
            State::at_rest((0..50).map(|i| if i < 20 { 0.1 } else { 0.0 }).collect(), vec![0.0; 50], vec![0.0; 50]),
        );
        for _ in 0..30 {
            m.step().unwrap();
        }
        let back = State::from_flat(&m.state.to_flat()).unwrap();
        assert_eq!(back, m.state);
        assert!(State::from_flat(&[3.0, 0.0]).is_none());
    }

    #[test]
    fn a_lake_at_rest_over_a_step_stays_at_rest() {
        // Well-balanced: a flat surface over an uneven bed has no driving force.
        let mut p = water(40, 0.01);
        p.bed = (0..40).map(|i| if i < 20 { 0.0 } else { 0.05 }).collect();
        let h = p.bed.iter().map(|b| 0.1 - b).collect();
        let mut m = OneD::new(p, State::at_rest(h, vec![0.0; 40], vec![0.0; 40]));
        for _ in 0..200 {
            m.step().unwrap();
        }
        assert!(m.u_max() < 1e-12, "{}", m.u_max());
    }

    #[test]
    fn yield_holds_a_debris_layer_at_rest_on_a_gentle_slope() {
        // c̄ = 0.5 on 10° between closed ends: tan θ < (c̄/c*)^{1/5}(σ−ρ)c̄ tan φs / ρ_m,
        // so the yield stress holds it. (A block with steep edges slumps
        // until its surface slope is within yield, as it should.)
        let mut p = water(40, 0.01);
        p.rheology = true;
        p.friction = true;
        p.theta0 = 10f64.to_radians();
        p.dry_depth = p.mixture.d;
        let h = vec![0.02; 40];
        let ch = h.iter().map(|h| 0.5 * h).collect();
        let mut m = OneD::new(p, State::at_rest(h.clone(), ch, vec![0.0; 40]));
        for _ in 0..500 {
            m.step().unwrap();
        }
        assert_eq!(m.u_max(), 0.0);
        assert_eq!(m.state.h, h);
    }

    #[test]
    fn erosion_never_takes_more_than_the_erodible_layer_and_the_budget_closes() {
        // Clear water over a thin erodible layer on 15°: E is limited by η.
        let n = 60;
        let mut p = water(n, 0.01);
        p.rheology = true;
        p.friction = true;
        p.erosion = true;
        p.outflow = true;
        p.theta0 = 15f64.to_radians();
        p.mixture = Mixture::seed_defaults(2640.0, 0.0014);
        p.dry_depth = p.mixture.d;
        let h: Vec<f64> = (0..n).map(|i| if i < 20 { 0.02 } else { 0.0 }).collect();
        let ch: Vec<f64> = h.iter().map(|h| 0.01 * h).collect();
        let eta = vec![0.002; n];
        let mut m = OneD::new(p, State::at_rest(h, ch, eta));
        let initial = m.mobile_sediment() + m.bed_sediment();
        for _ in 0..3000 {
            m.step().unwrap();
        }
        assert!(m.state.totals.eroded > 0.0);
        assert!(m.state.eta.iter().all(|&e| e >= 0.0));
        let now = m.mobile_sediment() + m.bed_sediment() + m.state.totals.outflow_sediment;
        assert!(((now - initial) / initial).abs() < 1e-12, "closure {}", (now - initial) / initial);
        for i in 0..n {
            assert!(m.state.ch[i] <= m.params.mixture.c_star * m.state.h[i] && m.state.h[i] >= 0.0);
        }
    }
}
