//! Loading a campaign: manifest file → [`Campaign`] with every case resolved
//! against the scene and identified by its case id.
//!
//! All or nothing: the first case that fails to resolve fails the whole
//! load, so a campaign is never queued in part. Errors are one line naming
//! the manifest, the line and column, and the manifest field.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

#[cfg(test)]
use super::case_id::case_id;
use super::expand::{expand, Plan};
use super::read::{one_line, read, Param, RawManifest, Source, Span};
use crate::checkpoint::policy::CheckpointPolicy;
use crate::scene::{Case, SceneError};

/// A loaded campaign: what to run, in queue order.
#[derive(Clone, Debug)]
pub struct Campaign {
    pub name: String,
    pub description: String,
    pub manifest_path: PathBuf,
    /// The manifest as read (kept for provenance).
    pub manifest_text: String,
    /// `campaign.scene` joined to the manifest's directory.
    pub scene_path: PathBuf,
    pub checkpoint: CheckpointPolicy,
    /// Distinct cases (by case id), in expansion order.
    pub cases: Vec<PlannedCase>,
}

/// One case of a campaign, resolved.
#[derive(Clone, Debug)]
pub struct PlannedCase {
    /// [`super::case_id()`] of the resolved scene.
    pub case_id: String,
    pub label: String,
    /// The dotted overrides applied to the scene file, in order: `[base]`,
    /// then the case's own values. Values are TOML text.
    pub overrides: Vec<(String, String)>,
    /// The scene with the overrides applied (`Case::load(scene_path, &overrides)`).
    pub case: Case,
    /// [`super::canonical_params`] of the resolved scene.
    pub params: serde_json::Value,
}

/// Why a manifest could not be loaded. One line, naming the file and, for
/// everything inside it, the line, column and manifest field.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    #[error("cannot read campaign manifest {}: {cause}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        cause: std::io::Error,
    },
    /// The manifest is not valid TOML.
    #[error("{file}:{line}:{column}: {message}")]
    Syntax { file: String, line: usize, column: usize, message: String },
    /// A manifest field is unknown, missing, of the wrong type or out of
    /// range; also a scene file that cannot be read or is invalid (field `campaign.scene`).
    #[error("{file}:{line}:{column}: field `{field}`: {message}")]
    Field { file: String, field: String, line: usize, column: usize, message: String },
    /// A case's values do not make a valid scene; `message` is the scene's own.
    #[error("{file}:{line}:{column}: field `{field}` (case `{label}`): {message}")]
    Case { file: String, field: String, line: usize, column: usize, label: String, message: String },
}

/// Reads, validates and expands a campaign manifest. Unless `force`, a case
/// whose particles would not fit in this machine's memory is refused.
pub fn load(path: &Path, force: bool) -> Result<Campaign, ManifestError> {
    let text = std::fs::read_to_string(path).map_err(|cause| ManifestError::Io { path: path.to_path_buf(), cause })?;
    parse(&text, path, force)
}

/// [`load`] from text: `manifest_path` names the manifest in messages, and
/// `campaign.scene` is read relative to its directory.
pub fn parse(text: &str, manifest_path: &Path, force: bool) -> Result<Campaign, ManifestError> {
    let src = Source { text, file: manifest_path.display().to_string() };
    let raw = read(&src)?;
    let dir = manifest_path.parent().unwrap_or(Path::new(""));
    let scene_path = dir.join(&raw.campaign.scene);
    let scene_text = std::fs::read_to_string(&scene_path).map_err(|e| {
        src.field_error(
            "campaign.scene",
            &raw.scene_span,
            format!("cannot read scene file {}: {e}", scene_path.display()),
        )
    })?;
    let scene_name = scene_path.display().to_string();

    let mut cases: Vec<PlannedCase> = Vec::new();
    // Case id and label → index in `cases`: a 100,000-case sweep searched
    // the list for each case (quadratic, minutes).
    let (mut by_id, mut by_label) = (HashMap::new(), HashMap::new());
    for plan in expand(&raw) {
        let overrides: Vec<(String, String)> =
            plan.params.iter().map(|p| (p.key.path.clone(), p.value.to_string())).collect();
        let case = Case::from_text(&scene_text, &scene_name, &overrides)
            .and_then(|c| c.check_size(force).map(|()| c))
            .map_err(|e| case_error(&src, &raw, &plan, &scene_text, &scene_name, e))?;
        let (id, params) = super::case_id::identity(&case.file);
        if let Some(&first) = by_id.get(&id) {
            let first: &PlannedCase = &cases[first];
            tracing::warn!(
                "{}: case `{}` has the same parameters as `{}` (case id {id}); it is planned once",
                src.file,
                plan.label,
                first.label
            );
            continue;
        }
        if let Some(&other) = by_label.get(&plan.label) {
            let other: &PlannedCase = &cases[other];
            return Err(src.field_error(
                &plan.origin_field,
                &plan.origin,
                format!(
                    "label `{}` is already used by another case ({}); give the cases different labels",
                    plan.label, other.case_id
                ),
            ));
        }
        by_id.insert(id.clone(), cases.len());
        by_label.insert(plan.label.clone(), cases.len());
        cases.push(PlannedCase { case_id: id, label: plan.label, overrides, case, params });
    }
    Ok(Campaign {
        name: raw.campaign.name,
        description: raw.campaign.description,
        manifest_path: manifest_path.to_path_buf(),
        manifest_text: text.to_string(),
        scene_path,
        checkpoint: raw.checkpoint,
        cases,
    })
}

