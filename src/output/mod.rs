//! Results of a run: the series schema, sinks that receive samples, and the
//! HDF5 writer (the only module that touches HDF5). Layout: schemas/results-hdf5.md.

pub mod hdf5;
pub mod series;

pub use series::{AttrValue, Column, MemorySink, Sink};

/// Why output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot write {}: {source}", path.display())]
    Hdf5 { path: std::path::PathBuf, source: ::hdf5::Error },
    #[error("cannot write {}: {source}", path.display())]
    Io { path: std::path::PathBuf, source: std::io::Error },
}
