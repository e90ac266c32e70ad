//! Inflow of a given discharge q(t) and concentration c_in through a buffer
//! at the upstream end (MODEL.md §8.1).
//!
//! The buffer is a zone of length L_b along the bed from its upstream face.
//! Buffer particles are ordinary fluid particles for everybody else's sums
//! (number density, pressure, viscosity), but they move rigidly at U_in t̂,
//! keep c = c_in and neither stop nor exchange sediment. Columns of n_col
//! particles enter at the upstream face from an accumulator s += U_in Δt, so
//! the volume rate is exactly n_col l0 U_in = q. A particle whose centre
//! reaches the downstream face of the buffer becomes a normal MOBILE particle.
//!
//! Buffer membership needs no per-particle flag: columns enter in id order
//! and leave the buffer in that order (they all move at the same speed), so
//! the buffer is exactly the fluid particles with id ≥ `first_buffer_id`.

use serde::{Deserialize, Serialize};

use super::Carried;
use crate::sim::params::InflowRule;
use crate::sim::particles::{Kind, Particles};

/// What has entered through the inflow so far, and the generator's state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct InflowState {
    /// Distance (m) the inflow has advanced since the last column entered, in [0, l0).
    pub accumulator: f64,
    /// Fluid particles with an id at or above this one are in the buffer.
    pub first_buffer_id: u64,
    /// What has entered so far.
    pub totals: Carried,
}

impl InflowRule {
    /// Discharge per unit width q(t) (m²/s): the hydrograph interpolated
    /// linearly, held at its end values outside it.
    pub fn discharge(&self, t: f64) -> f64 {
        let h = &self.hydrograph;
        match h.iter().position(|&[tk, _]| tk > t) {
            None => h.last().map_or(0.0, |p| p[1]),
            Some(0) => h[0][1],
            Some(k) => {
                let ([t0, q0], [t1, q1]) = (h[k - 1], h[k]);
                q0 + (q1 - q0) * (t - t0) / (t1 - t0)
            }
        }
    }

    /// Inlet speed U_in = q / (n_col l0) (m/s) at time t (MODEL.md §8.1:
    /// a varying q scales U_in at a fixed column height).
    pub fn speed(&self, t: f64, l0: f64) -> f64 {
        self.discharge(t) / (self.columns as f64 * l0)
    }

    /// Distance (m) of a point from the buffer's upstream face, along t̂.
    fn along(&self, x: f64, y: f64) -> f64 {
        (x - self.start[0]) * self.tangent[0] + (y - self.start[1]) * self.tangent[1]
    }
}

/// Whether each particle is in the buffer (fluid with id ≥ the first buffer id).
pub fn buffer_mask(p: &Particles, state: &InflowState) -> Vec<bool> {
    (0..p.len()).map(|i| p.kind[i] == Kind::Fluid && p.id[i] >= state.first_buffer_id).collect()
}

/// [`buffer_mask`] and the buffer's indices (ascending), looking only at the
/// mobile particles `mobile` (ascending: every kind-Fluid particle).
pub fn buffer_of(p: &Particles, state: &InflowState, mobile: &[u32]) -> (Vec<bool>, Vec<usize>) {
    let idx: Vec<usize> = mobile.iter().map(|&i| i as usize).filter(|&i| p.id[i] >= state.first_buffer_id).collect();
    let mut mask = vec![false; p.len()];
    for &i in &idx {
        mask[i] = true;
    }
    (mask, idx)
}

/// Rigid motion of the buffer over one step of `dt` (s) from the positions
/// `from` (x, y per buffer particle, in `buffer` order) at speed `u` (m/s):
/// overrides whatever the momentum stages did to them.
pub fn drive(p: &mut Particles, buffer: &[usize], from: &[[f64; 2]], rule: &InflowRule, u: f64, dt: f64) {
    let [tx, ty] = rule.tangent;
    for (&i, &[x, y]) in buffer.iter().zip(from) {
        p.vx[i] = u * tx;
        p.vy[i] = u * ty;
        p.x[i] = x + dt * p.vx[i];
        p.y[i] = y + dt * p.vy[i];
    }
}

/// Releases the particles whose centre has reached the downstream face of the
/// buffer: advances `first_buffer_id` past them (they are the oldest).
pub fn release(p: &Particles, rule: &InflowRule, state: &mut InflowState) {
    let still = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid && p.id[i] >= state.first_buffer_id)
        .filter(|&i| rule.along(p.x[i], p.y[i]) < rule.buffer_length)
        .map(|i| p.id[i])
        .min();
    state.first_buffer_id = still.unwrap_or(p.next_id);
}

