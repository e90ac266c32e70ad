//! The array job script, as a pure function of the submission's options: no
//! I/O here, so every line is unit-tested.

use std::path::Path;

/// Options of `mpsdf slurm submit` that shape the script.
#[derive(Clone, Debug, PartialEq)]
pub struct ArrayOptions {
    pub partition: Option<String>,
    /// Wall-clock limit per array task (s); `--time`.
    pub time_limit_secs: Option<u64>,
    pub cpus_per_task: u32,
    /// Array tasks running at once (`%K`); None: no throttle.
    pub max_parallel: Option<u32>,
    pub account: Option<String>,
    /// Extra `#SBATCH` options, verbatim (each checked by [`check_sbatch_arg`]).
    pub sbatch_args: Vec<String>,
    /// Requeues a case's task may do itself before it gives up (its
    /// `SLURM_RESTART_COUNT` cap).
    pub max_requeues: u32,
    /// Seconds before the limit at which SLURM sends SIGUSR1 (`--signal=B:USR1@S`);
    /// None: derived from the checkpoint cost ([`signal_lead_secs`]).
    pub signal_secs: Option<u64>,
}

/// Everything the script names besides the options.
#[derive(Clone, Debug)]
pub struct ScriptInput<'a> {
    pub job_name: &'a str,
    pub n_tasks: usize,
    /// Where `%A_%a.log` goes (the submission directory).
    pub log_dir: &'a Path,
    pub map_file: &'a Path,
    pub program: &'a Path,
    /// Seconds of warning before the limit.
    pub signal_secs: u64,
}

/// Parses `--time` as `[D-]HH:MM:SS`, `MM:SS` or minutes, the forms sbatch
/// takes, into seconds; anything else is refused with the form expected.
pub fn parse_time(s: &str) -> Result<u64, String> {
    let bad = || format!("--time `{s}`: expected HH:MM:SS (or D-HH:MM:SS, MM:SS, minutes), more than 0");
    let (days, rest) = match s.split_once('-') {
        Some((d, r)) => (d.parse::<u64>().map_err(|_| bad())?, r),
        None => (0, s),
    };
    let parts: Vec<&str> = rest.split(':').collect();
    let nums: Vec<u64> = parts
        .iter()
        .map(|p| {
            if p.is_empty() || !p.bytes().all(|b| b.is_ascii_digit()) {
                Err(bad())
            } else {
                p.parse().map_err(|_| bad())
            }
        })
        .collect::<Result<_, _>>()?;
    let secs = match (s.contains('-'), nums.as_slice()) {
        (false, [m]) => m * 60,
        (false, [m, sec]) if *sec < 60 => m * 60 + sec,
        (_, [h, m, sec]) if *m < 60 && *sec < 60 => h * 3600 + m * 60 + sec,
        (true, [h]) => h * 3600,
        _ => return Err(bad()),
    } + days * 86_400;
    if secs == 0 {
        return Err(bad());
    }
    Ok(secs)
}

/// `HH:MM:SS` (hours may exceed 24) as sbatch reads it.
pub fn format_time(secs: u64) -> String {
    format!("{:02}:{:02}:{:02}", secs / 3600, secs % 3600 / 60, secs % 60)
}

/// A partition or account name: letters, digits, `_`, `-`, `.`.
pub fn check_name(option: &str, s: &str) -> Result<(), String> {
    if s.is_empty() || !s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.') {
        return Err(format!("{option} `{s}`: only letters, digits, `_`, `-` and `.` are allowed"));
    }
    Ok(())
}

/// An `--sbatch-arg`: one long option (`--mem=2G`), one line, and not one
/// the script sets itself (those would silently change how requeue works).
pub fn check_sbatch_arg(s: &str) -> Result<(), String> {
    const OWN: [&str; 8] =
        ["--array", "--requeue", "--no-requeue", "--open-mode", "--signal", "--output", "--error", "--job-name"];
    if !s.starts_with("--") || s.len() < 3 || s.contains(['\n', '\r']) {
        return Err(format!("--sbatch-arg `{}`: expected one long sbatch option such as --mem=2G", s.escape_debug()));
    }
    let name = s.split('=').next().unwrap_or(s);
    if OWN.contains(&name) {
        return Err(format!("--sbatch-arg `{s}`: {name} is set by mpsdf slurm submit itself"));
    }
    Ok(())
}

