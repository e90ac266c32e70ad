//! Figures of merit of a finished case (issue 6): what it cost, how it
//! ended, and how far its series lie from a reference. Pure functions of
//! the run's [`Results`]; `engine::job` writes them to `/metrics` and
//! `/reference` of `results.h5`, the worker to the queue database, and
//! `mpsdf report` compares the cases of a campaign with one of them.
//!
//! References a scene carries by itself:
//! - a `[scene.gauges.front]` (the dam break, MODEL.md §10.4): `front_x`
//!   against Martin & Moyce (1952), a = 2.25 in, T ≤ 3, in metres and seconds;
//! - a `[scene.gauges.profile]` (uniform flow, §10.5): the steady u(z) and
//!   c(z) against the closed form (rigid bed) or the equilibrium ODE
//!   (erodible bed), over the ζ window the validation checks, and U.

pub mod deviation;
pub mod verdict;

use serde::Serialize;

use crate::output::{AttrValue, ReferenceCurve, Results};
use crate::scene::Case;
use crate::sim::stages::timestep::Limit;
use crate::validate::dam_break::{self, MARTIN_MOYCE_CSV};
use crate::validate::uniform_flow;
pub use deviation::{deviation, observed_order, pareto_front, Deviation};
pub use verdict::{classify, Verdict};

/// One series (or profile) against one reference.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SeriesError {
    /// `front_x`, `profile/u`, `downstream/q`, …
    pub series: String,
    pub source: String,
    #[serde(flatten)]
    pub deviation: Deviation,
}

/// What a run cost.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Cost {
    /// Wall-clock time of all attempts (s).
    pub wall_seconds: f64,
    pub steps: u64,
    /// Simulated time reached (s).
    pub sim_time: f64,
    /// sim_time / steps (s).
    pub mean_dt: f64,
    /// Σ over steps of the particles simulated (mobile, STATIC, wall and
    /// dummy), counted per output interval at its closing sample.
    pub particle_steps: f64,
    /// Largest number of mobile particles at a sample, and of all particles.
    pub mobile_max: f64,
    pub particles_max: f64,
    /// Steps bound by each stability limit (names of `Limit::name`).
    pub limit_steps: Vec<(&'static str, u64)>,
}

impl Cost {
    /// The limit that bound most steps.
    pub fn binding_limit(&self) -> &'static str {
        self.limit_steps.iter().fold(("", 0), |best, &(n, c)| if c > best.1 { (n, c) } else { best }).0
    }
}

/// Everything measured of one case.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Metrics {
    pub verdict: Verdict,
    pub cost: Cost,
    pub errors: Vec<SeriesError>,
    /// Extra scalar errors (e.g. `error.mean_velocity.rel`, `error.front_x.max_shifted`).
    pub scalars: Vec<(String, f64)>,
    #[serde(skip)]
    pub references: Vec<ReferenceCurve>,
    /// Why a reference could not be compared (the scene had one).
    pub notes: Vec<String>,
}

impl Metrics {
    /// Flat attributes for `/metrics` (and the database): `verdict`,
    /// `verdict_check`, `verdict_detail`, cost names, `steps_bound.<limit>`,
    /// `error.<series>.l2|max|points`, `error.<series>.source`, the scalars.
    pub fn attributes(&self) -> Vec<(String, AttrValue)> {
        let mut a: Vec<(String, AttrValue)> = self.texts().into_iter().map(|(k, v)| (k, AttrValue::Text(v))).collect();
        for (k, v) in self.values() {
            a.push((k, AttrValue::Real(v)));
        }
        for e in &self.errors {
            a.push((format!("error.{}.source", e.series), AttrValue::Text(e.source.clone())));
        }
        a
    }

    /// The words the database stores beside the numbers.
    pub fn texts(&self) -> Vec<(String, String)> {
        vec![
            ("verdict".into(), self.verdict.class().into()),
            ("verdict_check".into(), self.verdict.check().into()),
            ("verdict_detail".into(), self.verdict.detail().into()),
            ("binding_limit".into(), self.cost.binding_limit().into()),
        ]
    }

