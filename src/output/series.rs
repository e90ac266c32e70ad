//! Series columns and the sink interface the engine writes to.

use super::OutputError;
use crate::sim::particles::Particles;

/// One 1-D series dataset under `/series`.
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    pub name: String,
    /// Unit string written as the `units` attribute ("1" for dimensionless).
    pub units: &'static str,
    pub long_name: String,
    /// Stored as 64-bit integers (counts) rather than floats.
    pub integer: bool,
}

impl Column {
    pub fn real(name: &str, units: &'static str, long_name: &str) -> Self {
        Column { name: name.into(), units, long_name: long_name.into(), integer: false }
    }

    pub fn count(name: &str, long_name: &str) -> Self {
        Column { name: name.into(), units: "1", long_name: long_name.into(), integer: true }
    }
}

/// A profile as the engine hands it over: name, attributes, datasets.
pub type NamedProfile = (String, Vec<(String, AttrValue)>, Vec<ProfileColumn>);

/// An attribute value in `/case` or `/run`.
#[derive(Clone, Debug, PartialEq)]
pub enum AttrValue {
    Real(f64),
    Int(i64),
    Text(String),
    Reals(Vec<f64>),
}

impl AttrValue {
    /// Converts a resolved TOML parameter: numbers stay numbers, flat numeric
    /// arrays become arrays, anything else its TOML text.
    pub fn from_toml(v: &toml::Value) -> AttrValue {
        match v {
            toml::Value::Float(f) => AttrValue::Real(*f),
            toml::Value::Integer(i) => AttrValue::Int(*i),
            toml::Value::String(s) => AttrValue::Text(s.clone()),
            toml::Value::Boolean(b) => AttrValue::Text(b.to_string()),
            toml::Value::Array(a) if !a.is_empty() && a.iter().all(|x| x.is_float() || x.is_integer()) => {
                AttrValue::Reals(
                    a.iter().map(|x| x.as_float().unwrap_or_else(|| x.as_integer().unwrap_or(0) as f64)).collect(),
                )
            }
            other => AttrValue::Text(other.to_string()),
        }
    }
}

/// One dataset of a profile: name, units, values.
pub type ProfileColumn = (String, &'static str, Vec<f64>);

/// Where a run's output goes. Every call may fail with an I/O error; the
/// engine stops the run and reports it.
pub trait Sink {
    /// Called once before the first sample.
    fn begin(&mut self, columns: &[Column], case: &[(String, AttrValue)]) -> Result<(), OutputError>;
    /// One value per column, in column order.
    fn sample(&mut self, values: &[f64]) -> Result<(), OutputError>;
    /// A named profile (group `/profiles/<name>`): attributes and 1-D datasets
    /// (name, units, values). Called before `finish`.
    fn profile(&mut self, name: &str, attrs: &[(String, AttrValue)], data: &[ProfileColumn])
        -> Result<(), OutputError>;
    /// Called once at the end (also after a divergence): run metadata and the last particle state.
    fn finish(&mut self, run: &[(String, AttrValue)], particles: &Particles) -> Result<(), OutputError>;
    /// Called once per run before any frame: `None` on a fresh start (drop
    /// every frame an earlier run left), `Some(step)` on a resume from the
    /// checkpoint of that step (keep the frames up to it; later ones were
    /// written after the checkpoint and come again).
    fn keep_frames(&mut self, upto_step: Option<u64>) -> Result<(), OutputError>;
    /// One particle frame (`solver.snapshot_interval`), in time order.
    fn frame(&mut self, time: f64, step: u64, particles: &Particles) -> Result<(), OutputError>;
}

/// Keeps everything in memory (tests, benchmarks, validation).
#[derive(Clone, Debug, Default)]
pub struct MemorySink {
    pub columns: Vec<Column>,
    pub case: Vec<(String, AttrValue)>,
    pub rows: Vec<Vec<f64>>,
    pub run: Vec<(String, AttrValue)>,
    pub last: Option<Particles>,
    /// (name, attributes, datasets) of each profile.
    pub profiles: Vec<NamedProfile>,
    /// (time, step, particles) of each frame.
    pub frames: Vec<(f64, u64, Particles)>,
}

impl MemorySink {
    /// The values of one column, in sample order.
    pub fn series(&self, name: &str) -> Option<Vec<f64>> {
        let k = self.columns.iter().position(|c| c.name == name)?;
        Some(self.rows.iter().map(|r| r[k]).collect())
    }
}

impl Sink for MemorySink {
    fn begin(&mut self, columns: &[Column], case: &[(String, AttrValue)]) -> Result<(), OutputError> {
        self.columns = columns.to_vec();
        self.case = case.to_vec();
        Ok(())
    }

    fn sample(&mut self, values: &[f64]) -> Result<(), OutputError> {
        self.rows.push(values.to_vec());
        Ok(())
    }

    fn profile(
        &mut self,
        name: &str,
        attrs: &[(String, AttrValue)],
        data: &[ProfileColumn],
    ) -> Result<(), OutputError> {
        self.profiles.push((name.to_string(), attrs.to_vec(), data.to_vec()));
        Ok(())
    }

    fn finish(&mut self, run: &[(String, AttrValue)], particles: &Particles) -> Result<(), OutputError> {
        self.run = run.to_vec();
        self.last = Some(particles.clone());
        Ok(())
    }

    fn keep_frames(&mut self, upto_step: Option<u64>) -> Result<(), OutputError> {
        match upto_step {
            None => self.frames.clear(),
            Some(s) => self.frames.retain(|f| f.1 <= s),
        }
        Ok(())
    }

    fn frame(&mut self, time: f64, step: u64, particles: &Particles) -> Result<(), OutputError> {
        self.frames.push((time, step, particles.clone()));
        Ok(())
    }
}
