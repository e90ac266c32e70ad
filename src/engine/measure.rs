//! Per-sample measurements: conservation sums, speeds, the front gauge, and
//! how often each stability limit bound the step since the last sample.

use super::gauges::{self, Gauges};
use super::series::{always, Group, Names, Plan, Series, CLOCK};
use crate::checkpoint::{Accumulators, ProfileSums};
use crate::output::{AttrValue, ProfileColumn};
use crate::scene::config::{FrontGauge, ProfileGauge};
use crate::scene::Case;
use crate::sim::particles::Kind;
use crate::sim::stages::timestep::Limit;
use crate::sim::{Simulation, StepReport};

type G = Group<Recorder, Simulation>;

/// The particle model's `/series`, in row order: when each group is
/// present, its series, and the recorder method that measures them.
pub static SERIES: &[G] = &[
    G {
        present: always,
        names: Names::Fixed(CLOCK),
        measure: |r, sim, row| {
            row.extend([sim.state().time, sim.state().step as f64, r.last_head().map_or(0.0, |h| h[0])])
        },
    },
    G {
        present: always,
        names: Names::Fixed(&[
            Series::count(
                "dt_limit",
                "limit that bound the last step: 0 advective, 1 acoustic, 2 viscous, 3 body force, 4 ceiling",
            ),
            Series::real("sound_speed", "m/s", "virtual sound speed c_s of the last step"),
            Series::real("u_max", "m/s", "largest fluid particle speed"),
            Series::count("n_particles", "number of fluid particles"),
            Series::real("total_fluid_volume", "m^2", "fluid volume per unit width (n_particles l0^2)"),
            Series::real("kinetic_energy", "J/m", "fluid kinetic energy per unit width"),
            Series::real("momentum_x", "kg/s", "fluid x momentum per unit width"),
            Series::real("momentum_y", "kg/s", "fluid y momentum per unit width"),
            Series::real("p_max", "Pa", "largest fluid pressure"),
        ]),
        measure: Recorder::fluid,
    },
    G { present: always, names: Names::PerLimit, measure: Recorder::limits },
    G {
        present: |f| f.scene.physics.rheology,
        names: Names::Fixed(&[Series::real(
            "viscosity_cap_fraction",
            "1",
            "share of debris particles (c > 0) whose viscosity hit the cap in the last step",
        )]),
        measure: |r, _, row| {
            let (at_cap, debris) = r.cap;
            row.push(if debris > 0 { at_cap as f64 / debris as f64 } else { 0.0 });
        },
    },
    G {
        present: |f| f.scene.physics.rheology || f.scene.physics.transfer,
        names: Names::Fixed(&[
            Series::real(
                "sediment_volume",
                "m^2",
                "sediment volume per unit width, sum of c l0^2 over mobile and static particles",
            ),
            Series::real("mobile_sediment_volume", "m^2", "sediment volume per unit width in mobile particles"),
            Series::real("c_max", "1", "largest particle concentration"),
        ]),
        measure: |_, sim, row| row.extend(sediment(sim)),
    },
    G {
        present: |f| f.scene.physics.deposition_erosion,
        names: Names::Fixed(&[Series::real(
            "static_volume",
            "m^2",
            "volume per unit width of STATIC (deposited or bed) particles, count x l0^2",
        )]),
        measure: |_, sim, row| {
            let v0 = sim.params.l0 * sim.params.l0;
            row.push(sim.state().particles.count(Kind::Static) as f64 * v0);
        },
    },
    G {
        present: |f| f.scene.outflow.is_some(),
        names: Names::Fixed(&[
            Series::count("outflow_particles", "particles removed at the outflow so far (cumulative)"),
            Series::real(
                "outflow_volume",
                "m^2",
                "volume per unit width removed at the outflow so far, particles x l0^2",
            ),
            Series::real(
                "outflow_sediment_volume",
                "m^2",
                "sediment volume per unit width removed at the outflow so far, sum of c l0^2",
            ),
            Series::real("outflow_mass", "kg/m", "mass per unit width removed at the outflow so far"),
            Series::real("outflow_momentum_x", "kg/s", "x momentum per unit width carried out at the outflow so far"),
            Series::real("outflow_momentum_y", "kg/s", "y momentum per unit width carried out at the outflow so far"),
        ]),
        measure: |_, sim, row| {
            let o = &sim.state().outflow;
            row.extend([o.particles as f64, o.volume, o.sediment, o.mass, o.momentum[0], o.momentum[1]]);
        },
    },
    G {
        present: |f| f.scene.gauges.front.is_some(),
        names: Names::Fixed(&[Series::real(
            "front_x",
            "m",
            "surge front: leading edge distance from the upstream inner wall",
        )]),
        measure: |r, sim, row| row.push(r.front.as_ref().map_or(f64::NAN, |g| front_position(sim, g))),
    },
    G {
        present: |f| f.scene.gauges.profile.is_some(),
        names: Names::Fixed(&[Series::real(
            "mean_velocity",
            "m/s",
            "mean x velocity of the fluid particles (layer-mean U)",
        )]),
        measure: Recorder::profile,
    },
    G {
        present: |f| f.scene.inflow.is_some(),
        names: Names::Fixed(&[
            Series::count("inflow_particles", "particles added at the inflow so far (cumulative)"),
            Series::real("inflow_volume", "m^2", "volume per unit width added at the inflow so far, particles x l0^2"),
            Series::real("inflow_discharge", "m^2/s", "inflow discharge per unit width q(t) at this time"),
        ]),
        measure: |_, sim, row| {
            let f = &sim.state().inflow.totals;
            let q = sim.params.inflow.as_ref().map_or(f64::NAN, |rule| rule.discharge(sim.state().time));
            row.extend([f.particles as f64, f.volume, q]);
        },
    },
    G {
        present: always,
        names: Names::PerWindow(gauges::WINDOW),
        measure: |r, sim, row| r.gauges.sample_windows(sim, row),
    },
    G {
        present: gauges::has_budget,
        names: Names::Fixed(gauges::BUDGET),
        measure: |r, sim, row| r.gauges.sample_budget(sim, row),
    },
];

