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
    #[error("cannot write {}: {}", path.display(), reason(cause))]
    Hdf5 { path: std::path::PathBuf, cause: ::hdf5::Error },
    #[error("cannot read {}: {cause}", path.display())]
    Read { path: std::path::PathBuf, cause: ::hdf5::Error },
    /// The file opened but does not hold what was asked for.
    #[error("{}: {what}", path.display())]
    Content { path: std::path::PathBuf, what: String },
    #[error("cannot replace {}: {cause}", path.display())]
    Io { path: std::path::PathBuf, cause: std::io::Error },
}

/// One line for an HDF5 error: the operating system's reason when libhdf5
/// reports one (a full disk: "No space left on device (os error 28)"),
/// otherwise its message on one line. libhdf5 puts the errno into a long
/// multi-line text with buffer addresses and offsets.
pub fn reason(cause: &::hdf5::Error) -> String {
    let text = cause.to_string();
    let errno = text.split("errno = ").nth(1).and_then(|rest| {
        let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
        digits.parse::<i32>().ok()
    });
    match errno {
        Some(n) if n > 0 => std::io::Error::from_raw_os_error(n).to_string(),
        _ => text.split_whitespace().collect::<Vec<_>>().join(" "),
    }
}

#[cfg(test)]
mod tests {
    /// The text libhdf5 gave for a write past RLIMIT_FSIZE, and a plain one.
    #[test]
    fn an_hdf5_write_error_reads_as_the_os_reason_on_one_line() {
        let fsize = "H5Fflush(): unable to flush file's cached information: file write failed: time = Thu Dec 17 \
                     16:13:05 2026\n, filename = 'r/results.h5', file descriptor = 9, errno = 27, error message = \
                     'File too large', buf = 0x7efc, total write size = 2368";
        assert_eq!(super::reason(&::hdf5::Error::from(fsize)), "File too large (os error 27)");
        assert_eq!(super::reason(&::hdf5::Error::from("no such\n group")), "no such group");
    }
}
