//! Integration tests: one binary, themed modules.

mod campaigns;
mod cli;
mod debris;
mod determinism;
mod docs;
mod queue;
mod resume;
mod verification;
