//! A campaign's speed–accuracy report from the queue (`mpsdf report`):
//! every selected case's summary (a finished case without metrics is
//! measured now), the reference case, every case's errors against it
//! (stored in the database, scope `vs_case`, and in its `/metrics` as
//! `vs_case.*`), then `report::build`. The comparability rule (which
//! parameters make another scene) and the reference choice live here.

use std::collections::BTreeMap;

use super::{CaseRow, CaseState, Queue, QueueError};
use crate::metrics::{compare_runs, headline_series};
use crate::output::{AttrValue, Results};
use crate::report::{self, CaseSummary, ErrorKind, Report, COURANT, RELAXATION, SPACING};

/// Which cases: those with these ids (a manifest's cases now), else every
/// case of `campaign` (all cases without one).
#[derive(Clone, Debug, Default)]
pub struct Selection {
    pub ids: Option<Vec<String>>,
    pub campaign: Option<String>,
}

/// The report and its reference case.
#[derive(Debug)]
pub struct CampaignReport {
    pub report: Report,
    pub reference: Option<CaseRow>,
}

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Nothing to report, or a reference that cannot be used (an input error).
    #[error("{0}")]
    Input(String),
    #[error(transparent)]
    Queue(#[from] QueueError),
}

/// Builds the report of the selected cases with the reference case
/// `reference` (see `pick_reference`), ranking by `error`, with the
/// cheapest-case `budget` (relative).
pub fn campaign_report(
    queue: &Queue,
    selection: &Selection,
    reference: &str,
    error: Option<ErrorKind>,
    budget: f64,
) -> Result<CampaignReport, ReportError> {
    let rows: Vec<CaseRow> = queue
        .cases()?
        .into_iter()
        .filter(|r| match &selection.ids {
            Some(ids) => ids.contains(&r.case_id),
            None => selection.campaign.as_ref().is_none_or(|c| &r.campaign == c),
        })
        .collect();
    if rows.is_empty() {
        let of = selection.campaign.as_ref().map(|c| format!(" of campaign {c}")).unwrap_or_default();
        return Err(ReportError::Input(format!("no cases{of}")));
    }
    let mut cases: Vec<CaseSummary> = rows.iter().map(|r| summarise(queue, r)).collect::<Result<_, _>>()?;
    let k = pick_reference(reference, &rows, &cases)?;
    if let Some(k) = k {
        compare_with_reference(queue, &rows, &mut cases, k);
    }
    let source = reference_source(&rows);
    let report = report::build(cases, error, budget, &source);
    Ok(CampaignReport { report, reference: k.map(|k| rows[k].clone()) })
}

/// The case's parameters and `run` metrics; a finished case without
/// metrics (ended before this program measured cases) is measured now.
fn summarise(queue: &Queue, r: &CaseRow) -> Result<CaseSummary, ReportError> {
    let params: BTreeMap<String, f64> = r
        .params
        .as_object()
        .map(|m| m.iter().filter_map(|(k, v)| Some((k.clone(), v.as_f64()?))).collect())
        .unwrap_or_default();
    // Everything but the study parameters and the run's length and cadence.
    // The model and its settings, and the inflow's column count (round(h_u / l0),
    // set with l0), are how a scene is computed, not another scene: a 1D case
    // is compared with the particle case of the same scene.
    let how = |k: &str| {
        matches!(k, SPACING | COURANT | RELAXATION | "scene.model" | "scene.inflow.columns")
            || k.starts_with("solver.")
            || k.starts_with("scene.one_d.")
    };
    let scene_key = r
        .params
        .as_object()
        .map(|m| m.iter().filter(|(k, _)| !how(k)).map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join("\n"))
        .unwrap_or_default();
    let mut stored = queue.metrics(r.row)?;
    let ended = r.state.ran_to_an_end();
    if ended && !stored.iter().any(|m| m.scope == "run") && r.results_path().exists() {
        match crate::queue::worker::measure_case(queue, r) {
            Ok(_) => stored = queue.metrics(r.row)?,
            Err(e) => tracing::warn!("case {}: cannot measure: {e}", r.case_id),
        }
    }
    let run: Vec<_> = stored.iter().filter(|m| m.scope == "run").collect();
    let text = |name: &str| run.iter().find(|m| m.name == name).and_then(|m| m.text.clone()).unwrap_or_default();
    let verdict = match text("verdict") {
        v if !v.is_empty() => v,
        _ if r.state == CaseState::Diverged => "diverged".into(),
        _ => "unfinished".into(),
    };
    Ok(CaseSummary {
        case_id: r.case_id.clone(),
        label: r.label.clone(),
        state: r.state.to_string(),
        params,
        metrics: run.iter().map(|m| (m.name.clone(), m.value.unwrap_or(f64::NAN))).collect(),
        verdict,
        check: text("verdict_check"),
        vs_case: None,
        scene_key,
    })
}

