//! Painting prepared charts and particle fields with plotters' bitmap
//! backend. Everything numeric was decided in `scale`; this file only
//! places it on pixels. Errors come back as text for `PlotError::Draw`.

use std::path::Path;

use plotters::coord::Shift;
use plotters::element::{Circle, EmptyElement, PathElement, Rectangle, Text};
use plotters::prelude::{
    BitMapBackend, ChartBuilder, DashedLineSeries, DrawingArea, DrawingBackend, IntoDrawingArea, LineSeries,
    SeriesLabelPosition,
};
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{Color, FontTransform, IntoFont, RGBColor, ShapeStyle, TextStyle, BLACK, TRANSPARENT, WHITE};

use super::scale::{self, AxisRange, Coord, PreparedChart, PreparedParticles};
use super::{Chart, ParticleField, PlotError, Style, FONT};

const TITLE_PX: f64 = 20.0;
const LABEL_PX: f64 = 16.0;
const TICK_PX: f64 = 13.0;
const GREY: RGBColor = RGBColor(150, 150, 150);

fn text(px: f64) -> TextStyle<'static> {
    (FONT, px).into_font().color(&BLACK)
}

fn fail<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

pub(super) fn panels(
    charts: &[Chart],
    prepared: &[Result<PreparedChart, PlotError>],
    path: &Path,
    size: (u32, u32),
) -> Result<(), String> {
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(fail)?;
    let areas = root.split_evenly((charts.len().max(1), 1));
    for ((chart, p), area) in charts.iter().zip(prepared).zip(&areas) {
        match p {
            Ok(p) => chart_on(area, chart, p).map_err(fail)?,
            Err(e) => empty_on(area, &chart.title, &e.to_string()).map_err(fail)?,
        }
    }
    root.present().map_err(fail)
}

fn empty_on<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    message: &str,
) -> Result<(), plotters::drawing::DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = area.dim_in_pixel();
    let centre = |px: f64| text(px).pos(Pos::new(HPos::Center, VPos::Center));
    area.draw(&Text::new(title.to_string(), (w as i32 / 2, 16), centre(TITLE_PX)))?;
    area.draw(&Text::new(message.to_string(), (w as i32 / 2, h as i32 / 2), centre(LABEL_PX).color(&GREY)))
}

/// Width of the y tick labels, in pixels, for the longest label.
fn y_label_width(y: &AxisRange) -> u32 {
    let longest = y.ticks(10).iter().map(|v| scale::tick_label(*v).chars().count()).max().unwrap_or(3);
    (longest as f64 * TICK_PX * 0.62) as u32 + 36
}

fn chart_on<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    chart: &Chart,
    p: &PreparedChart,
) -> Result<(), plotters::drawing::DrawingAreaErrorKind<DB::ErrorType>> {
    let mut c = ChartBuilder::on(area)
        .caption(&chart.title, text(TITLE_PX))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(y_label_width(&p.y))
        .build_cartesian_2d(Coord(p.x), Coord(p.y))?;
    c.configure_mesh()
        .x_desc(&chart.x.label)
        .y_desc(&chart.y.label)
        .axis_desc_style(text(LABEL_PX))
        .label_style(text(TICK_PX))
        .x_labels(8)
        .y_labels(6)
        .max_light_lines(4)
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()?;
    for l in &p.layers {
        let colour = RGBColor(l.colour.0, l.colour.1, l.colour.2);
        let width = if l.emphasis { 3 } else { 2 };
        let radius = if l.emphasis { 5 } else { 3 };
        let line = ShapeStyle::from(&colour).stroke_width(width);
        let pts = l.points.clone();
        let anno = match l.style {
            Style::Line => c.draw_series(LineSeries::new(pts, line))?,
            Style::Dashed => c.draw_series(DashedLineSeries::new(pts, 10, 6, line))?,
            Style::Markers => c.draw_series(pts.into_iter().map(|q| Circle::new(q, radius, colour.filled())))?,
            Style::LineMarkers => {
                c.draw_series(LineSeries::new(pts.clone(), line))?;
                c.draw_series(pts.into_iter().map(|q| Circle::new(q, radius, colour.filled())))?
            }
        };
        if p.legend && !l.label.is_empty() {
            let (style, dashed) = (l.style, l.style == Style::Dashed);
            let stroke = if style == Style::Markers { ShapeStyle::from(&TRANSPARENT) } else { line };
            let dot = if matches!(style, Style::Markers | Style::LineMarkers) {
                colour.filled()
            } else {
                ShapeStyle::from(&TRANSPARENT)
            };
            let gap = if dashed { 3 } else { 0 };
            anno.label(&l.label).legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (12 - gap, 0)], stroke)
                    + PathElement::new(vec![(12 + gap, 0), (24, 0)], stroke)
                    + Circle::new((12, 0), radius, dot)
            });
        }
    }
    if p.legend {
        c.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .margin(8)
            .legend_area_size(30)
            .label_font(text(TICK_PX))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .draw()?;
    }
    Ok(())
}

/// Width of the colour-bar strip on the right, in pixels.
const BAR_STRIP: u32 = 130;

