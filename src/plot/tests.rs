//! The numbers behind each plot (`scale`), and one real render per kind.

use super::scale::{self, AxisRange};
use super::*;

fn axis(label: &str, log: bool) -> Axis {
    Axis { label: label.into(), log }
}

fn layer(label: &str, points: Vec<(f64, f64)>, style: Style) -> Layer {
    Layer { label: label.into(), points, style, emphasis: false }
}

fn chart(layers: Vec<Layer>, x_log: bool, y_log: bool) -> Chart {
    Chart { title: "test".into(), x: axis("t (s)", x_log), y: axis("u (m/s)", y_log), layers }
}

#[test]
fn the_embedded_font_parses() {
    assert!(plotters::style::register_font("mpsdf-test", plotters::style::FontStyle::Normal, DEJAVU_SANS).is_ok());
}

#[test]
fn non_finite_points_are_dropped_and_the_range_has_a_margin() {
    let c = chart(
        vec![layer("", vec![(0.0, 1.0), (f64::NAN, 2.0), (1.0, f64::INFINITY), (2.0, 3.0)], Style::Line)],
        false,
        false,
    );
    let p = scale::prepare_chart(&c).unwrap();
    assert_eq!(p.layers[0].points, vec![(0.0, 1.0), (2.0, 3.0)]);
    assert_eq!(p.x, AxisRange { lo: -0.1, hi: 2.1, log: false });
    assert!((p.y.lo - 0.9).abs() < 1e-12 && (p.y.hi - 3.1).abs() < 1e-12, "{:?}", p.y);
    assert!(!p.legend, "one unlabelled layer has no legend");
}

#[test]
fn log_axes_drop_non_positive_values_and_span_whole_decades() {
    let c = chart(
        vec![layer("a", vec![(0.0, 1.0), (1.0, 0.002), (2.0, -1.0), (3.0, 0.5), (-1.0, 3.0)], Style::Markers)],
        true,
        true,
    );
    let p = scale::prepare_chart(&c).unwrap();
    assert_eq!(p.layers[0].points, vec![(1.0, 0.002), (3.0, 0.5)]);
    assert_eq!(p.y, AxisRange { lo: 1e-3, hi: 1.0, log: true });
    assert_eq!(p.x, AxisRange { lo: 1.0, hi: 10.0, log: true });
    assert_eq!(p.y.ticks(10), vec![1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 0.1, 0.2, 0.5, 1.0]);
    assert!(p.legend, "a labelled layer has a legend");
}

#[test]
fn nothing_drawable_is_empty() {
    let c = chart(vec![layer("", vec![(1.0, 0.0), (f64::NAN, 1.0)], Style::Line)], false, true);
    assert!(matches!(scale::prepare_chart(&c), Err(PlotError::Empty(t)) if t == "test"));
    let none = chart(vec![], false, false);
    assert!(matches!(scale::prepare_chart(&none), Err(PlotError::Empty(_))));
    let dir = tempfile::tempdir().unwrap();
    assert!(matches!(render_chart(&c, &dir.path().join("x.png"), (400, 300)), Err(PlotError::Empty(_))));
}

#[test]
fn layers_get_distinct_colours_and_emphasis_is_drawn_last() {
    let mut front = layer("front", vec![(0.0, 0.0)], Style::LineMarkers);
    front.emphasis = true;
    let c = chart(
        vec![front, layer("b", vec![(1.0, 1.0)], Style::Line), layer("c", vec![(2.0, 2.0)], Style::Dashed)],
        false,
        false,
    );
    let p = scale::prepare_chart(&c).unwrap();
    assert_eq!(p.layers.iter().map(|l| l.index).collect::<Vec<_>>(), vec![1, 2, 0]);
    let mut colours: Vec<_> = p.layers.iter().map(|l| l.colour).collect();
    colours.dedup();
    assert_eq!(colours.len(), 3);
}

#[test]
fn degenerate_spans_widen() {
    assert_eq!(AxisRange::fit([2.0, 2.0], false), Some(AxisRange { lo: 1.9, hi: 2.1, log: false }));
    assert_eq!(AxisRange::fit([0.0], false), Some(AxisRange { lo: -1.0, hi: 1.0, log: false }));
    assert_eq!(AxisRange::fit([10.0], true), Some(AxisRange { lo: 10.0, hi: 100.0, log: true }));
    assert_eq!(AxisRange::fit([], false), None);
}

