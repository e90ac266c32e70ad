//! Two runs of one scene compared at a discharge gauge (issue 12 item 5:
//! what a coarser Courant number or spacing costs downstream): q, q_s, c_t
//! and c_v of each other run against the base over the `span` after the
//! base's arrival, at the same times and at the same times after each run's
//! own arrival, and the difference of the arrival times.

use serde::Serialize;

use crate::metrics::{deviation, Deviation};
use crate::output::results::Results;

/// The gauge quantities compared, with their units.
pub const QUANTITIES: [(&str, &str); 4] = [("q", "m^2/s"), ("q_s", "m^2/s"), ("c_t", "1"), ("c_v", "1")];

/// One quantity of one run against the base.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct QuantityError {
    pub name: &'static str,
    pub units: &'static str,
    /// At the base's sample times in the window (None: no sample to compare, or the base is all zero there).
    pub same_time: Option<Deviation>,
    /// The other run shifted by the arrival difference: the shape, without the lag.
    pub after_arrival: Option<Deviation>,
}

/// One run against the base at one gauge.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GaugeComparison {
    pub label: String,
    /// Arrival time at the gauge (s): the run's `arrival.<gauge>` attribute,
    /// else (an unfinished run) the first sample with q > 0.
    pub arrival: f64,
    /// This run's arrival minus the base's (s).
    pub arrival_difference: f64,
    /// The base's window actually compared (s): [arrival, arrival + span],
    /// cut at the end of the base's record.
    pub window: (f64, f64),
    pub quantities: Vec<QuantityError>,
}

/// The base run and every other against it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    pub gauge: String,
    /// Length of the window after the base's arrival (s).
    pub span: f64,
    pub base: String,
    pub base_arrival: f64,
    pub runs: Vec<GaugeComparison>,
}

/// A gauge series of a run: `<gauge>/<name>`, sampled at the run's `t`
/// (the gauge's `t` is a link to it).
fn gauge_series<'a>(label: &str, r: &'a Results, gauge: &str, name: &str) -> Result<&'a [f64], String> {
    if name == "t" {
        return r.series("t").ok_or_else(|| format!("{label}: no /series/t"));
    }
    r.series(&format!("{gauge}/{name}")).ok_or_else(|| format!("{label}: no gauge series /series/{gauge}/{name}"))
}

/// When the flow reached the gauge (s), as [`GaugeComparison::arrival`] says.
pub fn arrival(label: &str, r: &Results, gauge: &str) -> Result<f64, String> {
    if let Some(t) = r.run_real(&format!("arrival.{gauge}")) {
        return Ok(t);
    }
    let (t, q) = (gauge_series(label, r, gauge, "t")?, gauge_series(label, r, gauge, "q")?);
    t.iter()
        .zip(q)
        .find(|(_, &q)| q > 0.0)
        .map(|(&t, _)| t)
        .ok_or_else(|| format!("{label}: the flow never reached {gauge}"))
}

