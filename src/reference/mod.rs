//! Reference solutions the particle model is checked against (MODEL.md §5.5,
//! §10.5): steady uniform debris flow on a slope, over a rigid bed (closed
//! form) and over an erodible bed (the equilibrium ODE).
//!
//! Pure computation on top of [`crate::sim::egashira`]; the command line
//! prints them (`mpsdf reference uniform-flow`).

pub mod interp;
pub mod uniform_flow;

pub use uniform_flow::{
    discharge, erodible_bed, rigid_bed, velocity_scale, ErodibleProfile, ReferenceError, RigidProfile,
};