/// The series a particle case writes.
pub fn plan(case: &Case) -> Plan<Recorder, Simulation> {
    Plan::new(SERIES, &case.file)
}

/// Sediment volume per unit width over mobile and static particles and in
/// mobile ones (m²), and the largest concentration.
fn sediment(sim: &Simulation) -> [f64; 3] {
    let p = &sim.state().particles;
    let v0 = sim.params.l0 * sim.params.l0;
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
    [sum * v0, mobile * v0, c_max]
}

/// Accumulates step reports between samples; [`SERIES`] reads it to form
/// the sample rows.
pub struct Recorder {
    front: Option<FrontGauge>,
    /// (at cap, debris) of the last step.
    cap: (usize, usize),
    profile: Option<Profile>,
    last: Option<StepReport>,
    /// The last step's head values restored from a checkpoint, until a step replaces them.
    last_saved: Option<[f64; 3]>,
    limit_counts: [u64; Limit::ALL.len()],
    gauges: Gauges,
}

impl Recorder {
    pub fn new(case: &Case) -> Self {
        Recorder {
            front: case.file.scene.gauges.front.clone(),
            cap: (0, 0),
            profile: case.file.scene.gauges.profile.clone().map(|g| Profile { gauge: g, sums: ProfileSums::default() }),
            last: None,
            last_saved: None,
            limit_counts: [0; Limit::ALL.len()],
            gauges: Gauges::new(&case.file),
        }
    }

    /// What a checkpoint must carry: steps per limit since the last sample,
    /// Δt (s), limit code and sound speed (m/s) of the last step, and the
    /// observers' sums.
    pub fn save(&self) -> (Vec<u64>, Option<[f64; 3]>, Accumulators) {
        let acc = Accumulators { profile: self.profile.as_ref().map(|p| p.sums.clone()), ..self.gauges.save() };
        (self.limit_counts.to_vec(), self.last_head(), acc)
    }

