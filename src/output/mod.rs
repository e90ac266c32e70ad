//! Results of a run: the series schema, sinks that receive samples, and the
//! HDF5 writers (the only module that touches HDF5): `results.h5` and the
//! particle frames `frames.h5` beside it. Layout: schemas/results-hdf5.md.

pub mod frames;
pub mod hdf5;
pub mod results;
pub mod series;

pub use results::{ReferenceCurve, Results};
pub use series::{AttrValue, Column, MemorySink, NamedProfile, ProfileColumn, Sink};

/// Why output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot write {}: {cause}", path.display())]
    Hdf5 { path: std::path::PathBuf, cause: ::hdf5::Error },
    #[error("cannot read {}: {cause}", path.display())]
    Read { path: std::path::PathBuf, cause: ::hdf5::Error },
    /// The file opened but does not hold what was asked for.
    #[error("{}: {what}", path.display())]
    Content { path: std::path::PathBuf, what: String },
    #[error("cannot replace {}: {cause}", path.display())]
    Io { path: std::path::PathBuf, cause: std::io::Error },
}
