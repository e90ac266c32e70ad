//! mpsdf: the MPS-DF debris-flow particle model and its campaign engine.
//!
//! Modules in reading order, lowest layer first: `sim` (the pure solver),
//! `oned` (the pure 1D depth-averaged comparison model); `scene` (scene files → initial particles and solver parameters),
//! `output` (HDF5 results), `plot` (PNG charts from plain data),
//! `reference` (closed-form and ODE reference solutions); `checkpoint`;
//! `campaign` (manifests → cases); `engine` (runs one case: step loop,
//! output cadence, divergence policy); `validate` (verification cases);
//! `metrics` (figures of merit of a finished case); `report` (a campaign's
//! speed–accuracy report); `queue` (the SQLite case queue and workers);
//! `slurm` (campaigns as SLURM job arrays, reporting through files); `bench`; and `cli` (the command line). See ARCHITECTURE.md.

pub mod bench;
pub mod campaign;
pub mod checkpoint;
pub mod cli;
pub mod engine;
pub mod metrics;
pub mod oned;
pub mod output;
pub mod plot;
pub mod queue;
pub mod reference;
pub mod report;
pub mod scene;
pub mod sim;
pub mod slurm;
pub mod validate;
