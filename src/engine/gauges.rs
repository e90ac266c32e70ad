//! The scene's measurement gauges (MODEL.md §8.5) and the sediment budget:
//! window gauges integrated over every step and averaged per output
//! interval, deposit profiles taken at set times after the flow reaches a
//! section, and the budget closure per sample.
//!
//! Everything here that outlives a sample (running integrals, arrival
//! times, captured profiles, the initial inventory) goes into checkpoints
//! through [`Gauges::save`], so a resumed run writes the same numbers.

use crate::output::{AttrValue, Column};
use crate::scene::config::{DepositGauge, SceneFile};
use crate::sim::particles::Kind;
use crate::sim::Simulation;

/// A profile group to write: name under `/profiles`, attributes, datasets.
pub use crate::output::NamedProfile;

/// Default horizontal window length at the downstream end (m), MODEL.md §8.5.
pub const DEFAULT_WINDOW: f64 = 0.02;

/// A measurement window: mobile particles with x_end − length ≤ x ≤ x_end (frame x).
#[derive(Clone, Debug)]
struct Window {
    name: String,
    x0: f64,
    x1: f64,
    /// ∫ dt of Σ A u_x, Σ A c u_x, Σ A c, Σ A since the last sample, and ∫ dt.
    sums: [f64; 5],
    /// First sample time (s) with q > 0.
    arrival: f64,
}

/// A deposit gauge and what it has captured: (index of the time, the time
/// it was taken (s), Z per X bin).
#[derive(Clone, Debug)]
pub(crate) struct Deposit {
    pub(crate) gauge: DepositGauge,
    pub(crate) arrival: f64,
    taken: Vec<(usize, f64, Vec<f64>)>,
}

impl Deposit {
    pub(crate) fn new(gauge: &DepositGauge) -> Self {
        Deposit { gauge: gauge.clone(), arrival: f64::NAN, taken: Vec::new() }
    }

    /// Once the clock runs (`arrival` set), takes the profiles due at `t`;
    /// `surface` gives Z per X bin.
    pub(crate) fn take_due(&mut self, t: f64, surface: impl Fn(&DepositGauge) -> Vec<f64>) {
        if self.arrival.is_nan() {
            return;
        }
        for (k, &after) in self.gauge.times.iter().enumerate() {
            if t >= self.arrival + after && !self.taken.iter().any(|e| e.0 == k) {
                let z = surface(&self.gauge);
                self.taken.push((k, t, z));
            }
        }
    }

    /// The captured profiles: (`<gauge>/<k>`, attributes, X and Z) per time.
    pub(crate) fn profiles(&self, l0: f64) -> Vec<NamedProfile> {
        let mut taken = self.taken.clone();
        taken.sort_by_key(|e| e.0);
        let g = &self.gauge;
        taken
            .into_iter()
            .map(|(k, time, z)| {
                let attrs = vec![
                    ("time".to_string(), AttrValue::Real(time)),
                    ("after_arrival".to_string(), AttrValue::Real(g.times[k])),
                    ("arrival_time".to_string(), AttrValue::Real(self.arrival)),
                    ("arrival_x".to_string(), AttrValue::Real(g.arrival_x)),
                    ("origin".to_string(), AttrValue::Reals(g.origin.to_vec())),
                    ("angle_deg".to_string(), AttrValue::Real(g.angle_deg)),
                ];
                (
                    format!("{}/{k}", g.name),
                    attrs,
                    vec![("X".to_string(), "m", bin_centres(g, l0)), ("Z".to_string(), "m", z)],
                )
            })
            .collect()
    }

    /// Appends what a checkpoint must carry.
    pub(crate) fn save(&self, v: &mut Vec<f64>) {
        v.push(self.arrival);
        v.push(self.taken.len() as f64);
        for (k, t, z) in &self.taken {
            v.extend([*k as f64, *t, z.len() as f64]);
            v.extend(z);
        }
    }

    /// Reads back what [`Deposit::save`] wrote.
    pub(crate) fn restore(&mut self, next: &mut impl FnMut() -> f64) {
        self.arrival = next();
        let n = next() as usize;
        self.taken = (0..n)
            .map(|_| {
                let (k, t, len) = (next() as usize, next(), next() as usize);
                (k, t, (0..len).map(|_| next()).collect())
            })
            .collect();
    }
}

/// All gauges of a scene, plus the sediment budget.
#[derive(Clone, Debug)]
pub struct Gauges {
    windows: Vec<Window>,
    deposits: Vec<Deposit>,
    /// Sediment at the first sample (m²), once known; `None` without a budget.
    budget: Option<f64>,
    l0: f64,
}

