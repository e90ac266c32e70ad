//! Per-sample measurements: conservation sums, speeds, the front gauge, and
//! how often each stability limit bound the step since the last sample.

use crate::scene::config::FrontGauge;
use crate::scene::Case;
use crate::sim::particles::Kind;
use crate::sim::stages::timestep::Limit;
use crate::sim::{Simulation, StepReport};

/// Accumulates step reports between samples and forms sample rows in the
/// order of [`super::columns`].
pub struct Recorder {
    front: Option<FrontGauge>,
    last: Option<StepReport>,
    /// The last step's head values restored from a checkpoint, until a step replaces them.
    last_saved: Option<[f64; 3]>,
    limit_counts: [u64; Limit::ALL.len()],
}

impl Recorder {
    pub fn new(case: &Case) -> Self {
        Recorder { front: case.file.scene.gauges.front.clone(), last: None, last_saved: None, limit_counts: [0; Limit::ALL.len()] }
    }

    /// The accumulators a checkpoint must carry: steps per limit since the
    /// last sample, and Δt (s), limit code and sound speed (m/s) of the last step.
    pub fn save(&self) -> (Vec<u64>, Option<[f64; 3]>) {
        (self.limit_counts.to_vec(), self.last_head())
    }

    /// Restores what [`Recorder::save`] returned.
    pub fn restore(&mut self, limit_counts: &[u64], last: Option<[f64; 3]>) {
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

    pub fn note_step(&mut self, r: &StepReport) {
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
                let m = (prm.rho + (prm.rho_sediment - prm.rho) * p.c[i]) * v0;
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
        if let Some(g) = &self.front {
            row.push(front_position(sim, g));
        }
        row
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
