//! The results file `results.h5` (layout in schemas/results-hdf5.md):
//! `/series` (one growable 1-D dataset per column, each with `units` and
//! `long_name`), `/case` (resolved parameters and provenance as attributes),
//! `/run` (outcome) and `/particles/final` (the last state); particle frames
//! go to `frames.h5` beside it (`super::frames`). Only gzip and
//! shuffle filters, so h5py and h5dump read it without plugins. Samples are
//! written and flushed as they come, so a run that stops keeps them.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use hdf5::types::VarLenUnicode;
use hdf5::{Dataset, Extent, File, Group, Location};

use super::frames::{frames_path, FrameWriter};
use super::series::{AttrValue, Column, ProfileColumn, Sink};
use super::OutputError;
use crate::sim::particles::Particles;

const CHUNK: usize = 1024;

/// Writes one case's results file (and its frames file, if it gets frames).
pub struct Hdf5Sink {
    path: PathBuf,
    file: Option<File>,
    series: Vec<(Dataset, bool)>,
    len: usize,
    frames: FrameWriter,
}

impl Hdf5Sink {
    /// Creates (or truncates) the file at `path`; frames go to
    /// `frames.h5` in the same directory.
    pub fn create(path: &Path) -> Result<Self, OutputError> {
        // Strong close: a worker that runs the case again in this process can create the file anew.
        let file = super::frames::open_for_writing(path, true).map_err(|source| OutputError::Hdf5 { path: path.to_path_buf(), cause: source })?;
        Ok(Hdf5Sink { path: path.to_path_buf(), file: Some(file), series: Vec::new(), len: 0, frames: FrameWriter::new(&frames_path(path)) })
    }

    fn err(&self) -> impl Fn(hdf5::Error) -> OutputError {
        let path = self.path.clone();
        move |cause| OutputError::Hdf5 { path: path.clone(), cause }
    }

    fn file(&self) -> &File {
        self.file.as_ref().expect("results file is open until dropped")
    }
}

fn text(s: &str) -> VarLenUnicode {
    // Interior NULs cannot be stored in an HDF5 string; nothing we write has them.
    VarLenUnicode::from_str(&s.replace('\0', " ")).unwrap_or_default()
}

/// Writes a scalar or 1-D attribute.
pub fn write_attr(loc: &Location, name: &str, value: &AttrValue) -> hdf5::Result<()> {
    match value {
        AttrValue::Real(v) => loc.new_attr::<f64>().create(name)?.write_scalar(v),
        AttrValue::Int(v) => loc.new_attr::<i64>().create(name)?.write_scalar(v),
        AttrValue::Text(s) => loc.new_attr::<VarLenUnicode>().create(name)?.write_scalar(&text(s)),
        AttrValue::Reals(v) => loc.new_attr::<f64>().shape(v.len()).create(name)?.write(v.as_slice()),
    }
}

/// The group at `path` (`a/b/c`) under `root`, created as needed.
fn group_at(root: &Group, path: &str) -> hdf5::Result<Group> {
    let mut g = root.clone();
    for part in path.split('/').filter(|p| !p.is_empty()) {
        g = match g.group(part) {
            Ok(sub) => sub,
            Err(_) => g.create_group(part)?,
        };
    }
    Ok(g)
}

/// Splits `a/b/name` into the group path `a/b` and `name`.
fn parent_and_name(path: &str) -> (&str, &str) {
    path.rsplit_once('/').unwrap_or(("", path))
}

fn array<T: hdf5::H5Type>(group: &Group, name: &str, units: &str, data: &[T]) -> hdf5::Result<()> {
    let ds = group.new_dataset_builder().deflate(4).with_data(data).create(name)?;
    write_attr(&ds, "units", &AttrValue::Text(units.into()))
}

