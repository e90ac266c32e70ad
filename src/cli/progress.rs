//! Progress display of running cases: an indicatif bar on a terminal, a
//! `tracing` line every 10 s otherwise.

use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::engine::Progress;

/// One case's bar (simulated time, steps/s, ETA).
pub struct CaseBar {
    bar: ProgressBar,
    label: String,
    started: Instant,
    last_log: Instant,
    first: Option<(f64, u64)>,
}

impl CaseBar {
    pub fn new(multi: Option<&MultiProgress>, label: &str, end_time: f64) -> Self {
        let bar = ProgressBar::with_draw_target(Some((end_time * 1e6) as u64), ProgressDrawTarget::stderr_with_hz(4));
        let bar = match multi {
            Some(m) => m.add(bar),
            None => bar,
        };
        bar.set_style(
            ProgressStyle::with_template("{spinner} [{elapsed_precise}] {prefix} {wide_bar} {msg} eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_prefix(label.to_string());
        CaseBar { bar, label: label.to_string(), started: Instant::now(), last_log: Instant::now(), first: None }
    }

    pub fn update(&mut self, p: Progress) {
        // Rates count from the first report, so a resumed run's ETA is honest.
        let (t0, s0) = *self.first.get_or_insert((p.time, p.steps));
        let secs = self.started.elapsed().as_secs_f64().max(1e-9);
        let rate = (p.steps - s0) as f64 / secs;
        let sim_rate = (p.time - t0) / secs;
        let eta = if sim_rate > 0.0 { (p.end_time - p.time) / sim_rate } else { f64::NAN };
        self.bar.set_position((p.time * 1e6) as u64);
        self.bar.set_message(format!("t = {:.4}/{:.4} s, {:.0} steps/s", p.time, p.end_time, rate));
        if self.bar.is_hidden() && self.last_log.elapsed() > Duration::from_secs(10) {
            tracing::info!(
                "{}: t = {:.4}/{:.4} s, {} steps, {:.0} steps/s, eta {:.0} s",
                self.label,
                p.time,
                p.end_time,
                p.steps,
                rate,
                eta
            );
            self.last_log = Instant::now();
        }
    }

    pub fn finish(self) {
        self.bar.finish_and_clear();
    }
}
