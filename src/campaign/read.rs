//! Manifest text → [`RawManifest`]: the manifest's structure checked and its
//! free tables flattened to dotted paths, every value with the byte span it
//! was written at.
//!
//! The TOML is walked from `toml::de::DeTable` rather than deserialized into
//! structs because `base`, `[[sweep]]` and `[[case]]` have free keys whose
//! lines must survive until a case fails to resolve, possibly much later.
//! Maps iterate in key order, so every table is re-sorted by span: "in the
//! order written" is then true whatever features the `toml` crate is built
//! with.

use std::ops::Range;

use serde::Deserialize;
use toml::de::{DeTable, DeValue, ValueDeserializer};
use toml::Spanned;

use super::format::{CampaignTable, TOP_LEVEL_KEYS};
use super::manifest::ManifestError;
use crate::checkpoint::policy::CheckpointPolicy;

/// Byte range in the manifest text.
pub(crate) type Span = Range<usize>;

/// One dotted scene path with its value(s), as written.
#[derive(Clone, Debug)]
pub(crate) struct Key {
    /// Scene path, e.g. `solver.courant`.
    pub path: String,
    /// Manifest field, e.g. `sweep.0.solver.courant` (for messages).
    pub field: String,
    /// Where the key is written.
    pub span: Span,
}

/// The values of one swept key, each with where it is written.
pub(crate) type Values = Vec<(toml::Value, Span)>;

/// A single value (in `[base]` or a `[[case]]`).
#[derive(Clone, Debug)]
pub(crate) struct Param {
    pub key: Key,
    pub value: toml::Value,
    pub value_span: Span,
}

/// One factor of a sweep's product: a single key, or a zip group of keys
/// varied together. `rows[i][k]` is the value of `keys[k]` in row i.
#[derive(Clone, Debug)]
pub(crate) struct Factor {
    pub keys: Vec<Key>,
    pub rows: Vec<Values>,
}

#[derive(Clone, Debug)]
pub(crate) struct RawSweep {
    pub label: Option<String>,
    pub factors: Vec<Factor>,
    /// The `[[sweep]]` table.
    pub span: Span,
}

#[derive(Clone, Debug)]
pub(crate) struct RawCase {
    pub label: Option<(String, Span)>,
    pub params: Vec<Param>,
    /// The `[[case]]` table.
    pub span: Span,
}

/// A manifest whose structure and types are valid. Scene values are not
/// checked yet: that needs the scene (see `manifest::load`).
#[derive(Clone, Debug)]
pub(crate) struct RawManifest {
    pub campaign: CampaignTable,
    /// Where `campaign.scene` is written (errors about the scene file point here).
    pub scene_span: Span,
    /// Where `[campaign]` is written (the origin of a base-only case).
    pub campaign_span: Span,
    pub checkpoint: CheckpointPolicy,
    pub base: Vec<Param>,
    pub sweeps: Vec<RawSweep>,
    pub cases: Vec<RawCase>,
}

/// Names the manifest in messages and turns spans into lines.
pub(crate) struct Source<'a> {
    pub text: &'a str,
    pub file: String,
}

impl Source<'_> {
    /// 1-based line and column of a byte offset.
    pub fn line_column(&self, offset: usize) -> (usize, usize) {
        let before = self.text.get(..offset.min(self.text.len())).unwrap_or(self.text);
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        (line, column)
    }

    pub fn field_error(&self, field: &str, span: &Span, message: impl Into<String>) -> ManifestError {
        let (line, column) = self.line_column(span.start);
        ManifestError::Field {
            file: self.file.clone(),
            field: field.to_string(),
            line,
            column,
            message: one_line(&message.into()),
        }
    }
}

pub(crate) fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

type Entry<'i> = (&'i Spanned<toml::de::DeString<'i>>, &'i Spanned<DeValue<'i>>);

