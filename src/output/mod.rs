//! Results of a run: the series schema, sinks that receive samples, and the
//! HDF5 writer (the only module that touches HDF5). Layout: schemas/results-hdf5.md.

pub mod hdf5;
pub mod results;
pub mod series;

pub use results::{ReferenceCurve, Results};
pub use series::{AttrValue, Column, MemorySink, ProfileColumn, Sink};

/// Why output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot write {}: {cause}", path.display())]
    Hdf5 { path: std::path::PathBuf, cause: ::hdf5::Error },
    #[error("cannot read {}: {cause}", path.display())]
    Read { path: std::path::PathBuf, cause: ::hdf5::Error },
}
