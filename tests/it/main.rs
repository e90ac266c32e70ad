//! Integration tests: one binary, themed modules.

mod cli;
mod determinism;
mod verification;
