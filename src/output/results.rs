//! A finished run's results as plain data (series, `/run`, profiles), read
//! from `results.h5` or taken from a [`MemorySink`], and the groups written
//! after the run: `/metrics` (figures of merit and the verdict) and
//! `/reference/<series>` (the reference curve each error was taken against).

use std::collections::BTreeMap;
use std::path::Path;

use hdf5::File;

use super::hdf5::{array, attributes_of, group_at, read_profiles, series_names, write_attr, StoredProfile};
use super::{AttrValue, MemorySink, OutputError};

/// What a run left, as plain data.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Results {
    /// Every series by name (`t`, `front_x`, `downstream/q`, …).
    pub series: BTreeMap<String, Vec<f64>>,
    /// `/run` attributes (empty for an unfinished run).
    pub run: Vec<(String, AttrValue)>,
    /// Profiles by path under `/profiles` (`steady`, `deposit/0`, …).
    pub profiles: BTreeMap<String, StoredProfile>,
    /// Particles of each kind in the final state (mobile, wall, dummy, static).
    pub final_kinds: [usize; 4],
}

/// A reference curve a series was compared with.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceCurve {
    /// The compared quantity (a series name, or `profile/u` for a profile).
    pub series: String,
    /// Where the curve comes from ("Martin & Moyce (1952)", "case 1a2b3c4d").
    pub source: String,
    /// Abscissa name and unit: ("t", "s") for series, ("z", "m") for profiles.
    pub abscissa: (&'static str, &'static str),
    pub units: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
}

impl Results {
    pub fn series(&self, name: &str) -> Option<&[f64]> {
        self.series.get(name).map(Vec::as_slice)
    }

    pub fn run_attr(&self, key: &str) -> Option<&AttrValue> {
        self.run.iter().find(|a| a.0 == key).map(|a| &a.1)
    }

    pub fn run_real(&self, key: &str) -> Option<f64> {
        match self.run_attr(key)? {
            AttrValue::Real(v) => Some(*v),
            AttrValue::Int(v) => Some(*v as f64),
            _ => None,
        }
    }

    pub fn run_text(&self, key: &str) -> Option<&str> {
        match self.run_attr(key)? {
            AttrValue::Text(s) => Some(s),
            _ => None,
        }
    }

    /// The same data from an in-memory run.
    pub fn from_memory(sink: &MemorySink) -> Results {
        let series = sink
            .columns
            .iter()
            .enumerate()
            .map(|(k, c)| (c.name.clone(), sink.rows.iter().map(|r| r[k]).collect()))
            .collect();
        let profiles = sink
            .profiles
            .iter()
            .map(|(name, attrs, data)| {
                (
                    name.clone(),
                    StoredProfile {
                        name: name.clone(),
                        attributes: attrs.clone(),
                        datasets: data.iter().map(|(k, _, v)| (k.clone(), v.clone())).collect(),
                    },
                )
            })
            .collect();
        let mut final_kinds = [0; 4];
        for k in sink.last.iter().flat_map(|p| &p.kind) {
            final_kinds[k.code() as usize] += 1;
        }
        Results { series, run: sink.run.clone(), profiles, final_kinds }
    }

    /// Reads a results file.
    pub fn read(path: &Path) -> Result<Results, OutputError> {
        let err = |cause| OutputError::Read { path: path.to_path_buf(), cause };
        let mut series = BTreeMap::new();
        for name in series_names(path)? {
            series.insert(name.clone(), super::hdf5::read_series(path, &name)?);
        }
        let file = File::open(path).map_err(err)?;
        let run = match file.group("run") {
            Ok(g) => attributes_of(&g).map_err(err)?,
            Err(_) => Vec::new(),
        };
        let mut profiles = BTreeMap::new();
        let tops = file.group("profiles").and_then(|g| g.member_names()).unwrap_or_default();
        for top in tops {
            for p in read_profiles(path, &top)? {
                profiles.insert(p.name.clone(), p);
            }
        }
        let mut final_kinds = [0; 4];
        if let Ok(ds) = file.dataset("particles/final/kind") {
            for k in ds.read_raw::<u8>().map_err(err)? {
                if let Some(slot) = final_kinds.get_mut(k as usize) {
                    *slot += 1;
                }
            }
        }
        Ok(Results { series, run, profiles, final_kinds })
    }
}