pub(super) fn particles(
    field: &ParticleField,
    p: &PreparedParticles,
    path: &Path,
    size: (u32, u32),
) -> Result<(), String> {
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(fail)?;
    let body = root.titled(&field.title, text(TITLE_PX)).map_err(fail)?;
    let (w, _) = body.dim_in_pixel();
    let (main, bar) = body.split_horizontally(w.saturating_sub(BAR_STRIP));
    field_on(&main, field, p).map_err(fail)?;
    colour_bar_on(&bar, field, p).map_err(fail)?;
    root.present().map_err(fail)
}

const MARGIN_PX: u32 = 12;
const X_AREA: u32 = 44;
const Y_AREA: u32 = 64;

/// The axis ranges that make 1 m the same number of pixels both ways in a
/// plotting area of `plot_px`: the bounding box plus a margin, widened in
/// the direction that would otherwise be stretched.
pub(super) fn equal_aspect(x: (f64, f64), y: (f64, f64), plot_px: (u32, u32)) -> (AxisRange, AxisRange) {
    let pad = |(lo, hi): (f64, f64)| {
        let span = (hi - lo).max(1e-9 * (lo.abs() + hi.abs()).max(1e-3));
        (lo - scale::MARGIN * span, hi + scale::MARGIN * span)
    };
    let (x, y) = (pad(x), pad(y));
    let (pw, ph) = (plot_px.0.max(1) as f64, plot_px.1.max(1) as f64);
    // Metres per pixel: the larger of the two fits both.
    let m_per_px = ((x.1 - x.0) / pw).max((y.1 - y.0) / ph);
    let widen = |(lo, hi): (f64, f64), px: f64| {
        let (mid, half) = (0.5 * (lo + hi), 0.5 * m_per_px * px);
        AxisRange { lo: mid - half, hi: mid + half, log: false }
    };
    (widen(x, pw), widen(y, ph))
}

fn field_on<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    field: &ParticleField,
    p: &PreparedParticles,
) -> Result<(), plotters::drawing::DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = area.dim_in_pixel();
    let plot_px = (w.saturating_sub(2 * MARGIN_PX + Y_AREA), h.saturating_sub(2 * MARGIN_PX + X_AREA));
    let (xr, yr) = equal_aspect(p.x, p.y, plot_px);
    let mut c = ChartBuilder::on(area)
        .margin(MARGIN_PX)
        .x_label_area_size(X_AREA)
        .y_label_area_size(Y_AREA)
        .build_cartesian_2d(Coord(xr), Coord(yr))?;
    c.configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .axis_desc_style(text(LABEL_PX))
        .label_style(text(TICK_PX))
        .disable_mesh()
        .draw()?;
    let radius = if field.marker_px > 0 {
        field.marker_px
    } else {
        let px_per_m = plot_px.0 as f64 / (xr.hi - xr.lo);
        let area_px = (p.x.1 - p.x.0) * (p.y.1 - p.y.0) * px_per_m * px_per_m;
        scale::auto_marker_px(p.dots.len() + p.fixed.len(), area_px)
    } as i32;
    c.draw_series(p.fixed.iter().map(|q| Circle::new(*q, radius, GREY.filled())))?;
    c.draw_series(p.dots.iter().map(|&(x, y, f)| {
        let (r, g, b) = scale::viridis(f);
        Circle::new((x, y), radius, RGBColor(r, g, b).filled())
    }))?;
    Ok(())
}

/// The colour bar, drawn by hand (a chart of its own leaves the bar a
/// sliver): the gradient beside the plotting area, tick labels to its
/// right, the value label rotated beyond them.
fn colour_bar_on<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    field: &ParticleField,
    p: &PreparedParticles,
) -> Result<(), plotters::drawing::DrawingAreaErrorKind<DB::ErrorType>> {
    let (_, h) = area.dim_in_pixel();
    let bar = AxisRange { lo: p.range.0, hi: p.range.1, log: false };
    let (x0, x1) = (8, 30);
    let (top, bottom) = (MARGIN_PX as i32, h as i32 - (MARGIN_PX + X_AREA) as i32);
    let y_of = |f: f64| bottom - (f * (bottom - top) as f64).round() as i32;
    const SLICES: usize = 128;
    for k in 0..SLICES {
        let (a, b) = (k as f64 / SLICES as f64, (k + 1) as f64 / SLICES as f64);
        let (r, g, bl) = scale::viridis(0.5 * (a + b));
        area.draw(&Rectangle::new([(x0, y_of(b)), (x1, y_of(a))], RGBColor(r, g, bl).filled()))?;
    }
    area.draw(&Rectangle::new([(x0, top), (x1, bottom)], ShapeStyle::from(&BLACK).stroke_width(1)))?;
    let label = text(TICK_PX).pos(Pos::new(HPos::Left, VPos::Center));
    let mut widest = 0;
    for v in bar.ticks(6) {
        let y = y_of(bar.fraction(v));
        area.draw(&PathElement::new(vec![(x1, y), (x1 + 4, y)], BLACK))?;
        let s = scale::tick_label(v);
        widest = widest.max(s.chars().count());
        area.draw(&Text::new(s, (x1 + 7, y), label.clone()))?;
    }
    let x_desc = x1 + 7 + (widest as f64 * TICK_PX * 0.62) as i32 + 12;
    let desc = text(LABEL_PX).transform(FontTransform::Rotate270).pos(Pos::new(HPos::Center, VPos::Center));
    area.draw(&Text::new(field.value_label.clone(), (x_desc, (top + bottom) / 2), desc))
}
