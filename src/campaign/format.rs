//! The campaign manifest file format, as types (`schemas/campaign.md`).
//!
//! These types are the single description of the format: the JSON Schema of
//! `mpsdf schema campaign` is derived from them, and their doc comments are
//! its descriptions. Only [`CampaignTable`] (and the checkpoint policy) are
//! deserialized with serde; `base`, `[[sweep]]` and `[[case]]` hold free
//! dotted keys, which `read` walks by hand so that every value keeps the
//! line it was written on for error messages.

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::Deserialize;

use crate::checkpoint::policy::CheckpointPolicy;

/// The top-level keys of a manifest, in the order they are documented.
/// `read` rejects any other key; a unit test keeps this list and
/// [`ManifestFile`] in step.
pub const TOP_LEVEL_KEYS: [&str; 5] = ["campaign", "base", "checkpoint", "sweep", "case"];

/// A campaign manifest (TOML): a scene file, parameters applied to every
/// case, a checkpoint policy, and the cases, given as sweeps and explicit
/// cases. Parameters are set by the dotted paths of `mpsdf run --set`
/// (`solver.courant`, `scene.spacing`, `scene.walls.0.points`), in the units
/// of the scene file (SI: m, s, kg).
// For the schema only: `read` parses manifests from their spans.
#[derive(JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct ManifestFile {
    pub campaign: CampaignTable,
    /// Overrides applied to every case before its own values (dotted paths,
    /// or nested tables such as `[base.solver]`).
    #[serde(default)]
    pub base: BTreeMap<String, serde_json::Value>,
    /// Checkpoint cadence of every case of the campaign.
    #[serde(default)]
    pub checkpoint: CheckpointPolicy,
    /// Sweeps, expanded in file order before the explicit cases.
    #[serde(default)]
    pub sweep: Vec<SweepTable>,
    /// Explicit cases, after the sweeps, in file order.
    #[serde(default)]
    pub case: Vec<CaseTable>,
}

/// What the campaign is and which scene its cases start from.
#[derive(Clone, Debug, PartialEq, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CampaignTable {
    /// Campaign name: letters, digits, `_`, `.` and `-` only, at most 128 of
    /// them (it names the campaign in the queue and on disk). The label of a
    /// campaign's only case when it has neither sweeps nor cases.
    #[schemars(pattern(r"^[A-Za-z0-9_.-]+$"), length(max = 128))]
    pub name: String,
    /// Scene file (TOML) the cases start from, relative to the manifest's directory.
    #[schemars(length(min = 1))]
    pub scene: String,
    /// Free text: what the campaign is for.
    #[serde(default)]
    pub description: String,
}

/// A sweep: the cartesian product of the value lists of its keys (in the
/// order written, the last key varying fastest). Every other key is a dotted
/// scene path whose value is the non-empty list of values to sweep; one
/// element is one value, which may itself be an array such as a point
/// `[x, y]` (m).
#[derive(JsonSchema)]
pub struct SweepTable {
    /// Prefix of the generated case labels (`LABEL:courant=0.05`).
    #[schemars(length(min = 1))]
    pub label: Option<String>,
    /// Lists of equal length varied together (element i of every list makes
    /// case i of the group); the group is one more factor of the product.
    pub zip: Option<BTreeMap<String, SweepValues>>,
    #[serde(flatten)]
    pub values: BTreeMap<String, SweepValues>,
}

/// The values of one swept key: a non-empty list, or a table of further
/// path segments (`solver.courant = [...]` is the table `solver` with key
/// `courant`).
#[derive(JsonSchema)]
#[serde(untagged)]
pub enum SweepValues {
    /// The values, in sweep order.
    List(#[schemars(length(min = 1))] Vec<serde_json::Value>),
    /// More path segments.
    Table(BTreeMap<String, SweepValues>),
}

/// An explicit case: single values by dotted scene path, applied after `[base]`.
#[derive(JsonSchema)]
pub struct CaseTable {
    /// Case label; generated from the case's values when absent.
    #[schemars(length(min = 1))]
    pub label: Option<String>,
    #[serde(flatten)]
    pub values: BTreeMap<String, serde_json::Value>,
}