    /// Restores what [`Recorder::save`] returned.
    pub fn restore(&mut self, limit_counts: &[u64], last: Option<[f64; 3]>, accumulators: &Accumulators) {
        if let (Some(p), Some(saved)) = (&mut self.profile, &accumulators.profile) {
            p.sums = saved.clone();
        }
        self.gauges.restore(accumulators);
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

    /// After the clock: the last step's limit and sound speed, and sums over the fluid particles.
    fn fluid(&mut self, sim: &Simulation, row: &mut Vec<f64>) {
        let p = &sim.state().particles;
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
        let (limit, cs) = match self.last_head() {
            Some([_, limit, cs]) => (limit, cs),
            None => (f64::NAN, prm.u_floor / prm.mach),
        };
        row.extend([
            if limit.is_nan() { -1.0 } else { limit },
            cs,
            sim.u_max(),
            count as f64,
            count as f64 * v0,
            ke,
            mx,
            my,
            p_max,
        ]);
    }

    /// Steps per limit since the last sample; starts the next interval.
    fn limits(&mut self, _: &Simulation, row: &mut Vec<f64>) {
        row.extend(self.limit_counts.iter().map(|&c| c as f64));
        self.limit_counts = [0; Limit::ALL.len()];
    }

    /// The mean velocity; adds this sample to the profile once it is due.
    fn profile(&mut self, sim: &Simulation, row: &mut Vec<f64>) {
        row.push(mean_velocity(sim));
        if let Some(prof) = &mut self.profile {
            if sim.state().time >= prof.gauge.start_time - 1e-12 {
                prof.add(sim);
            }
        }
    }

    /// The gauges (arrival times, deposit profiles) for the end of the run.
    pub fn gauges(&self) -> &Gauges {
        &self.gauges
    }

    /// The averaged profile, if the scene declares one and it has samples.
    pub fn profile_output(&self, sim: &Simulation) -> Option<ProfileOutput> {
        self.profile.as_ref().filter(|p| p.sums.samples > 0).map(|p| p.output(sim))
    }
}

/// Mean x velocity of the fluid particles (m/s): the layer-mean U of a
/// periodic uniform flow.
pub fn mean_velocity(sim: &Simulation) -> f64 {
    let p = &sim.state().particles;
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

/// The profile gauge and its sums per height bin above the bed.
#[derive(Clone, Debug)]
struct Profile {
    gauge: ProfileGauge,
    sums: ProfileSums,
}

/// `/profiles/steady`: attributes and datasets.
pub type ProfileOutput = (Vec<(String, AttrValue)>, Vec<ProfileColumn>);

impl Profile {
    fn add(&mut self, sim: &Simulation) {
        let p = &sim.state().particles;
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
            if k >= self.sums.bins.len() {
                self.sums.bins.resize(k + 1, [0.0; 3]);
            }
            self.sums.bins[k][0] += p.c[i];
            self.sums.bins[k][1] += p.vx[i];
            self.sums.bins[k][2] += 1.0;
        }
        self.sums.samples += 1;
    }

    fn output(&self, sim: &Simulation) -> ProfileOutput {
        let prm = &sim.params;
        let h = self.gauge.bin * prm.l0;
        let bins: Vec<(usize, &[f64; 3])> = self.sums.bins.iter().enumerate().filter(|(_, b)| b[2] > 0.0).collect();
        let z: Vec<f64> = bins.iter().map(|(k, _)| (*k as f64 + 0.5) * h).collect();
        let c: Vec<f64> = bins.iter().map(|(_, b)| b[0] / b[2]).collect();
        let u: Vec<f64> = bins.iter().map(|(_, b)| b[1] / b[2]).collect();
        let count: Vec<f64> = bins.iter().map(|(_, b)| b[2] / self.sums.samples as f64).collect();
        // Depth = fluid volume per unit length of bed: (mobile rows) × l0 on a lattice.
        let width = if prm.period > 0.0 { prm.period } else { prm.domain_max[0] - prm.domain_min[0] };
        let fluid = sim.state().particles.count(Kind::Fluid) as f64;
        let depth = fluid * prm.l0 * prm.l0 / width;
        let total: f64 = self.sums.bins.iter().map(|b| b[2]).sum();
        let mean_u = self.sums.bins.iter().map(|b| b[1]).sum::<f64>() / total.max(1.0);
        let attrs = vec![
            ("depth".to_string(), AttrValue::Real(depth)),
            ("mean_velocity".to_string(), AttrValue::Real(mean_u)),
            ("start_time".to_string(), AttrValue::Real(self.gauge.start_time)),
            ("samples".to_string(), AttrValue::Int(self.sums.samples as i64)),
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
    let p = &sim.state().particles;
    let l0 = sim.params.l0;
    let mut near_floor: Vec<usize> =
        (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid && p.y[i] - g.floor_y < g.band * l0).collect();
    near_floor.sort_by(|&a, &b| p.x[b].total_cmp(&p.x[a]).then(a.cmp(&b)));
    near_floor
        .into_iter()
        .find(|&i| sim.fluid_neighbours_within(i, sim.params.re_n) >= g.min_fluid_neighbours)
        .map_or(f64::NAN, |i| p.x[i] - g.origin_x)
}
