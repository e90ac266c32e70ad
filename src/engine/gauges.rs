//! The scene's measurement gauges (MODEL.md §8.5) and the sediment budget:
//! window gauges integrated over every step and averaged per output
//! interval, deposit profiles taken at set times after the flow reaches a
//! section, and the budget closure per sample.
//!
//! Everything here that outlives a sample (running integrals, arrival
//! times, captured profiles, the initial inventory) goes into checkpoints
//! through [`Gauges::save`], so a resumed run writes the same numbers.

use super::series::Series;
use crate::checkpoint::{Accumulators, DepositSums, TakenProfile, WindowSums};
use crate::output::AttrValue;
use crate::scene::config::{DepositGauge, SceneFile, WindowGauge};
use crate::sim::particles::Kind;
use crate::sim::Simulation;

/// A profile group to write: name under `/profiles`, attributes, datasets.
pub use crate::output::NamedProfile;

/// Default horizontal window length at the downstream end (m), MODEL.md §8.5.
pub const DEFAULT_WINDOW: f64 = 0.02;

/// The series of every window gauge, `/series/<gauge>/…`, for both models.
pub const WINDOW: &[Series] = &[
    Series::real("q", "m^2/s", "discharge per unit width through the window, averaged over the output interval"),
    Series::real(
        "q_s",
        "m^2/s",
        "sediment discharge per unit width through the window, averaged over the output interval",
    ),
    Series::real("c_t", "1", "transport concentration q_s / q over the interval (NaN while q <= 0)"),
    Series::real("c_v", "1", "volume concentration of the flow in the window over the interval (NaN while empty)"),
];

/// The sediment budget, `/series/budget/…`, for both models.
pub const BUDGET: &[Series] = &[
    Series::real("budget/inflow", "m^2", "sediment volume per unit width that has entered through the inflow"),
    Series::real("budget/outflow", "m^2", "sediment volume per unit width that has left through the outflow"),
    Series::real("budget/mobile", "m^2", "sediment volume per unit width in the flow"),
    Series::real(
        "budget/static",
        "m^2",
        "sediment volume per unit width in the bed and deposits (STATIC particles; 1D: c* eta)",
    ),
    Series::real("budget/deposited", "m^2", "sediment volume per unit width deposited into the bed so far"),
    Series::real("budget/eroded", "m^2", "sediment volume per unit width eroded from the bed so far"),
    Series::real("budget/closure", "1", "(mobile + static + outflow - inflow - initial) / (initial + inflow)"),
];

/// The frame-x span [x_end − length, x_end] of a window gauge (m).
pub(crate) fn window_span(w: &WindowGauge, f: &SceneFile) -> (f64, f64) {
    let s = &f.scene;
    let cos = s.slope_deg.map_or(1.0, |a| a.to_radians().cos());
    // Validation guarantees an end: its own or the outflow's.
    let x1 = w.x_end.or(s.outflow.as_ref().map(|o| o.x_end)).unwrap_or(f64::NAN);
    (x1 - w.length.unwrap_or(DEFAULT_WINDOW / cos), x1)
}

/// Adds one step's sums [discharge, sediment discharge, sediment, size] over `dt`.
pub(crate) fn window_add(w: &mut WindowSums, v: [f64; 4], dt: f64) {
    for (sum, x) in w.sums.iter_mut().zip(v) {
        *sum += x * dt;
    }
    w.sums[4] += dt;
}

/// This sample's q, q_s (sums over the interval divided by `size`: the
/// window length, or its cell count), c_t and c_v; notes the arrival at
/// `t` and starts the next interval.
pub(crate) fn window_sample(w: &mut WindowSums, size: f64, t: f64) -> [f64; 4] {
    let [qa, qsa, ca, aa, time] = w.sums;
    let (q, qs) = if time > 0.0 { (qa / (size * time), qsa / (size * time)) } else { (0.0, 0.0) };
    if q > 0.0 && w.arrival.is_nan() {
        w.arrival = t;
    }
    w.sums = [0.0; 5];
    [q, qs, if qa > 0.0 { qsa / qa } else { f64::NAN }, if aa > 0.0 { ca / aa } else { f64::NAN }]
}

