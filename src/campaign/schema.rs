//! JSON Schemas of campaign manifests and scene files, generated from the
//! Rust types (`format::ManifestFile`, `scene::SceneFile`) so they cannot
//! drift from what `load` accepts. The committed copies in `schemas/` are
//! checked against these by `tests/schema_files.rs`.
//!
//! A schema describes the shape (keys, types, required fields, enumerations
//! and simple ranges) of the file converted from TOML to JSON; the rest of
//! validation (scene ranges, zip lengths, case resolution) happens in
//! `campaign::load` and `scene::load`.

use serde_json::Value;

use super::format::ManifestFile;
use crate::scene::SceneFile;

/// JSON Schema (2020-12) of a campaign manifest.
pub fn campaign_schema() -> Value {
    without_null(schemars::schema_for!(ManifestFile).to_value())
}

/// JSON Schema (2020-12) of a scene file.
pub fn scene_schema() -> Value {
    without_null(schemars::schema_for!(SceneFile).to_value())
}

/// The text `mpsdf schema` prints and `schemas/*.schema.json` hold: pretty
/// JSON and a trailing newline.
pub fn pretty(schema: &Value) -> String {
    let mut s = serde_json::to_string_pretty(schema).unwrap_or_default();
    s.push('\n');
    s
}

/// TOML has no null: an optional field is absent, never null. schemars
/// describes `Option<T>` as "T or null"; this removes the null alternative
/// (`"type": [T, "null"]`, `anyOf: [T, {"type": "null"}]`) and null defaults.
fn without_null(mut v: Value) -> Value {
    strip(&mut v);
    v
}

fn strip(v: &mut Value) {
    match v {
        Value::Object(o) => {
            if let Some(Value::Array(types)) = o.get_mut("type") {
                types.retain(|t| t != "null");
                if types.len() == 1 {
                    let only = types.remove(0);
                    o.insert("type".into(), only);
                }
            }
            if let Some(Value::Array(any)) = o.get_mut("anyOf") {
                any.retain(|s| s.get("type").is_none_or(|t| t != "null"));
                if let [Value::Object(single)] = any.as_slice() {
                    let single = single.clone();
                    o.remove("anyOf");
                    for (k, x) in single {
                        o.entry(k).or_insert(x);
                    }
                }
            }
            match o.get_mut("default") {
                Some(Value::Null) => {
                    o.remove("default");
                }
                Some(Value::Object(d)) => d.retain(|_, x| !x.is_null()),
                _ => {}
            }
            o.values_mut().for_each(strip);
        }
        Value::Array(a) => a.iter_mut().for_each(strip),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::format::TOP_LEVEL_KEYS;

    #[test]
    fn manifest_schema_matches_the_reader() {
        let s = campaign_schema();
        let mut keys: Vec<&str> = s["properties"].as_object().unwrap().keys().map(String::as_str).collect();
        let mut expected = TOP_LEVEL_KEYS.to_vec();
        keys.sort();
        expected.sort();
        assert_eq!(keys, expected, "format::TOP_LEVEL_KEYS and ManifestFile disagree");
        assert_eq!(s["additionalProperties"], false);
        assert_eq!(s["$defs"]["CampaignTable"]["additionalProperties"], false);
        assert_eq!(s["$defs"]["CheckpointPolicy"]["additionalProperties"], false);
        assert_ne!(s["$defs"]["SweepTable"]["additionalProperties"], false);
        assert_ne!(s["$defs"]["CaseTable"]["additionalProperties"], false);
    }

    #[test]
    fn no_null_survives() {
        for s in [campaign_schema(), scene_schema()] {
            let text = s.to_string();
            assert!(!text.contains("null"), "{text}");
        }
        assert_eq!(scene_schema()["$defs"]["SolverConfig"]["properties"]["max_speed"]["type"], "number");
        assert_eq!(scene_schema()["$defs"]["Gauges"]["properties"]["front"]["$ref"], "#/$defs/FrontGauge");
    }
}