/// Seconds of warning to ask for before the time limit: enough to finish
/// the current step, write a checkpoint of `checkpoint_bytes` and run
/// `scontrol requeue`. The write is costed at a pessimistic 20 MB/s (a busy
/// shared file system) times 3, plus 20 s for the step and the requeue call,
/// and never more than half the limit. SLURM may deliver the signal up to
/// 60 s earlier than asked (ENGINEERING.md §6): that only costs progress.
pub fn signal_lead_secs(checkpoint_bytes: u64, time_limit_secs: Option<u64>) -> u64 {
    let write = (checkpoint_bytes as f64 / 20e6 * 3.0).ceil() as u64;
    let lead = 20 + write;
    match time_limit_secs {
        Some(limit) => lead.min(limit / 2).max(1),
        None => lead,
    }
}

/// Quotes a path for the shell (single quotes).
fn sh_quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', "'\\''"))
}

/// The batch script. The task is `exec`ed as the last command, so the
/// batch shell's SIGUSR1 (`B:`) reaches mpsdf itself rather than a shell
/// whose trap would wait for a foreground child.
pub fn render(opts: &ArrayOptions, input: &ScriptInput) -> String {
    let mut s = String::from("#!/bin/bash\n");
    let mut o = |line: String| {
        s.push_str("#SBATCH ");
        s.push_str(&line);
        s.push('\n');
    };
    o(format!("--job-name={}", input.job_name));
    let last = input.n_tasks.saturating_sub(1);
    o(match opts.max_parallel {
        Some(k) => format!("--array=0-{last}%{k}"),
        None => format!("--array=0-{last}"),
    });
    o("--requeue".into());
    o("--open-mode=append".into());
    o(format!("--signal=B:USR1@{}", input.signal_secs));
    o(format!("--output={}", input.log_dir.join("%A_%a.log").display()));
    o(format!("--cpus-per-task={}", opts.cpus_per_task));
    if let Some(t) = opts.time_limit_secs {
        o(format!("--time={}", format_time(t)));
    }
    if let Some(p) = &opts.partition {
        o(format!("--partition={p}"));
    }
    if let Some(a) = &opts.account {
        o(format!("--account={a}"));
    }
    for a in &opts.sbatch_args {
        o(a.clone());
    }
    s.push_str(&format!(
        "# Written by mpsdf slurm submit. Task k runs the case on line k of the map file; it\n\
         # checkpoints and requeues itself on SIGUSR1/SIGTERM (at most {} times) and reports\n\
         # through files in its case directory (schemas/slurm.md), never the database.\n",
        opts.max_requeues
    ));
    s.push_str(&format!(
        "exec {} slurm task --map {} --max-requeues {}\n",
        sh_quote(input.program),
        sh_quote(input.map_file),
        opts.max_requeues
    ));
    s
}

/// The index → case map beside the script: `index<TAB>case id<TAB>case directory` per line.
pub fn render_map(cases: &[(String, std::path::PathBuf)]) -> String {
    cases.iter().enumerate().map(|(k, (id, dir))| format!("{k}\t{id}\t{}\n", dir.display())).collect()
}

