//! `mpsdf report CAMPAIGN_OR_DB [--out DIR]`: the speed–accuracy report of
//! a campaign. Gathers every case's metrics from the database (measuring a
//! finished case that has none), compares each case with the reference
//! case (by default the finest finished one: smallest l0, then C_u),
//! stores those errors (database scope `vs_case`, `/metrics` attributes
//! `vs_case.*`), then prints the table and writes `report.csv`,
//! `report.json` and the PNG charts of `report::build` into DIR.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};

use super::invalid;
use super::queue_cmd::{print_table, DB_NAME};
use crate::metrics::{compare_runs, headline_series};
use crate::output::{AttrValue, Results};
use crate::queue::{CaseRow, CaseState, Queue};
use crate::report::{self, CaseSummary, ErrorKind, Report, COURANT, RELAXATION, SPACING};

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// A campaign manifest (the cases it expands to; its database is mpsdf.db beside it unless --db) or a queue database (all its cases).
    target: PathBuf,
    /// Queue database (default: mpsdf.db beside the manifest, or TARGET itself).
    #[arg(long)]
    db: Option<PathBuf>,
    /// With a database: only this campaign's cases (default: all).
    #[arg(long)]
    campaign: Option<String>,
    /// Directory for report.csv, report.json and the PNGs (default: report-CAMPAIGN beside the database).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Reference case: `finest` (smallest l0, then C_u, among finished cases), a label, a case id prefix, or `none`.
    #[arg(long, default_value = "finest")]
    reference: String,
    /// Error to rank by: against the scene's reference, or against the reference case (default: the scene's when it has one).
    #[arg(long, value_enum)]
    error: Option<ErrorArg>,
    /// Error budget (relative, 0.05 = 5 %) for the cheapest-case pick.
    #[arg(long, default_value_t = 0.05)]
    budget: f64,
    /// Print the report as JSON instead of the table.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum ErrorArg {
    Reference,
    VsCase,
}

pub fn run(a: ReportArgs) -> anyhow::Result<u8> {
    let is_manifest = a.target.extension().is_some_and(|e| e == "toml");
    // A manifest means exactly the cases it expands to now; a database, every
    // case (of --campaign), including those an older manifest or program submitted.
    let (db, campaign, ids) = if is_manifest {
        let c = crate::campaign::load(&a.target, true).map_err(|e| invalid(e.to_string()))?;
        let ids: Vec<String> = c.cases.iter().map(|p| p.case_id.clone()).collect();
        (
            a.db.clone().unwrap_or_else(|| a.target.parent().unwrap_or(Path::new(".")).join(DB_NAME)),
            Some(c.name),
            Some(ids),
        )
    } else {
        (a.db.clone().unwrap_or_else(|| a.target.clone()), a.campaign.clone(), None)
    };
    if !(a.budget > 0.0 && a.budget.is_finite()) {
        return Err(invalid(format!("--budget: must be a positive number (got {})", a.budget)));
    }
    let queue = Queue::open(&db, false).map_err(|e| invalid(e.to_string()))?;
    super::slurm_cmd::fold_quietly(&queue);
    let rows: Vec<CaseRow> = queue
        .cases()?
        .into_iter()
        .filter(|r| match &ids {
            Some(ids) => ids.contains(&r.case_id),
            None => campaign.as_ref().is_none_or(|c| &r.campaign == c),
        })
        .collect();
    if rows.is_empty() {
        return Err(invalid(format!(
            "{}: no cases{}",
            db.display(),
            campaign.as_ref().map(|c| format!(" of campaign {c}")).unwrap_or_default()
        )));
    }
    let mut cases: Vec<CaseSummary> = rows.iter().map(|r| summarise(&queue, r)).collect::<anyhow::Result<_>>()?;
    let reference = pick_reference(&a.reference, &rows, &cases)?;
    if let Some(k) = reference {
        compare_with_reference(&queue, &rows, &mut cases, k);
    }
    let source = reference_source(&rows);
    let report = report::build(
        cases,
        a.error.map(|e| match e {
            ErrorArg::Reference => ErrorKind::Reference,
            ErrorArg::VsCase => ErrorKind::VsCase,
        }),
        a.budget,
        &source,
    );
    let out = a.out.clone().unwrap_or_else(|| {
        db.parent().unwrap_or(Path::new(".")).join(format!("report-{}", campaign.as_deref().unwrap_or("all")))
    });
    std::fs::create_dir_all(&out).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", out.display()))?;
    write_csv(&out.join("report.csv"), &report)?;
    std::fs::write(out.join("report.json"), serde_json::to_string_pretty(&report)?)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", out.join("report.json").display()))?;
    let mut written = Vec::new();
    for (stem, chart) in &report.charts {
        let path = out.join(format!("{stem}.png"));
        match crate::plot::render_chart(chart, &path, (900, 600)) {
            Ok(()) => written.push(path),
            // A chart with nothing finite (no finished case yet) is skipped, not fatal.
            Err(e) => tracing::warn!("{stem}: {e}"),
        }
    }
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(0);
    }
    print_report(&report, reference.map(|k| &rows[k]));
    println!(
        "\nwritten: {} {}",
        out.join("report.csv").display(),
        written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" ")
    );
    Ok(0)
}

