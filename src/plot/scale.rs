//! What a plot draws, as numbers: the points left after dropping
//! non-finite values (and non-positive ones on log axes), the axis ranges
//! with their margins, tick positions and labels, layer colours, and the
//! viridis colour map. Pure functions, so tests check these and not pixels.

use std::ops::Range;

use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};

use super::{Chart, ParticleField, PlotError, Style};

/// Fraction of the data span added on each side of a linear axis.
pub const MARGIN: f64 = 0.05;

/// One axis as drawn: `lo..hi` in data units, linear or log10.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisRange {
    pub lo: f64,
    pub hi: f64,
    pub log: bool,
}

impl AxisRange {
    /// The range that shows `values` (finite, and positive on a log axis):
    /// linear with `MARGIN` on each side (a degenerate span widened to
    /// ±5 % of the value, or ±1 at 0), log padded out to whole decades.
    pub fn fit(values: impl IntoIterator<Item = f64>, log: bool) -> Option<AxisRange> {
        let (lo, hi) =
            values.into_iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
        if !(lo.is_finite() && hi.is_finite()) {
            return None;
        }
        if log {
            let a = (lo.log10() + 1e-9).floor();
            let mut b = (hi.log10() - 1e-9).ceil();
            if b <= a {
                b = a + 1.0;
            }
            return Some(AxisRange { lo: 10f64.powf(a), hi: 10f64.powf(b), log });
        }
        let span = hi - lo;
        let (lo, hi) = if span > 0.0 {
            (lo - MARGIN * span, hi + MARGIN * span)
        } else {
            let half = if lo == 0.0 { 1.0 } else { 0.05 * lo.abs() };
            (lo - half, hi + half)
        };
        Some(AxisRange { lo, hi, log })
    }

    /// Position of `v` along the axis, 0 at `lo` and 1 at `hi`.
    pub fn fraction(&self, v: f64) -> f64 {
        if self.log {
            (v.log10() - self.lo.log10()) / (self.hi.log10() - self.lo.log10())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        }
    }

    /// At most `max` tick positions inside the range: multiples of 1, 2 or
    /// 5 × 10^k on a linear axis; decades (with 2 and 5 between when there
    /// are few) on a log axis.
    pub fn ticks(&self, max: usize) -> Vec<f64> {
        let max = max.max(2);
        if self.log {
            let (a, b) = ((self.lo.log10() - 1e-9).ceil() as i32, (self.hi.log10() + 1e-9).floor() as i32);
            let decades: Vec<i32> = (a..=b).collect();
            let every = decades.len().div_ceil(max).max(1);
            let mut out: Vec<f64> = decades.iter().step_by(every).map(|&k| 10f64.powi(k)).collect();
            if 3 * decades.len() <= max + 2 {
                for &k in &decades[..decades.len().saturating_sub(1)] {
                    out.extend([2.0, 5.0].map(|m| m * 10f64.powi(k)));
                }
                out.sort_by(f64::total_cmp);
            }
            return out;
        }
        let step = nice_step((self.hi - self.lo) / max as f64);
        let (k0, k1) = ((self.lo / step - 1e-9).ceil() as i64, (self.hi / step + 1e-9).floor() as i64);
        (k0..=k1).map(|k| k as f64 * step).map(|v| if v.abs() < step * 1e-9 { 0.0 } else { v }).collect()
    }
}

/// The smallest 1, 2 or 5 × 10^k at least `raw` (> 0).
fn nice_step(raw: f64) -> f64 {
    if !(raw > 0.0 && raw.is_finite()) {
        return 1.0;
    }
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * p).find(|s| *s >= raw * (1.0 - 1e-12)).unwrap_or(10.0 * p)
}

/// A tick label: short, no float noise (0.30000000000000004 → "0.3"),
/// exponent form for very small or large magnitudes.
pub fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.3e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = m.trim_end_matches('0').trim_end_matches('.');
        return format!("{m}e{e}");
    }
    let s = format!("{v:.6}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// plotters' view of an `AxisRange`: our mapping, ticks and labels.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Coord(pub AxisRange);

impl Ranged for Coord {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let f = self.0.fraction(*value);
        let px = limit.0 as f64 + f * (limit.1 - limit.0) as f64;
        px.clamp(-1e6, 1e6).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        self.0.ticks(hint.max_num_points())
    }

    fn range(&self) -> Range<f64> {
        self.0.lo..self.0.hi
    }
}

impl ValueFormatter<f64> for Coord {
    fn format_ext(&self, value: &f64) -> String {
        tick_label(*value)
    }
}

/// A layer as drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct PreparedLayer {
    /// Index in `Chart::layers` (fixes the colour).
    pub index: usize,
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
    pub emphasis: bool,
    pub colour: (u8, u8, u8),
}

/// A chart as drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct PreparedChart {
    pub x: AxisRange,
    pub y: AxisRange,
    /// Non-empty layers, emphasised ones last (drawn on top).
    pub layers: Vec<PreparedLayer>,
    /// A legend is drawn when there is more than one layer or any label.
    pub legend: bool,
}

/// Whether (x, y) can be drawn on these axes.
pub fn drawable(p: (f64, f64), x_log: bool, y_log: bool) -> bool {
    p.0.is_finite() && p.1.is_finite() && (!x_log || p.0 > 0.0) && (!y_log || p.1 > 0.0)
}