/// The case id and directory of array index `index` in a map file's text.
pub fn lookup_map(text: &str, index: usize) -> Option<(String, std::path::PathBuf)> {
    text.lines().find_map(|line| {
        let mut f = line.splitn(3, '\t');
        let k: usize = f.next()?.parse().ok()?;
        let (id, dir) = (f.next()?, f.next()?);
        (k == index).then(|| (id.to_string(), std::path::PathBuf::from(dir)))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn opts() -> ArrayOptions {
        ArrayOptions {
            partition: Some("debug".into()),
            time_limit_secs: Some(3600),
            cpus_per_task: 2,
            max_parallel: Some(3),
            account: None,
            sbatch_args: vec!["--mem=2G".into()],
            max_requeues: 5,
            signal_secs: None,
        }
    }

    #[test]
    fn the_script_has_every_directive_and_execs_the_task() {
        let log = PathBuf::from("/runs/slurm/sub-1");
        let map = log.join("array.map");
        let program = PathBuf::from("/opt/mp sdf/mpsdf");
        let input = ScriptInput {
            job_name: "mpsdf-demo",
            n_tasks: 4,
            log_dir: &log,
            map_file: &map,
            program: &program,
            signal_secs: 45,
        };
        let s = render(&opts(), &input);
        let directives: Vec<&str> = s.lines().filter_map(|l| l.strip_prefix("#SBATCH ")).collect();
        assert_eq!(
            directives,
            [
                "--job-name=mpsdf-demo",
                "--array=0-3%3",
                "--requeue",
                "--open-mode=append",
                "--signal=B:USR1@45",
                "--output=/runs/slurm/sub-1/%A_%a.log",
                "--cpus-per-task=2",
                "--time=01:00:00",
                "--partition=debug",
                "--mem=2G"
            ]
        );
        assert!(s.starts_with("#!/bin/bash\n"));
        assert_eq!(
            s.lines().last().unwrap(),
            "exec '/opt/mp sdf/mpsdf' slurm task --map '/runs/slurm/sub-1/array.map' --max-requeues 5"
        );
        let unthrottled =
            render(&ArrayOptions { max_parallel: None, time_limit_secs: None, partition: None, ..opts() }, &input);
        assert!(
            unthrottled.contains("#SBATCH --array=0-3\n")
                && !unthrottled.contains("--time")
                && !unthrottled.contains("--partition")
        );
    }

    #[test]
    fn times_parse_in_the_forms_sbatch_takes() {
        assert_eq!(parse_time("01:02:03"), Ok(3723));
        assert_eq!(parse_time("00:01:00"), Ok(60));
        assert_eq!(parse_time("90"), Ok(5400));
        assert_eq!(parse_time("5:30"), Ok(330));
        assert_eq!(parse_time("1-02:00:00"), Ok(93_600));
        assert_eq!(format_time(93_600), "26:00:00");
        for bad in ["", "0", "00:00:00", "1:60:00", "1h", "-1", "01:02:03:04", "1:2:x", "+5"] {
            assert!(parse_time(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn names_and_extra_arguments_are_checked() {
        assert!(check_name("--partition", "gpu_a100-2.x").is_ok());
        assert!(check_name("--partition", "a b").is_err());
        assert!(check_name("--account", "").is_err());
        assert!(check_sbatch_arg("--mem=2G").is_ok());
        assert!(check_sbatch_arg("--mem=2G\n#SBATCH --array=0-9").is_err());
        assert!(check_sbatch_arg("-N1").is_err());
        assert!(check_sbatch_arg("--array=0-9").unwrap_err().contains("set by mpsdf"));
        assert!(check_sbatch_arg("--no-requeue").is_err());
    }

    #[test]
    fn the_signal_lead_grows_with_the_checkpoint_and_stays_within_half_the_limit() {
        assert_eq!(signal_lead_secs(0, None), 20);
        assert_eq!(signal_lead_secs(200_000_000, None), 50);
        assert_eq!(signal_lead_secs(200_000_000, Some(60)), 30);
        assert!(signal_lead_secs(10, Some(3600)) >= 20);
    }

    #[test]
    fn the_map_round_trips() {
        let cases =
            vec![("aa11".to_string(), PathBuf::from("/r/aa11")), ("bb22".to_string(), PathBuf::from("/r/b b22"))];
        let text = render_map(&cases);
        assert_eq!(lookup_map(&text, 1), Some(("bb22".into(), PathBuf::from("/r/b b22"))));
        assert_eq!(lookup_map(&text, 0).unwrap().0, "aa11");
        assert_eq!(lookup_map(&text, 2), None);
    }
}