/// Points a scene error at the manifest key to blame: the override the
/// scene names, else (a problem of the scene file itself) `campaign.scene`.
fn case_error(
    src: &Source,
    raw: &RawManifest,
    plan: &Plan,
    scene_text: &str,
    scene_name: &str,
    e: SceneError,
) -> ManifestError {
    let culprit = match &e {
        SceneError::Override { key, .. } => {
            let blamed: Vec<&str> = key.split(", ").collect();
            let candidates: Vec<&Param> =
                plan.params.iter().filter(|p| blamed.contains(&p.key.path.as_str())).collect();
            match candidates.as_slice() {
                [one] => Some(*one),
                _ => first_failing(plan, scene_text, scene_name),
            }
        }
        // No override names the field: a deeper one (`scene.walls.0.points.1`)
        // may have made it invalid, or one of another field
        // (`solver.radius_laplacian` for `scene.dummy_layers`); else the
        // scene file is invalid by itself.
        SceneError::Invalid { field, .. } => {
            plan.params.iter().rev().find(|p| p.key.path.starts_with(&format!("{field}."))).or_else(|| {
                let scene_alone_is_valid = Case::from_text(scene_text, scene_name, &[]).is_ok();
                if scene_alone_is_valid {
                    first_failing(plan, scene_text, scene_name)
                } else {
                    None
                }
            })
        }
        _ => None,
    };
    let scene_file_at_fault = !matches!(e, SceneError::Override { .. });
    let message = match e {
        // `set_path` messages do not name the scene; the others start with it.
        SceneError::Override { message, .. } if !message.starts_with(scene_name) => format!("{scene_name}: {message}"),
        SceneError::Override { message, .. } => message,
        other => other.to_string(),
    };
    match culprit {
        Some(p) => at(src, &p.key.field, &p.value_span, &plan.label, message),
        // The scene file fails by itself (unreadable, a syntax error, or a
        // field no override touches): the same for every case.
        None if scene_file_at_fault => src.field_error("campaign.scene", &raw.scene_span, message),
        None => at(src, &plan.origin_field, &plan.origin, &plan.label, message),
    }
}

/// The first override whose addition makes the scene fail (only on the error
/// path, when the scene's message cannot name a single key).
fn first_failing<'p>(plan: &'p Plan, scene_text: &str, scene_name: &str) -> Option<&'p Param> {
    (1..=plan.params.len()).find_map(|k| {
        let overrides: Vec<(String, String)> =
            plan.params[..k].iter().map(|p| (p.key.path.clone(), p.value.to_string())).collect();
        Case::from_text(scene_text, scene_name, &overrides).is_err().then(|| &plan.params[k - 1])
    })
}

