//! `mpsdf run SCENE --out DIR`: one case, progress bar, `DIR/results.h5`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::{load_scene, with_threads, SolverArgs, EXIT_DIVERGED};
use crate::engine::{self, Outcome, RunOptions};
use crate::output::hdf5::Hdf5Sink;

#[derive(Args, Debug)]
pub struct RunArgs {
    /// Scene file (TOML), or the name of a built-in scene (still-water, dam-break).
    scene: String,
    /// Output directory; results go to DIR/results.h5.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    solver: SolverArgs,
    /// Print a JSON summary on stdout instead of a text line.
    #[arg(long)]
    json: bool,
}

pub fn run(a: RunArgs) -> anyhow::Result<u8> {
    // Validate everything before touching the output directory.
    let case = load_scene(&a.scene, &a.solver.set)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create output directory {}", a.out.display()))?;
    let path = a.out.join("results.h5");
    let mut sink = Hdf5Sink::create(&path)?;

    let end = case.file.solver.end_time;
    let bar = ProgressBar::with_draw_target(Some((end * 1e6) as u64), ProgressDrawTarget::stderr_with_hz(4));
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {wide_bar} {msg} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let mut last_log = Instant::now();
    let mut progress = |p: engine::Progress| {
        let rate = p.steps as f64 / started.elapsed().as_secs_f64().max(1e-9);
        bar.set_position((p.time * 1e6) as u64);
        bar.set_message(format!("t = {:.4}/{:.4} s, {:.0} steps/s", p.time, p.end_time, rate));
        if bar.is_hidden() && last_log.elapsed() > Duration::from_secs(10) {
            tracing::info!("t = {:.4}/{:.4} s, {} steps, {:.0} steps/s", p.time, p.end_time, p.steps, rate);
            last_log = Instant::now();
        }
    };
    let search = a.solver.neighbor_search.into();
    let (summary, threads) = with_threads(a.solver.threads, || {
        let threads = rayon::current_num_threads();
        engine::run(&case, RunOptions { search, threads }, &mut sink, &mut progress)
    })?;
    bar.finish_and_clear();
    let summary = summary?;
    let (status, message) = match &summary.outcome {
        Outcome::Completed => ("completed", String::new()),
        Outcome::Diverged(d) => ("diverged", d.to_string()),
    };
    if a.json {
        let v = serde_json::json!({
            "status": status,
            "message": message,
            "results": path,
            "steps": summary.steps,
            "time": summary.time,
            "samples": summary.samples,
            "wall_seconds": summary.wall_seconds,
            "threads": threads,
            "neighbor_search": search.name(),
        });
        println!("{v}");
    } else {
        println!(
            "{status}: {} steps to t = {:.6} s in {:.1} s wall ({} samples) -> {}",
            summary.steps,
            summary.time,
            summary.wall_seconds,
            summary.samples,
            path.display()
        );
    }
    match summary.outcome {
        Outcome::Completed => Ok(0),
        Outcome::Diverged(d) => {
            eprintln!("error: {d}; output so far kept in {}", path.display());
            Ok(EXIT_DIVERGED)
        }
    }
}
