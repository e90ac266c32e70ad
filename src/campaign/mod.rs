//! Campaigns: manifests (TOML) with base parameters, sweeps and explicit
//! cases, expanded into resolved cases with stable case ids.
//!
//! `manifest::load` reads a manifest (`read`: structure and types, with the
//! line of every value), expands sweeps and cases into an ordered plan
//! (`expand`), resolves each planned case against the scene file (the same
//! dotted overrides as `mpsdf run --set`) and names it by [`case_id()`].
//! `format` holds the file format's types and `schema` the JSON Schemas
//! derived from them. Format and rules: `schemas/campaign.md`.

mod case_id;
mod expand;
pub mod format;
mod manifest;
mod read;
pub mod schema;

pub use case_id::{canonical_params, case_id, identity};
pub use manifest::{load, parse, Campaign, ManifestError, PlannedCase};
