//! `mpsdf series FILE|CASE_ID NAME` prints one series against t;
//! `mpsdf export FILE|CASE_ID --csv|--json` writes every series (and the
//! `/run` outcome with --json) for spreadsheets, pandas or scripts.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

use crate::output::hdf5::{read_series, run_attributes, series_names};
use crate::output::AttrValue;

/// A results file given directly or as a case id (unique prefix) in the queue database.
#[derive(Args, Debug, Clone)]
pub struct Target {
    /// A results.h5 file, or a case id (unique prefix) in the queue database.
    pub file: PathBuf,
    /// Queue database for case ids (default: $MPSDF_DB, else ./mpsdf.db).
    #[arg(long, env = "MPSDF_DB")]
    pub db: Option<PathBuf>,
}

impl Target {
    /// This target, then each of `others` looked up in the same database.
    pub fn with_others(&self, others: &[PathBuf]) -> Vec<Target> {
        let mut all = vec![self.clone()];
        all.extend(others.iter().map(|f| Target { file: f.clone(), db: self.db.clone() }));
        all
    }

    /// The results file; for a case id, looked up in the database (and said on stderr).
    pub fn resolve(&self) -> anyhow::Result<PathBuf> {
        if self.file.is_file() {
            return Ok(self.file.clone());
        }
        let db = self.db.clone().unwrap_or_else(|| PathBuf::from(crate::queue::DEFAULT_DB));
        let id = self.file.display().to_string();
        let looks_like_id = !id.is_empty() && id.chars().all(|c| c.is_ascii_hexdigit());
        if !(looks_like_id && db.is_file()) {
            return Err(super::invalid(format!(
                "no results file at {} (and not a case id in {})",
                self.file.display(),
                db.display()
            )));
        }
        let queue = crate::queue::Queue::open_read_only(&db).map_err(|e| super::invalid(e.to_string()))?;
        let case = queue.resolve(&id).map_err(|e| super::invalid(e.to_string()))?;
        let path = case.results_path();
        if !path.is_file() {
            return Err(super::invalid(format!(
                "case {} ({}) has no results yet: {}",
                case.case_id,
                case.state,
                path.display()
            )));
        }
        eprintln!("case {} ({}): {}", case.case_id, case.label, path.display());
        Ok(path)
    }
}

#[derive(Args, Debug)]
pub struct SeriesArgs {
    #[command(flatten)]
    target: Target,
    /// Series name, e.g. u_max, downstream/c_t, budget/closure (`mpsdf plot FILE` lists them).
    name: String,
    /// Print {"t": [...], NAME: [...]} (NaN as null).
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    #[command(flatten)]
    target: Target,
    /// Comma-separated values: a header row of series names (t first), one row per sample.
    #[arg(long, conflicts_with = "json", required_unless_present = "json")]
    csv: bool,
    /// One JSON object: {"file", "run": {...}, "metrics": {...}, "series": {name: [...]}} (NaN as null).
    #[arg(long)]
    json: bool,
    /// With --csv: the `/metrics` figures as `name,value` rows instead of the series.
    #[arg(long, requires = "csv")]
    metrics: bool,
    /// Write here instead of standard output.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Shortest text that reads back to the same f64, in exponent form when very
/// small or large; NaN as `NaN`, infinities as `inf` / `-inf`.
pub fn number(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v == 0.0 || (1e-4..1e15).contains(&v.abs()) || v.is_infinite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// A closed pipe (`| head`) ends the output quietly.
fn quiet_pipe(r: std::io::Result<()>) -> anyhow::Result<()> {
    match r {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

fn json_number(v: f64) -> serde_json::Value {
    serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, serde_json::Value::Number)
}

fn read_all(path: &std::path::Path) -> anyhow::Result<Vec<(String, Vec<f64>)>> {
    let mut names = series_names(path)?;
    // t first, the rest in the file's (alphabetical) order.
    names.retain(|n| n != "t");
    names.insert(0, "t".into());
    names.into_iter().map(|n| Ok((n.clone(), read_series(path, &n)?))).collect()
}

pub fn series(a: SeriesArgs) -> anyhow::Result<u8> {
    let path = a.target.resolve()?;
    let t = read_series(&path, "t")?;
    let y = read_series(&path, &a.name).map_err(|e| super::invalid(format!("series {:?}: {e}", a.name)))?;
    if a.json {
        let v = serde_json::json!({ "t": t.iter().map(|&x| json_number(x)).collect::<Vec<_>>(), a.name.clone(): y.iter().map(|&x| json_number(x)).collect::<Vec<_>>() });
        println!("{v}");
        return Ok(0);
    }
    let mut text = format!("t\t{}\n", a.name);
    for (x, v) in t.iter().zip(&y) {
        text += &format!("{}\t{}\n", number(*x), number(*v));
    }
    quiet_pipe(std::io::stdout().lock().write_all(text.as_bytes()))?;
    Ok(0)
}

pub fn export(a: ExportArgs) -> anyhow::Result<u8> {
    let path = a.target.resolve()?;
    let all = read_all(&path)?;
    let attrs_json = |attrs: Vec<(String, AttrValue)>| -> serde_json::Map<String, serde_json::Value> {
        attrs
            .into_iter()
            .map(|(k, v)| {
                let v = match v {
                    AttrValue::Real(x) => json_number(x),
                    AttrValue::Int(i) => serde_json::Value::from(i),
                    AttrValue::Text(s) => serde_json::Value::from(s),
                    AttrValue::Reals(xs) => xs.into_iter().map(json_number).collect(),
                };
                (k, v)
            })
            .collect()
    };
    let metrics = crate::output::results::read_metrics(&path).unwrap_or_default();
    let text = if a.json {
        let run = attrs_json(run_attributes(&path).unwrap_or_default());
        let metrics = attrs_json(metrics);
        let series: serde_json::Map<String, serde_json::Value> =
            all.iter().map(|(n, v)| (n.clone(), v.iter().map(|&x| json_number(x)).collect())).collect();
        serde_json::json!({ "file": path.display().to_string(), "run": run, "metrics": metrics, "series": series })
            .to_string()
            + "\n"
    } else if a.metrics {
        let quote = super::table::csv_field;
        let mut s = String::from("name,value\n");
        for (k, v) in metrics {
            let v = match v {
                AttrValue::Real(x) => number(x),
                AttrValue::Int(i) => i.to_string(),
                AttrValue::Text(t) => quote(&t),
                AttrValue::Reals(xs) => quote(&xs.iter().map(|x| number(*x)).collect::<Vec<_>>().join(" ")),
            };
            s += &format!("{},{v}\n", quote(&k));
        }
        s
    } else {
        let rows = all.iter().map(|c| c.1.len()).min().unwrap_or(0);
        let mut s = all.iter().map(|c| c.0.as_str()).collect::<Vec<_>>().join(",") + "\n";
        for k in 0..rows {
            s += &all.iter().map(|c| number(c.1[k])).collect::<Vec<_>>().join(",");
            s.push('\n');
        }
        s
    };
    match &a.out {
        Some(p) => std::fs::write(p, text).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", p.display()))?,
        None => quiet_pipe(std::io::stdout().lock().write_all(text.as_bytes()))?,
    }
    Ok(0)
}
