//! Per-sample measurements: conservation sums, speeds, the front gauge, and
//! how often each stability limit bound the step since the last sample.

use crate::output::{AttrValue, ProfileColumn};
use crate::scene::config::{FrontGauge, ProfileGauge};
use crate::scene::Case;
use crate::sim::particles::Kind;
use crate::sim::stages::timestep::Limit;
use crate::sim::{Simulation, StepReport};

/// Accumulates step reports between samples and forms sample rows in the
/// order of [`super::columns`].
pub struct Recorder {
    front: Option<FrontGauge>,
    rheology: bool,
    sediment: bool,
    deposition: bool,
    outflow: bool,
    /// (at cap, debris) of the last step.
    cap: (usize, usize),
    profile: Option<Profile>,
    last: Option<StepReport>,
    /// The last step's head values restored from a checkpoint, until a step replaces them.
    last_saved: Option<[f64; 3]>,
    limit_counts: [u64; Limit::ALL.len()],
    gauges: super::gauges::Gauges,
}

impl Recorder {
    pub fn new(case: &Case) -> Self {
        let ph = &case.file.scene.physics;
        Recorder {
            front: case.file.scene.gauges.front.clone(),
            rheology: ph.rheology,
            sediment: ph.rheology || ph.transfer,
            deposition: ph.deposition_erosion,
            outflow: case.file.scene.outflow.is_some(),
            cap: (0, 0),
            profile: case.file.scene.gauges.profile.clone().map(|g| Profile { gauge: g, bins: Vec::new(), samples: 0 }),
            last: None,
            last_saved: None,
            limit_counts: [0; Limit::ALL.len()],
            gauges: super::gauges::Gauges::new(&case.file),
        }
    }

    /// The accumulators a checkpoint must carry: steps per limit since the
    /// last sample, Δt (s), limit code and sound speed (m/s) of the last
    /// step, and the observers' sums: [profile length, profile sums, gauges].
    pub fn save(&self) -> (Vec<u64>, Option<[f64; 3]>, Vec<f64>) {
        let profile = self.profile.as_ref().map(Profile::save).unwrap_or_default();
        let mut acc = vec![profile.len() as f64];
        acc.extend(profile);
        acc.extend(self.gauges.save());
        (self.limit_counts.to_vec(), self.last_head(), acc)
    }

    /// Restores what [`Recorder::save`] returned.
    pub fn restore(&mut self, limit_counts: &[u64], last: Option<[f64; 3]>, accumulators: &[f64]) {
        let (len, rest) = accumulators.split_first().map_or((0, &[][..]), |(&n, r)| (n as usize, r));
        let (profile, gauges) = rest.split_at(len.min(rest.len()));
        if let Some(p) = &mut self.profile {
            p.restore(profile);
        }
        self.gauges.restore(gauges);
        for (slot, &c) in self.limit_counts.iter_mut().zip(limit_counts) {
            *slot = c;
        }
        self.last_saved = last;
        self.last = None;
    }

    fn last_head(&self) -> Option<[f64; 3]> {
        match &self.last {
            Some(r) => Some([r.size.dt, r.size.limit as u8 as f64, r.size.sound_speed]),
            None => self.last_saved,
        }
    }

    pub fn note_step(&mut self, r: &StepReport, sim: &Simulation) {
        self.gauges.note_step(sim, r.size.dt);
        self.cap = (r.at_cap, r.debris);
        self.limit_counts[r.size.limit as usize] += 1;
        self.last = Some(*r);
    }

    /// One row; resets the per-interval counters.
    pub fn sample(&mut self, sim: &Simulation) -> Vec<f64> {
        let p = &sim.state.particles;
        let prm = &sim.params;
        let v0 = prm.l0 * prm.l0;
        let (mut count, mut ke, mut mx, mut my, mut p_max) = (0usize, 0.0, 0.0, 0.0, 0.0f64);
        for i in 0..p.len() {
            if p.kind[i] == Kind::Fluid {
                let m = prm.mixture.mixture_density(p.c[i]) * v0;
                count += 1;
                ke += 0.5 * m * (p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i]);
                mx += m * p.vx[i];
                my += m * p.vy[i];
                p_max = p_max.max(p.p[i]);
            }
        }
        let (dt, limit, cs) = match self.last_head() {
            Some([dt, limit, cs]) => (dt, limit, cs),
            None => (0.0, f64::NAN, prm.u_floor / prm.mach),
        };
        let mut row = vec![
            sim.state.time,
            sim.state.step as f64,
            dt,
            if limit.is_nan() { -1.0 } else { limit },
            cs,
            sim.u_max(),
            count as f64,
            count as f64 * v0,
            ke,
            mx,
            my,
            p_max,
        ];
        row.extend(self.limit_counts.iter().map(|&c| c as f64));
        self.limit_counts = [0; Limit::ALL.len()];
        if self.rheology {
            row.push(if self.cap.1 > 0 { self.cap.0 as f64 / self.cap.1 as f64 } else { 0.0 });
        }
        if self.sediment {
            let (mut sum, mut mobile, mut c_max) = (0.0, 0.0, 0.0f64);
            for i in 0..p.len() {
                if matches!(p.kind[i], Kind::Fluid | Kind::Static) {
                    sum += p.c[i];
                    c_max = c_max.max(p.c[i]);
                    if p.kind[i] == Kind::Fluid {
                        mobile += p.c[i];
                    }
                }
            }
            row.push(sum * v0);
            row.push(mobile * v0);
            row.push(c_max);
        }
        if self.deposition {
            row.push(p.kind.iter().filter(|&&k| k == Kind::Static).count() as f64 * v0);
        }
        if self.outflow {
            let o = &sim.state.outflow;
            row.extend([o.particles as f64, o.volume, o.sediment, o.mass, o.momentum[0], o.momentum[1]]);
        }
        if let Some(g) = &self.front {
            row.push(front_position(sim, g));
        }
        if let Some(prof) = &mut self.profile {
            row.push(mean_velocity(sim));
            if sim.state.time >= prof.gauge.start_time - 1e-12 {
                prof.add(sim);
            }
        }
        if let Some(rule) = &prm.inflow {
            let f = &sim.state.inflow.totals;
            row.extend([f.particles as f64, f.volume, rule.discharge(sim.state.time)]);
        }
        self.gauges.sample(sim, &mut row);
        row
    }

    /// The gauges (arrival times, deposit profiles) for the end of the run.
    pub fn gauges(&self) -> &super::gauges::Gauges {
        &self.gauges
    }

    /// The averaged profile, if the scene declares one and it has samples.
    pub fn profile_output(&self, sim: &Simulation) -> Option<ProfileOutput> {
        self.profile.as_ref().filter(|p| p.samples > 0).map(|p| p.output(sim))
    }
}