/// Compares each of `others` with `base` (label, results) at `gauge` over
/// `span` seconds (> 0) after the base's arrival.
pub fn compare(
    base: (&str, &Results),
    others: &[(&str, &Results)],
    gauge: &str,
    span: f64,
) -> Result<Comparison, String> {
    if !(span > 0.0) {
        return Err(format!("the span after arrival must be positive, not {span} s"));
    }
    let (base_label, b) = base;
    let t_a = arrival(base_label, b, gauge)?;
    let bt = gauge_series(base_label, b, gauge, "t")?;
    let end = bt.last().copied().unwrap_or(f64::NAN).min(t_a + span);
    let in_window: Vec<usize> = (0..bt.len()).filter(|&k| bt[k] >= t_a && bt[k] <= end).collect();
    let rx: Vec<f64> = in_window.iter().map(|&k| bt[k]).collect();
    let mut runs = Vec::new();
    for &(label, r) in others {
        let t_o = arrival(label, r, gauge)?;
        let t = gauge_series(label, r, gauge, "t")?;
        let shifted: Vec<f64> = t.iter().map(|t| t - (t_o - t_a)).collect();
        let mut quantities = Vec::new();
        for (name, units) in QUANTITIES {
            let ry: Vec<f64> = in_window
                .iter()
                .map(|&k| gauge_series(base_label, b, gauge, name).map(|y| y[k]))
                .collect::<Result<_, _>>()?;
            let y = gauge_series(label, r, gauge, name)?;
            quantities.push(QuantityError {
                name,
                units,
                same_time: deviation(t, y, &rx, &ry),
                after_arrival: deviation(&shifted, y, &rx, &ry),
            });
        }
        runs.push(GaugeComparison {
            label: label.to_string(),
            arrival: t_o,
            arrival_difference: t_o - t_a,
            window: (t_a, end),
            quantities,
        });
    }
    Ok(Comparison { gauge: gauge.to_string(), span, base: base_label.to_string(), base_arrival: t_a, runs })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::AttrValue;

    /// A gauge record sampled every 0.1 s to `end`: a front at `arrive`, then
    /// q = 0.02 (1 + sin t) m²/s and c_t = c_v = 0.2 + 0.01 t.
    fn run(arrive: f64, end: f64, attribute: bool) -> Results {
        let t: Vec<f64> = (0..=(end * 10.0).round() as usize).map(|k| k as f64 * 0.1).collect();
        let on = |t: f64| t >= arrive - 1e-9;
        let q: Vec<f64> = t.iter().map(|&t| if on(t) { 0.02 * (1.0 + (t - arrive).sin()) } else { 0.0 }).collect();
        let c: Vec<f64> = t.iter().map(|&t| if on(t) { 0.2 + 0.01 * (t - arrive) } else { f64::NAN }).collect();
        let qs: Vec<f64> = q.iter().zip(&c).map(|(q, c)| if c.is_nan() { 0.0 } else { q * c }).collect();
        let mut r = Results::default();
        r.series.insert("t".into(), t);
        for (name, v) in [("q", q), ("q_s", qs), ("c_t", c.clone()), ("c_v", c)] {
            r.series.insert(format!("downstream/{name}"), v);
        }
        if attribute {
            r.run.push(("arrival.downstream".into(), AttrValue::Real(arrive)));
        }
        r
    }

    #[test]
    fn a_late_copy_differs_at_the_same_times_and_not_after_its_own_arrival() {
        let (base, late) = (run(2.0, 10.0, true), run(2.5, 10.0, false));
        let c = compare(("base", &base), &[("late", &late)], "downstream", 5.0).unwrap();
        assert_eq!(c.base_arrival, 2.0);
        let r = &c.runs[0];
        assert!((r.arrival - 2.5).abs() < 1e-12 && (r.arrival_difference - 0.5).abs() < 1e-12, "{r:?}");
        assert_eq!(r.window, (2.0, 7.0));
        for q in &r.quantities {
            let (same, after) = (q.same_time.unwrap(), q.after_arrival.unwrap());
            assert!(after.l2 < 1e-9, "{}: the shape is the same: {after:?}", q.name);
            assert!(same.l2 > 1e-3, "{}: the lag shows at the same times: {same:?}", q.name);
            // c_t is NaN before the late run's arrival: only finite samples count.
            assert_eq!(after.points, 51, "{}", q.name);
        }
        let c = compare(("base", &base), &[("same", &base)], "downstream", 5.0).unwrap();
        assert!(c.runs[0].quantities.iter().all(|q| q.same_time.unwrap().l2 == 0.0));
    }

    #[test]
    fn the_window_ends_with_the_base_record_and_errors_name_what_is_missing() {
        let (base, other) = (run(8.0, 10.0, true), run(8.0, 20.0, true));
        let c = compare(("base", &base), &[("other", &other)], "downstream", 10.0).unwrap();
        assert_eq!(c.runs[0].window, (8.0, 10.0));
        assert_eq!(c.runs[0].quantities[0].same_time.unwrap().points, 21);
        let e = compare(("base", &base), &[("other", &other)], "x7m", 10.0).unwrap_err();
        assert!(e.contains("base") && e.contains("/series/x7m/"), "{e}");
        let never = run(30.0, 10.0, false);
        let e = compare(("dry", &never), &[], "downstream", 10.0).unwrap_err();
        assert!(e.contains("dry") && e.contains("never reached downstream"), "{e}");
        assert!(compare(("base", &base), &[], "downstream", 0.0).unwrap_err().contains("positive"));
    }
}