/// The budget row in [`BUDGET`] order from this sample's sediment volumes
/// (m²): the inventory at the first sample becomes `initial`.
pub(crate) fn budget_sample(
    initial: &mut f64,
    [inflow, outflow, mobile, fixed]: [f64; 4],
    [deposited, eroded]: [f64; 2],
) -> [f64; 7] {
    if initial.is_nan() {
        *initial = mobile + fixed + outflow - inflow;
    }
    let scale = *initial + inflow;
    let closure = if scale > 0.0 { (mobile + fixed + outflow - inflow - *initial) / scale } else { 0.0 };
    [inflow, outflow, mobile, fixed, deposited, eroded, closure]
}

/// `/run` attributes: the arrival time at every window and deposit gauge (s, NaN: never).
pub(crate) fn arrival_attributes<'a>(
    windows: impl Iterator<Item = (&'a str, &'a WindowSums)>,
    deposits: &[Deposit],
) -> Vec<(String, AttrValue)> {
    let mut a: Vec<(String, AttrValue)> =
        windows.map(|(name, w)| (format!("arrival.{name}"), AttrValue::Real(w.arrival))).collect();
    a.extend(deposits.iter().map(|d| (format!("arrival.{}", d.gauge.name), AttrValue::Real(d.acc.arrival))));
    a
}

/// A measurement window: mobile particles with x0 ≤ x ≤ x1 (frame x).
#[derive(Clone, Debug)]
struct Window {
    name: String,
    x0: f64,
    x1: f64,
    acc: WindowSums,
}

/// A deposit gauge and what it has captured.
#[derive(Clone, Debug)]
pub(crate) struct Deposit {
    pub(crate) gauge: DepositGauge,
    pub(crate) acc: DepositSums,
}

impl Deposit {
    pub(crate) fn new(gauge: &DepositGauge) -> Self {
        Deposit { gauge: gauge.clone(), acc: DepositSums::default() }
    }

    /// Starts the clock at `t` the first time the flow has `reached` the
    /// section at frame x `arrival_x` (m), then takes the profiles due at
    /// `t`; `surface` gives Z per X bin.
    pub(crate) fn note(
        &mut self,
        t: f64,
        reached: impl FnOnce(f64) -> bool,
        surface: impl Fn(&DepositGauge) -> Vec<f64>,
    ) {
        if self.acc.arrival.is_nan() && reached(self.gauge.arrival_x) {
            self.acc.arrival = t;
        }
        if self.acc.arrival.is_nan() {
            return;
        }
        for (k, &after) in self.gauge.times.iter().enumerate() {
            if t >= self.acc.arrival + after && !self.acc.taken.iter().any(|e| e.index == k as u64) {
                let z = surface(&self.gauge);
                self.acc.taken.push(TakenProfile { index: k as u64, time: t, z });
            }
        }
    }

