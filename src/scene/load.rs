//! Reading a scene file: TOML text → [`SceneFile`], with `--set` overrides
//! by dotted path and validation that names the offending field.

use std::path::{Path, PathBuf};

use super::config::SceneFile;

/// Why a scene could not be loaded. Each message is one line that names the
/// file and the field.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("cannot read scene file {}: {cause}", path.display())]
    Io { path: PathBuf, cause: std::io::Error },
    #[error("{file}:{line}:{column}: {message}")]
    Syntax { file: String, line: usize, column: usize, message: String },
    #[error("{file}{}: field `{field}`: {message}", location(*line, *column))]
    Field { file: String, field: String, line: usize, column: usize, message: String },
    #[error("--set {key}: {message}")]
    Override { key: String, message: String },
    #[error("{file}: field `{field}`: {message}")]
    Invalid { file: String, field: String, message: String },
}

fn location(line: usize, column: usize) -> String {
    if line == 0 {
        String::new()
    } else {
        format!(":{line}:{column}")
    }
}

/// 1-based line and column of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Reads and validates a scene file, then applies `overrides` (dotted path, value).
pub fn load(path: &Path, overrides: &[(String, String)]) -> Result<(SceneFile, String), SceneError> {
    let text = std::fs::read_to_string(path).map_err(|cause| SceneError::Io { path: path.to_path_buf(), cause })?;
    let scene = parse(&text, &path.display().to_string(), overrides)?;
    Ok((scene, text))
}

/// Parses scene text; `file` names it in error messages.
pub fn parse(text: &str, file: &str, overrides: &[(String, String)]) -> Result<SceneFile, SceneError> {
    let de = toml::de::Deserializer::parse(text).map_err(|e| syntax(text, file, &e))?;
    let scene: SceneFile = serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        let (line, column) = inner.span().map_or((0, 0), |s| line_column(text, s.start));
        SceneError::Field { file: file.to_string(), field, line, column, message: one_line(inner.message()) }
    })?;
    let scene = if overrides.is_empty() {
        scene
    } else {
        let mut value = toml::Value::try_from(&scene)
            .map_err(|e| SceneError::Override { key: String::new(), message: e.to_string() })?;
        for (key, raw) in overrides {
            set_path(&mut value, key, parse_value(raw))
                .map_err(|message| SceneError::Override { key: key.clone(), message })?;
        }
        serde_path_to_error::deserialize(value).map_err(|e| {
            let field = e.path().to_string();
            SceneError::Override {
                key: blame(overrides, &field),
                message: format!("{file}: field `{field}`: {}", one_line(e.into_inner().message())),
            }
        })?
    };
    super::validate::validate(&scene).map_err(|(field, message)| invalid(file, overrides, field, message))?;
    Ok(scene)
}

/// An invalid field, blamed on the `--set` that gave it when one did.
pub(crate) fn invalid(file: &str, overrides: &[(String, String)], field: String, message: String) -> SceneError {
    if overrides.iter().any(|(k, _)| k == &field || field.starts_with(&format!("{k}."))) {
        SceneError::Override { key: blame(overrides, &field), message: format!("{file}: field `{field}`: {message}") }
    } else {
        SceneError::Invalid { file: file.to_string(), field, message }
    }
}

/// The `--set` keys that touch `field` (all of them if none does).
fn blame(overrides: &[(String, String)], field: &str) -> String {
    let touching: Vec<&str> = overrides
        .iter()
        .map(|(k, _)| k.as_str())
        .filter(|k| {
            *k == field
                || field.starts_with(&format!("{k}."))
                || k.starts_with(&format!("{field}."))
                || field.is_empty()
                || *field == **k
        })
        .collect();
    if touching.is_empty() {
        overrides.iter().map(|(k, _)| k.as_str()).collect::<Vec<_>>().join(", ")
    } else {
        touching.join(", ")
    }
}

fn syntax(text: &str, file: &str, e: &toml::de::Error) -> SceneError {
    let (line, column) = e.span().map_or((0, 0), |s| line_column(text, s.start));
    SceneError::Syntax { file: file.to_string(), line, column, message: one_line(e.message()) }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// A `--set` value: any TOML value (`0.05`, `true`, `[1, 2]`, `"text"`), or
/// else the raw text as a string.
pub fn parse_value(raw: &str) -> toml::Value {
    toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()))
}

