//! What the particle and the 1D step loops share: when a sample and a
//! checkpoint are due, the series rows written so far, how a resume picks
//! up the rows and the cadence, the run position a checkpoint carries, and
//! the summary of the attempt. Each model's loop steps, measures and
//! encodes its own state; everything about the course of the run is here.

use std::time::Instant;

use super::{Checkpointing, Outcome, RunOptions, RunSummary};
use crate::checkpoint::store::Written;
use crate::checkpoint::{Accumulators, Header, RunPosition};
use crate::output::{AttrValue, OutputError, Sink};
use crate::scene::Case;

/// One attempt at a run: its cadence and what it has written.
pub(crate) struct Course<'a> {
    options: &'a RunOptions,
    /// Values per series row.
    columns: usize,
    end_time: f64,
    interval: f64,
    /// How far before a due time a sample counts as due (s).
    tolerance: f64,
    started: Instant,
    /// Every series row so far, row-major (a checkpoint carries them).
    pub rows: Vec<f64>,
    /// Simulated time of the next sample (s).
    pub next_output: f64,
    /// Wall seconds of the attempts before this one.
    wall_before: f64,
    pub resumed_from: Option<u64>,
    pub checkpoints: Vec<Written>,
    /// Wall clock and step of the last periodic checkpoint.
    last_checkpoint: (Instant, u64),
}

impl<'a> Course<'a> {
    /// The course of a run `started` (wall clock) with `columns` values per row.
    pub fn new(case: &Case, options: &'a RunOptions, columns: usize, started: Instant) -> Self {
        let (end_time, interval) = (case.file.solver.end_time, case.file.solver.output_interval);
        Course {
            options,
            columns,
            end_time,
            interval,
            // A sample is due when t reaches the next multiple of the interval;
            // the tolerance keeps float round-off from skipping or doubling a
            // sample. It scales with the shorter of interval and run, so an
            // interval longer than the run (first and last sample only) does
            // not end the run early.
            tolerance: 1e-9 * interval.min(end_time),
            started,
            rows: Vec::new(),
            next_output: interval,
            wall_before: 0.0,
            resumed_from: None,
            checkpoints: Vec::new(),
            last_checkpoint: (Instant::now(), 0),
        }
    }

    pub fn end_time(&self) -> f64 {
        self.end_time
    }

    fn due(&self, t: f64, at: f64) -> bool {
        t >= at - self.tolerance
    }

    /// The run has reached its end time at `t`.
    pub fn at_end(&self, t: f64) -> bool {
        self.due(t, self.end_time)
    }

    /// A sample is due at `t` (the next multiple of the interval, or the end).
    pub fn sample_due(&self, t: f64) -> bool {
        self.due(t, self.next_output) || self.at_end(t)
    }

    /// Writes a row to the sink and keeps it for checkpoints.
    pub fn write(&mut self, sink: &mut dyn Sink, row: Vec<f64>) -> Result<(), OutputError> {
        sink.sample(&row)?;
        self.rows.extend(row);
        Ok(())
    }

    /// Writes this sample's row taken at `t` and moves the cadence past `t`.
    pub fn sampled(&mut self, sink: &mut dyn Sink, row: Vec<f64>, t: f64) -> Result<(), OutputError> {
        self.write(sink, row)?;
        while self.due(t, self.next_output) {
            self.next_output += self.interval;
        }
        Ok(())
    }

    /// Picks the course up from a checkpoint: its rows go to the sink again,
    /// and the cadence and the wall time so far continue from it.
    pub fn resume(&mut self, sink: &mut dyn Sink, header: &Header, series: Vec<f64>) -> Result<(), OutputError> {
        for row in series.chunks_exact(self.columns) {
            sink.sample(row)?;
        }
        self.rows = series;
        self.next_output = header.run.next_output;
        self.wall_before = header.run.wall_seconds;
        self.resumed_from = Some(header.step);
        self.last_checkpoint = (Instant::now(), header.step);
        Ok(())
    }

    /// The run position for a checkpoint now; `end` says how the run ended
    /// ("completed" or the divergence message), None while it goes on.
    pub fn position(
        &self,
        c: &Checkpointing,
        (limit_counts, last_step, accumulators): (Vec<u64>, Option<[f64; 3]>, Accumulators),
        end: Option<String>,
    ) -> RunPosition {
        RunPosition {
            params: c.params.clone(),
            next_output: self.next_output,
            samples: (self.rows.len() / self.columns) as u64,
            columns: self.columns as u32,
            limit_counts,
            last_step,
            accumulators,
            wall_seconds: self.total_wall_seconds(),
            finished: end.is_some(),
            end: end.unwrap_or_default(),
        }
    }

    /// A periodic checkpoint is due after `step` at `t` (never at the end:
    /// the ended run writes its own).
    pub fn checkpoint_due(&self, step: u64, t: f64) -> bool {
        let Some(c) = &self.options.checkpoints else { return false };
        let by_steps = c.policy.every_steps > 0 && step - self.last_checkpoint.1 >= c.policy.every_steps;
        let by_time =
            c.policy.every_secs > 0.0 && self.last_checkpoint.0.elapsed().as_secs_f64() >= c.policy.every_secs;
        (by_steps || by_time) && !self.at_end(t)
    }

    /// Notes a checkpoint written after `step`; `periodic` ones restart the cadence.
    pub fn checkpointed(&mut self, written: Option<Written>, step: u64, periodic: bool) {
        self.checkpoints.extend(written);
        if periodic {
            self.last_checkpoint = (Instant::now(), step);
        }
    }

    /// Wall seconds of all attempts so far.
    pub fn total_wall_seconds(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }

    /// `/run` of a run stopped on request (interrupt or cancel).
    pub fn interrupted(step: u64, time: f64) -> Vec<(String, AttrValue)> {
        vec![
            ("status".to_string(), AttrValue::Text("interrupted".into())),
            ("steps".into(), AttrValue::Int(step as i64)),
            ("time".into(), AttrValue::Real(time)),
        ]
    }

    /// The `/run` attributes every ended run starts with.
    pub fn ended(&self, diverged: bool, step: u64, time: f64) -> Vec<(String, AttrValue)> {
        vec![
            ("status".to_string(), AttrValue::Text(if diverged { "diverged" } else { "completed" }.into())),
            ("steps".into(), AttrValue::Int(step as i64)),
            ("time".into(), AttrValue::Real(time)),
            ("wall_seconds".into(), AttrValue::Real(self.total_wall_seconds())),
            ("threads".into(), AttrValue::Int(self.options.threads as i64)),
        ]
    }

    /// What the attempt reports.
    pub fn summary(self, outcome: Outcome, steps: u64, time: f64) -> RunSummary {
        let wall_seconds = self.started.elapsed().as_secs_f64();
        RunSummary {
            outcome,
            steps,
            time,
            wall_seconds,
            total_wall_seconds: self.wall_before + wall_seconds,
            samples: self.rows.len() / self.columns,
            resumed_from: self.resumed_from,
            checkpoints: self.checkpoints,
        }
    }
}
