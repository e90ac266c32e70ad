//! The command line: argument types, subcommands and exit codes. No physics.
//!
//! Exit codes: 0 success, 1 runtime failure (I/O), 2 invalid input (scene
//! file, manifest, arguments), 3 interrupted by SIGINT/SIGTERM after writing a
//! checkpoint (run again to resume; `work` requeued its cases), 4 the run
//! diverged (its output is kept), 130 a second signal (immediate exit).

mod bench_cmd;
mod compare_cmd;
mod deposits_cmd;
mod export_cmd;
mod plot;
mod progress;
mod queue_cmd;
mod reference_cmd;
mod report_cmd;
mod run_cmd;
mod schema_cmd;
mod signals;
mod slurm_cmd;
mod snapshot_cmd;
mod table;
mod validate_cmd;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::scene::Case;
use crate::sim::neighbors::SearchMethod;

/// Exit code of a run that diverged.
pub const EXIT_DIVERGED: u8 = 4;
/// Exit code of invalid input.
pub const EXIT_INVALID: u8 = 2;

#[derive(Parser, Debug)]
#[command(name = "mpsdf", version = crate::VERSION_LINE, about = "MPS-DF debris-flow particle simulations")]
pub struct Cli {
    /// Log filter (error, warn, info, debug), also from MPSDF_LOG.
    #[arg(long, global = true, env = "MPSDF_LOG", default_value = "warn")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run one scene and write DIR/results.h5 (rerun to resume from its checkpoint).
    Run(run_cmd::RunArgs),
    /// Validate a campaign manifest, expand its sweeps and queue its cases.
    Submit(queue_cmd::SubmitArgs),
    /// Claim and run queued cases until none is left.
    Work(queue_cmd::WorkArgs),
    /// Counts and a table of every case in the database.
    Status(queue_cmd::StatusArgs),
    /// One case: parameters, history, checkpoints, results.
    Show(queue_cmd::ShowArgs),
    /// Queue a failed, diverged or cancelled case again.
    Retry(queue_cmd::RetryArgs),
    /// Cancel a queued or running case.
    Cancel(queue_cmd::CancelArgs),
    /// Time the solver on a scene and print particle-steps per second and the stage profile.
    Bench(bench_cmd::BenchArgs),
    /// Run a verification case (still water, dam break) and print its figures.
    Validate(validate_cmd::ValidateArgs),
    /// Plot series of a results file in the terminal or to a PNG (or list them); deposit and steady profiles.
    Plot(plot::PlotArgs),
    /// Where the deposit lies along a deposit gauge at each time after arrival, and runs compared (e.g. 1D vs particles).
    Deposits(deposits_cmd::DepositsArgs),
    /// Runs of one scene compared at a discharge gauge: arrival difference, errors of q, q_s, c_t, c_v after arrival.
    Compare(compare_cmd::CompareArgs),
    /// Draw the particle frame nearest a time (coloured by concentration or speed), or list the frames.
    Snapshot(snapshot_cmd::SnapshotArgs),
    /// Speed–accuracy report of a campaign: table, CSV and PNG charts (Pareto front, convergence orders, cost, stability).
    Report(report_cmd::ReportArgs),
    /// Print one series of a results file (or case id) against t.
    Series(export_cmd::SeriesArgs),
    /// Export every series of a results file (or case id) as CSV or JSON.
    Export(export_cmd::ExportArgs),
    /// Reference solutions: uniform debris flow on a slope (rigid-bed closed form, erodible-bed ODE profile).
    Reference(reference_cmd::ReferenceArgs),
    /// Print the JSON Schema of campaign manifests or scene files (generated from the types).
    Schema(schema_cmd::SchemaArgs),
    /// Run a campaign's cases as a SLURM job array: submit, cancel (and the array task itself).
    Slurm(slurm_cmd::SlurmArgs),
}

/// `--neighbor-search` values.
#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum SearchArg {
    Cells,
    Brute,
}

impl From<SearchArg> for SearchMethod {
    fn from(a: SearchArg) -> Self {
        match a {
            SearchArg::Cells => SearchMethod::Cells,
            SearchArg::Brute => SearchMethod::Brute,
        }
    }
}

/// Options shared by the commands that run the solver.
#[derive(Args, Debug, Clone)]
pub struct SolverArgs {
    /// Override a scene or solver field by dotted path, e.g. solver.courant=0.02 or scene.spacing=0.005.
    #[arg(long = "set", value_parser = parse_set, value_name = "KEY=VALUE")]
    pub set: Vec<(String, String)>,
    /// Worker threads; 0 (the default) means one per core. More than 4 per core is refused unless --force.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Neighbour search: the cell-linked list, or the O(N²) oracle (same results, slower).
    #[arg(long, value_enum, default_value_t = SearchArg::Cells)]
    pub neighbor_search: SearchArg,
}

/// Checkpoint cadence and resume options of `run` and `work`.
#[derive(Args, Debug, Clone)]
pub struct CheckpointArgs {
    /// Write a checkpoint every N steps (0: not by steps; default: the manifest's, else 0).
    #[arg(long, value_name = "N")]
    pub checkpoint_every_steps: Option<u64>,
    /// Write a checkpoint every S wall-clock seconds (0: not by time; default: the manifest's, else 300).
    #[arg(long, value_name = "S")]
    pub checkpoint_every_secs: Option<f64>,
    /// Resume even from a checkpoint written with other parameters or by another program version.
    #[arg(long)]
    pub force: bool,
    /// Discard existing checkpoints and start over.
    #[arg(long)]
    pub fresh: bool,
}