/// A table's entries in the order written.
fn entries<'i>(t: &'i DeTable<'i>) -> Vec<Entry<'i>> {
    let mut v: Vec<Entry<'i>> = t.iter().collect();
    v.sort_by_key(|(k, _)| k.span().start);
    v
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Parses and checks the manifest's structure.
pub(crate) fn read(src: &Source) -> Result<RawManifest, ManifestError> {
    let root = DeTable::parse(src.text).map_err(|e| {
        let (line, column) = e.span().map_or((1, 1), |s| src.line_column(s.start));
        ManifestError::Syntax { file: src.file.clone(), line, column, message: one_line(e.message()) }
    })?;
    let mut campaign = None;
    let mut checkpoint = CheckpointPolicy::default();
    let mut base = Vec::new();
    let mut sweeps = Vec::new();
    let mut cases = Vec::new();
    for (key, value) in entries(root.get_ref()) {
        match key.get_ref().as_ref() {
            "campaign" => campaign = Some((typed::<CampaignTable>(src, "campaign", value)?, value)),
            "checkpoint" => {
                checkpoint = typed::<CheckpointPolicy>(src, "checkpoint", value)?;
                check_policy(src, value, &checkpoint)?;
            }
            "base" => {
                base = params(src, "base", "", table(src, "base", value)?)?;
                check_unique(src, &base)?;
            }
            "sweep" => {
                for (k, t) in array_of_tables(src, "sweep", value)?.into_iter().enumerate() {
                    sweeps.push(sweep(src, &format!("sweep.{k}"), t)?);
                }
            }
            "case" => {
                for (k, t) in array_of_tables(src, "case", value)?.into_iter().enumerate() {
                    cases.push(case(src, &format!("case.{k}"), t)?);
                }
            }
            other => {
                return Err(src.field_error(
                    other,
                    &key.span(),
                    format!("unknown key; expected one of {}", TOP_LEVEL_KEYS.join(", ")),
                ));
            }
        }
    }
    let Some((campaign, campaign_value)) = campaign else {
        return Err(src.field_error("campaign", &(0..0), "missing table [campaign] (with `name` and `scene`)"));
    };
    let campaign_table = table(src, "campaign", campaign_value)?;
    let name_span = campaign_table.get("name").map_or(campaign_value.span(), |v| v.span());
    check_name(src, &campaign.name, &name_span)?;
    let scene_span = campaign_table.get("scene").map_or(campaign_value.span(), |v| v.span());
    if campaign.scene.trim().is_empty() {
        return Err(src.field_error("campaign.scene", &scene_span, "must name a scene file"));
    }
    Ok(RawManifest { campaign, scene_span, campaign_span: campaign_value.span(), checkpoint, base, sweeps, cases })
}

/// Deserializes a strict table with serde; errors keep their spans.
fn typed<'de, T: Deserialize<'de>>(
    src: &Source,
    prefix: &str,
    value: &Spanned<DeValue<'de>>,
) -> Result<T, ManifestError> {
    serde_path_to_error::deserialize(ValueDeserializer::from(value.clone())).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        // serde names a missing field only in the message: put it in the field too.
        let missing = inner.message().strip_prefix("missing field `").and_then(|m| m.split('`').next());
        let field = match (path.as_str(), missing) {
            (".", Some(m)) => join(prefix, m),
            (".", None) => prefix.to_string(),
            (p, Some(m)) => join(prefix, &join(p, m)),
            (p, None) => join(prefix, p),
        };
        let span = inner.span().unwrap_or(value.span());
        src.field_error(&field, &span, inner.message())
    })
}

/// Longest campaign name (ASCII characters).
pub const MAX_NAME_LEN: usize = 128;

fn check_name(src: &Source, name: &str, span: &Span) -> Result<(), ManifestError> {
    if name.is_empty() {
        return Err(src.field_error("campaign.name", span, "must not be empty"));
    }
    // It names the report directory `report-<name>`, within a file name's 255 bytes.
    if name.len() > MAX_NAME_LEN {
        return Err(src.field_error(
            "campaign.name",
            span,
            format!("is {} characters long; at most {MAX_NAME_LEN} (it becomes a directory name)", name.len()),
        ));
    }
    if let Some(c) = name.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'))) {
        return Err(src.field_error(
            "campaign.name",
            span,
            format!("{c:?} is not allowed: use letters, digits, `_`, `.` and `-` (got {name:?})"),
        ));
    }
    Ok(())
}

