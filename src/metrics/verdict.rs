//! How a case ended, for the stability studies: done, diverged (with the
//! check that fired), or unphysical (it ran, or stopped on a check, but the
//! state it produced breaks a conservation law or a bound no real flow can).

use serde::Serialize;

use crate::output::Results;

/// Relative sediment-budget error above which a run is unphysical. The
/// budget closes to round-off (≈ 1e-13, issue 5) when the transfer is
/// conservative; 1e-6 is far above round-off and far below any visible loss.
pub const BUDGET_TOLERANCE: f64 = 1e-6;
/// Concentration slack over c* (and below 0) before it counts as a breach.
pub const CONCENTRATION_SLACK: f64 = 1e-9;

/// The class of a case's end.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "class", rename_all = "snake_case")]
pub enum Verdict {
    Done,
    /// Stopped by a divergence check: its code (`non_finite`, `speed_limit`,
    /// `out_of_domain`) and message.
    Diverged {
        check: String,
        detail: String,
    },
    /// The first law or bound it broke.
    Unphysical {
        check: String,
        detail: String,
    },
    /// No `/run` outcome yet.
    Unfinished,
}

impl Verdict {
    pub fn class(&self) -> &'static str {
        match self {
            Verdict::Done => "done",
            Verdict::Diverged { .. } => "diverged",
            Verdict::Unphysical { .. } => "unphysical",
            Verdict::Unfinished => "unfinished",
        }
    }

    /// The check that fired ("" when done or unfinished).
    pub fn check(&self) -> &str {
        match self {
            Verdict::Diverged { check, .. } | Verdict::Unphysical { check, .. } => check,
            _ => "",
        }
    }

    pub fn detail(&self) -> &str {
        match self {
            Verdict::Diverged { detail, .. } | Verdict::Unphysical { detail, .. } => detail,
            _ => "",
        }
    }
}

/// Classifies a run from its results. `c_star` is the packing
/// concentration and `l0` the spacing (m) of the case.
pub fn classify(r: &Results, c_star: f64, l0: f64) -> Verdict {
    let unphysical = |check: &str, detail: String| Verdict::Unphysical { check: check.into(), detail };
    match r.run_text("status") {
        None => return Verdict::Unfinished,
        Some("diverged") => {
            let check = r.run_text("diverged_check").unwrap_or("unknown").to_string();
            let detail = r.run_text("message").unwrap_or("").to_string();
            // A particle through a wall is a state no flow can reach, not a blow-up.
            if check == "through_wall" {
                return unphysical("through_wall", detail);
            }
            return Verdict::Diverged { check, detail };
        }
        Some(_) => {}
    }
    let t = r.series("t").unwrap_or(&[]);
    let at = |k: usize| t.get(k).copied().unwrap_or(f64::NAN);
    for name in ["kinetic_energy", "momentum_x", "momentum_y", "u_max", "sediment_volume"] {
        if let Some(k) = r.series(name).and_then(|v| v.iter().position(|x| !x.is_finite())) {
            return unphysical("non_finite_series", format!("{name} is not finite at t = {:.6} s", at(k)));
        }
    }
    if let Some((k, e)) = worst(r.series("budget/closure"), |e| e.abs()) {
        if e > BUDGET_TOLERANCE {
            return unphysical(
                "sediment_budget",
                format!("sediment budget closure {e:.3e} > {BUDGET_TOLERANCE:.0e} at t = {:.6} s", at(k)),
            );
        }
    }
    if let Some((k, c)) = worst(r.series("c_max"), |c| c) {
        if c > c_star + CONCENTRATION_SLACK {
            return unphysical("concentration_bound", format!("c_max {c:.6} > c* = {c_star} at t = {:.6} s", at(k)));
        }
    }
    if let Some((k, lost)) = particle_balance(r, l0) {
        return unphysical(
            "particle_count",
            format!(
                "{lost} particles unaccounted for at t = {:.6} s (mobile + static + outflow − inflow changed)",
                at(k)
            ),
        );
    }
    Verdict::Done
}