/// Advances the accumulator by u Δt and pushes the columns that are due
/// (their centres at (l0/2 + s − l0) t̂ + (k − ½) l0 n̂ from the face), adding
/// them to the inflow totals; `m` (kg/m) is the mass of one entering
/// particle. Returns the number of particles added.
pub fn generate(
    p: &mut Particles,
    rule: &InflowRule,
    state: &mut InflowState,
    u: f64,
    dt: f64,
    l0: f64,
    m: f64,
) -> usize {
    state.accumulator += u * dt;
    let before = p.len();
    let (t, n) = (rule.tangent, rule.normal);
    while state.accumulator >= l0 {
        state.accumulator -= l0;
        let a = 0.5 * l0 + state.accumulator;
        for k in 0..rule.columns {
            let b = (k as f64 + 0.5) * l0;
            p.push(Kind::Fluid, rule.start[0] + a * t[0] + b * n[0], rule.start[1] + a * t[1] + b * n[1]);
            let i = p.len() - 1;
            p.vx[i] = u * t[0];
            p.vy[i] = u * t[1];
            p.c[i] = rule.concentration;
            state.totals.add(l0 * l0, rule.concentration, m, [p.vx[i], p.vy[i]]);
        }
    }
    p.len() - before
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rule(hydrograph: Vec<[f64; 2]>) -> InflowRule {
        let a = 18f64.to_radians();
        InflowRule {
            start: [0.0, 0.0],
            tangent: [a.cos(), -a.sin()],
            normal: [a.sin(), a.cos()],
            columns: 8,
            buffer_length: 5.0 * 0.0025,
            concentration: 0.349,
            hydrograph,
        }
    }

    #[test]
    fn the_hydrograph_interpolates_and_holds_its_ends() {
        let r = rule(vec![[1.0, 0.01], [3.0, 0.03]]);
        assert_eq!(r.discharge(0.0), 0.01);
        assert!((r.discharge(2.0) - 0.02).abs() < 1e-15);
        assert_eq!(r.discharge(5.0), 0.03);
        assert_eq!(rule(vec![[0.0, 0.0127]]).discharge(7.0), 0.0127);
    }

    /// MODEL.md §8.1: the volume rate is n_col l0 U_in = q exactly, up to the
    /// one column the accumulator holds back.
    #[test]
    fn columns_enter_at_the_rate_of_the_discharge() {
        let l0 = 0.0025;
        let r = rule(vec![[0.0, 0.01273]]);
        let u = r.speed(0.0, l0);
        assert!((u - 0.6365).abs() < 1e-12, "U_in = q / (8 l0): {u}");
        let (mut p, mut s) = (Particles::default(), InflowState::default());
        let dt: f64 = 7.3e-5;
        let steps = (1.0 / dt).round() as usize;
        for _ in 0..steps {
            generate(&mut p, &r, &mut s, u, dt, l0, 1575.85 * l0 * l0);
        }
        let expected = r.discharge(0.0) * steps as f64 * dt;
        let f = &s.totals;
        assert!(
            (f.volume + s.accumulator * 8.0 * l0 - expected).abs() < 1e-12 * expected,
            "volume is exact with the accumulator"
        );
        assert!((f.volume - expected).abs() <= 8.0 * l0 * l0, "within one column");
        assert_eq!(f.particles as usize, p.len());
        assert!((f.sediment - 0.349 * f.volume).abs() < 1e-15);
        // Columns are l0 apart along t̂ and stacked l0 apart along n̂ from the bed.
        let along: Vec<f64> = (0..p.len()).step_by(8).map(|i| r.along(p.x[i], p.y[i])).collect();
        let n = &r.normal;
        let height = |i: usize| (p.x[i] - r.start[0]) * n[0] + (p.y[i] - r.start[1]) * n[1];
        assert!((height(0) - 0.5 * l0).abs() < 1e-15 && (height(7) - 7.5 * l0).abs() < 1e-15);
        assert!(
            along.iter().all(|&a| (0.5 * l0..1.5 * l0).contains(&a)),
            "each column enters within one spacing of the face"
        );
    }

    #[test]
    fn the_buffer_is_the_newest_particles_until_they_pass_its_face() {
        let l0 = 0.0025;
        let r = rule(vec![[0.0, 0.01273]]);
        let u = r.speed(0.0, l0);
        let (mut p, mut s) = (Particles::default(), InflowState::default());
        p.push(Kind::Fluid, 1.0, 1.0); // an older particle is never in the buffer
        s.first_buffer_id = p.next_id;
        let dt = 1e-4;
        for _ in 0..2000 {
            let mask = buffer_mask(&p, &s);
            let idx: Vec<usize> = (0..p.len()).filter(|&i| mask[i]).collect();
            let from: Vec<[f64; 2]> = idx.iter().map(|&i| [p.x[i], p.y[i]]).collect();
            drive(&mut p, &idx, &from, &r, u, dt);
            release(&p, &r, &mut s);
            generate(&mut p, &r, &mut s, u, dt, l0, 1575.85 * l0 * l0);
        }
        let mask = buffer_mask(&p, &s);
        // From the mobile list alone (with a STATIC particle among them): the same buffer.
        p.push(Kind::Static, 0.5, 0.5);
        let mobile: Vec<u32> = (0..p.len() as u32).filter(|&i| p.kind[i as usize] == Kind::Fluid).collect();
        let (listed, idx) = buffer_of(&p, &s, &mobile);
        assert_eq!(listed, buffer_mask(&p, &s));
        assert_eq!(idx, (0..p.len()).filter(|&i| listed[i]).collect::<Vec<_>>());
        assert!(!mask[0]);
        for (i, &m) in mask.iter().enumerate().skip(1) {
            assert_eq!(m, r.along(p.x[i], p.y[i]) < r.buffer_length + 1e-12, "particle {i}");
        }
        // A full buffer holds five columns (L_b = 5 l0).
        let inside = mask.iter().filter(|&&b| b).count();
        assert!((32..=48).contains(&inside), "{inside} particles in the buffer");
    }
}
