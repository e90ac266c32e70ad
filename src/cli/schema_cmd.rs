//! `mpsdf schema [campaign|scene]`: prints the JSON Schema generated from the Rust types.

use std::io::Write;

use clap::{Args, ValueEnum};

use crate::campaign::schema;

/// Which file format.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum SchemaKind {
    /// Campaign manifests (`campaigns/demo.toml`).
    Campaign,
    /// Scene files (`campaigns/dam-break.toml`).
    Scene,
}

#[derive(Args, Debug)]
pub struct SchemaArgs {
    /// The format whose schema to print.
    #[arg(value_enum, default_value_t = SchemaKind::Campaign)]
    pub kind: SchemaKind,
}

pub fn run(a: SchemaArgs) -> anyhow::Result<u8> {
    let value = match a.kind {
        SchemaKind::Campaign => schema::campaign_schema(),
        SchemaKind::Scene => schema::scene_schema(),
    };
    let mut out = std::io::stdout().lock();
    out.write_all(schema::pretty(&value).as_bytes())?;
    out.flush()?;
    Ok(0)
}
