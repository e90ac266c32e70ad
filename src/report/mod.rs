//! The speed–accuracy report of a campaign (issue 6), as plain data: one
//! row per case, the Pareto front of (wall time, error), the observed
//! orders of convergence in l0 and C_u, the cost growth with particle
//! count, the cheapest case within an error budget, and the charts that
//! show them. `mpsdf report` gathers the cases and writes the table, CSV
//! and PNGs; everything here is a pure function of the case summaries, so
//! the numbers behind each plot are tested directly.

pub mod deposit;
pub mod gauge;

use std::collections::BTreeMap;

use serde::Serialize;

use crate::metrics::{observed_order, pareto_front};
use crate::plot::{Axis, Chart, Layer, Style};

/// Parameter paths the report reads (all resolved cases carry them).
pub const SPACING: &str = "scene.spacing";
pub const COURANT: &str = "solver.courant";
pub const RELAXATION: &str = "solver.relaxation_k";

/// One case as the report sees it.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CaseSummary {
    pub case_id: String,
    pub label: String,
    /// Queue state (queued, running, done, failed, diverged, cancelled).
    pub state: String,
    /// Numeric resolved parameters by dotted path.
    pub params: BTreeMap<String, f64>,
    /// Every other resolved parameter, canonical (cases with different
    /// scenes, e.g. an explicit case with another concentration, never
    /// share a fit or a reference comparison).
    #[serde(skip)]
    pub scene_key: String,
    /// Metrics of scope `run` (metrics::Metrics::values) by name.
    pub metrics: BTreeMap<String, f64>,
    /// done / diverged / unphysical / unfinished, and the check that fired.
    pub verdict: String,
    pub check: String,
    /// Relative L2 error of the headline series against the reference case,
    /// and that series' name (None for the reference case itself).
    pub vs_case: Option<(String, f64)>,
}

impl CaseSummary {
    pub fn param(&self, key: &str) -> f64 {
        self.params.get(key).copied().unwrap_or(f64::NAN)
    }

    pub fn metric(&self, key: &str) -> f64 {
        self.metrics.get(key).copied().unwrap_or(f64::NAN)
    }

    /// The error against the scene's own reference: the first of the
    /// front (dam break) and the velocity profile (uniform flow).
    pub fn reference_error(&self) -> Option<(&'static str, f64)> {
        ["front_x", "profile/u"]
            .into_iter()
            .find_map(|s| self.metrics.get(&format!("error.{s}.l2")).filter(|v| v.is_finite()).map(|&v| (s, v)))
    }
}

/// Which error the report ranks by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// Against the scene's reference (data or analytic profile).
    Reference,
    /// Against the campaign's reference case.
    VsCase,
}

/// A fitted power law within one group of cases.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Fit {
    /// What is held fixed, e.g. "C_u = 0.05".
    pub group: String,
    /// Exponent p of y ∝ xᵖ and the prefactor.
    pub exponent: f64,
    pub prefactor: f64,
    pub points: usize,
}

/// The whole report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    pub error_kind: ErrorKind,
    /// Human name of the error, e.g. "front_x relative L2 vs Martin & Moyce".
    pub error_name: String,
    pub cases: Vec<CaseSummary>,
    /// The error each case is ranked by (NaN when it has none).
    pub error: Vec<f64>,
    /// Indices into `cases` of the Pareto front (wall time, error), cheapest first.
    pub pareto: Vec<usize>,
    pub budget: f64,
    /// The cheapest finished case within the budget.
    pub budget_pick: Option<usize>,
    pub order_in_spacing: Vec<Fit>,
    pub order_in_courant: Vec<Fit>,
    /// Wall time against the largest particle count, per C_u.
    pub cost_growth: Vec<Fit>,
    /// (file stem, chart).
    pub charts: Vec<(String, Chart)>,
}