    /// The numeric figures by name (what the database stores).
    pub fn values(&self) -> Vec<(String, f64)> {
        let c = &self.cost;
        let mut v = vec![
            ("wall_seconds".to_string(), c.wall_seconds),
            ("steps".into(), c.steps as f64),
            ("sim_time".into(), c.sim_time),
            ("mean_dt".into(), c.mean_dt),
            ("particle_steps".into(), c.particle_steps),
            ("mobile_max".into(), c.mobile_max),
            ("particles_max".into(), c.particles_max),
        ];
        v.extend(c.limit_steps.iter().map(|(n, s)| (format!("steps_bound.{n}"), *s as f64)));
        for e in &self.errors {
            v.push((format!("error.{}.l2", e.series), e.deviation.l2));
            v.push((format!("error.{}.max", e.series), e.deviation.max));
            v.push((format!("error.{}.points", e.series), e.deviation.points as f64));
        }
        v.extend(self.scalars.iter().cloned());
        v
    }

    /// The error a study ranks cases by: the first reference comparison.
    pub fn primary(&self) -> Option<&SeriesError> {
        self.errors.first()
    }
}

/// Measures a finished (or diverged) run of `case`.
pub fn evaluate(case: &Case, r: &Results) -> Metrics {
    let mixture = crate::scene::build::solver_params(&case.file, crate::sim::neighbors::SearchMethod::Cells).mixture;
    let l0 = case.file.scene.spacing;
    let verdict = classify(r, mixture.c_star, l0);
    let mut m = Metrics {
        verdict,
        cost: cost(r, l0),
        errors: Vec::new(),
        scalars: Vec::new(),
        references: Vec::new(),
        notes: Vec::new(),
    };
    if case.file.scene.gauges.front.is_some() {
        dam_break_reference(case, r, &mut m);
    }
    if case.file.scene.gauges.profile.is_some() && r.profiles.contains_key("steady") {
        match uniform_flow::compare(case, r, m.cost.steps, m.cost.wall_seconds) {
            Ok(report) => uniform_flow_reference(&report, &mut m),
            Err(e) => m.notes.push(format!("uniform-flow reference: {e}")),
        }
    }
    m
}

/// Reads a finished results file, measures it and writes `/metrics` and
/// `/reference` into it. Nothing the run wrote is touched.
pub fn measure_file(case: &Case, path: &std::path::Path) -> Result<Metrics, crate::output::OutputError> {
    let r = Results::read(path)?;
    let m = evaluate(case, &r);
    crate::output::results::write_metrics(path, &m.attributes(), &m.references)?;
    Ok(m)
}

/// One line for a terminal: the verdict and each reference error.
pub fn summary_line(m: &Metrics) -> String {
    let mut line = format!("verdict: {}", m.verdict.class());
    if !m.verdict.check().is_empty() {
        line.push_str(&format!(" ({})", m.verdict.check()));
    }
    for e in &m.errors {
        line.push_str(&format!(
            "; {} vs {}: L2 {:.2} %, max {:.2} %",
            e.series,
            e.source,
            100.0 * e.deviation.l2,
            100.0 * e.deviation.max
        ));
    }
    line
}

fn cost(r: &Results, l0: f64) -> Cost {
    let series = |name: &str| r.series(name).unwrap_or(&[]);
    let (step, mobile, statics) = (series("step"), series("n_particles"), series("static_volume"));
    let fixed = (r.final_kinds[1] + r.final_kinds[2]) as f64;
    let all = |k: usize| {
        mobile.get(k).copied().unwrap_or(0.0) + statics.get(k).map_or(0.0, |v| (v / (l0 * l0)).round()) + fixed
    };
    let particle_steps = (1..step.len()).map(|k| all(k) * (step[k] - step[k - 1])).sum();
    let steps = r.run_real("steps").unwrap_or_else(|| step.last().copied().unwrap_or(0.0)) as u64;
    let sim_time = r.run_real("time").unwrap_or_else(|| series("t").last().copied().unwrap_or(0.0));
    Cost {
        wall_seconds: r.run_real("wall_seconds").unwrap_or(f64::NAN),
        steps,
        sim_time,
        mean_dt: if steps > 0 { sim_time / steps as f64 } else { f64::NAN },
        particle_steps,
        mobile_max: mobile.iter().copied().fold(0.0, f64::max),
        particles_max: (0..mobile.len()).map(all).fold(0.0, f64::max),
        limit_steps: Limit::ALL
            .iter()
            .map(|l| (l.name(), series(&format!("steps_{}", l.name())).iter().sum::<f64>() as u64))
            .collect(),
    }
}

