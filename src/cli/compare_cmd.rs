//! `mpsdf compare FILE|CASE_ID --vs FILE|CASE_ID... [--gauge downstream]
//! [--span 10] [--json]`: each `--vs` run against the first at a discharge
//! gauge: the arrival difference, and the relative L2 and max errors of q,
//! q_s, c_t, c_v over the span after the first run's arrival
//! (`report::gauge`).

use std::path::PathBuf;

use clap::Args;

use super::export_cmd::Target;
use crate::output::results::Results;
use crate::report::gauge::{compare, Comparison};

#[derive(Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    target: Target,
    /// Another results file or case id of the same scene, compared with the first (repeatable).
    #[arg(long, required = true)]
    vs: Vec<PathBuf>,
    /// The discharge gauge (window): its series are /series/NAME/{t, q, q_s, c_t, c_v}.
    #[arg(long, default_value = "downstream")]
    gauge: String,
    /// Seconds after the first run's arrival that are compared.
    #[arg(long, default_value_t = 10.0)]
    span: f64,
    /// Print the comparison as JSON (errors as {l2, max, points}, null where nothing is compared).
    #[arg(long)]
    json: bool,
}

pub fn run(a: CompareArgs) -> anyhow::Result<u8> {
    let mut runs = Vec::new();
    for t in &a.target.with_others(&a.vs) {
        let file = t.resolve()?;
        runs.push((t.file.display().to_string(), Results::read(&file)?));
    }
    let labelled: Vec<(&str, &Results)> = runs.iter().map(|(l, r)| (l.as_str(), r)).collect();
    let comparison = compare(labelled[0], &labelled[1..], &a.gauge, a.span).map_err(super::invalid)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&comparison)?);
    } else {
        print!("{}", table(&comparison));
    }
    Ok(0)
}

fn table(c: &Comparison) -> String {
    let pct = |d: Option<crate::metrics::Deviation>, f: fn(&crate::metrics::Deviation) -> f64| {
        d.map_or("      –".to_string(), |d| format!("{:6.1}%", 100.0 * f(&d)))
    };
    let mut out = format!("{}: arrival at {} {:.3} s\n", c.base, c.gauge, c.base_arrival);
    for r in &c.runs {
        out.push_str(&format!(
            "{}: arrival {:.3} s ({:+.3} s); over {:.2}–{:.2} s of the first (relative errors)\n",
            r.label, r.arrival, r.arrival_difference, r.window.0, r.window.1
        ));
        out.push_str("  quantity  units   L2 same t  max same t  L2 after arrival  max after arrival  points\n");
        for q in &r.quantities {
            out.push_str(&format!(
                "  {:<8}  {:<6}  {:>9}  {:>10}  {:>16}  {:>17}  {:>6}\n",
                q.name,
                q.units,
                pct(q.same_time, |d| d.l2),
                pct(q.same_time, |d| d.max),
                pct(q.after_arrival, |d| d.l2),
                pct(q.after_arrival, |d| d.max),
                q.same_time.map_or(0, |d| d.points)
            ));
        }
    }
    out
}
