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

/// The version and build commit, read from the build environment here only:
/// `--version`, the `/case` provenance attributes and checkpoint headers
/// all use these (a resume compares them).
macro_rules! version {
    () => {
        env!("CARGO_PKG_VERSION")
    };
}
macro_rules! git_commit {
    () => {
        env!("MPSDF_GIT_COMMIT")
    };
}
/// This program's version (Cargo.toml).
pub const VERSION: &str = version!();
/// The git commit it was built from (build.rs).
pub const GIT_COMMIT: &str = git_commit!();
/// `mpsdf --version`: "VERSION (GIT_COMMIT)"; clap takes a constant.
pub const VERSION_LINE: &str = concat!(version!(), " (", git_commit!(), ")");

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