/// Sets `value` at a dotted path (`solver.courant`, `scene.walls.0.points`),
/// creating missing tables. Integer segments index arrays.
pub fn set_path(root: &mut toml::Value, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("empty segment in dotted path".into());
    }
    let mut node = root;
    for (k, part) in parts.iter().enumerate() {
        let last = k + 1 == parts.len();
        node = match node {
            toml::Value::Table(t) => {
                if last {
                    // An integer where the file has a float (or the reverse) is what the user meant.
                    let value = match (t.get(*part), value) {
                        (Some(toml::Value::Float(_)), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                        (_, v) => v,
                    };
                    t.insert(part.to_string(), value);
                    return Ok(());
                }
                t.entry(part.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let index: usize = part.parse().map_err(|_| format!("`{part}` is not an array index"))?;
                let len = a.len();
                let slot = a.get_mut(index).ok_or_else(|| format!("index {index} out of range (length {len})"))?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => return Err(format!("`{}` is not a table", parts[..k].join("."))),
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_path_creates_tables_and_indexes_arrays() {
        let mut v: toml::Value = toml::from_str("[a]\nx = 1.5\nlist = [[1, 2], [3, 4]]").unwrap();
        set_path(&mut v, "a.x", parse_value("2")).unwrap();
        set_path(&mut v, "a.list.1.0", parse_value("9")).unwrap();
        set_path(&mut v, "b.c", parse_value("\"s\"")).unwrap();
        assert_eq!(v["a"]["x"], toml::Value::Float(2.0));
        assert_eq!(v["a"]["list"][1][0], toml::Value::Integer(9));
        assert_eq!(v["b"]["c"], toml::Value::String("s".into()));
        assert!(set_path(&mut v, "a.x.y", parse_value("1")).is_err());
        assert!(set_path(&mut v, "a.list.7", parse_value("1")).is_err());
        assert_eq!(parse_value("cells"), toml::Value::String("cells".into()));
    }

    #[test]
    fn line_column_counts_from_one() {
        assert_eq!(line_column("ab\ncd", 0), (1, 1));
        assert_eq!(line_column("ab\ncd", 4), (2, 2));
    }

    #[test]
    fn debris_settings_are_validated_by_field() {
        let text = include_str!("../../campaigns/uniform-flow-rigid-18.toml");
        let err = |sets: &[(&str, &str)]| {
            let o: Vec<(String, String)> = sets.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
            parse(text, "uf.toml", &o).unwrap_err().to_string()
        };
        let e = err(&[("scene.physics.transfer", "true"), ("solver.relaxation_k", "1.5")]);
        assert!(e.contains("solver.relaxation_k") && e.contains("at least 2"), "{e}");
        let e = err(&[("scene.fluid.0.concentration", "0.7")]);
        assert!(e.contains("scene.fluid.0.concentration"), "{e}");
        let e = err(&[("scene.slope_deg", "95")]);
        assert!(e.contains("scene.slope_deg"), "{e}");
        let e = err(&[("scene.domain.max", "[0.101, 0.1]")]);
        assert!(e.contains("scene.periodic") && e.contains("multiples"), "{e}");
        assert!(
            parse(text, "uf.toml", &[("solver.relaxation_k".into(), "1.5".into())]).is_ok(),
            "K is only checked with transfer on"
        );
    }

    #[test]
    fn inflow_and_gauge_settings_are_validated_by_field() {
        let text = include_str!("../../campaigns/takahama-2002-deposition.toml");
        let err = |sets: &[(&str, &str)]| {
            let o: Vec<(String, String)> = sets.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
            parse(text, "tk.toml", &o).unwrap_err().to_string()
        };
        let e = err(&[("scene.inflow.hydrograph", "[[0.0, 0.01], [1.0, 0.02]]")]);
        assert!(e.contains("scene.inflow") && e.contains("exactly one"), "{e}");
        let e = err(&[("scene.inflow.concentration", "0.7")]);
        assert!(e.contains("scene.inflow.concentration"), "{e}");
        let e = err(&[("scene.inflow.columns", "0")]);
        assert!(e.contains("scene.inflow.columns"), "{e}");
        let e = err(&[("scene.inflow.start", "[5.0, 0.0]")]);
        assert!(e.contains("scene.inflow.start"), "{e}");
        let e = err(&[("scene.gauges.window.1.name", "downstream")]);
        assert!(e.contains("scene.gauges.window.1.name") && e.contains("taken"), "{e}");
        let e = err(&[("scene.gauges.window.1.name", "a/b")]);
        assert!(e.contains("scene.gauges.window.1.name"), "{e}");
        let e = err(&[("scene.gauges.deposit.0.x_range", "[0.5, 0.1]")]);
        assert!(e.contains("scene.gauges.deposit.0.x_range"), "{e}");
        let e = err(&[("scene.gauges.deposit.0.times", "[1.0, -2.0]")]);
        assert!(e.contains("scene.gauges.deposit.0.times.1"), "{e}");
    }

    #[test]
    fn snapshot_interval_must_be_positive_and_finite() {
        let text = include_str!("../../campaigns/dam-break.toml");
        let parsed = |v: &str| parse(text, "db.toml", &[("solver.snapshot_interval".into(), v.into())]);
        for bad in ["0", "-0.1", "inf", "nan"] {
            let e = parsed(bad).unwrap_err().to_string();
            assert!(e.contains("solver.snapshot_interval") && e.contains("positive"), "{bad}: {e}");
        }
        assert_eq!(parsed("0.05").unwrap().solver.snapshot_interval, Some(0.05));
        assert_eq!(parse(text, "db.toml", &[]).unwrap().solver.snapshot_interval, None, "off by default");
    }
}