impl CheckpointArgs {
    /// `base` (the manifest's policy) with the command-line overrides.
    pub fn policy(
        &self,
        base: &crate::checkpoint::policy::CheckpointPolicy,
    ) -> anyhow::Result<crate::checkpoint::policy::CheckpointPolicy> {
        base.overridden(self.checkpoint_every_steps, self.checkpoint_every_secs).map_err(invalid)
    }
}

/// An error that decides the exit code.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct Exit {
    pub code: u8,
    pub message: String,
}

pub(crate) fn invalid(message: impl Into<String>) -> anyhow::Error {
    Exit { code: EXIT_INVALID, message: message.into() }.into()
}

/// The exit code of an error, by its kind: the code an [`Exit`] carries;
/// 2 for input at fault (a scene, a manifest, a case id, a path or an
/// argument), found anywhere in the error's chain; else 1 (runtime).
fn exit_code(e: &anyhow::Error) -> u8 {
    if let Some(x) = e.downcast_ref::<Exit>() {
        return x.code;
    }
    let input = e.chain().any(|c| {
        c.is::<crate::scene::SceneError>()
            || c.is::<crate::campaign::ManifestError>()
            || c.downcast_ref::<crate::queue::QueueError>().is_some_and(crate::queue::QueueError::is_input)
    });
    if input {
        EXIT_INVALID
    } else {
        1
    }
}

/// `key=value` of `--set`.
pub(crate) fn parse_set(s: &str) -> Result<(String, String), String> {
    let (k, v) = s.split_once('=').ok_or_else(|| format!("`{s}` is not key=value"))?;
    if k.trim().is_empty() {
        return Err(format!("`{s}` has an empty key"));
    }
    Ok((k.trim().to_string(), v.trim().to_string()))
}

/// Scenes shipped in `campaigns/`, embedded so `--scene NAME` works anywhere.
pub const BUILTIN_SCENES: [(&str, &str); 3] = [
    ("still-water", include_str!("../../campaigns/still-water.toml")),
    ("dam-break", include_str!("../../campaigns/dam-break.toml")),
    ("uniform-flow-rigid-18", include_str!("../../campaigns/uniform-flow-rigid-18.toml")),
];

/// Loads a scene by built-in name or path.
pub(crate) fn load_scene(name_or_path: &str, overrides: &[(String, String)]) -> anyhow::Result<Case> {
    let loaded = match BUILTIN_SCENES.iter().find(|(n, _)| *n == name_or_path) {
        Some((n, text)) if !std::path::Path::new(name_or_path).exists() => {
            Case::from_text(text, &format!("{n} (built in)"), overrides)
        }
        _ => Case::load(&PathBuf::from(name_or_path), overrides),
    };
    loaded.map_err(|e| invalid(e.to_string()))
}

/// `s` for a terminal: control characters (a NUL or an escape sequence in a
/// label) escaped as Rust does (`\0`, `\u{1b}`), the rest as it is.
pub(crate) fn printable(s: &str) -> std::borrow::Cow<'_, str> {
    if !s.chars().any(char::is_control) {
        return s.into();
    }
    s.chars()
        .map(|c| if c.is_control() { c.escape_default().to_string() } else { c.to_string() })
        .collect::<String>()
        .into()
}

/// Cores of this machine.
pub(crate) fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Refuses a thread count above 4 per core unless `force`: 100,000 threads
/// took minutes to start and ignored SIGTERM meanwhile.
pub(crate) fn check_threads(flag: &str, n: usize, force: bool) -> anyhow::Result<()> {
    let cores = cores();
    if n > 4 * cores && !force {
        return Err(invalid(format!(
            "{flag} {n} is more than 4 per core ({cores} cores here); 0 means one per core, --force uses {n} anyway"
        )));
    }
    Ok(())
}

/// Runs `f` inside a rayon pool of `threads` threads (0: one per core).
pub(crate) fn with_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> anyhow::Result<(T, usize)> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let n = pool.current_num_threads();
    Ok((pool.install(f), n))
}

/// Entry point of the binary.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter =
        tracing_subscriber::EnvFilter::try_new(&cli.log).unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(false).init();
    let result = match cli.command {
        Command::Run(a) => run_cmd::run(a),
        Command::Submit(a) => queue_cmd::submit(a),
        Command::Work(a) => queue_cmd::work(a),
        Command::Status(a) => queue_cmd::status(a),
        Command::Show(a) => queue_cmd::show(a),
        Command::Retry(a) => queue_cmd::retry(a),
        Command::Cancel(a) => queue_cmd::cancel(a),
        Command::Bench(a) => bench_cmd::run(a),
        Command::Validate(a) => validate_cmd::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Deposits(a) => deposits_cmd::run(a),
        Command::Compare(a) => compare_cmd::run(a),
        Command::Schema(a) => schema_cmd::run(a),
        Command::Reference(a) => reference_cmd::run(a),
        Command::Snapshot(a) => snapshot_cmd::run(a),
        Command::Report(a) => report_cmd::run(a),
        Command::Series(a) => export_cmd::series(a),
        Command::Export(a) => export_cmd::export(a),
        Command::Slurm(a) => slurm_cmd::run(a),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            let code = exit_code(&e);
            eprintln!("error: {}", format!("{e:#}").replace('\n', " "));
            ExitCode::from(code)
        }
    }
}
