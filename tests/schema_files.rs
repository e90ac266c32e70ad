//! The committed JSON Schemas match the types, and every shipped manifest
//! and scene file satisfies them and loads.

use std::path::{Path, PathBuf};

use mpsdf::campaign::{self, schema};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `campaigns/*.toml`, sorted.
fn shipped_tomls() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("campaigns"))
        .expect("campaigns/ exists")
        .map(|e| e.expect("readable directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    v.sort();
    assert!(!v.is_empty());
    v
}

fn toml_as_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).expect("readable");
    let table: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::to_value(table).expect("TOML converts to JSON")
}

#[test]
fn committed_schemas_are_the_generated_ones() {
    for (kind, generated) in [("campaign", schema::campaign_schema()), ("scene", schema::scene_schema())] {
        let file = format!("schemas/{kind}.schema.json");
        let committed = std::fs::read_to_string(root().join(&file)).unwrap_or_default();
        assert!(
            committed == schema::pretty(&generated),
            "{file} is not the schema generated from the types: run `cargo run -- schema {kind} > {file}` and commit it"
        );
    }
}

#[test]
fn shipped_files_satisfy_their_schema() {
    let campaign = jsonschema::validator_for(&schema::campaign_schema()).expect("campaign schema compiles");
    let scene = jsonschema::validator_for(&schema::scene_schema()).expect("scene schema compiles");
    let (mut manifests, mut scenes) = (0, 0);
    for path in shipped_tomls() {
        let value = toml_as_json(&path);
        for (key, validator, count) in [("campaign", &campaign, &mut manifests), ("scene", &scene, &mut scenes)] {
            if value.get(key).is_some() {
                let errors: Vec<String> =
                    validator.iter_errors(&value).map(|e| format!("{} at {}", e, e.instance_path())).collect();
                assert!(errors.is_empty(), "{} against the {key} schema: {errors:?}", path.display());
                *count += 1;
            }
        }
    }
    assert!(manifests >= 1 && scenes >= 2, "{manifests} manifests, {scenes} scenes");
}

#[test]
fn schemas_reject_what_load_rejects() {
    let campaign = jsonschema::validator_for(&schema::campaign_schema()).expect("compiles");
    let bad = [
        "[campaign]\nname = \"x\"\nnmae = \"y\"\nscene = \"s.toml\"\n",
        "[campaign]\nname = \"a b\"\nscene = \"s.toml\"\n",
        "[campaign]\nname = \"x\"\nscene = \"s.toml\"\n[checkpoint]\nevery_sec = 1\n",
        "[campaign]\nname = \"x\"\nscene = \"s.toml\"\n[[sweep]]\nsolver.courant = 0.1\n",
        "[campaign]\nname = \"x\"\nscene = \"s.toml\"\n[[sweep]]\nsolver.courant = []\n",
        "[campaign]\nname = \"x\"\nscene = \"s.toml\"\n[[case]]\nlabel = 3\n",
        "[campaign]\nname = \"x\"\nscene = \"s.toml\"\n[extra]\n",
    ];
    for text in bad {
        let value = serde_json::to_value(toml::from_str::<toml::Table>(text).expect("valid TOML")).expect("JSON");
        assert!(!campaign.is_valid(&value), "accepted:\n{text}");
    }
    let good = "[campaign]\nname = \"x\"\nscene = \"s.toml\"\n[base.solver]\nend_time = 1.0\n[[sweep]]\nlabel = \"a\"\nscene.gravity = [[0.0, -9.81]]\n[sweep.zip]\n\"solver.courant\" = [0.1]\n[[case]]\nscene.spacing = 0.01\n";
    let value = serde_json::to_value(toml::from_str::<toml::Table>(good).expect("valid TOML")).expect("JSON");
    assert!(campaign.is_valid(&value));
}

#[test]
fn shipped_manifests_load() {
    let mut loaded = 0;
    for path in shipped_tomls() {
        if toml_as_json(&path).get("campaign").is_none() {
            continue;
        }
        let c = campaign::load(&path, false).unwrap_or_else(|e| panic!("{e}"));
        assert!(!c.cases.is_empty(), "{}: no cases", path.display());
        loaded += 1;
    }
    assert!(loaded >= 1);
}

#[test]
fn demo_is_the_readme_sweep() {
    let c = campaign::load(&root().join("campaigns/demo.toml"), false).unwrap_or_else(|e| panic!("{e}"));
    let labels: Vec<&str> = c.cases.iter().map(|c| c.label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "spacing=0.0073,courant=0.05",
            "spacing=0.0073,courant=0.1",
            "spacing=0.00365,courant=0.05",
            "spacing=0.00365,courant=0.1"
        ]
    );
    assert!(c.cases.iter().all(|c| c.case.file.solver.end_time == 0.25));
}