/// Whether the scene gets a sediment budget: it carries sediment or exchanges it across its ends.
fn has_budget(f: &SceneFile) -> bool {
    let s = &f.scene;
    s.physics.rheology || s.physics.transfer || s.inflow.is_some() || s.outflow.is_some()
}

impl Gauges {
    pub fn new(f: &SceneFile) -> Self {
        let s = &f.scene;
        let cos = s.slope_deg.map_or(1.0, |a| a.to_radians().cos());
        let windows = s
            .gauges
            .window
            .iter()
            .map(|w| {
                // Validation guarantees an end: its own or the outflow's.
                let x1 = w.x_end.or(s.outflow.as_ref().map(|o| o.x_end)).unwrap_or(f64::NAN);
                let len = w.length.unwrap_or(DEFAULT_WINDOW / cos);
                Window { name: w.name.clone(), x0: x1 - len, x1, sums: [0.0; 5], arrival: f64::NAN }
            })
            .collect();
        let deposits = s.gauges.deposit.iter().map(Deposit::new).collect();
        Gauges { windows, deposits, budget: has_budget(f).then_some(f64::NAN), l0: s.spacing }
    }

    /// Series columns, in the order [`Gauges::sample`] fills them.
    pub fn columns(f: &SceneFile) -> Vec<Column> {
        let mut c = Vec::new();
        for w in &f.scene.gauges.window {
            let n = &w.name;
            c.push(Column::real(
                &format!("{n}/q"),
                "m^2/s",
                "discharge per unit width through the window, averaged over the output interval",
            ));
            c.push(Column::real(
                &format!("{n}/q_s"),
                "m^2/s",
                "sediment discharge per unit width through the window, averaged over the output interval",
            ));
            c.push(Column::real(
                &format!("{n}/c_t"),
                "1",
                "transport concentration q_s / q over the interval (NaN while q <= 0)",
            ));
            c.push(Column::real(
                &format!("{n}/c_v"),
                "1",
                "volume concentration of the mobile particles in the window over the interval (NaN while empty)",
            ));
        }
        if has_budget(f) {
            for (name, long) in [
                ("inflow", "sediment volume per unit width that has entered through the inflow"),
                ("outflow", "sediment volume per unit width that has left through the outflow"),
                ("mobile", "sediment volume per unit width in mobile particles"),
                ("static", "sediment volume per unit width in STATIC particles (bed and deposits)"),
                ("deposited", "sediment volume per unit width carried into the bed by particles that stopped"),
                ("eroded", "sediment volume per unit width carried out of the bed by mobilised particles"),
            ] {
                c.push(Column::real(&format!("budget/{name}"), "m^2", long));
            }
            c.push(Column::real(
                "budget/closure",
                "1",
                "(mobile + static + outflow - inflow - initial) / (initial + inflow)",
            ));
        }
        c
    }

    /// After every step: the window integrals, arrivals at the deposit
    /// sections and the profiles that are due.
    pub fn note_step(&mut self, sim: &Simulation, dt: f64) {
        let p = &sim.state.particles;
        let a = sim.params.l0 * sim.params.l0;
        for w in &mut self.windows {
            let mut s = [0.0; 4];
            for i in (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid && p.x[i] >= w.x0 && p.x[i] <= w.x1) {
                s[0] += a * p.vx[i];
                s[1] += a * p.c[i] * p.vx[i];
                s[2] += a * p.c[i];
                s[3] += a;
            }
            for (sum, v) in w.sums.iter_mut().zip(s) {
                *sum += v * dt;
            }
            w.sums[4] += dt;
        }
        let t = sim.state.time;
        for d in &mut self.deposits {
            if d.arrival.is_nan() && (0..p.len()).any(|i| p.kind[i] == Kind::Fluid && p.x[i] >= d.gauge.arrival_x) {
                d.arrival = t;
            }
            d.take_due(t, |g| deposit_surface(sim, g));
        }
    }