/// The ranges the checkpoint writer relies on (`checkpoint::policy` documents them).
fn check_policy(src: &Source, value: &Spanned<DeValue>, p: &CheckpointPolicy) -> Result<(), ManifestError> {
    let at = |key: &str| value.get_ref().as_table().and_then(|t| t.get(key)).map_or(value.span(), |v| v.span());
    if !(p.every_secs.is_finite() && p.every_secs >= 0.0) {
        return Err(src.field_error(
            "checkpoint.every_secs",
            &at("every_secs"),
            format!("must be zero or positive (got {})", p.every_secs),
        ));
    }
    if p.keep < 2 {
        return Err(src.field_error("checkpoint.keep", &at("keep"), format!("must be at least 2 (got {})", p.keep)));
    }
    if !(1..=19).contains(&p.zstd_level) {
        return Err(src.field_error(
            "checkpoint.zstd_level",
            &at("zstd_level"),
            format!("must be in [1, 19] (got {})", p.zstd_level),
        ));
    }
    Ok(())
}

fn table<'a, 'i>(src: &Source, field: &str, value: &'a Spanned<DeValue<'i>>) -> Result<&'a DeTable<'i>, ManifestError> {
    value.get_ref().as_table().ok_or_else(|| {
        src.field_error(field, &value.span(), format!("expected a table, got {}", value.get_ref().type_str()))
    })
}

/// `[[name]]`: an array of tables.
fn array_of_tables<'a, 'i>(
    src: &Source,
    field: &str,
    value: &'a Spanned<DeValue<'i>>,
) -> Result<Vec<(&'a DeTable<'i>, Span)>, ManifestError> {
    let Some(items) = value.get_ref().as_array() else {
        return Err(src.field_error(
            field,
            &value.span(),
            format!("expected an array of tables [[{field}]], got {}", value.get_ref().type_str()),
        ));
    };
    items.iter().enumerate().map(|(k, item)| Ok((table(src, &format!("{field}.{k}"), item)?, item.span()))).collect()
}

/// A TOML value as an owned `toml::Value`.
fn owned(src: &Source, field: &str, value: &Spanned<DeValue>) -> Result<toml::Value, ManifestError> {
    toml::Value::deserialize(ValueDeserializer::from(value.clone()))
        .map_err(|e| src.field_error(field, &value.span(), e.message()))
}

/// Flattens a table of single values to dotted paths: a table nests, anything
/// else (arrays included) is a value. `prefix` is the manifest field of the
/// table, `path` the scene path so far.
fn params(src: &Source, prefix: &str, path: &str, t: &DeTable) -> Result<Vec<Param>, ManifestError> {
    let mut out = Vec::new();
    for (k, v) in entries(t) {
        let path = join(path, k.get_ref());
        match v.get_ref() {
            DeValue::Table(inner) => out.extend(params(src, prefix, &path, inner)?),
            _ => {
                let field = join(prefix, &path);
                let value = owned(src, &field, v)?;
                out.push(Param { key: Key { path, field, span: k.span() }, value, value_span: v.span() });
            }
        }
    }
    // Dotted keys group by table (`solver.a`, `scene.b`, `solver.c`): back to the order written.
    out.sort_by_key(|p| p.key.span.start);
    Ok(out)
}

/// Flattens a table of value lists: a table nests, an array is the list of
/// values of its path, anything else is an error.
fn lists(src: &Source, prefix: &str, path: &str, t: &DeTable) -> Result<Vec<(Key, Values)>, ManifestError> {
    let mut out = Vec::new();
    for (k, v) in entries(t) {
        let path = join(path, k.get_ref());
        let field = join(prefix, &path);
        match v.get_ref() {
            DeValue::Table(inner) => out.extend(lists(src, prefix, &path, inner)?),
            DeValue::Array(items) => {
                if items.is_empty() {
                    return Err(src.field_error(&field, &k.span(), "empty list: a swept key needs at least one value"));
                }
                let values = items.iter().map(|item| Ok((owned(src, &field, item)?, item.span()))).collect::<Result<
                    Vec<_>,
                    ManifestError,
                >>(
                )?;
                out.push((Key { path, field, span: k.span() }, values));
            }
            other => {
                let message = format!("expected an array, the list of values to sweep (got {}); a single value belongs in [base] or a [[case]]", other.type_str());
                return Err(src.field_error(&field, &k.span(), message));
            }
        }
    }
    out.sort_by_key(|(key, _)| key.span.start);
    Ok(out)
}