/// Mean x velocity of the fluid particles (m/s): the layer-mean U of a
/// periodic uniform flow.
pub fn mean_velocity(sim: &Simulation) -> f64 {
    let p = &sim.state.particles;
    let (mut sum, mut n) = (0.0, 0usize);
    for i in 0..p.len() {
        if p.kind[i] == Kind::Fluid {
            sum += p.vx[i];
            n += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// Sums per height bin above the bed: (Σc, Σu, count).
#[derive(Clone, Debug)]
struct Profile {
    gauge: ProfileGauge,
    bins: Vec<[f64; 3]>,
    samples: u64,
}

/// `/profiles/steady`: attributes and datasets.
pub type ProfileOutput = (Vec<(String, AttrValue)>, Vec<ProfileColumn>);

impl Profile {
    fn add(&mut self, sim: &Simulation) {
        let p = &sim.state.particles;
        let h = self.gauge.bin * sim.params.l0;
        for i in 0..p.len() {
            if p.kind[i] != Kind::Fluid {
                continue;
            }
            let z = p.y[i] - self.gauge.bed;
            if !(z >= 0.0) {
                continue;
            }
            let k = (z / h) as usize;
            if k >= self.bins.len() {
                self.bins.resize(k + 1, [0.0; 3]);
            }
            self.bins[k][0] += p.c[i];
            self.bins[k][1] += p.vx[i];
            self.bins[k][2] += 1.0;
        }
        self.samples += 1;
    }

    fn save(&self) -> Vec<f64> {
        let mut v = vec![self.samples as f64];
        v.extend(self.bins.iter().flatten());
        v
    }

    fn restore(&mut self, v: &[f64]) {
        if let Some((&samples, rest)) = v.split_first() {
            self.samples = samples as u64;
            self.bins = rest.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        }
    }

    fn output(&self, sim: &Simulation) -> ProfileOutput {
        let prm = &sim.params;
        let h = self.gauge.bin * prm.l0;
        let bins: Vec<(usize, &[f64; 3])> = self.bins.iter().enumerate().filter(|(_, b)| b[2] > 0.0).collect();
        let z: Vec<f64> = bins.iter().map(|(k, _)| (*k as f64 + 0.5) * h).collect();
        let c: Vec<f64> = bins.iter().map(|(_, b)| b[0] / b[2]).collect();
        let u: Vec<f64> = bins.iter().map(|(_, b)| b[1] / b[2]).collect();
        let count: Vec<f64> = bins.iter().map(|(_, b)| b[2] / self.samples as f64).collect();
        // Depth = fluid volume per unit length of bed: (mobile rows) × l0 on a lattice.
        let width = if prm.period > 0.0 { prm.period } else { prm.domain_max[0] - prm.domain_min[0] };
        let fluid = sim.state.particles.count(Kind::Fluid) as f64;
        let depth = fluid * prm.l0 * prm.l0 / width;
        let total: f64 = self.bins.iter().map(|b| b[2]).sum();
        let mean_u = self.bins.iter().map(|b| b[1]).sum::<f64>() / total.max(1.0);
        let attrs = vec![
            ("depth".to_string(), AttrValue::Real(depth)),
            ("mean_velocity".to_string(), AttrValue::Real(mean_u)),
            ("start_time".to_string(), AttrValue::Real(self.gauge.start_time)),
            ("samples".to_string(), AttrValue::Int(self.samples as i64)),
            ("bed".to_string(), AttrValue::Real(self.gauge.bed)),
        ];
        let data = vec![
            ("z".to_string(), "m", z),
            ("c".to_string(), "1", c),
            ("u".to_string(), "m/s", u),
            ("particles_per_sample".to_string(), "1", count),
        ];
        (attrs, data)
    }
}

/// Surge-front position (m) per MODEL.md §10.4: the x of the foremost fluid
/// particle (its centre) within the floor band that has enough fluid
/// neighbours within r_e^n (splashes do not count).
pub fn front_position(sim: &Simulation, g: &FrontGauge) -> f64 {
    let p = &sim.state.particles;
    let l0 = sim.params.l0;
    let mut near_floor: Vec<usize> =
        (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid && p.y[i] - g.floor_y < g.band * l0).collect();
    near_floor.sort_by(|&a, &b| p.x[b].total_cmp(&p.x[a]).then(a.cmp(&b)));
    near_floor
        .into_iter()
        .find(|&i| sim.fluid_neighbours_within(i, sim.params.re_n) >= g.min_fluid_neighbours)
        .map_or(f64::NAN, |i| p.x[i] - g.origin_x)
}
