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

/// Minimum number of particles per rayon task: large enough that scheduling
/// overhead stays small next to the pair sums.
pub(crate) const MIN_LEN: usize = 512;

#[cfg(test)]
mod tests;