fn label(src: &Source, field: &str, value: &Spanned<DeValue>) -> Result<String, ManifestError> {
    match value.get_ref().as_str() {
        Some(s) if !s.trim().is_empty() => Ok(s.to_string()),
        Some(_) => Err(src.field_error(field, &value.span(), "must not be empty")),
        None => {
            Err(src.field_error(field, &value.span(), format!("expected a string, got {}", value.get_ref().type_str())))
        }
    }
}

fn sweep(src: &Source, prefix: &str, (t, span): (&DeTable, Span)) -> Result<RawSweep, ManifestError> {
    let mut label_value = None;
    // (position written, factor): the zip group sits where `zip` is written.
    let mut factors: Vec<(usize, Factor)> = Vec::new();
    let mut body = DeTable::new();
    for (k, v) in entries(t) {
        match k.get_ref().as_ref() {
            "label" => label_value = Some(label(src, &join(prefix, "label"), v)?),
            "zip" => {
                let field = join(prefix, "zip");
                let group = lists(src, &field, "", table(src, &field, v)?)?;
                factors.push((k.span().start, zip(src, &field, &k.span(), group)?));
            }
            _ => {
                body.insert(k.clone(), v.clone());
            }
        }
    }
    for (key, values) in lists(src, prefix, "", &body)? {
        let at = key.span.start;
        factors.push((at, Factor { keys: vec![key], rows: values.into_iter().map(|v| vec![v]).collect() }));
    }
    factors.sort_by_key(|(at, _)| *at);
    let factors: Vec<Factor> = factors.into_iter().map(|(_, f)| f).collect();
    if factors.is_empty() {
        return Err(src.field_error(prefix, &span, "a sweep needs at least one key with a list of values"));
    }
    let mut seen: Vec<&Key> = Vec::new();
    for key in factors.iter().flat_map(|f| &f.keys) {
        if let Some(first) = seen.iter().find(|s| s.path == key.path) {
            return Err(src.field_error(
                &key.field,
                &key.span,
                format!("`{}` is already swept as `{}`", key.path, first.field),
            ));
        }
        seen.push(key);
    }
    Ok(RawSweep { label: label_value, factors, span })
}

/// A zip group: equal-length lists → one factor whose row i takes element i of each.
fn zip(src: &Source, field: &str, span: &Span, group: Vec<(Key, Values)>) -> Result<Factor, ManifestError> {
    let Some((first, first_values)) = group.first() else {
        return Err(src.field_error(field, span, "an empty zip group: give lists of equal length"));
    };
    let n = first_values.len();
    if let Some((key, values)) = group.iter().find(|(_, v)| v.len() != n) {
        return Err(src.field_error(
            &key.field,
            &key.span,
            format!("zip lists must have equal lengths: `{}` has {}, `{}` has {n}", key.path, values.len(), first.path),
        ));
    }
    let rows = (0..n).map(|i| group.iter().map(|(_, v)| v[i].clone()).collect()).collect();
    Ok(Factor { keys: group.into_iter().map(|(k, _)| k).collect(), rows })
}

fn case(src: &Source, prefix: &str, (t, span): (&DeTable, Span)) -> Result<RawCase, ManifestError> {
    let mut label_value = None;
    let mut body = DeTable::new();
    for (k, v) in entries(t) {
        if k.get_ref() == "label" {
            label_value = Some((label(src, &join(prefix, "label"), v)?, k.span()));
        } else {
            body.insert(k.clone(), v.clone());
        }
    }
    let params = params(src, prefix, "", &body)?;
    check_unique(src, &params)?;
    Ok(RawCase { label: label_value, params, span })
}

/// `solver.courant` and `"solver.courant"` are different TOML keys but one path.
pub(crate) fn check_unique(src: &Source, params: &[Param]) -> Result<(), ManifestError> {
    for (k, p) in params.iter().enumerate() {
        if let Some(first) = params[..k].iter().find(|q| q.key.path == p.key.path) {
            return Err(src.field_error(
                &p.key.field,
                &p.key.span,
                format!("`{}` is already set as `{}`", p.key.path, first.key.field),
            ));
        }
    }
    Ok(())
}