    /// The captured profiles: (`<gauge>/<k>`, attributes, X and Z) per time.
    pub(crate) fn profiles(&self, l0: f64) -> Vec<NamedProfile> {
        let mut taken = self.acc.taken.clone();
        taken.sort_by_key(|e| e.index);
        let g = &self.gauge;
        taken
            .into_iter()
            .map(|TakenProfile { index, time, z }| {
                let k = index as usize;
                let attrs = vec![
                    ("time".to_string(), AttrValue::Real(time)),
                    ("after_arrival".to_string(), AttrValue::Real(g.times[k])),
                    ("arrival_time".to_string(), AttrValue::Real(self.acc.arrival)),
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
pub(crate) fn has_budget(f: &SceneFile) -> bool {
    let s = &f.scene;
    s.physics.rheology || s.physics.transfer || s.inflow.is_some() || s.outflow.is_some()
}

impl Gauges {
    pub fn new(f: &SceneFile) -> Self {
        let s = &f.scene;
        let windows = s
            .gauges
            .window
            .iter()
            .map(|w| {
                let (x0, x1) = window_span(w, f);
                Window { name: w.name.clone(), x0, x1, acc: WindowSums::default() }
            })
            .collect();
        let deposits = s.gauges.deposit.iter().map(Deposit::new).collect();
        Gauges { windows, deposits, budget: has_budget(f).then_some(f64::NAN), l0: s.spacing }
    }

    /// After every step: the window integrals, arrivals at the deposit
    /// sections and the profiles that are due.
    pub fn note_step(&mut self, sim: &Simulation, dt: f64) {
        let p = &sim.state().particles;
        let a = sim.params.l0 * sim.params.l0;
        for w in &mut self.windows {
            let mut s = [0.0; 4];
            for i in (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid && p.x[i] >= w.x0 && p.x[i] <= w.x1) {
                s[0] += a * p.vx[i];
                s[1] += a * p.c[i] * p.vx[i];
                s[2] += a * p.c[i];
                s[3] += a;
            }
            window_add(&mut w.acc, s, dt);
        }
        let t = sim.state().time;
        for d in &mut self.deposits {
            let reached = |x| (0..p.len()).any(|i| p.kind[i] == Kind::Fluid && p.x[i] >= x);
            d.note(t, reached, |g| deposit_surface(sim, g));
        }
    }

    /// This sample's [`WINDOW`] values of every window; starts their next interval.
    pub fn sample_windows(&mut self, sim: &Simulation, row: &mut Vec<f64>) {
        for w in &mut self.windows {
            row.extend(window_sample(&mut w.acc, w.x1 - w.x0, sim.state().time));
        }
    }

    /// This sample's [`BUDGET`] row (a scene with a budget only).
    pub fn sample_budget(&mut self, sim: &Simulation, row: &mut Vec<f64>) {
        let Some(initial) = &mut self.budget else { return };
        let p = &sim.state().particles;
        let v0 = self.l0 * self.l0;
        let (mut mobile, mut fixed) = (0.0, 0.0);
        for i in 0..p.len() {
            match p.kind[i] {
                Kind::Fluid => mobile += p.c[i] * v0,
                Kind::Static => fixed += p.c[i] * v0,
                _ => {}
            }
        }
        let (inflow, outflow) = (sim.state().inflow.totals.sediment, sim.state().outflow.sediment);
        let e = &sim.state().exchange;
        row.extend(budget_sample(initial, [inflow, outflow, mobile, fixed], [e.deposited, e.eroded]));
    }

    /// `/run` attributes: the arrival time at every window and deposit gauge (s, NaN: never).
    pub fn run_attributes(&self) -> Vec<(String, AttrValue)> {
        arrival_attributes(self.windows.iter().map(|w| (w.name.as_str(), &w.acc)), &self.deposits)
    }

    /// Deposit profiles: (`<gauge>/<k>`, attributes, datasets) per captured time.
    pub fn profiles(&self) -> Vec<NamedProfile> {
        self.deposits.iter().flat_map(|d| d.profiles(self.l0)).collect()
    }

    /// What a checkpoint must carry (the profile gauge's part is the recorder's).
    pub fn save(&self) -> Accumulators {
        Accumulators {
            profile: None,
            windows: self.windows.iter().map(|w| w.acc).collect(),
            deposits: self.deposits.iter().map(|d| d.acc.clone()).collect(),
            budget_initial: self.budget,
        }
    }

    /// Restores what [`Gauges::save`] wrote.
    pub fn restore(&mut self, a: &Accumulators) {
        // In scene order; a part the checkpoint lacks (only possible under
        // --force) stays as a fresh run has it.
        for (w, saved) in self.windows.iter_mut().zip(&a.windows) {
            w.acc = *saved;
        }
        for (d, saved) in self.deposits.iter_mut().zip(&a.deposits) {
            d.acc = saved.clone();
        }
        if let (Some(b), Some(initial)) = (&mut self.budget, a.budget_initial) {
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
    let p = &sim.state().particles;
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
