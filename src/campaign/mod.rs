//! Campaigns: manifests (TOML) with base parameters, sweeps and explicit
//! cases, expanded into resolved cases with stable case ids.
