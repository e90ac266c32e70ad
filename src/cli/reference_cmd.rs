//! `mpsdf reference uniform-flow`: analytic and ODE reference profiles (stub).

use clap::Args;

#[derive(Args, Debug)]
pub struct ReferenceArgs {}

pub fn run(_a: ReferenceArgs) -> anyhow::Result<u8> {
    anyhow::bail!("not built yet")
}