fn worst(v: Option<&[f64]>, key: impl Fn(f64) -> f64) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for (k, &x) in v?.iter().enumerate() {
        let e = key(x);
        if !e.is_nan() && best.is_none_or(|(_, b)| e > b) {
            best = Some((k, e));
        }
    }
    best
}

/// The first sample where mobile + STATIC + removed − added differs from
/// t = 0 (particles only change kind, leave at the outflow or enter at the
/// inflow), and by how many.
fn particle_balance(r: &Results, l0: f64) -> Option<(usize, i64)> {
    let n = r.series("n_particles")?;
    let get = |name: &str, k: usize| r.series(name).and_then(|v| v.get(k).copied()).unwrap_or(0.0);
    let total = |k: usize| {
        (n[k] + (get("static_volume", k) / (l0 * l0)).round() + get("outflow_particles", k)
            - get("inflow_particles", k))
        .round() as i64
    };
    let start = total(0);
    (0..n.len()).map(|k| (k, total(k) - start)).find(|&(_, d)| d != 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::AttrValue;

    fn results(status: &str, series: &[(&str, Vec<f64>)]) -> Results {
        let mut r = Results::default();
        r.run.push(("status".into(), AttrValue::Text(status.into())));
        for (k, v) in series {
            r.series.insert(k.to_string(), v.clone());
        }
        r
    }

    #[test]
    fn a_clean_run_is_done_and_each_breach_is_named() {
        let base = vec![
            ("t", vec![0.0, 0.1, 0.2]),
            ("n_particles", vec![10.0, 10.0, 9.0]),
            ("outflow_particles", vec![0.0, 0.0, 1.0]),
            ("budget/closure", vec![0.0, 1e-14, -2e-13]),
            ("c_max", vec![0.3, 0.5, 0.6]),
        ];
        assert_eq!(classify(&results("completed", &base), 0.6, 0.01), Verdict::Done);

        let mut leak = base.clone();
        leak[3].1[2] = -3e-4;
        let v = classify(&results("completed", &leak), 0.6, 0.01);
        assert_eq!(v.check(), "sediment_budget");
        assert!(v.detail().contains("3.000e-4") && v.detail().contains("t = 0.200000"), "{}", v.detail());

        let mut packed = base.clone();
        packed[4].1[1] = 0.61;
        assert_eq!(classify(&results("completed", &packed), 0.6, 0.01).check(), "concentration_bound");

        let mut lost = base.clone();
        lost[2].1[2] = 0.0;
        let v = classify(&results("completed", &lost), 0.6, 0.01);
        assert_eq!(v.check(), "particle_count");
        assert!(v.detail().starts_with("-1 particles"), "{}", v.detail());

        let mut nan = base.clone();
        nan.push(("kinetic_energy", vec![0.0, f64::NAN, 1.0]));
        assert_eq!(classify(&results("completed", &nan), 0.6, 0.01).check(), "non_finite_series");
    }

    #[test]
    fn divergence_keeps_its_check_and_walls_are_unphysical() {
        let mut r = results("diverged", &[]);
        r.run.push(("diverged_check".into(), AttrValue::Text("speed_limit".into())));
        r.run.push(("message".into(), AttrValue::Text("diverged at step 3".into())));
        assert_eq!(
            classify(&r, 0.6, 0.01),
            Verdict::Diverged { check: "speed_limit".into(), detail: "diverged at step 3".into() }
        );
        r.run[1].1 = AttrValue::Text("through_wall".into());
        assert_eq!(classify(&r, 0.6, 0.01).class(), "unphysical");
        assert_eq!(classify(&Results::default(), 0.6, 0.01), Verdict::Unfinished);
    }

    #[test]
    fn static_particles_count_in_the_balance() {
        // Two particles stop: mobile 10 → 8, static volume 0 → 2 l0².
        let l0: f64 = 0.01;
        let r = results(
            "completed",
            &[("t", vec![0.0, 1.0]), ("n_particles", vec![10.0, 8.0]), ("static_volume", vec![0.0, 2.0 * l0 * l0])],
        );
        assert_eq!(classify(&r, 0.6, l0), Verdict::Done);
    }
}
