//! `mpsdf schema [campaign|scene]`: prints the JSON Schema generated from the Rust types.

use clap::Args;

#[derive(Args, Debug)]
pub struct SchemaArgs {}

pub fn run(_a: SchemaArgs) -> anyhow::Result<u8> {
    anyhow::bail!("not built yet")
}
