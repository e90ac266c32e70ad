//! Scenes: what is simulated. A scene file (TOML, SI units) is parsed and
//! validated ([`load`]), then turned into solver parameters and the initial
//! particles ([`build`]). Nothing here steps time.

pub mod build;
pub mod config;
pub mod load;
pub mod one_d;
pub mod validate;

use std::path::Path;

pub use config::SceneFile;
pub use load::SceneError;

use crate::sim::neighbors::SearchMethod;
use crate::sim::Simulation;

/// A scene ready to run: its resolved configuration, its source text, and
/// the overrides that were applied.
#[derive(Clone, Debug)]
pub struct Case {
    pub file: SceneFile,
    /// The scene file as read (stored in the results for provenance).
    pub source_text: String,
    pub source_path: String,
    pub overrides: Vec<(String, String)>,
}

impl Case {
    pub fn load(path: &Path, overrides: &[(String, String)]) -> Result<Case, SceneError> {
        let (file, text) = load::load(path, overrides)?;
        Ok(Case { file, source_text: text, source_path: path.display().to_string(), overrides: overrides.to_vec() })
    }

    pub fn from_text(text: &str, name: &str, overrides: &[(String, String)]) -> Result<Case, SceneError> {
        let file = load::parse(text, name, overrides)?;
        Ok(Case { file, source_text: text.to_string(), source_path: name.to_string(), overrides: overrides.to_vec() })
    }

    /// The initial simulation.
    pub fn simulation(&self, search: SearchMethod) -> Simulation {
        Simulation::new(
            build::solver_params(&self.file, search),
            build::walls(&self.file),
            build::particles(&self.file),
        )
    }

    /// Refuses the scene when its particles would not fit in this machine's
    /// memory (estimated before allocating); `force` skips the check.
    pub fn check_size(&self, force: bool) -> Result<(), SceneError> {
        if force {
            return Ok(());
        }
        validate::size(&self.file, machine_memory())
            .map(|_| ())
            .map_err(|(field, message)| load::invalid(&self.source_path, &self.overrides, field, message))
    }

    /// Every resolved parameter as (dotted path, value), defaults included, sorted.
    pub fn flat_parameters(&self) -> Vec<(String, toml::Value)> {
        let mut out = Vec::new();
        if let Ok(v) = toml::Value::try_from(&self.file) {
            flatten("", &v, &mut out);
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }
}

/// Physical memory (B): `MemTotal` of /proc/meminfo, unbounded where there
/// is none. Read once per process (a sweep checks every case).
fn machine_memory() -> f64 {
    static MEMORY: std::sync::OnceLock<f64> = std::sync::OnceLock::new();
    *MEMORY.get_or_init(|| {
        let total = std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
            let line = m.lines().find(|l| l.starts_with("MemTotal:"))?.to_string();
            line.split_whitespace().nth(1)?.parse::<f64>().ok()
        });
        total.map_or(f64::INFINITY, |kib| kib * 1024.0)
    })
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(&key, v, out);
            }
        }
        _ => out.push((prefix.to_string(), v.clone())),
    }
}