/// Martin & Moyce's front in the case's units: x = Z L, t = T / √(2g/L),
/// with L the first fluid block's width (the column).
fn dam_break_reference(case: &Case, r: &Results, m: &mut Metrics) {
    let (Some(t), Some(front)) = (r.series("t"), r.series("front_x")) else {
        m.notes.push("dam-break reference: no front_x series".into());
        return;
    };
    let s = &case.file.scene;
    let Some(block) = s.fluid.first() else { return };
    let width = block.max[0] - block.min[0];
    let rate = (2.0 * s.gravity[0].hypot(s.gravity[1]) / width).sqrt();
    let data: Vec<(f64, f64)> =
        dam_break::reference(MARTIN_MOYCE_CSV, Some("a=2.25in")).into_iter().filter(|p| p.0 <= 3.0).collect();
    let (rx, ry): (Vec<f64>, Vec<f64>) = data.iter().map(|&(tt, z)| (tt / rate, z * width)).unzip();
    let source = "Martin & Moyce (1952), a = 2.25 in, T <= 3".to_string();
    if let Some(d) = deviation(t, front, &rx, &ry) {
        m.errors.push(SeriesError { series: "front_x".into(), source: source.clone(), deviation: d });
    }
    let tt: Vec<f64> = t.iter().map(|t| t * rate).collect();
    let zz: Vec<f64> = front.iter().map(|x| x / width).collect();
    let a = dam_break::analyse(&tt, &zz);
    m.scalars.push(("error.front_x.max_shifted".into(), a.shifted_max_rel_error));
    m.scalars.push(("error.front_x.best_shift".into(), a.best_shift));
    m.scalars.push(("error.front_speed.rel".into(), a.front_speed_rel_error));
    m.references.push(ReferenceCurve {
        series: "front_x".into(),
        source,
        abscissa: ("t", "s"),
        units: "m".into(),
        x: rx,
        y: ry,
    });
}

fn uniform_flow_reference(rep: &uniform_flow::UniformFlowReport, m: &mut Metrics) {
    let source = format!(
        "{} profile of MODEL.md §5.5 ({}° slope)",
        if rep.bed == "erodible" { "equilibrium ODE" } else { "closed-form rigid-bed" },
        rep.slope_deg
    );
    let bins: Vec<&uniform_flow::Bin> = rep
        .bins
        .iter()
        .filter(|b| (rep.window.0..=rep.window.1).contains(&b.zeta) && b.u.is_finite() && b.c.is_finite())
        .collect();
    let z: Vec<f64> = bins.iter().map(|b| b.zeta * rep.depth).collect();
    for (name, units, sim, reference) in [
        (
            "profile/u",
            "m/s",
            bins.iter().map(|b| b.u).collect::<Vec<_>>(),
            bins.iter().map(|b| b.u_ref).collect::<Vec<_>>(),
        ),
        ("profile/c", "1", bins.iter().map(|b| b.c).collect(), bins.iter().map(|b| b.c_ref).collect()),
    ] {
        if let Some(d) = deviation(&z, &sim, &z, &reference) {
            m.errors.push(SeriesError { series: name.into(), source: source.clone(), deviation: d });
        }
        m.references.push(ReferenceCurve {
            series: name.into(),
            source: source.clone(),
            abscissa: ("z", "m"),
            units: units.into(),
            x: z.clone(),
            y: reference,
        });
    }
    m.scalars.push(("error.mean_velocity.rel".into(), rep.u_mean_error.abs()));
}

