//! Sweeps and explicit cases → the ordered list of planned cases, each a
//! label and the overrides to apply to the scene. Pure: no scene, no I/O.
//!
//! Order (the queue order, so it must not depend on hashing or maps): sweeps
//! in file order, each as the product of its factors in the order written
//! with the last factor varying fastest, then explicit cases in file order.

use super::read::{Param, RawManifest, Span};

/// One case before it is resolved against the scene.
#[derive(Clone, Debug)]
pub(crate) struct Plan {
    pub label: String,
    /// `base` first, then the case's own values; a base value that the case
    /// sets again is dropped, so each path appears at most once.
    pub params: Vec<Param>,
    /// Manifest field and span of the table the case comes from (`sweep.0`,
    /// `case.2`, `campaign`): where to point when no single key is to blame.
    pub origin_field: String,
    pub origin: Span,
}

pub(crate) fn expand(m: &RawManifest) -> Vec<Plan> {
    let mut plans = Vec::new();
    for (s, sweep) in m.sweeps.iter().enumerate() {
        for own in product(&sweep.factors) {
            let generated = generated_label(&own);
            let label = match &sweep.label {
                Some(prefix) => format!("{prefix}:{generated}"),
                None => generated,
            };
            plans.push(plan(m, label, own, format!("sweep.{s}"), sweep.span.clone()));
        }
    }
    for (c, case) in m.cases.iter().enumerate() {
        let label = match &case.label {
            Some((label, _)) => label.clone(),
            None if case.params.is_empty() => m.campaign.name.clone(),
            None => generated_label(&case.params),
        };
        plans.push(plan(m, label, case.params.clone(), format!("case.{c}"), case.span.clone()));
    }
    if m.sweeps.is_empty() && m.cases.is_empty() {
        plans.push(plan(m, m.campaign.name.clone(), Vec::new(), "campaign".into(), m.campaign_span.clone()));
    }
    plans
}

fn plan(m: &RawManifest, label: String, own: Vec<Param>, origin_field: String, origin: Span) -> Plan {
    let mut params: Vec<Param> =
        m.base.iter().filter(|b| !own.iter().any(|o| o.key.path == b.key.path)).cloned().collect();
    params.extend(own);
    Plan { label, params, origin_field, origin }
}

/// The rows of a sweep: the cartesian product of its factors, last fastest.
fn product(factors: &[super::read::Factor]) -> Vec<Vec<Param>> {
    let mut rows: Vec<Vec<Param>> = vec![Vec::new()];
    for f in factors {
        let mut next = Vec::with_capacity(rows.len() * f.rows.len());
        for done in &rows {
            for row in &f.rows {
                let mut r = done.clone();
                r.extend(f.keys.iter().zip(row).map(|(key, (value, span))| Param {
                    key: key.clone(),
                    value: value.clone(),
                    value_span: span.clone(),
                }));
                next.push(r);
            }
        }
        rows = next;
    }
    rows
}

/// `courant=0.05,spacing=0.0073`: the last path segment of each varied key
/// and its value, or the whole path where two varied keys share a last
/// segment (`scene.fluid.0.velocity`, `scene.fluid.1.velocity`).
pub(crate) fn generated_label(varied: &[Param]) -> String {
    let last = |p: &str| p.rsplit('.').next().unwrap_or(p).to_string();
    varied
        .iter()
        .map(|p| {
            let short = last(&p.key.path);
            let shared = varied.iter().filter(|q| last(&q.key.path) == short).count() > 1;
            let name = if shared { p.key.path.clone() } else { short };
            format!("{name}={}", p.value)
        })
        .collect::<Vec<_>>()
        .join(",")
}