impl Sink for Hdf5Sink {
    fn begin(&mut self, columns: &[Column], case: &[(String, AttrValue)]) -> Result<(), OutputError> {
        let err = self.err();
        let file = self.file();
        let g = file.create_group("case").map_err(&err)?;
        for (k, v) in case {
            write_attr(&g, k, v).map_err(&err)?;
        }
        let s = file.create_group("series").map_err(&err)?;
        let mut series = Vec::new();
        for c in columns {
            // Gauge and budget series live in subgroups (`/series/<gauge>/q`).
            let (dir, leaf) = parent_and_name(&c.name);
            let parent = group_at(&s, dir).map_err(&err)?;
            let b = parent.new_dataset_builder().chunk(CHUNK).shuffle().deflate(4);
            let ds = if c.integer {
                b.empty::<i64>().shape(Extent::resizable(0)).create(leaf)
            } else {
                b.empty::<f64>().shape(Extent::resizable(0)).create(leaf)
            }
            .map_err(&err)?;
            write_attr(&ds, "units", &AttrValue::Text(c.units.into())).map_err(&err)?;
            write_attr(&ds, "long_name", &AttrValue::Text(c.long_name.clone())).map_err(&err)?;
            series.push((ds, c.integer));
        }
        file.flush().map_err(&err)?;
        self.series = series;
        Ok(())
    }

    fn sample(&mut self, values: &[f64]) -> Result<(), OutputError> {
        let err = self.err();
        let n = self.len;
        assert_eq!(values.len(), self.series.len(), "one value per series column");
        // Grow every dataset first, so a failed write leaves equal lengths.
        for (ds, _) in &self.series {
            ds.resize(n + 1).map_err(&err)?;
        }
        for ((ds, integer), &v) in self.series.iter().zip(values) {
            if *integer {
                ds.write_slice(&[v as i64], n..n + 1).map_err(&err)?;
            } else {
                ds.write_slice(&[v], n..n + 1).map_err(&err)?;
            }
        }
        self.file().flush().map_err(&err)?;
        self.len = n + 1;
        Ok(())
    }

    fn profile(&mut self, name: &str, attrs: &[(String, AttrValue)], data: &[ProfileColumn]) -> Result<(), OutputError> {
        let err = self.err();
        let file = self.file();
        let g = group_at(file, &format!("profiles/{name}")).map_err(&err)?;
        for (k, v) in attrs {
            write_attr(&g, k, v).map_err(&err)?;
        }
        for (k, units, values) in data {
            array(&g, k, units, values).map_err(&err)?;
        }
        file.flush().map_err(&err)?;
        Ok(())
    }

    fn finish(&mut self, run: &[(String, AttrValue)], p: &Particles) -> Result<(), OutputError> {
        let err = self.err();
        let file = self.file();
        let g = file.create_group("run").map_err(&err)?;
        for (k, v) in run {
            write_attr(&g, k, v).map_err(&err)?;
        }
        let fin = file.create_group("particles").and_then(|g| g.create_group("final")).map_err(&err)?;
        let kind: Vec<u8> = p.kind.iter().map(|k| k.code()).collect();
        array(&fin, "x", "m", &p.x).map_err(&err)?;
        array(&fin, "y", "m", &p.y).map_err(&err)?;
        array(&fin, "vx", "m/s", &p.vx).map_err(&err)?;
        array(&fin, "vy", "m/s", &p.vy).map_err(&err)?;
        array(&fin, "p", "Pa", &p.p).map_err(&err)?;
        array(&fin, "n", "1", &p.n).map_err(&err)?;
        array(&fin, "c", "1", &p.c).map_err(&err)?;
        array(&fin, "kind", "0 fluid (mobile), 1 wall, 2 dummy, 3 static", &kind).map_err(&err)?;
        array(&fin, "id", "1", &p.id).map_err(&err)?;
        file.flush().map_err(&err)?;
        Ok(())
    }

    fn keep_frames(&mut self, upto_step: Option<u64>) -> Result<(), OutputError> {
        match upto_step {
            None => self.frames.discard(),
            Some(s) => self.frames.keep_until(s),
        }
    }

