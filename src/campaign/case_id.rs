//! Case ids: a short hash of a case's canonical resolved parameters.
//!
//! The id names a case in the queue and on disk and decides at resume
//! whether stored work belongs to a case, so it must depend on what is
//! simulated and on nothing else: not on how the manifest was written (key
//! order, `0.1` vs `1e-1`, a value in `[base]` vs in the case), nor on the
//! campaign name, the label or the checkpoint policy.
//!
//! Canonical form (`schemas/campaign.md`): the resolved [`SceneFile`], every
//! field including defaults, flattened to dotted paths (tables nest; arrays
//! of tables nest by index, `scene.walls.0.points`; other arrays are values),
//! sorted by path. The hash input is the line `mpsdf-case-v2` and then one
//! line `"PATH"=VALUE` per parameter, VALUE encoded as: a float `f` and the
//! 16 hex digits of its IEEE-754 bits (−0 as +0, every NaN as the quiet NaN
//! 0x7ff8000000000000), an integer `i` and its decimal digits,
//! `true`/`false`, a string as a JSON string, an array `[v,v]`, a table
//! `{"k"=v,"k"=v}` sorted by key. Floats enter as bits so that no float
//! formatting can change an id. The id is the first 12 hex digits of the
//! SHA-256.
//!
//! Changing any of this changes every stored id: do it deliberately, with a
//! new version tag. Adding a scene field with a default changes the ids too
//! (the resolved scene has one more parameter); an optional field that is
//! unset (`None`) is absent and does not.

use sha2::{Digest, Sha256};

use crate::scene::SceneFile;

/// First line of the hash input: names the canonical form.
const VERSION: &str = "mpsdf-case-v2";

/// The resolved parameters by sorted dotted path, as stored with a case and
/// compared at resume. Floats are JSON numbers (non-finite ones, which
/// validation rejects, the strings `NaN`, `inf`, `-inf`).
pub fn canonical_params(file: &SceneFile) -> serde_json::Value {
    let map = flat(file).into_iter().map(|(k, v)| (k, json(&v))).collect::<serde_json::Map<_, _>>();
    serde_json::Value::Object(map)
}

/// 12 hex digits of SHA-256 of the canonical form (module docs).
pub fn case_id(file: &SceneFile) -> String {
    id_of(&flat(file))
}

/// [`case_id`] and [`canonical_params`] from one flattening (a sweep of
/// 100,000 cases flattened each twice).
pub fn identity(file: &SceneFile) -> (String, serde_json::Value) {
    let flat = flat(file);
    let params = flat.iter().map(|(k, v)| (k.clone(), json(v))).collect::<serde_json::Map<_, _>>();
    (id_of(&flat), serde_json::Value::Object(params))
}

fn id_of(flat: &[(String, toml::Value)]) -> String {
    let mut h = Sha256::new();
    h.update(canonical_text(flat).as_bytes());
    h.finalize().iter().take(6).map(|b| format!("{b:02x}")).collect()
}

/// The hash input.
fn canonical_text(flat: &[(String, toml::Value)]) -> String {
    let mut s = format!("{VERSION}\n");
    for (k, v) in flat {
        s.push_str(&string(k));
        s.push('=');
        encode(v, &mut s);
        s.push('\n');
    }
    s
}

/// Every resolved field by dotted path, sorted.
fn flat(file: &SceneFile) -> Vec<(String, toml::Value)> {
    // SceneFile holds only tables, numbers, strings and arrays, and its
    // integers come from TOML (i64) or are small, so this cannot fail.
    let root = toml::Value::try_from(file).expect("a SceneFile serializes to a TOML value");
    let mut out = Vec::new();
    flatten("", &root, &mut out);
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
    let key = |k: &str| if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
    match v {
        toml::Value::Table(t) => t.iter().for_each(|(k, v)| flatten(&key(k), v, out)),
        toml::Value::Array(a) if !a.is_empty() && a.iter().all(toml::Value::is_table) => {
            a.iter().enumerate().for_each(|(i, v)| flatten(&key(&i.to_string()), v, out));
        }
        _ => out.push((prefix.to_string(), v.clone())),
    }
}