    /// This sample's values; resets the window integrals.
    pub fn sample(&mut self, sim: &Simulation, row: &mut Vec<f64>) {
        let t = sim.state.time;
        for w in &mut self.windows {
            let [qa, qsa, ca, aa, time] = w.sums;
            let len = w.x1 - w.x0;
            let (q, qs) = if time > 0.0 { (qa / (len * time), qsa / (len * time)) } else { (0.0, 0.0) };
            row.extend([q, qs, if qa > 0.0 { qsa / qa } else { f64::NAN }, if aa > 0.0 { ca / aa } else { f64::NAN }]);
            if q > 0.0 && w.arrival.is_nan() {
                w.arrival = t;
            }
            w.sums = [0.0; 5];
        }
        if let Some(initial) = &mut self.budget {
            let p = &sim.state.particles;
            let v0 = self.l0 * self.l0;
            let (mut mobile, mut fixed) = (0.0, 0.0);
            for i in 0..p.len() {
                match p.kind[i] {
                    Kind::Fluid => mobile += p.c[i] * v0,
                    Kind::Static => fixed += p.c[i] * v0,
                    _ => {}
                }
            }
            let (inflow, outflow) = (sim.state.inflow.totals.sediment, sim.state.outflow.sediment);
            if initial.is_nan() {
                *initial = mobile + fixed + outflow - inflow;
            }
            let scale = *initial + inflow;
            let closure = if scale > 0.0 { (mobile + fixed + outflow - inflow - *initial) / scale } else { 0.0 };
            let e = &sim.state.exchange;
            row.extend([inflow, outflow, mobile, fixed, e.deposited, e.eroded, closure]);
        }
    }

    /// `/run` attributes: the arrival time at every window (s, NaN: never).
    pub fn run_attributes(&self) -> Vec<(String, AttrValue)> {
        let mut a: Vec<(String, AttrValue)> =
            self.windows.iter().map(|w| (format!("arrival.{}", w.name), AttrValue::Real(w.arrival))).collect();
        a.extend(self.deposits.iter().map(|d| (format!("arrival.{}", d.gauge.name), AttrValue::Real(d.arrival))));
        a
    }

    /// Deposit profiles: (`<gauge>/<k>`, attributes, datasets) per captured time.
    pub fn profiles(&self) -> Vec<NamedProfile> {
        self.deposits.iter().flat_map(|d| d.profiles(self.l0)).collect()
    }

    /// What a checkpoint must carry, flattened.
    pub fn save(&self) -> Vec<f64> {
        let mut v = Vec::new();
        for w in &self.windows {
            v.extend(w.sums);
            v.push(w.arrival);
        }
        for d in &self.deposits {
            d.save(&mut v);
        }
        v.push(self.budget.unwrap_or(f64::NAN));
        v
    }

    /// Restores what [`Gauges::save`] wrote (missing values read as NaN).
    pub fn restore(&mut self, v: &[f64]) {
        let mut it = v.iter().copied();
        let mut next = || it.next().unwrap_or(f64::NAN);
        for w in &mut self.windows {
            for s in &mut w.sums {
                *s = next();
            }
            w.arrival = next();
        }
        for d in &mut self.deposits {
            d.restore(&mut next);
        }
        let initial = next();
        if let Some(b) = &mut self.budget {
            *b = initial;
        }
    }
}

pub(crate) fn bins(g: &DepositGauge, l0: f64) -> usize {
    ((g.x_range[1] - g.x_range[0]) / l0).ceil().max(0.0) as usize
}

fn bin_centres(g: &DepositGauge, l0: f64) -> Vec<f64> {
    (0..bins(g, l0)).map(|k| g.x_range[0] + (k as f64 + 0.5) * l0).collect()
}

/// The deposit surface in the gauge's frame (X along the reach from its
/// origin, Z normal to it, both m): per X bin of width l0, the highest
/// STATIC particle centre + l0/2, NaN where the bin has none.
pub fn deposit_surface(sim: &Simulation, g: &DepositGauge) -> Vec<f64> {
    let p = &sim.state.particles;
    let l0 = sim.params.l0;
    let a = g.angle_deg.to_radians();
    let (t, n) = ([a.cos(), -a.sin()], [a.sin(), a.cos()]);
    let mut z = vec![f64::NAN; bins(g, l0)];
    for i in (0..p.len()).filter(|&i| p.kind[i] == Kind::Static) {
        let (dx, dy) = (p.x[i] - g.origin[0], p.y[i] - g.origin[1]);
        let (xx, zz) = (dx * t[0] + dy * t[1], dx * n[0] + dy * n[1]);
        let k = ((xx - g.x_range[0]) / l0).floor();
        if k >= 0.0 && (k as usize) < z.len() {
            let top = zz + 0.5 * l0;
            let slot = &mut z[k as usize];
            if slot.is_nan() || top > *slot {
                *slot = top;
            }
        }
    }
    z
}