/// The reference case: `none`, `finest` (smallest l0, then C_u, among the
/// done cases), a label, or a unique case id prefix (which must be done).
fn pick_reference(choice: &str, rows: &[CaseRow], cases: &[CaseSummary]) -> Result<Option<usize>, ReportError> {
    let done: Vec<usize> = (0..cases.len()).filter(|&k| cases[k].verdict == "done").collect();
    match choice {
        "none" => Ok(None),
        "finest" => Ok(done.iter().copied().min_by(|&a, &b| {
            let key = |k: usize| (cases[k].param(SPACING), cases[k].param(COURANT));
            let (ka, kb) = (key(a), key(b));
            ka.0.total_cmp(&kb.0).then(ka.1.total_cmp(&kb.1)).then(a.cmp(&b))
        })),
        name => {
            let k = rows.iter().position(|r| r.label == name).or_else(|| {
                let m: Vec<usize> = (0..rows.len()).filter(|&k| rows[k].case_id.starts_with(name)).collect();
                (m.len() == 1).then(|| m[0])
            });
            match k {
                Some(k) if cases[k].verdict == "done" => Ok(Some(k)),
                Some(k) => Err(ReportError::Input(format!(
                    "--reference {name}: case {} is {}, not done",
                    rows[k].case_id, cases[k].verdict
                ))),
                None => Err(ReportError::Input(format!(
                    "--reference {name}: no case has this label or a unique id starting with it"
                ))),
            }
        }
    }
}

/// Errors of every finished case against the reference case: stored in
/// the database (scope `vs_case`) and in the case's `/metrics`.
fn compare_with_reference(queue: &Queue, rows: &[CaseRow], cases: &mut [CaseSummary], reference: usize) {
    let read =
        |r: &CaseRow| Results::read(&r.results_path()).map_err(|e| tracing::warn!("case {}: {e}", r.case_id)).ok();
    let Some(base) = read(&rows[reference]) else { return };
    let source = format!("case {} ({})", rows[reference].case_id, rows[reference].label);
    for (k, r) in rows.iter().enumerate() {
        // Only runs of the same scene are comparable series by series.
        if k == reference || cases[k].verdict != "done" || cases[k].scene_key != cases[reference].scene_key {
            // No comparison: drop what an earlier report stored.
            if let Err(e) = queue.set_metrics(r.row, "vs_case", &[], &[]) {
                tracing::warn!("case {}: {e}", r.case_id);
            }
            continue;
        }
        let Some(this) = read(r) else { continue };
        let errors = compare_runs(&this, &base, &source);
        cases[k].vs_case = headline_series(&errors).map(|e| (e.series.clone(), e.deviation.l2));
        let values: Vec<(String, f64)> = errors
            .iter()
            .flat_map(|e| {
                [
                    (format!("vs_case.{}.l2", e.series), e.deviation.l2),
                    (format!("vs_case.{}.max", e.series), e.deviation.max),
                ]
            })
            .collect();
        let texts = [("reference_case".to_string(), rows[reference].case_id.clone())];
        if let Err(e) = queue.set_metrics(r.row, "vs_case", &values, &texts) {
            tracing::warn!("case {}: {e}", r.case_id);
        }
        let mut attrs: Vec<(String, AttrValue)> = values.into_iter().map(|(k, v)| (k, AttrValue::Real(v))).collect();
        attrs.push(("vs_case.reference".into(), AttrValue::Text(source.clone())));
        if let Err(e) = crate::output::results::add_metrics(&r.results_path(), &attrs) {
            tracing::warn!("case {}: {e}", r.case_id);
        }
    }
}

/// The scene reference's name, from the first case whose metrics say.
fn reference_source(rows: &[CaseRow]) -> String {
    rows.iter()
        .filter(|r| r.results_path().exists())
        .find_map(|r| {
            crate::output::results::read_metrics(&r.results_path()).ok()?.into_iter().find_map(|(k, v)| match v {
                AttrValue::Text(s) if k.starts_with("error.") && k.ends_with(".source") => Some(s),
                _ => None,
            })
        })
        .unwrap_or_else(|| "the scene's reference".into())
}
