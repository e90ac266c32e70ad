//! Integration tests: one binary, themed modules.

mod active;
mod campaigns;
mod cli;
mod debris;
mod determinism;
mod docs;
mod events;
mod export;
mod frames;
mod hostile;
mod one_d;
mod outflow;
mod plots;
mod queue;
mod report;
mod resume;
mod seed_scenes;
mod slurm;
mod verification;