fn at(src: &Source, field: &str, span: &Span, label: &str, message: String) -> ManifestError {
    let (line, column) = src.line_column(span.start);
    ManifestError::Case {
        file: src.file.clone(),
        field: field.to_string(),
        line,
        column,
        label: label.to_string(),
        message: one_line(&message),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A manifest "written" next to the shipped scenes, so `scene = "dam-break.toml"` resolves.
    fn manifest_path() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns").join("unit-test.toml")
    }

    fn campaign(text: &str) -> Campaign {
        match parse(text, &manifest_path(), false) {
            Ok(c) => c,
            Err(e) => panic!("{e}"),
        }
    }

    /// The error message; asserts it names the manifest file, `line` and `field`.
    fn error(text: &str, line: usize, field: &str) -> String {
        let e = match parse(text, &manifest_path(), false) {
            Ok(_) => panic!("expected an error for\n{text}"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains(&format!("unit-test.toml:{line}:")), "no `unit-test.toml:{line}:` in: {e}");
        assert!(e.contains(field), "no `{field}` in: {e}");
        assert!(!e.contains('\n'), "not one line: {e}");
        e
    }

    const HEAD: &str = "[campaign]\nname = \"t\"\nscene = \"dam-break.toml\"\n";

    fn labels(c: &Campaign) -> Vec<&str> {
        c.cases.iter().map(|c| c.label.as_str()).collect()
    }

    fn pairs(list: &[(&str, &str)]) -> Vec<(String, String)> {
        list.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect()
    }

    #[test]
    fn sweep_expands_in_written_key_order_last_fastest() {
        let c = campaign(&format!(
            "{HEAD}[base]\nsolver.end_time = 0.25\n[checkpoint]\nevery_secs = 60\n\n[[sweep]]\nscene.spacing = [0.0073, 0.00365]\nsolver.courant = [0.05, 0.1]\n"
        ));
        assert_eq!(c.name, "t");
        assert_eq!(c.scene_path, manifest_path().parent().unwrap().join("dam-break.toml"));
        assert_eq!(c.checkpoint.every_secs, 60.0);
        assert_eq!(c.checkpoint.keep, CheckpointPolicy::default().keep);
        assert_eq!(
            labels(&c),
            [
                "spacing=0.0073,courant=0.05",
                "spacing=0.0073,courant=0.1",
                "spacing=0.00365,courant=0.05",
                "spacing=0.00365,courant=0.1"
            ]
        );
        assert_eq!(
            c.cases[1].overrides,
            pairs(&[("solver.end_time", "0.25"), ("scene.spacing", "0.0073"), ("solver.courant", "0.1")])
        );
        let f = &c.cases[2].case.file;
        assert_eq!((f.scene.spacing, f.solver.courant, f.solver.end_time), (0.00365, 0.05, 0.25));
        assert_eq!(c.cases[0].case.source_path, c.scene_path.display().to_string());
        let ids: std::collections::BTreeSet<&str> = c.cases.iter().map(|c| c.case_id.as_str()).collect();
        assert_eq!(ids.len(), 4);
        for case in &c.cases {
            assert_eq!(case.case_id, case_id(&case.case.file));
        }

        // The other key order swaps the loops, not the cases.
        let swapped = campaign(&format!("{HEAD}[base]\nsolver.end_time = 0.25\n[[sweep]]\nsolver.courant = [0.05, 0.1]\nscene.spacing = [0.0073, 0.00365]\n"));
        assert_eq!(swapped.cases[1].label, "courant=0.05,spacing=0.00365");
        let a: std::collections::BTreeSet<&str> = swapped.cases.iter().map(|c| c.case_id.as_str()).collect();
        assert_eq!(a, ids);
    }

    #[test]
    fn nested_tables_quoted_keys_and_number_formats_give_the_same_cases() {
        let dotted =
            campaign(&format!("{HEAD}[base]\nsolver.end_time = 0.25\n[[sweep]]\nsolver.courant = [0.05, 0.1]\n"));
        let nested = campaign(&format!("{HEAD}[base.solver]\nend_time = 2.5e-1\n[[sweep]]\n[sweep.solver]\ncourant = [5e-2, 0.10]\n[[case]]\n\"solver.courant\" = 0.05\n"));
        let ids = |c: &Campaign| c.cases.iter().map(|c| c.case_id.clone()).collect::<Vec<_>>();
        assert_eq!(ids(&dotted), ids(&nested), "the explicit case duplicates the first sweep case");
        assert_eq!(labels(&nested), ["courant=0.05", "courant=0.1"]);
        // An integer for a float field is the float.
        let int = campaign(&format!("{HEAD}[base]\nsolver.end_time = 1\n"));
        let float = campaign(&format!("{HEAD}[base]\nsolver.end_time = 1.0\n"));
        assert_eq!(int.cases[0].case_id, float.cases[0].case_id);
        // Labels write values as TOML does.
        let c = campaign(&format!("{HEAD}[[sweep]]\nscene.material.viscosity = [1e-6]\n"));
        assert_eq!(labels(&c), ["viscosity=0.000001"]);
    }

    #[test]
    fn zip_is_one_factor_where_it_is_written() {
        let c = campaign(&format!(
            "{HEAD}[[sweep]]\nlabel = \"z\"\nscene.spacing = [0.0073, 0.00365]\n[sweep.zip]\n\"solver.courant\" = [0.05, 0.1, 0.2]\n\"solver.output_interval\" = [0.01, 0.02, 0.04]\n"
        ));
        assert_eq!(c.cases.len(), 6);
        assert_eq!(c.cases[0].label, "z:spacing=0.0073,courant=0.05,output_interval=0.01");
        assert_eq!(c.cases[2].label, "z:spacing=0.0073,courant=0.2,output_interval=0.04");
        assert_eq!(c.cases[3].label, "z:spacing=0.00365,courant=0.05,output_interval=0.01");
        let f = &c.cases[4].case.file.solver;
        assert_eq!((f.courant, f.output_interval), (0.1, 0.02));

        // Dotted keys of one table, interleaved with another's, keep the order written.
        let c = campaign(&format!(
            "{HEAD}[[sweep]]\nsolver.courant = [0.05, 0.1]\nscene.spacing = [0.0073]\nsolver.output_interval = [0.01]\n[[case]]\nsolver.courant = 0.2\nscene.spacing = 0.0073\nsolver.end_time = 0.1\n"
        ));
        assert_eq!(
            labels(&c),
            [
                "courant=0.05,spacing=0.0073,output_interval=0.01",
                "courant=0.1,spacing=0.0073,output_interval=0.01",
                "courant=0.2,spacing=0.0073,end_time=0.1"
            ]
        );
        assert_eq!(
            c.cases[2].overrides,
            pairs(&[("solver.courant", "0.2"), ("scene.spacing", "0.0073"), ("solver.end_time", "0.1")])
        );

        // Inline `zip` before the other key: the zip group varies slowest.
        let c = campaign(&format!(
            "{HEAD}[[sweep]]\nzip = {{ solver.courant = [0.05, 0.1] }}\nscene.spacing = [0.0073, 0.00365]\n"
        ));
        assert_eq!(labels(&c)[..2], ["courant=0.05,spacing=0.0073", "courant=0.05,spacing=0.00365"]);
    }

    #[test]
    fn cases_follow_sweeps_override_base_and_get_labels() {
        let c = campaign(&format!(
            "{HEAD}[base]\nsolver.courant = 0.1\n[[case]]\nlabel = \"fine\"\nscene.spacing = 0.0025\n[[case]]\n[[sweep]]\nsolver.courant = [0.05]\n\
             [[case]]\nsolver.courant = 0.02\nscene.gravity = [0.0, -9.8]\n"
        ));
        assert_eq!(labels(&c), ["courant=0.05", "fine", "t", "courant=0.02,gravity=[0.0, -9.8]"]);
        assert_eq!(c.cases[0].overrides, pairs(&[("solver.courant", "0.05")]), "the case's value replaces base's");
        assert_eq!(c.cases[1].overrides, pairs(&[("solver.courant", "0.1"), ("scene.spacing", "0.0025")]));
        assert_eq!(c.cases[3].case.file.scene.gravity, [0.0, -9.8]);
    }

    #[test]
    fn base_only_campaign_is_one_case_named_after_it() {
        let c = campaign(&format!("{HEAD}description = \"just the scene\"\n[base]\nsolver.end_time = 0.1\n"));
        assert_eq!(labels(&c), ["t"]);
        assert_eq!(c.description, "just the scene");
        assert_eq!(c.cases[0].overrides, pairs(&[("solver.end_time", "0.1")]));
        let bare = campaign(HEAD);
        assert_eq!(bare.cases.len(), 1);
        assert!(bare.cases[0].overrides.is_empty());
    }

    #[test]
    fn same_parameters_are_one_case() {
        // 0.05 twice, and an explicit case equal to the scene's own courant.
        let c = campaign(&format!(
            "{HEAD}[[sweep]]\nsolver.courant = [0.05, 5e-2, 0.1]\n[[case]]\nlabel = \"again\"\nsolver.end_time = 0.4\n"
        ));
        assert_eq!(labels(&c), ["courant=0.05", "courant=0.1"]);
    }

    #[test]
    fn labels_use_the_full_path_when_last_segments_clash() {
        let c = campaign(&format!(
            "{HEAD}[[sweep]]\n\"scene.fluid.0.velocity\" = [[0.0, 0.0], [0.1, 0.0]]\n\"scene.gravity\" = [[0.0, -9.81]]\n[[case]]\nscene.lattice_origin = [0.001, 0.0]\n"
        ));
        assert_eq!(
            labels(&c),
            [
                "velocity=[0.0, 0.0],gravity=[0.0, -9.81]",
                "velocity=[0.1, 0.0],gravity=[0.0, -9.81]",
                "lattice_origin=[0.001, 0.0]"
            ]
        );
        let c = campaign(&format!("{HEAD}[[sweep]]\nscene.domain.max = [[0.634, 1.2], [0.7, 1.2]]\n\"scene.fluid.0.max\" = [[0.146, 0.292]]\nsolver.courant = [0.1]\n"));
        assert_eq!(
            labels(&c),
            [
                "scene.domain.max=[0.634, 1.2],scene.fluid.0.max=[0.146, 0.292],courant=0.1",
                "scene.domain.max=[0.7, 1.2],scene.fluid.0.max=[0.146, 0.292],courant=0.1"
            ]
        );
    }

    #[test]
    fn override_text_round_trips_through_parse_value() {
        for text in [
            "0.05",
            "1e-6",
            "3",
            "true",
            "\"x\"",
            "[0.0, -9.81]",
            "[[0.0, 1.0], [2.0, 3.0]]",
            "{ min = [0.0, 0.0], max = [0.1, 0.2] }",
            "[{ min = [0.0, 0.0] }]",
        ] {
            let v = crate::scene::load::parse_value(text);
            assert_eq!(crate::scene::load::parse_value(&v.to_string()), v, "{text} → {v}");
        }
        let c = campaign(&format!("{HEAD}[[case]]\nscene.fluid = [{{ min = [0.0, 0.0], max = [0.1, 0.2] }}]\n"));
        assert_eq!(c.cases[0].case.file.scene.fluid[0].max, [0.1, 0.2]);
    }

    #[test]
    fn errors_name_file_line_and_field() {
        error("[campaign]\nname = \"t\"\nnmae = \"x\"\nscene = \"dam-break.toml\"\n", 3, "campaign.nmae");
        error(&format!("{HEAD}[sweeps]\nx = 1\n"), 4, "sweeps");
        error("[campaign]\nname = 3\nscene = \"dam-break.toml\"\n", 2, "campaign.name");
        error("[campaign]\nname = \"a b\"\nscene = \"dam-break.toml\"\n", 2, "campaign.name");
        error("[campaign]\nname = \"\"\nscene = \"dam-break.toml\"\n", 2, "campaign.name");
        error("[campaign]\nname = \"t\"\n", 1, "campaign.scene");
        error("[campaign]\nscene = \"dam-break.toml\"\n", 1, "campaign.name");
        error("[base]\nsolver.courant = 0.1\n", 1, "campaign");
        error(&format!("{HEAD}[[sweep]]\nsolver.courant = 0.05\n"), 5, "sweep.0.solver.courant");
        error(
            &format!("{HEAD}[[sweep]]\nsolver.courant = [0.05]\n[[sweep]]\nsolver.courant = []\n"),
            7,
            "sweep.1.solver.courant",
        );
        error(&format!("{HEAD}[[sweep]]\nlabel = \"x\"\n"), 4, "sweep.0");
        error(&format!("{HEAD}[[sweep]]\nlabel = 2\nsolver.courant = [0.1]\n"), 5, "sweep.0.label");
        let e = error(
            &format!(
                "{HEAD}[[sweep]]\n[sweep.zip]\n\"solver.courant\" = [0.05, 0.1]\n\"solver.output_interval\" = [0.01]\n"
            ),
            7,
            "sweep.0.zip.solver.output_interval",
        );
        assert!(e.contains("equal lengths"), "{e}");
        error(
            &format!("{HEAD}[[sweep]]\nsolver.courant = [0.1]\nzip = {{ \"solver.courant\" = [0.05] }}\n"),
            6,
            "sweep.0.zip.solver.courant",
        );
        error(&format!("{HEAD}[[case]]\nsolver.courant = 0.1\n\"solver.courant\" = 0.2\n"), 6, "case.0.solver.courant");
        error(&format!("{HEAD}[checkpoint]\nevery_sec = 60\n"), 5, "checkpoint.every_sec");
        error(&format!("{HEAD}[checkpoint]\nkeep = 1\n"), 5, "checkpoint.keep");
        error(&format!("{HEAD}[checkpoint]\nevery_secs = \"1m\"\n"), 5, "checkpoint.every_secs");
        error(
            &format!(
                "{HEAD}[[case]]\nlabel = \"a\"\nsolver.courant = 0.1\n[[case]]\nlabel = \"a\"\nsolver.courant = 0.2\n"
            ),
            7,
            "case.1",
        );
        let e = error("[campaign]\nname = \"t\"\nscene = \n", 3, "");
        assert!(e.starts_with(&format!("{}:3:", manifest_path().display())), "{e}");
    }

    #[test]
    fn case_errors_point_at_the_value_and_quote_the_scene() {
        // A negative spacing, second element of a multi-line list.
        let e = error(
            &format!("{HEAD}[[sweep]]\nsolver.courant = [0.05, 0.1]\nscene.spacing = [\n  0.0073,\n  -0.01,\n]\n"),
            8,
            "sweep.0.scene.spacing",
        );
        assert!(e.contains("unit-test.toml:8:3:"), "{e}");
        assert!(e.contains("dam-break.toml: field `scene.spacing`: must be a positive number (got -0.01)"), "{e}");
        assert!(e.contains("case `courant=0.05,spacing=-0.01`"), "{e}");

        let e = error(&format!("{HEAD}[[case]]\nlabel = \"fast\"\nsolver.courant = 1.5\n"), 6, "case.0.solver.courant");
        assert!(e.contains("must be in (0, 1] (got 1.5)") && e.contains("case `fast`"), "{e}");

        let e = error(
            &format!("{HEAD}[base]\nsolver.end_time = 0.25\n\n[[sweep]]\nsolver.courantt = [0.1]\n"),
            8,
            "sweep.0.solver.courantt",
        );
        assert!(e.contains("unknown field `courantt`"), "{e}");
        let e = error(&format!("{HEAD}[base]\nsolver.end_time = 0.25\nsolve.courant = 0.1\n"), 6, "base.solve.courant");
        assert!(e.contains("solve"), "{e}");
        error(
            &format!("{HEAD}[base]\nsolver.end_time = -1.0\n[[sweep]]\nsolver.courant = [0.05]\n"),
            5,
            "base.solver.end_time",
        );
        error(&format!("{HEAD}[[case]]\nscene.dummy_layers = \"two\"\n"), 5, "case.0.scene.dummy_layers");
        error(&format!("{HEAD}[[case]]\nscene.walls.0.points.1 = [0.0, 0.6]\n"), 5, "case.0.scene.walls.0.points.1");
        error(&format!("{HEAD}[[case]]\nscene.walls.3.points = [[0.0, 0.6]]\n"), 5, "case.0.scene.walls.3.points");
        // Valid alone, invalid with another field of the scene.
        let e = error(
            &format!("{HEAD}[[case]]\nsolver.end_time = 0.1\nsolver.radius_laplacian = 8.0\n"),
            6,
            "case.0.solver.radius_laplacian",
        );
        assert!(e.contains("field `scene.dummy_layers`"), "{e}");
    }

    #[test]
    fn missing_files_are_named() {
        let missing = manifest_path().with_file_name("no-such-manifest.toml");
        let e = load(&missing, false).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("no-such-manifest.toml") && e.contains("cannot read campaign manifest"), "{e}");

        let e = error("[campaign]\nname = \"t\"\nscene = \"no-such-scene.toml\"\n", 3, "campaign.scene");
        assert!(e.contains(&manifest_path().with_file_name("no-such-scene.toml").display().to_string()), "{e}");
    }

    #[test]
    fn a_broken_scene_file_is_blamed_on_campaign_scene() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("bad.toml"), "[scene]\nname = \"x\"\n").unwrap();
        let path = dir.path().join("m.toml");
        std::fs::write(&path, "[campaign]\nname = \"t\"\nscene = \"bad.toml\"\n[[sweep]]\nsolver.courant = [0.1]\n")
            .unwrap();
        let e = load(&path, false).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("m.toml:3:") && e.contains("campaign.scene") && e.contains("bad.toml"), "{e}");
    }
}
