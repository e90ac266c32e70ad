//! Reference solutions (being built).
