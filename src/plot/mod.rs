//! TEMPORARY stub of the plotting module (another branch has the real one):
//! the interface `cli::snapshot_cmd` uses, with a placeholder renderer.
//! Drop this file when merging with the real `plot` module.

use std::path::Path;

/// Particles coloured by a value, with fixed particles in grey.
#[derive(Clone, Debug, PartialEq)]
pub struct ParticleField {
    pub title: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub value: Vec<f64>,
    /// "c (1)" or "|u| (m/s)".
    pub value_label: String,
    /// Colour range; None = min..max.
    pub range: Option<(f64, f64)>,
    /// Walls and STATIC particles, grey.
    pub fixed: Vec<(f64, f64)>,
    /// Marker size in pixels; 0 = automatic.
    pub marker_px: u32,
}

#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {cause}")]
pub struct PlotError {
    path: String,
    cause: std::io::Error,
}

/// Placeholder: writes a one-line text file instead of a picture.
pub fn render_particles(field: &ParticleField, path: &Path, size: (u32, u32)) -> Result<(), PlotError> {
    let text = format!("placeholder {}x{}: {} ({} coloured, {} fixed)\n", size.0, size.1, field.title, field.x.len(), field.fixed.len());
    std::fs::write(path, text).map_err(|cause| PlotError { path: path.display().to_string(), cause })
}