/// −0 → +0 and one NaN, so equal numbers hash equally.
fn canonical_float(x: f64) -> f64 {
    if x.is_nan() {
        // Spelled out: `f64::NAN`'s bit pattern is not guaranteed.
        f64::from_bits(0x7ff8_0000_0000_0000)
    } else if x == 0.0 {
        0.0
    } else {
        x
    }
}

fn string(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

fn encode(v: &toml::Value, out: &mut String) {
    match v {
        toml::Value::Float(x) => out.push_str(&format!("f{:016x}", canonical_float(*x).to_bits())),
        toml::Value::Integer(i) => out.push_str(&format!("i{i}")),
        toml::Value::Boolean(b) => out.push_str(if *b { "true" } else { "false" }),
        toml::Value::String(s) => out.push_str(&string(s)),
        toml::Value::Datetime(d) => out.push_str(&format!("d{}", string(&d.to_string()))),
        toml::Value::Array(a) => {
            out.push('[');
            for (k, x) in a.iter().enumerate() {
                if k > 0 {
                    out.push(',');
                }
                encode(x, out);
            }
            out.push(']');
        }
        toml::Value::Table(t) => {
            let mut keys: Vec<&String> = t.keys().collect();
            keys.sort();
            out.push('{');
            for (k, key) in keys.into_iter().enumerate() {
                if k > 0 {
                    out.push(',');
                }
                out.push_str(&string(key));
                out.push('=');
                encode(&t[key.as_str()], out);
            }
            out.push('}');
        }
    }
}

fn json(v: &toml::Value) -> serde_json::Value {
    use serde_json::Value as J;
    match v {
        toml::Value::Float(x) => {
            let x = canonical_float(*x);
            serde_json::Number::from_f64(x).map_or_else(
                || {
                    J::String(if x.is_nan() {
                        "NaN".into()
                    } else if x > 0.0 {
                        "inf".into()
                    } else {
                        "-inf".into()
                    })
                },
                J::Number,
            )
        }
        toml::Value::Integer(i) => J::from(*i),
        toml::Value::Boolean(b) => J::Bool(*b),
        toml::Value::String(s) => J::String(s.clone()),
        toml::Value::Datetime(d) => J::String(d.to_string()),
        toml::Value::Array(a) => J::Array(a.iter().map(json).collect()),
        toml::Value::Table(t) => J::Object(t.iter().map(|(k, v)| (k.clone(), json(v))).collect()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENE: &str = r#"
[scene]
name = "tank"
spacing = 0.01
domain = { min = [-0.1, -0.1], max = [1.0, 1.0] }
[scene.material]
[[scene.walls]]
points = [[0.0, 0.5], [0.0, 0.0], [0.5, 0.0], [0.5, 0.5]]
[[scene.fluid]]
min = [0.0, 0.0]
max = [0.2, 0.2]
[solver]
courant = 0.1
end_time = 0.5
output_interval = 0.01
"#;

    fn scene(text: &str, overrides: &[(&str, &str)]) -> SceneFile {
        let o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        crate::scene::load::parse(text, "tank.toml", &o).unwrap()
    }

    /// PINNED. These ids are stored in campaign databases and on disk:
    /// changing the canonical form (or the scene's fields or defaults)
    /// changes every stored id, so a change here must be deliberate (bump
    /// `VERSION`, say so in the change log) and never a side effect.
    #[test]
    fn pinned_ids() {
        assert_eq!(case_id(&scene(SCENE, &[])), "29c0544c7e4c");
        assert_eq!(case_id(&scene(SCENE, &[("solver.courant", "0.05")])), "ed452539391e");
        assert_eq!(case_id(&scene(SCENE, &[("scene.spacing", "0.005"), ("solver.end_time", "1.0")])), "2147634c52d7");
        // The form itself, as documented in schemas/campaign.md.
        let f = scene(SCENE, &[("solver.courant", "0.05")]);
        assert_eq!(identity(&f), (case_id(&f), canonical_params(&f)), "one flattening gives both");
        let text = canonical_text(&flat(&scene(SCENE, &[])));
        assert!(
            text.starts_with("mpsdf-case-v2\n\"scene.domain.max\"=[f3ff0000000000000,f3ff0000000000000]\n"),
            "{text}"
        );
        assert!(text.contains("\n\"scene.walls.0.fluid_side\"=\"left\"\n\"scene.walls.0.points\"=[[f0000000000000000,f3fe0000000000000],"), "{text}");
        assert!(
            text.contains("\n\"solver.courant\"=f3fb999999999999a\n")
                && text.contains("\n\"solver.reorder_interval\"=i100\n"),
            "{text}"
        );
    }

    #[test]
    fn id_ignores_formatting_and_order() {
        let a = scene(SCENE, &[]);
        let reordered = SCENE.replace("courant = 0.1\nend_time = 0.5", "end_time = 0.5\ncourant = 0.1");
        assert_ne!(reordered, SCENE);
        for text in [
            reordered,
            SCENE.replace("courant = 0.1", "courant = 0.10"),
            SCENE.replace("courant = 0.1", "courant = 1e-1"),
            SCENE.replace("end_time = 0.5", "end_time = 5.0e-1"),
            SCENE.replace("[scene.material]", "[scene.material]\ndensity = 1000"),
            SCENE.replace("[scene.material]", "[scene.material]\ndensity = 1e3"),
        ] {
            assert_eq!(case_id(&scene(&text, &[])), case_id(&a), "{text}");
        }
        // A default written out, or set by an override, is the same case.
        assert_eq!(case_id(&scene(SCENE, &[("solver.artificial_viscosity", "0.01")])), case_id(&a));
        assert_eq!(case_id(&scene(SCENE, &[("solver.courant", "1e-1")])), case_id(&a));
        assert_eq!(case_id(&scene(SCENE, &[("scene.gravity", "[-0.0, -9.81]")])), case_id(&a));
    }

    #[test]
    fn id_changes_with_any_parameter() {
        let a = case_id(&scene(SCENE, &[]));
        for (k, v) in [
            ("solver.courant", "0.1000000001"),
            ("scene.spacing", "0.005"),
            ("scene.name", "\"tank2\""),
            ("scene.dummy_layers", "3"),
            ("scene.walls.0.fluid_side", "\"right\""),
            ("scene.walls.0.points.1.0", "0.001"),
            ("solver.max_speed", "5.0"),
            ("solver.collision", "false"),
            ("solver.snapshot_interval", "0.1"),
        ] {
            assert_ne!(case_id(&scene(SCENE, &[(k, v)])), a, "{k}");
        }
        assert_eq!(a.len(), 12);
        assert!(a.chars().all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase()));
    }

    #[test]
    fn canonical_params_are_flat_sorted_and_readable() {
        let p = canonical_params(&scene(SCENE, &[]));
        let obj = p.as_object().unwrap();
        let keys: Vec<&String> = obj.keys().collect();
        let mut sorted = keys.clone();
        sorted.sort();
        assert_eq!(keys, sorted);
        assert_eq!(p["solver.courant"], serde_json::json!(0.1));
        assert_eq!(p["scene.walls.0.points"], serde_json::json!([[0.0, 0.5], [0.0, 0.0], [0.5, 0.0], [0.5, 0.5]]));
        assert_eq!(p["scene.walls.0.fluid_side"], "left");
        assert_eq!(p["scene.fluid.0.velocity"], serde_json::json!([0.0, 0.0]));
        assert_eq!(p["solver.reorder_interval"], 100);
        assert!(obj.get("solver.max_speed").is_none(), "unset options are absent");
        assert!(obj.get("solver.snapshot_interval").is_none(), "frames off by default: absent, so existing ids stay");
        assert!(serde_json::to_string(&p).unwrap().contains("\"solver.courant\":0.1"));
    }
}