/// Distinct colours per layer (matplotlib's tab10), repeating after ten.
pub const PALETTE: [(u8, u8, u8); 10] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
];

/// The points, ranges and colours of `chart`; `Empty` if no layer has a
/// drawable point.
pub fn prepare_chart(chart: &Chart) -> Result<PreparedChart, PlotError> {
    let (x_log, y_log) = (chart.x.log, chart.y.log);
    let mut layers: Vec<PreparedLayer> = chart
        .layers
        .iter()
        .enumerate()
        .map(|(index, l)| PreparedLayer {
            index,
            label: l.label.clone(),
            points: l.points.iter().copied().filter(|p| drawable(*p, x_log, y_log)).collect(),
            style: l.style,
            emphasis: l.emphasis,
            colour: PALETTE[index % PALETTE.len()],
        })
        .filter(|l| !l.points.is_empty())
        .collect();
    layers.sort_by_key(|l| l.emphasis);
    let all = || layers.iter().flat_map(|l| l.points.iter());
    let (Some(x), Some(y)) = (AxisRange::fit(all().map(|p| p.0), x_log), AxisRange::fit(all().map(|p| p.1), y_log))
    else {
        return Err(PlotError::Empty(if chart.title.is_empty() { chart.y.label.clone() } else { chart.title.clone() }));
    };
    let legend = chart.layers.len() > 1 || chart.layers.iter().any(|l| !l.label.is_empty());
    Ok(PreparedChart { x, y, layers, legend })
}

/// A particle field as drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct PreparedParticles {
    /// Coloured particles: position and the colour fraction in 0..=1.
    pub dots: Vec<(f64, f64, f64)>,
    pub fixed: Vec<(f64, f64)>,
    /// Colour range (value at fraction 0 and 1).
    pub range: (f64, f64),
    /// Bounding box of everything drawn, in m.
    pub x: (f64, f64),
    pub y: (f64, f64),
}

/// The drawable particles (finite position and value), their colour
/// fractions and the bounding box.
pub fn prepare_particles(field: &ParticleField) -> Result<PreparedParticles, PlotError> {
    if field.x.len() != field.y.len() || field.x.len() != field.value.len() {
        let what =
            format!("{} x, {} y and {} values differ in length", field.x.len(), field.y.len(), field.value.len());
        return Err(PlotError::Mismatch { title: field.title.clone(), what });
    }
    let finite: Vec<(f64, f64, f64)> = (0..field.x.len())
        .map(|i| (field.x[i], field.y[i], field.value[i]))
        .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
        .collect();
    let fixed: Vec<(f64, f64)> = field.fixed.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
    let bbox = |f: &dyn Fn(&(f64, f64)) -> f64| {
        finite
            .iter()
            .map(|p| (p.0, p.1))
            .chain(fixed.iter().copied())
            .map(|p| f(&p))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
    };
    let (x, y) = (bbox(&|p| p.0), bbox(&|p| p.1));
    if !x.0.is_finite() {
        return Err(PlotError::Empty(field.title.clone()));
    }
    let range = match field.range {
        Some((a, b)) if a.is_finite() && b.is_finite() => (a.min(b), a.max(b)),
        _ => finite.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.2), hi.max(p.2))),
    };
    let range = if !range.0.is_finite() {
        (0.0, 1.0)
    } else if range.1 > range.0 {
        range
    } else {
        let half = if range.0 == 0.0 { 0.5 } else { 0.05 * range.0.abs() };
        (range.0 - half, range.1 + half)
    };
    let dots =
        finite.into_iter().map(|(px, py, v)| (px, py, ((v - range.0) / (range.1 - range.0)).clamp(0.0, 1.0))).collect();
    Ok(PreparedParticles { dots, fixed, range, x, y })
}

/// Viridis at `f` in 0..=1 (matplotlib's map at 11 stops, linearly
/// interpolated; f outside is clamped, NaN gives the low end).
pub fn viridis(f: f64) -> (u8, u8, u8) {
    const STOPS: [(u8, u8, u8); 11] = [
        (68, 1, 84),
        (72, 36, 117),
        (65, 68, 135),
        (53, 95, 141),
        (42, 120, 142),
        (33, 145, 140),
        (34, 168, 132),
        (68, 191, 112),
        (122, 209, 81),
        (189, 223, 38),
        (253, 231, 37),
    ];
    let f = if f.is_nan() { 0.0 } else { f.clamp(0.0, 1.0) } * 10.0;
    let k = (f.floor() as usize).min(9);
    let w = f - k as f64;
    let mix = |a: u8, b: u8| (a as f64 + w * (b as f64 - a as f64)).round() as u8;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    (mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Marker radius in pixels for about `n` particles over `area_px` pixels
/// of bounding box: 0.4 of the mean spacing (so neighbours do not touch),
/// 1 to 6 px.
pub fn auto_marker_px(n: usize, area_px: f64) -> u32 {
    if n == 0 || area_px.is_nan() || area_px <= 0.0 {
        return 2;
    }
    (0.4 * (area_px / n as f64).sqrt()).round().clamp(1.0, 6.0) as u32
}
