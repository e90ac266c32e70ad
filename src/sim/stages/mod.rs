//! The stages of one explicit MPS step (MODEL.md §2.2), each a plain function
//! over particle slices. Every stage is in gather form: particle `i` writes
//! only its own outputs and reads neighbours in list order, so results do not
//! depend on the thread count.

pub mod active;
pub mod bed;
pub mod collision;
pub mod column;
pub mod density;
pub mod gradient;
pub mod inflow;
pub mod integrate;
pub mod outflow;
pub mod pressure;
pub mod rheology;
pub mod timestep;
pub mod transfer;
pub mod viscosity;

/// What particles carried across a boundary so far (per unit width): the
/// outflow totals (MODEL.md §8.2) and the inflow totals (§8.1) alike.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Carried {
    pub particles: u64,
    /// Volume l0² per particle (m²).
    pub volume: f64,
    /// Sediment volume Σ c l0² (m²).
    pub sediment: f64,
    /// Mass Σ ρ_m l0² (kg/m).
    pub mass: f64,
    /// Momentum Σ m u (kg/s per m of width).
    pub momentum: [f64; 2],
}

impl Carried {
    /// Adds one particle of volume `v0` (m²), concentration `c`, mass `m` (kg/m) and velocity `u` (m/s).
    pub fn add(&mut self, v0: f64, c: f64, m: f64, u: [f64; 2]) {
        self.particles += 1;
        self.volume += v0;
        self.sediment += c * v0;
        self.mass += m;
        self.momentum[0] += m * u[0];
        self.momentum[1] += m * u[1];
    }
}

/// Minimum number of particles per rayon task: large enough that scheduling
/// overhead stays small next to the pair sums.
pub(crate) const MIN_LEN: usize = 512;

#[cfg(test)]
mod tests;