/// The case's parameters and `run` metrics; a finished case without
/// metrics (ended before this program measured cases) is measured now.
fn summarise(queue: &Queue, r: &CaseRow) -> anyhow::Result<CaseSummary> {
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

fn pick_reference(choice: &str, rows: &[CaseRow], cases: &[CaseSummary]) -> anyhow::Result<Option<usize>> {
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
                Some(k) => Err(invalid(format!(
                    "--reference {name}: case {} is {}, not done",
                    rows[k].case_id, cases[k].verdict
                ))),
                None => {
                    Err(invalid(format!("--reference {name}: no case has this label or a unique id starting with it")))
                }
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

fn fmt(v: f64, prec: usize) -> String {
    if v.is_finite() {
        format!("{v:.prec$}")
    } else {
        "-".into()
    }
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.2} %", 100.0 * v)
    } else {
        "-".into()
    }
}

fn print_report(r: &Report, reference: Option<&CaseRow>) {
    let rows: Vec<Vec<String>> = r
        .cases
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let verdict = if c.check.is_empty() { c.verdict.clone() } else { format!("{} ({})", c.verdict, c.check) };
            let mark = if r.pareto.contains(&k) { "*" } else { "" };
            vec![
                format!("{}{mark}", &c.case_id[..c.case_id.len().min(8)]),
                c.label.clone(),
                fmt(c.param(SPACING), 6),
                fmt(c.param(COURANT), 3),
                fmt(c.param(RELAXATION), 1),
                verdict,
                fmt(c.metric("wall_seconds"), 1),
                fmt(c.metric("particles_max"), 0),
                c.reference_error().map_or("-".into(), |e| pct(e.1)),
                c.vs_case.as_ref().map_or("-".into(), |e| pct(e.1)),
            ]
        })
        .collect();
    print_table(
        &[
            "case id",
            "label",
            "l0 (m)",
            "C_u",
            "K",
            "verdict",
            "wall (s)",
            "particles",
            "error (ref)",
            "error (vs case)",
        ],
        &rows,
    );
    println!("\n* on the Pareto front of (wall time, error). error: {}", r.error_name);
    if let Some(ref_row) = reference {
        println!("reference case: {} ({})", ref_row.case_id, ref_row.label);
    }
    for (name, fits) in [
        ("order in l0", &r.order_in_spacing),
        ("order in C_u", &r.order_in_courant),
        ("wall time ~ particles^p", &r.cost_growth),
    ] {
        let parts: Vec<String> =
            fits.iter().map(|f| format!("{}: {:.2} ({} cases)", f.group, f.exponent, f.points)).collect();
        if !parts.is_empty() {
            println!("{name}: {}", parts.join("; "));
        }
    }
    match r.budget_pick {
        Some(k) => {
            let c = &r.cases[k];
            println!(
                "cheapest within {:.0} %: {} ({}): l0 = {} m, C_u = {}, K = {}; error {}, {:.1} s wall",
                100.0 * r.budget,
                &c.case_id[..c.case_id.len().min(8)],
                c.label,
                fmt(c.param(SPACING), 6),
                fmt(c.param(COURANT), 3),
                fmt(c.param(RELAXATION), 1),
                pct(r.error[k]),
                c.metric("wall_seconds")
            );
        }
        None => println!("no finished case is within {:.0} %", 100.0 * r.budget),
    }
}

/// One row per case: identity, parameters, verdict, then every metric.
fn write_csv(path: &Path, r: &Report) -> anyhow::Result<()> {
    let mut names: Vec<&String> = r.cases.iter().flat_map(|c| c.metrics.keys()).collect();
    names.sort();
    names.dedup();
    let quote = super::export_cmd::csv_field;
    let mut out = String::from(
        "case_id,label,state,verdict,verdict_check,l0_m,courant,relaxation_k,error,vs_case_series,vs_case_l2,pareto",
    );
    for n in &names {
        out.push(',');
        out.push_str(&quote(n));
    }
    out.push('\n');
    for (k, c) in r.cases.iter().enumerate() {
        // Exact round-trip numbers; an empty cell where there is none.
        let num = |v: f64| if v.is_finite() { super::export_cmd::number(v) } else { String::new() };
        let fields = [
            quote(&c.case_id),
            quote(&c.label),
            quote(&c.state),
            quote(&c.verdict),
            quote(&c.check),
            num(c.param(SPACING)),
            num(c.param(COURANT)),
            num(c.param(RELAXATION)),
            num(r.error[k]),
            quote(c.vs_case.as_ref().map_or("", |v| v.0.as_str())),
            num(c.vs_case.as_ref().map_or(f64::NAN, |v| v.1)),
            (r.pareto.contains(&k) as u8).to_string(),
        ];
        out.push_str(&fields.join(","));
        for n in &names {
            out.push(',');
            out.push_str(&num(c.metric(n)));
        }
        out.push('\n');
    }
    std::fs::write(path, out).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}
