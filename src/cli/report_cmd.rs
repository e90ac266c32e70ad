//! `mpsdf report CAMPAIGN_OR_DB [--out DIR]`: the speed–accuracy report of
//! a campaign (`queue::report::campaign_report`: the cases, the reference
//! case and the errors against it), printed as a table and written as
//! `report.csv`, `report.json` and the PNG charts into DIR.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};

use super::invalid;
use super::table::print_table;
use crate::queue::report::{campaign_report, CampaignReport, ReportError, Selection};
use crate::queue::DEFAULT_DB;
use crate::queue::{CaseRow, Queue};
use crate::report::{ErrorKind, Report, COURANT, RELAXATION, SPACING};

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
            a.db.clone().unwrap_or_else(|| a.target.parent().unwrap_or(Path::new(".")).join(DEFAULT_DB)),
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
    let selection = Selection { ids, campaign: campaign.clone() };
    let error = a.error.map(|e| match e {
        ErrorArg::Reference => ErrorKind::Reference,
        ErrorArg::VsCase => ErrorKind::VsCase,
    });
    let CampaignReport { report, reference } = campaign_report(&queue, &selection, &a.reference, error, a.budget)
        .map_err(|e| match e {
            ReportError::Input(m) => invalid(format!("{}: {m}", db.display())),
            e => anyhow::anyhow!("{}: {e}", db.display()),
        })?;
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
    print_report(&report, reference.as_ref());
    println!(
        "\nwritten: {} {}",
        out.join("report.csv").display(),
        written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" ")
    );
    Ok(0)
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
    let quote = super::table::csv_field;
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
