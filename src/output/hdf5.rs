//! The results file `results.h5` (layout in schemas/results-hdf5.md):
//! `/series` (one growable 1-D dataset per column, each with `units` and
//! `long_name`), `/case` (resolved parameters and provenance as attributes),
//! `/run` (outcome), `/particles/final` (the last state), `/profiles` and
//! `/reference/<series>` (a published curve to compare with; read only);
//! particle frames go to `frames.h5` beside it (`super::frames`). Only gzip and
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
        let file = super::frames::open_for_writing(path, true)
            .map_err(|source| OutputError::Hdf5 { path: path.to_path_buf(), cause: source })?;
        Ok(Hdf5Sink {
            path: path.to_path_buf(),
            file: Some(file),
            series: Vec::new(),
            len: 0,
            frames: FrameWriter::new(&frames_path(path)),
        })
    }

    fn err(&self) -> impl Fn(hdf5::Error) -> OutputError {
        let path = self.path.clone();
        move |cause| OutputError::Hdf5 { path: path.clone(), cause }
    }

    fn file(&self) -> &File {
        self.file.as_ref().expect("results file is open until dropped")
    }
}

impl Drop for Hdf5Sink {
    /// Datasets first, then the file. The file's strong close also closes
    /// the datasets still open; after a failed write (a full disk) libhdf5
    /// then crashed (SIGSEGV in `H5D_close`) when their handles were
    /// dropped after it, ending the whole worker.
    fn drop(&mut self) {
        self.series.clear();
        self.file.take();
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
pub(super) fn group_at(root: &Group, path: &str) -> hdf5::Result<Group> {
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

/// Largest chunk of a fixed-size array (particles, frames, profiles).
const ARRAY_CHUNK: usize = 65536;

/// A fixed 1-D dataset with a `units` attribute: shuffle plus gzip level 4.
pub(super) fn array<T: hdf5::H5Type>(group: &Group, name: &str, units: &str, data: &[T]) -> hdf5::Result<Dataset> {
    let b = group.new_dataset_builder();
    // A chunk may not be empty, and an empty dataset needs no filter.
    let ds = if data.is_empty() {
        b.with_data(data).create(name)?
    } else {
        b.chunk(data.len().min(ARRAY_CHUNK)).shuffle().deflate(4).with_data(data).create(name)?
    };
    write_attr(&ds, "units", &AttrValue::Text(units.into()))?;
    Ok(ds)
}

/// HDF5 dimension scales (H5DS, in the high-level library `hdf5_hl`, which
/// hdf5-metno does not bind): a scale is a dataset with `CLASS =
/// "DIMENSION_SCALE"` and `NAME`, and a dataset attached to it gets a
/// `DIMENSION_LIST` pointing back. netCDF readers (xarray's h5netcdf engine)
/// then take the scale as the coordinate of the datasets attached to it,
/// instead of a `phony_dim_0`; h5py and h5dump read the datasets as before.
mod scales {
    use std::ffi::{c_char, c_int, c_uint, CString};

    use hdf5::Dataset;

    #[link(name = "hdf5_hl")]
    extern "C" {
        fn H5DSset_scale(dsid: i64, dimname: *const c_char) -> c_int;
        fn H5DSattach_scale(did: i64, dsid: i64, idx: c_uint) -> c_int;
    }

    fn check(code: c_int, what: &str) -> hdf5::Result<()> {
        if code < 0 {
            Err(hdf5::Error::from(format!("{what} failed")))
        } else {
            Ok(())
        }
    }

    /// Makes `ds` the dimension scale `name`.
    pub fn set(ds: &Dataset, name: &str) -> hdf5::Result<()> {
        let name = CString::new(name).map_err(|e| hdf5::Error::from(e.to_string()))?;
        // SAFETY: a valid dataset id and a NUL-terminated name; libhdf5's
        // global lock is held as for every other call.
        let code = hdf5::sync::sync(|| unsafe { H5DSset_scale(ds.id(), name.as_ptr()) });
        check(code, "H5DSset_scale")
    }

    /// Attaches `scale` to dimension 0 of the 1-D dataset `ds`.
    pub fn attach(ds: &Dataset, scale: &Dataset) -> hdf5::Result<()> {
        // SAFETY: two valid dataset ids in one file.
        let code = hdf5::sync::sync(|| unsafe { H5DSattach_scale(ds.id(), scale.id(), 0) });
        check(code, "H5DSattach_scale")
    }
}

/// Makes `/series/t` the dimension scale of every series, and links it into
/// each gauge group as `t`, so that each group opens in xarray with `t` as
/// its coordinate (a link, not a copy: one dataset, grown once per sample).
fn attach_time(series: &Group, columns: &[Column], datasets: &[(Dataset, bool)]) -> hdf5::Result<()> {
    let Some(k) = columns.iter().position(|c| c.name == TIME) else { return Ok(()) };
    let t = &datasets[k].0;
    scales::set(t, TIME)?;
    for (c, (ds, _)) in columns.iter().zip(datasets) {
        if c.name == TIME {
            continue;
        }
        scales::attach(ds, t)?;
        let (dir, _) = parent_and_name(&c.name);
        if !dir.is_empty() && !series.link_exists(&format!("{dir}/{TIME}")) {
            series.link_hard(TIME, &format!("{dir}/{TIME}"))?;
        }
    }
    Ok(())
}

/// The time series' abscissa, and its link in each gauge group.
pub const TIME: &str = "t";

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
        attach_time(&s, columns, &series).map_err(&err)?;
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

    fn profile(
        &mut self,
        name: &str,
        attrs: &[(String, AttrValue)],
        data: &[ProfileColumn],
    ) -> Result<(), OutputError> {
        let err = self.err();
        let file = self.file();
        let g = group_at(file, &format!("profiles/{name}")).map_err(&err)?;
        for (k, v) in attrs {
            write_attr(&g, k, v).map_err(&err)?;
        }
        let mut written = Vec::new();
        for (k, units, values) in data {
            written.push((k.as_str(), values.len(), array(&g, k, units, values).map_err(&err)?));
        }
        // The height (steady profile) or distance (deposit profile) is the
        // abscissa of the other columns of its length.
        if let Some((name, len, scale)) = written.iter().find(|w| matches!(w.0, "z" | "X")) {
            scales::set(scale, name).map_err(&err)?;
            for (other, n, ds) in &written {
                if other != name && n == len {
                    scales::attach(ds, scale).map_err(&err)?;
                }
            }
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
    attributes_of(&g).map_err(err)
}

/// The scalar real, integer and text attributes of a group or dataset
/// (others are skipped).
pub(super) fn attributes_of(loc: &Location) -> hdf5::Result<Vec<(String, AttrValue)>> {
    let mut out = Vec::new();
    for name in loc.attr_names()? {
        let a = loc.attr(&name)?;
        // By stored type: a read converts silently (a float read as i64 truncates).
        let dtype = a.dtype()?;
        let v = if dtype.is::<i64>() {
            AttrValue::Int(a.read_scalar::<i64>()?)
        } else if dtype.is::<f64>() && a.is_scalar() {
            AttrValue::Real(a.read_scalar::<f64>()?)
        } else if dtype.is::<f64>() {
            AttrValue::Reals(a.read_raw::<f64>()?)
        } else if let Ok(s) = a.read_scalar::<VarLenUnicode>() {
            AttrValue::Text(s.as_str().to_string())
        } else {
            continue;
        };
        out.push((name, v));
    }
    Ok(out)
}

fn text_attr(loc: &Location, name: &str) -> Option<String> {
    loc.attr(name).ok()?.read_scalar::<VarLenUnicode>().ok().map(|s| s.as_str().to_string())
}

/// The `units` attribute of `/series/<name>` ("" when it has none).
pub fn read_series_units(path: &Path, name: &str) -> Result<String, OutputError> {
    let err = |cause| OutputError::Read { path: path.to_path_buf(), cause };
    let file = File::open(path).map_err(err)?;
    let ds = file.dataset(&format!("series/{name}")).map_err(err)?;
    Ok(text_attr(&ds, "units").unwrap_or_default())
}

/// The reference curve stored for a series, if any: `/reference/<series>/`
/// with datasets `t` and `y` and a text attribute `source`; as (source, t, y).
/// None when the group (or a part of it) is absent or unreadable.
pub fn read_reference(path: &Path, series: &str) -> Option<(String, Vec<f64>, Vec<f64>)> {
    let file = File::open(path).ok()?;
    let g = file.group(&format!("reference/{series}")).ok()?;
    let t = g.dataset("t").ok()?.read_raw::<f64>().ok()?;
    let y = g.dataset("y").ok()?.read_raw::<f64>().ok()?;
    Some((text_attr(&g, "source").unwrap_or_default(), t, y))
}

/// One stored profile group: its attributes and its 1-D real datasets.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredProfile {
    /// The group's path below `/profiles`, e.g. `deposit/0` or `steady`.
    pub name: String,
    pub attributes: Vec<(String, AttrValue)>,
    pub datasets: Vec<(String, Vec<f64>)>,
}

impl StoredProfile {
    pub fn real(&self, name: &str) -> Option<f64> {
        self.attributes
            .iter()
            .find(|a| a.0 == name)
            .and_then(|a| if let AttrValue::Real(v) = a.1 { Some(v) } else { None })
    }

    pub fn dataset(&self, name: &str) -> Option<&[f64]> {
        self.datasets.iter().find(|d| d.0 == name).map(|d| d.1.as_slice())
    }
}

/// The profile `/profiles/<name>` when it holds datasets itself (as
/// `steady` does), else every subgroup that does (`<name>/<k>`, in
/// numeric order of k). Empty when there is no such group.
pub fn read_profiles(path: &Path, name: &str) -> Result<Vec<StoredProfile>, OutputError> {
    let err = |cause| OutputError::Read { path: path.to_path_buf(), cause };
    let file = File::open(path).map_err(err)?;
    let Ok(g) = file.group(&format!("profiles/{name}")) else { return Ok(Vec::new()) };
    fn one(g: &Group, name: String) -> hdf5::Result<StoredProfile> {
        let mut datasets = Vec::new();
        for m in g.member_names()? {
            if let Ok(ds) = g.dataset(&m) {
                if let Ok(v) = ds.read_raw::<f64>() {
                    datasets.push((m, v));
                }
            }
        }
        Ok(StoredProfile { name, attributes: attributes_of(g)?, datasets })
    }
    let own = one(&g, name.to_string()).map_err(err)?;
    if !own.datasets.is_empty() {
        return Ok(vec![own]);
    }
    let mut subs: Vec<String> = g.member_names().map_err(err)?.into_iter().filter(|m| g.group(m).is_ok()).collect();
    subs.sort_by_key(|m| (m.parse::<u64>().unwrap_or(u64::MAX), m.clone()));
    subs.into_iter().map(|m| one(&g.group(&m).map_err(err)?, format!("{name}/{m}")).map_err(err)).collect()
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
            if !prefix.is_empty() && name == TIME {
                continue; // the link to /series/t
            }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A results file with one series, a deposit gauge's two profiles, a
    /// steady profile and a reference curve for `u_max`.
    fn sample_file(dir: &Path) -> PathBuf {
        let path = dir.join("results.h5");
        let mut sink = Hdf5Sink::create(&path).unwrap();
        sink.begin(&[Column::real("t", "s", "time"), Column::real("u_max", "m/s", "largest speed")], &[]).unwrap();
        sink.sample(&[0.0, 1.0]).unwrap();
        for k in [1, 0, 10] {
            let attrs = [
                ("time".to_string(), AttrValue::Real(2.0 + k as f64)),
                ("after_arrival".to_string(), AttrValue::Real(0.5 * k as f64)),
                ("origin".to_string(), AttrValue::Reals(vec![1.0, 2.0])),
            ];
            sink.profile(
                &format!("deposit/{k}"),
                &attrs,
                &[("X".into(), "m", vec![0.0, 1.0]), ("Z".into(), "m", vec![k as f64, f64::NAN])],
            )
            .unwrap();
        }
        sink.profile(
            "steady",
            &[("depth".to_string(), AttrValue::Real(0.1))],
            &[("z".into(), "m", vec![0.01]), ("u".into(), "m/s", vec![0.5]), ("c".into(), "1", vec![0.3])],
        )
        .unwrap();
        let g = sink.file().create_group("reference").unwrap().create_group("u_max").unwrap();
        g.new_dataset_builder().with_data(&[0.0, 1.0]).create("t").unwrap();
        g.new_dataset_builder().with_data(&[2.0, 3.0]).create("y").unwrap();
        write_attr(&g, "source", &AttrValue::Text("Shige-eda & Akiyama (2003)".into())).unwrap();
        drop(sink);
        path
    }

    #[test]
    fn units_reference_and_profiles_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = sample_file(dir.path());
        assert_eq!(read_series_units(&path, "u_max").unwrap(), "m/s");
        assert!(read_series_units(&path, "nope").is_err());
        assert_eq!(
            read_reference(&path, "u_max"),
            Some(("Shige-eda & Akiyama (2003)".to_string(), vec![0.0, 1.0], vec![2.0, 3.0]))
        );
        assert_eq!(read_reference(&path, "t"), None);

        let deposit = read_profiles(&path, "deposit").unwrap();
        assert_eq!(
            deposit.iter().map(|p| p.name.as_str()).collect::<Vec<_>>(),
            ["deposit/0", "deposit/1", "deposit/10"]
        );
        assert_eq!(deposit[1].real("after_arrival"), Some(0.5));
        assert_eq!(deposit[1].dataset("X"), Some(&[0.0, 1.0][..]));
        assert!(deposit[1].attributes.iter().any(|a| a == &("origin".to_string(), AttrValue::Reals(vec![1.0, 2.0]))));
        let steady = read_profiles(&path, "steady").unwrap();
        assert_eq!(steady.len(), 1);
        assert_eq!(steady[0].dataset("u"), Some(&[0.5][..]));
        assert!(read_profiles(&path, "none").unwrap().is_empty());
    }
}