    fn frame(&mut self, time: f64, step: u64, particles: &Particles) -> Result<(), OutputError> {
        self.frames.write(time, step, particles)
    }
}

/// Reads one series back (for `mpsdf plot`, tests and validation).
pub fn read_series(path: &Path, name: &str) -> Result<Vec<f64>, OutputError> {
    let err = |cause| OutputError::Read { path: path.to_path_buf(), cause };
    let file = File::open(path).map_err(err)?;
    let ds = file.dataset(&format!("series/{name}")).map_err(err)?;
    let v: Vec<f64> = ds.read_raw::<f64>().map_err(err)?;
    Ok(v)
}

/// The `/run` attributes (outcome, arrival times; empty while the run is unfinished).
pub fn run_attributes(path: &Path) -> Result<Vec<(String, AttrValue)>, OutputError> {
    let err = |cause| OutputError::Read { path: path.to_path_buf(), cause };
    let file = File::open(path).map_err(err)?;
    let Ok(g) = file.group("run") else { return Ok(Vec::new()) };
    let mut out = Vec::new();
    for name in g.attr_names().map_err(err)? {
        let a = g.attr(&name).map_err(err)?;
        // By stored type: a read converts silently (a float read as i64 truncates).
        let dtype = a.dtype().map_err(err)?;
        let v = if dtype.is::<i64>() {
            AttrValue::Int(a.read_scalar::<i64>().map_err(err)?)
        } else if dtype.is::<f64>() {
            AttrValue::Real(a.read_scalar::<f64>().map_err(err)?)
        } else if let Ok(s) = a.read_scalar::<VarLenUnicode>() {
            AttrValue::Text(s.as_str().to_string())
        } else {
            continue;
        };
        out.push((name, v));
    }
    Ok(out)
}

/// One `/case` attribute as a number (`None` if absent or not a number).
pub fn case_real(path: &Path, name: &str) -> Result<Option<f64>, OutputError> {
    let err = |cause| OutputError::Read { path: path.to_path_buf(), cause };
    let file = File::open(path).map_err(err)?;
    let Ok(a) = file.group("case").and_then(|g| g.attr(name)) else { return Ok(None) };
    let dtype = a.dtype().map_err(err)?;
    Ok(if dtype.is::<f64>() { Some(a.read_scalar::<f64>().map_err(err)?) } else { None })
}

/// One `/case` attribute as text (`None` if absent or not a string).
pub fn case_text(path: &Path, name: &str) -> Result<Option<String>, OutputError> {
    let err = |cause| OutputError::Read { path: path.to_path_buf(), cause };
    let file = File::open(path).map_err(err)?;
    let Ok(a) = file.group("case").and_then(|g| g.attr(name)) else { return Ok(None) };
    Ok(a.read_scalar::<VarLenUnicode>().ok().map(|s| s.as_str().to_string()))
}

/// True when a results file was finished: it opens and holds the last
/// dataset `finish` writes (`/particles/final/id`). A run killed between its
/// final checkpoint and the end of `finish` leaves a file without it.
pub fn is_complete(path: &Path) -> bool {
    File::open(path).is_ok_and(|f| f.dataset("particles/final/id").is_ok())
}

/// Names of all series in a results file, subgroups as `gauge/name`, in
/// the order of the file's (alphabetical) links.
pub fn series_names(path: &Path) -> Result<Vec<String>, OutputError> {
    let err = |cause| OutputError::Read { path: path.to_path_buf(), cause };
    let file = File::open(path).map_err(err)?;
    fn walk(g: &Group, prefix: &str, out: &mut Vec<String>) -> hdf5::Result<()> {
        for name in g.member_names()? {
            let full = if prefix.is_empty() { name.clone() } else { format!("{prefix}/{name}") };
            match g.group(&name) {
                Ok(sub) => walk(&sub, &full, out)?,
                Err(_) => out.push(full),
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    file.group("series").and_then(|g| walk(&g, "", &mut out)).map_err(err)?;
    Ok(out)
}