/// Replaces `/metrics` (attributes) and `/reference` (one group per curve:
/// datasets `t` or `z`, and `y`; attributes `source`, `units`) in a
/// finished results file. Written after the run, so rewriting them never
/// touches what the run computed.
pub fn write_metrics(
    path: &Path,
    metrics: &[(String, AttrValue)],
    references: &[ReferenceCurve],
) -> Result<(), OutputError> {
    let err = |cause| OutputError::Hdf5 { path: path.to_path_buf(), cause };
    let file = File::append(path).map_err(err)?;
    for name in ["metrics", "reference"] {
        if file.link_exists(name) {
            file.unlink(name).map_err(err)?;
        }
    }
    let m = file.create_group("metrics").map_err(err)?;
    for (k, v) in metrics {
        write_attr(&m, k, v).map_err(err)?;
    }
    for r in references {
        let g = group_at(&file, &format!("reference/{}", r.series)).map_err(err)?;
        write_attr(&g, "source", &AttrValue::Text(r.source.clone())).map_err(err)?;
        write_attr(&g, "units", &AttrValue::Text(r.units.clone())).map_err(err)?;
        array(&g, r.abscissa.0, r.abscissa.1, &r.x).map_err(err)?;
        array(&g, "y", &r.units, &r.y).map_err(err)?;
    }
    file.flush().map_err(err)?;
    Ok(())
}

/// Adds (or replaces) attributes of `/metrics`, leaving the others.
pub fn add_metrics(path: &Path, metrics: &[(String, AttrValue)]) -> Result<(), OutputError> {
    let err = |cause| OutputError::Hdf5 { path: path.to_path_buf(), cause };
    let file = File::append(path).map_err(err)?;
    let m = group_at(&file, "metrics").map_err(err)?;
    for (k, v) in metrics {
        if m.attr(k).is_ok() {
            m.delete_attr(k).map_err(err)?;
        }
        write_attr(&m, k, v).map_err(err)?;
    }
    file.flush().map_err(err)?;
    Ok(())
}

/// The `/metrics` attributes of a results file (empty if it has none).
pub fn read_metrics(path: &Path) -> Result<Vec<(String, AttrValue)>, OutputError> {
    let err = |cause| OutputError::Read { path: path.to_path_buf(), cause };
    let file = File::open(path).map_err(err)?;
    match file.group("metrics") {
        Ok(g) => attributes_of(&g).map_err(err),
        Err(_) => Ok(Vec::new()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_and_references_round_trip_and_are_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.h5");
        File::create(&path).unwrap();
        let curve = ReferenceCurve {
            series: "front_x".into(),
            source: "data".into(),
            abscissa: ("t", "s"),
            units: "m".into(),
            x: vec![0.0, 1.0],
            y: vec![2.0, 3.0],
        };
        write_metrics(
            &path,
            &[("a".into(), AttrValue::Real(1.5)), ("verdict".into(), AttrValue::Text("done".into()))],
            std::slice::from_ref(&curve),
        )
        .unwrap();
        write_metrics(&path, &[("a".into(), AttrValue::Real(2.5))], &[curve]).unwrap();
        assert_eq!(read_metrics(&path).unwrap(), vec![("a".to_string(), AttrValue::Real(2.5))]);
        add_metrics(&path, &[("a".into(), AttrValue::Real(3.5)), ("b".into(), AttrValue::Int(1))]).unwrap();
        assert_eq!(
            read_metrics(&path).unwrap(),
            vec![("a".to_string(), AttrValue::Real(3.5)), ("b".to_string(), AttrValue::Int(1))]
        );
        let f = File::open(&path).unwrap();
        assert_eq!(f.dataset("reference/front_x/y").unwrap().read_raw::<f64>().unwrap(), vec![2.0, 3.0]);
        assert_eq!(f.dataset("reference/front_x/t").unwrap().read_raw::<f64>().unwrap(), vec![0.0, 1.0]);
    }
}
