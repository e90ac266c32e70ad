//! PNG plots: plain data in (`Chart`, `ParticleField`), a PNG file out.
//!
//! Callers build the data (what tests check: the numbers behind each plot,
//! not the pixels); `scale` turns it into what is drawn (finite points only,
//! non-positive values dropped on log axes, ranges with a margin, colours),
//! and `draw` paints it with plotters' bitmap backend.
//! The font is DejaVu Sans, embedded (`assets/fonts`), so a plot looks the
//! same on every machine and needs no system font lookup.
//! **Boundary:** this module knows nothing of the solver (`sim`), HDF5 or
//! the command line.

mod draw;
pub mod scale;

use std::path::{Path, PathBuf};

/// One axis: its label, with the unit, and whether it is logarithmic.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Axis {
    /// Name with unit, e.g. "t (s)".
    pub label: String,
    /// Logarithmic (base 10); non-positive values are not drawn.
    pub log: bool,
}

/// How a layer's points are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Style {
    Line,
    Markers,
    LineMarkers,
    Dashed,
}

/// One curve or point set of a chart.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Layer {
    /// Legend text; empty for none.
    pub label: String,
    /// (x, y) in the axes' units; non-finite points are not drawn.
    pub points: Vec<(f64, f64)>,
    pub style: Style,
    /// Drawn bold and on top, e.g. a Pareto front.
    pub emphasis: bool,
}

/// An x–y chart with any number of layers.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Chart {
    pub title: String,
    pub x: Axis,
    pub y: Axis,
    pub layers: Vec<Layer>,
}

/// Particles as dots coloured by a value, in metres on both axes.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ParticleField {
    pub title: String,
    /// Positions in m, one entry per coloured particle.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// The colour value, one per particle.
    pub value: Vec<f64>,
    /// Colour-bar label with unit, e.g. "c (1)" or "|u| (m/s)".
    pub value_label: String,
    /// Colour range; None = min..max of the finite values.
    pub range: Option<(f64, f64)>,
    /// Positions in m of walls / STATIC particles, drawn in grey.
    pub fixed: Vec<(f64, f64)>,
    /// Marker radius in pixels, 0 = automatic (from the particle spacing).
    pub marker_px: u32,
}

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("cannot draw {path}: {cause}")]
    Draw { path: PathBuf, cause: String },
    #[error("{0}: nothing finite to plot")]
    Empty(String),
    #[error("image size {0}x{1} is too small to plot")]
    Size(u32, u32),
    /// x, y and value of a `ParticleField` differ in length.
    #[error("{title}: {what}")]
    Mismatch { title: String, what: String },
}

/// One chart to a PNG of `size` pixels.
pub fn render_chart(chart: &Chart, path: &Path, size: (u32, u32)) -> Result<(), PlotError> {
    render_panels(std::slice::from_ref(chart), path, size)
}

/// Charts stacked vertically in one PNG (each panel size.1 / n high).
/// A panel with nothing finite shows its title and says so; the call fails
/// with `Empty` only when every panel is empty.
pub fn render_panels(charts: &[Chart], path: &Path, size: (u32, u32)) -> Result<(), PlotError> {
    let n = charts.len().max(1) as u32;
    if size.0 < 64 || size.1 / n < 48 {
        return Err(PlotError::Size(size.0, size.1));
    }
    let prepared: Vec<Result<scale::PreparedChart, PlotError>> = charts.iter().map(scale::prepare_chart).collect();
    if prepared.iter().all(|p| p.is_err()) {
        let title = charts.iter().map(|c| c.title.as_str()).collect::<Vec<_>>().join(", ");
        return Err(PlotError::Empty(if title.is_empty() { "chart".into() } else { title }));
    }
    register_fonts();
    draw::panels(charts, &prepared, path, size).map_err(|cause| PlotError::Draw { path: path.to_path_buf(), cause })
}

/// Particles as dots coloured by value (viridis), equal aspect ratio
/// (1 m = 1 m), a colour bar with its label, fixed particles grey.
pub fn render_particles(field: &ParticleField, path: &Path, size: (u32, u32)) -> Result<(), PlotError> {
    if size.0 < 200 || size.1 < 100 {
        return Err(PlotError::Size(size.0, size.1));
    }
    let prepared = scale::prepare_particles(field)?;
    register_fonts();
    draw::particles(field, &prepared, path, size).map_err(|cause| PlotError::Draw { path: path.to_path_buf(), cause })
}

/// DejaVu Sans (licence in assets/fonts/LICENSE).
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The family every text style here asks for; registered under plotters'
/// default name too, so nothing falls back to a missing font.
pub(crate) const FONT: &str = "sans-serif";

fn register_fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid font (checked by a test), so this cannot fail.
        let ok = plotters::style::register_font(FONT, plotters::style::FontStyle::Normal, DEJAVU_SANS).is_ok();
        debug_assert!(ok, "the embedded font parses");
    });
}

#[cfg(test)]
mod tests;