#[test]
fn linear_ticks_are_round_and_labels_have_no_float_noise() {
    let r = AxisRange { lo: -0.13, hi: 1.07, log: false };
    assert_eq!(r.ticks(8), vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]);
    assert_eq!(
        r.ticks(8).iter().map(|v| scale::tick_label(*v)).collect::<Vec<_>>(),
        ["0", "0.2", "0.4", "0.6", "0.8", "1"]
    );
    assert_eq!(scale::tick_label(0.30000000000000004), "0.3");
    assert_eq!(scale::tick_label(2.5e-5), "2.5e-5");
    assert_eq!(scale::tick_label(120000.0), "1.2e5");
    assert_eq!(scale::tick_label(-40.0), "-40");
}

#[test]
fn viridis_ends_and_middle() {
    assert_eq!(scale::viridis(0.0), (68, 1, 84));
    assert_eq!(scale::viridis(1.0), (253, 231, 37));
    assert_eq!(scale::viridis(0.5), (33, 145, 140));
    assert_eq!(scale::viridis(-3.0), scale::viridis(0.0));
    assert_eq!(scale::viridis(f64::NAN), scale::viridis(0.0));
}

fn field() -> ParticleField {
    let mut x = Vec::new();
    let mut y = Vec::new();
    let mut value = Vec::new();
    for i in 0..40 {
        for j in 0..10 {
            x.push(0.01 * i as f64);
            y.push(0.01 * (j + 1) as f64);
            value.push(i as f64 * 0.01);
        }
    }
    x.push(f64::NAN);
    y.push(0.0);
    value.push(1.0);
    let fixed = (0..45).map(|i| (0.01 * i as f64 - 0.02, 0.0)).collect();
    ParticleField {
        title: "dam".into(),
        x,
        y,
        value,
        value_label: "|u| (m/s)".into(),
        range: None,
        fixed,
        marker_px: 0,
    }
}

#[test]
fn particle_colours_span_the_value_range_and_non_finite_particles_are_dropped() {
    let f = field();
    let p = scale::prepare_particles(&f).unwrap();
    assert_eq!(p.dots.len(), 400);
    assert_eq!(p.range, (0.0, 0.39));
    assert_eq!(p.dots[0].2, 0.0);
    assert_eq!(p.dots[399].2, 1.0);
    assert_eq!(p.x, (-0.02, 0.42));
    assert_eq!(p.y, (0.0, 0.1));
    let fixed_range = ParticleField { range: Some((0.0, 0.78)), ..f.clone() };
    assert_eq!(scale::prepare_particles(&fixed_range).unwrap().dots[399].2, 0.5);
    let short = ParticleField { value: vec![1.0], ..f };
    assert!(matches!(scale::prepare_particles(&short), Err(PlotError::Mismatch { .. })));
}

#[test]
fn particle_axes_have_equal_metres_per_pixel() {
    let (x, y) = super::draw::equal_aspect((0.0, 4.0), (0.0, 0.5), (800, 400));
    let (mx, my) = ((x.hi - x.lo) / 800.0, (y.hi - y.lo) / 400.0);
    assert!((mx - my).abs() < 1e-12 * mx, "{mx} vs {my}");
    assert!(x.lo < 0.0 && x.hi > 4.0 && y.lo < 0.0 && y.hi > 0.5);
}

fn is_png(path: &std::path::Path) -> bool {
    let bytes = std::fs::read(path).unwrap();
    bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 4000
}

#[test]
fn renders_pngs() {
    let dir = tempfile::tempdir().unwrap();
    let sine: Vec<(f64, f64)> = (0..200).map(|k| (k as f64 * 0.01, (k as f64 * 0.05).sin())).collect();
    let c = chart(
        vec![
            layer("this run", sine.clone(), Style::Line),
            layer("reference", sine.iter().map(|p| (p.0, 0.8 * p.1)).collect(), Style::Dashed),
        ],
        false,
        false,
    );
    let one = dir.path().join("one.png");
    render_chart(&c, &one, (800, 500)).unwrap();
    assert!(is_png(&one));
    let log =
        chart(vec![layer("", sine.iter().map(|p| (p.0, p.1.abs() + 1e-3)).collect(), Style::Markers)], false, true);
    let empty = chart(vec![layer("", vec![(f64::NAN, 1.0)], Style::Line)], false, false);
    let panels = dir.path().join("panels.png");
    render_panels(&[c, log, empty], &panels, (800, 900)).unwrap();
    assert!(is_png(&panels));
    let particles = dir.path().join("particles.png");
    render_particles(&field(), &particles, (900, 400)).unwrap();
    assert!(is_png(&particles));
    if let Some(keep) = std::env::var_os("MPSDF_PLOT_KEEP") {
        for n in ["one.png", "panels.png", "particles.png"] {
            std::fs::copy(dir.path().join(n), std::path::Path::new(&keep).join(n)).unwrap();
        }
    }
}