/// Builds the report. `error_kind` None picks the scene reference when any
/// case has one, else the reference case.
pub fn build(cases: Vec<CaseSummary>, error_kind: Option<ErrorKind>, budget: f64, reference_name: &str) -> Report {
    let kind = error_kind.unwrap_or(if cases.iter().any(|c| c.reference_error().is_some()) {
        ErrorKind::Reference
    } else {
        ErrorKind::VsCase
    });
    let finished = |c: &CaseSummary| c.verdict == "done";
    let error: Vec<f64> = cases
        .iter()
        .map(|c| match kind {
            ErrorKind::Reference => c.reference_error().map_or(f64::NAN, |e| e.1),
            ErrorKind::VsCase => c.vs_case.as_ref().map_or(f64::NAN, |e| e.1),
        })
        .collect();
    let error_name = match kind {
        ErrorKind::Reference => {
            let series = cases.iter().find_map(|c| c.reference_error()).map_or("?", |e| e.0);
            format!("{series} relative L2 error vs {reference_name}")
        }
        ErrorKind::VsCase => {
            let series =
                cases.iter().find_map(|c| c.vs_case.as_ref().map(|v| v.0.clone())).unwrap_or_else(|| "?".into());
            format!("{series} relative L2 error vs the reference case")
        }
    };
    let ok: Vec<usize> = (0..cases.len()).filter(|&k| finished(&cases[k]) && error[k].is_finite()).collect();
    let wall: Vec<f64> = cases.iter().map(|c| c.metric("wall_seconds")).collect();
    let front: Vec<usize> = {
        let (cost, err): (Vec<f64>, Vec<f64>) = ok.iter().map(|&k| (wall[k], error[k])).unzip();
        pareto_front(&cost, &err).into_iter().map(|j| ok[j]).collect()
    };
    let budget_pick = ok
        .iter()
        .copied()
        .filter(|&k| error[k] <= budget && wall[k].is_finite())
        .min_by(|&a, &b| wall[a].total_cmp(&wall[b]));
    let order_in_spacing = fits(&cases, &ok, SPACING, SPACING, &|k| error[k]);
    let order_in_courant = fits(&cases, &ok, COURANT, COURANT, &|k| error[k]);
    // Cost needs no error: every finished case counts, the reference case too.
    let timed: Vec<usize> = (0..cases.len()).filter(|&k| finished(&cases[k]) && wall[k].is_finite()).collect();
    let cost_growth = fits(&cases, &timed, "particles_max", SPACING, &|k| wall[k]);

    let mut charts = Vec::new();
    let err_axis = Axis { label: format!("{error_name} (1)"), log: true };
    let wall_axis = Axis { label: "wall time (s)".into(), log: true };
    let mut pareto_layers = vec![Layer {
        label: "cases".into(),
        points: ok.iter().map(|&k| (wall[k], error[k])).collect(),
        style: Style::Markers,
        emphasis: false,
    }];
    pareto_layers.push(Layer {
        label: "Pareto front".into(),
        points: front.iter().map(|&k| (wall[k], error[k])).collect(),
        style: Style::LineMarkers,
        emphasis: true,
    });
    if budget.is_finite() && !ok.is_empty() {
        let (lo, hi) = ok.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &k| (lo.min(wall[k]), hi.max(wall[k])));
        pareto_layers.push(Layer {
            label: format!("budget {:.0} %", 100.0 * budget),
            points: vec![(lo, budget), (hi, budget)],
            style: Style::Dashed,
            emphasis: false,
        });
    }
    charts.push((
        "error_vs_wall".to_string(),
        Chart {
            title: "Error against cost (Pareto front marked)".into(),
            x: wall_axis.clone(),
            y: err_axis.clone(),
            layers: pareto_layers,
        },
    ));
    charts.push((
        "error_vs_spacing".into(),
        fit_chart(
            "Error against particle spacing",
            Axis { label: "l0 (m)".into(), log: true },
            err_axis.clone(),
            &cases,
            &ok,
            SPACING,
            SPACING,
            &order_in_spacing,
            &|k| error[k],
        ),
    ));
    charts.push((
        "error_vs_courant".into(),
        fit_chart(
            "Error against Courant number",
            Axis { label: "C_u (1)".into(), log: true },
            err_axis,
            &cases,
            &ok,
            COURANT,
            COURANT,
            &order_in_courant,
            &|k| error[k],
        ),
    ));
    charts.push((
        "wall_vs_particles".into(),
        fit_chart(
            "Cost growth",
            Axis { label: "particles (1)".into(), log: true },
            wall_axis,
            &cases,
            &timed,
            "particles_max",
            SPACING,
            &cost_growth,
            &|k| wall[k],
        ),
    ));
    if let Some(chart) = stability_chart(&cases) {
        charts.push(("stability".into(), chart));
    }
    Report {
        error_kind: kind,
        error_name,
        cases,
        error,
        pareto: front,
        budget,
        budget_pick,
        order_in_spacing,
        order_in_courant,
        cost_growth,
        charts,
    }
}