/// Series a case-against-case comparison skips: bookkeeping, not physics.
fn bookkeeping(name: &str) -> bool {
    matches!(name, "t" | "step" | "dt" | "dt_limit" | "sound_speed" | "inflow_discharge")
        || name.starts_with("steps_")
        || name.starts_with("budget/closure")
}

/// Compares every physical series the two runs share, each interpolated at
/// the reference run's sample times; `source` names the reference case.
pub fn compare_runs(r: &Results, reference: &Results, source: &str) -> Vec<SeriesError> {
    let (Some(t), Some(rt)) = (r.series("t"), reference.series("t")) else { return Vec::new() };
    reference
        .series
        .iter()
        .filter(|(name, _)| !bookkeeping(name))
        .filter_map(|(name, ry)| {
            let y = r.series(name)?;
            Some(SeriesError { series: name.clone(), source: source.to_string(), deviation: deviation(t, y, rt, ry)? })
        })
        .collect()
}

/// The series a study ranks case-against-case errors by, in order of
/// preference: the front, the layer velocity, the last window's discharge,
/// then the kinetic energy.
pub fn headline_series(errors: &[SeriesError]) -> Option<&SeriesError> {
    let rank = |s: &str| match s {
        "front_x" => 0,
        "mean_velocity" => 1,
        s if s.ends_with("/q") => 2,
        "kinetic_energy" => 3,
        _ => 4,
    };
    errors.iter().filter(|e| rank(&e.series) < 4).min_by_key(|e| (rank(&e.series), e.series.clone()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(r: &mut Results, name: &str, v: Vec<f64>) {
        r.series.insert(name.into(), v);
    }

    #[test]
    fn cost_counts_particle_steps_and_limits() {
        let mut r = Results { final_kinds: [0, 3, 2, 0], ..Default::default() };
        series(&mut r, "t", vec![0.0, 1.0, 2.0]);
        series(&mut r, "step", vec![0.0, 10.0, 30.0]);
        series(&mut r, "n_particles", vec![4.0, 4.0, 6.0]);
        series(&mut r, "steps_advective", vec![0.0, 10.0, 4.0]);
        series(&mut r, "steps_acoustic", vec![0.0, 0.0, 15.0]);
        r.run.push(("steps".into(), AttrValue::Int(30)));
        r.run.push(("time".into(), AttrValue::Real(2.0)));
        r.run.push(("wall_seconds".into(), AttrValue::Real(7.0)));
        let c = cost(&r, 0.01);
        // (4 + 5) · 10 + (6 + 5) · 20
        assert_eq!(c.particle_steps, 310.0);
        assert_eq!(c.binding_limit(), "acoustic");
        assert_eq!(c.limit_steps[0], ("advective", 14));
        assert!((c.mean_dt - 2.0 / 30.0).abs() < 1e-15);
        assert_eq!((c.mobile_max, c.particles_max), (6.0, 11.0));
    }

    #[test]
    fn runs_compare_on_the_reference_times_and_skip_bookkeeping() {
        let mut a = Results::default();
        let mut b = Results::default();
        series(&mut a, "t", vec![0.0, 0.5, 1.0]);
        series(&mut a, "front_x", vec![1.0, 1.5, 2.0]);
        series(&mut a, "dt", vec![0.0, 1.0, 1.0]);
        series(&mut b, "t", vec![0.0, 0.25, 1.0]);
        series(&mut b, "front_x", vec![1.0, 1.0, 2.0]);
        series(&mut b, "dt", vec![0.0, 2.0, 2.0]);
        let e = compare_runs(&a, &b, "case x");
        assert_eq!(e.len(), 1);
        // At t = 0.25, a gives 1.25 against 1.0: max error 0.25 / 2.
        assert!((e[0].deviation.max - 0.125).abs() < 1e-12);
        assert_eq!(headline_series(&e).map(|e| e.series.as_str()), Some("front_x"));
    }
}
