//! `mpsdf deposits FILE|CASE_ID [--vs FILE|CASE_ID]... [--gauge NAME] [--json]`:
//! where each run's deposit lies along its deposit gauge (start, end,
//! length, highest surface) at every time after arrival the gauge recorded,
//! and each `--vs` run against the first (`report::deposit`).

use std::path::PathBuf;

use clap::Args;

use super::export_cmd::Target;
use crate::output::hdf5::read_profiles;
use crate::report::deposit::{compare, Comparison};

#[derive(Args, Debug)]
pub struct DepositsArgs {
    #[command(flatten)]
    target: Target,
    /// Another results file or case id of the same scene, compared with the first (repeatable).
    #[arg(long)]
    vs: Vec<PathBuf>,
    /// The deposit gauge: its profiles are /profiles/NAME/<k>.
    #[arg(long, default_value = "deposit")]
    gauge: String,
    /// Print the extents and differences as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: DepositsArgs) -> anyhow::Result<u8> {
    let mut runs = Vec::new();
    for t in &a.target.with_others(&a.vs) {
        let file = t.resolve()?;
        let stored = read_profiles(&file, &a.gauge)?;
        if stored.is_empty() {
            return Err(super::invalid(format!("{}: no deposit gauge /profiles/{}", file.display(), a.gauge)));
        }
        runs.push((t.file.display().to_string(), stored));
    }
    let comparison = compare(&runs).map_err(super::invalid)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&comparison)?);
    } else {
        print!("{}", table(&comparison));
    }
    Ok(0)
}

fn table(c: &Comparison) -> String {
    let cm = |v: f64| format!("{:7.1}", v * 100.0);
    let mut out = String::new();
    for run in &c.runs {
        out.push_str(&format!(
            "{}\n  t_a+ (s)  t (s)   X start  X end   length  depth (cm; depth: deepest Z at X ≥ 0)\n",
            run.label
        ));
        for e in &run.extents {
            let edge = |clipped: bool, mark: &'static str| if clipped { mark } else { " " };
            out.push_str(&format!(
                "  {:7.2}  {:6.2}  {}{}  {}{} {}  {}\n",
                e.after_arrival,
                e.time,
                edge(e.clipped_upstream, "≤"),
                cm(e.x_start),
                cm(e.x_end),
                edge(e.clipped_downstream, "≥"),
                cm(e.length),
                cm(e.top),
            ));
        }
    }
    for (run, diffs) in c.runs.iter().skip(1).zip(&c.differences) {
        out.push_str(&format!(
            "{} − {}\n  t_a+ (s)  Δstart  Δend    Δlength  ratio  Δdepth (cm; ratio of lengths)\n",
            run.label, c.runs[0].label
        ));
        for d in diffs {
            out.push_str(&format!(
                "  {:7.2}  {} {} {}  {:5.2} {}\n",
                d.after_arrival,
                cm(d.d_start),
                cm(d.d_end),
                cm(d.d_length),
                d.length_ratio,
                cm(d.d_top)
            ));
        }
    }
    out
}