/// A parameter, or a metric when it is not a parameter (`particles_max`).
fn value(c: &CaseSummary, key: &str) -> f64 {
    c.params.get(key).or_else(|| c.metrics.get(key)).copied().unwrap_or(f64::NAN)
}

/// The study parameters a campaign varies (more than one value), with
/// their short names.
fn varied(cases: &[CaseSummary]) -> Vec<(&'static str, &'static str)> {
    [(SPACING, "l0"), (COURANT, "C_u"), (RELAXATION, "K")]
        .into_iter()
        .filter(|(key, _)| {
            let mut v: Vec<f64> = cases.iter().map(|c| c.param(key)).filter(|v| v.is_finite()).collect();
            v.sort_by(f64::total_cmp);
            v.dedup();
            v.len() > 1
        })
        .collect()
}

/// Groups `ok` so that every varied study parameter except `free` is held
/// fixed within a group; labelled "C_u = 0.05, K = 5" ("all" when nothing
/// else varies). Sorted by the held values.
fn groups(cases: &[CaseSummary], ok: &[usize], free: &str) -> Vec<(String, Vec<usize>)> {
    let held: Vec<(&str, &str)> = varied(cases).into_iter().filter(|(key, _)| *key != free).collect();
    let key = |k: usize| held.iter().map(|(p, _)| cases[k].param(p)).collect::<Vec<f64>>();
    // The scene most cases share; groups of another scene are named by their first case.
    let common = {
        let mut keys: Vec<&str> = cases.iter().map(|c| c.scene_key.as_str()).collect();
        keys.sort_unstable();
        keys.chunk_by(|a, b| a == b).max_by_key(|run| run.len()).map(|run| run[0]).unwrap_or("")
    };
    let mut out: Vec<(Vec<f64>, &str, Vec<usize>)> = Vec::new();
    for &k in ok {
        let g = key(k);
        let scene = cases[k].scene_key.as_str();
        match out.iter_mut().find(|e| e.1 == scene && e.0.iter().zip(&g).all(|(a, b)| a.total_cmp(b).is_eq())) {
            Some(e) => e.2.push(k),
            None => out.push((g, scene, vec![k])),
        }
    }
    out.sort_by(|a, b| {
        (a.1 != common).cmp(&(b.1 != common)).then_with(|| {
            a.0.iter().zip(&b.0).map(|(x, y)| x.total_cmp(y)).find(|o| o.is_ne()).unwrap_or(std::cmp::Ordering::Equal)
        })
    });
    out.into_iter()
        .map(|(g, scene, members)| {
            let mut label = if held.is_empty() {
                "all".to_string()
            } else {
                held.iter()
                    .zip(&g)
                    .map(|((_, name), v)| format!("{name} = {}", short(*v)))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            if scene != common {
                label = format!("{label} ({})", cases[members[0]].label);
            }
            (label, members)
        })
        .collect()
}

/// Fits y ∝ (value of `x`)ᵖ in each group (`free` varies within it) that
/// has two or more distinct x.
fn fits(cases: &[CaseSummary], ok: &[usize], x: &str, free: &str, y: &dyn Fn(usize) -> f64) -> Vec<Fit> {
    groups(cases, ok, free)
        .into_iter()
        .filter_map(|(group, members)| {
            let xs: Vec<f64> = members.iter().map(|&k| value(&cases[k], x)).collect();
            let ys: Vec<f64> = members.iter().map(|&k| y(k)).collect();
            let (exponent, prefactor) = observed_order(&xs, &ys)?;
            Some(Fit { group, exponent, prefactor, points: members.len() })
        })
        .collect()
}

fn short(v: f64) -> String {
    format!("{}", (v * 1e9).round() / 1e9)
}

#[allow(clippy::too_many_arguments)]
fn fit_chart(
    title: &str,
    x_axis: Axis,
    y_axis: Axis,
    cases: &[CaseSummary],
    ok: &[usize],
    x: &str,
    free: &str,
    fitted: &[Fit],
    y: &dyn Fn(usize) -> f64,
) -> Chart {
    let mut layers = Vec::new();
    for (label, members) in groups(cases, ok, free) {
        let mut points: Vec<(f64, f64)> = members.iter().map(|&k| (value(&cases[k], x), y(k))).collect();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        let legend = match fitted.iter().find(|f| f.group == label) {
            Some(f) => format!("{label}: slope {:.2}", f.exponent),
            None => label,
        };
        layers.push(Layer { label: legend, points, style: Style::LineMarkers, emphasis: false });
    }
    Chart { title: title.into(), x: x_axis, y: y_axis, layers }
}

/// The (C_u, K) plane by verdict, with the seed's bound K = 1/(2 C_u), when
/// the campaign varies both.
pub fn stability_chart(cases: &[CaseSummary]) -> Option<Chart> {
    let distinct = |key: &str| {
        let mut v: Vec<f64> = cases.iter().map(|c| c.param(key)).filter(|v| v.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let (cu, k) = (distinct(COURANT), distinct(RELAXATION));
    if cu.len() < 2 || k.len() < 2 {
        return None;
    }
    let mut layers = Vec::new();
    for class in ["done", "diverged", "unphysical"] {
        let points: Vec<(f64, f64)> =
            cases.iter().filter(|c| c.verdict == class).map(|c| (c.param(COURANT), c.param(RELAXATION))).collect();
        if !points.is_empty() {
            layers.push(Layer { label: class.into(), points, style: Style::Markers, emphasis: class != "done" });
        }
    }
    let (lo, hi) = (cu[0], cu[cu.len() - 1]);
    let bound: Vec<(f64, f64)> =
        (0..=20).map(|j| lo * (hi / lo).powf(j as f64 / 20.0)).map(|c| (c, 1.0 / (2.0 * c))).collect();
    layers.push(Layer {
        label: "seed bound K = 1/(2 C_u)".into(),
        points: bound,
        style: Style::Dashed,
        emphasis: false,
    });
    Some(Chart {
        title: "Stability in (C_u, K)".into(),
        x: Axis { label: "C_u (1)".into(), log: true },
        y: Axis { label: "K (1)".into(), log: true },
        layers,
    })
}

/// The cases that were not done, each with its verdict or state.
pub fn unstable(report: &Report) -> Vec<&CaseSummary> {
    report.cases.iter().filter(|c| c.verdict != "done").collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(id: &str, l0: f64, cu: f64, k: f64, wall: f64, error: f64, verdict: &str) -> CaseSummary {
        CaseSummary {
            case_id: id.into(),
            label: id.into(),
            state: "done".into(),
            params: [(SPACING.to_string(), l0), (COURANT.to_string(), cu), (RELAXATION.to_string(), k)]
                .into_iter()
                .collect(),
            metrics: [
                ("wall_seconds".to_string(), wall),
                ("error.front_x.l2".to_string(), error),
                ("particles_max".to_string(), 1.0 / (l0 * l0)),
            ]
            .into_iter()
            .collect(),
            verdict: verdict.into(),
            check: String::new(),
            vs_case: None,
            scene_key: String::new(),
        }
    }

    /// Error = 2 l0 + 0.1 C_u², wall = 1e-4 / (l0² C_u): known orders, front and pick.
    fn campaign() -> Vec<CaseSummary> {
        let mut v = Vec::new();
        for (i, l0) in [0.04, 0.02, 0.01].into_iter().enumerate() {
            for (j, cu) in [0.05, 0.1, 0.2].into_iter().enumerate() {
                v.push(case(&format!("c{i}{j}"), l0, cu, 5.0, 1e-4 / (l0 * l0 * cu), 2.0 * l0 + 0.1 * cu * cu, "done"));
            }
        }
        v.push(case("bad", 0.01, 0.4, 50.0, 1.0, f64::NAN, "diverged"));
        v
    }

    #[test]
    fn the_numbers_behind_the_plots() {
        let mut cases = campaign();
        // A K-sweep case at l0 = 0.02, C_u = 0.05 must not join the K = 5 fits,
        // nor a case of another scene at the same (l0, C_u, K).
        cases.push(case("k20", 0.02, 0.05, 20.0, 1.0, 0.9, "done"));
        let mut other = case("water", 0.02, 0.05, 5.0, 1.0, 0.9, "done");
        other.scene_key = "c = 0".into();
        cases.push(other);
        let r = build(cases, None, 0.05, "data");
        assert_eq!(r.error_kind, ErrorKind::Reference);
        // Cost ∝ l0⁻² C_u⁻¹, so at fixed C_u the wall time grows as N¹ (N ∝ l0⁻²).
        for f in &r.cost_growth {
            assert!((f.exponent - 1.0).abs() < 1e-9, "{f:?}");
        }
        // At C_u = 0.05 the error is 2 l0 + 0.00025: slope close to 1 (a bit below).
        let f = &r.order_in_spacing[0];
        assert_eq!(f.group, "C_u = 0.05, K = 5");
        assert_eq!(f.points, 3);
        assert!(f.exponent > 0.95 && f.exponent < 1.0, "{f:?}");
        assert_eq!(r.order_in_spacing.len(), 3);
        assert_eq!(r.order_in_courant.len(), 3);
        // Within 5 %: 2 l0 + 0.1 C_u² ≤ 0.05 needs l0 = 0.02 or 0.01; the cheapest is l0 = 0.02, C_u = 0.2.
        assert_eq!(r.cases[r.budget_pick.unwrap()].case_id, "c12");
        // The front is sorted by wall time, error decreasing, and ends at the most accurate case.
        let w: Vec<f64> = r.pareto.iter().map(|&k| r.cases[k].metric("wall_seconds")).collect();
        assert!(w.windows(2).all(|p| p[0] <= p[1]));
        let e: Vec<f64> = r.pareto.iter().map(|&k| r.error[k]).collect();
        assert!(e.windows(2).all(|p| p[0] > p[1]));
        assert_eq!(r.cases[*r.pareto.last().unwrap()].case_id, "c20");
        // The diverged case is on no chart but the stability map; the first chart has every finished case.
        let names: Vec<&str> = r.charts.iter().map(|c| c.0.as_str()).collect();
        assert_eq!(names, ["error_vs_wall", "error_vs_spacing", "error_vs_courant", "wall_vs_particles", "stability"]);
        assert_eq!(r.charts[0].1.layers[0].points.len(), 11);
        assert!(r.charts[1].1.layers.iter().any(|l| l.label == "C_u = 0.05, K = 5 (water)"));
        let stab = &r.charts[4].1;
        assert_eq!(
            stab.layers.iter().map(|l| l.label.as_str()).collect::<Vec<_>>(),
            ["done", "diverged", "seed bound K = 1/(2 C_u)"]
        );
        assert_eq!(stab.layers[1].points, vec![(0.4, 50.0)]);
        let bound = &stab.layers[2].points;
        assert!((bound[0].1 - 10.0).abs() < 1e-12 && (bound[20].1 - 1.25).abs() < 1e-12);
        assert_eq!(unstable(&r).len(), 1);
        assert_eq!(
            r.charts[1].1.layers.iter().map(|l| l.label.as_str()).filter(|l| l.contains("K = 20")).collect::<Vec<_>>(),
            ["C_u = 0.05, K = 20"]
        );
    }

    #[test]
    fn without_a_scene_reference_the_reference_case_ranks() {
        let mut cases = campaign();
        for c in &mut cases {
            c.metrics.remove("error.front_x.l2");
            c.vs_case = Some(("kinetic_energy".into(), 0.5 * c.param(SPACING)));
        }
        // The reference case has no error against itself: it is on no chart.
        cases[6].vs_case = None;
        let r = build(cases, None, 0.05, "data");
        assert_eq!(r.error_kind, ErrorKind::VsCase);
        assert!(r.error_name.starts_with("kinetic_energy"));
        assert!(r.error[6].is_nan());
        assert!(!r.pareto.contains(&6));
        assert_eq!(r.charts[0].1.layers[0].points.len(), 8);
        assert_eq!(r.order_in_spacing[0].points, 2);
        assert_eq!(r.cost_growth[0].points, 3);
        assert!((r.order_in_spacing[0].exponent - 1.0).abs() < 1e-9);
    }
}
