//! When a run writes checkpoints and how many it keeps.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Checkpoint cadence of a case (the manifest's `[checkpoint]` table; `run`
/// and `work` override it with `--checkpoint-every-steps/-secs`). A
/// checkpoint is written when either interval has passed since the last one,
/// and always when a run is stopped by a signal or a cancel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CheckpointPolicy {
    /// Steps between checkpoints (0: no step-based checkpoints).
    #[serde(default = "default_every_steps")]
    pub every_steps: u64,
    /// Wall-clock seconds between checkpoints (0: no time-based checkpoints).
    #[serde(default = "default_every_secs")]
    pub every_secs: f64,
    /// Checkpoints kept per case (the newest ones), at least 2 so a damaged
    /// newest one leaves a valid one behind.
    #[serde(default = "default_keep")]
    pub keep: usize,
    /// zstd level of the particle sections (1 to 19).
    #[serde(default = "default_level")]
    pub zstd_level: i32,
}

impl CheckpointPolicy {
    /// This policy with the command line's `--checkpoint-every-steps/-secs`
    /// applied (`run` and `work` share it). A negative or non-finite
    /// interval is refused with the option named.
    pub fn overridden(&self, every_steps: Option<u64>, every_secs: Option<f64>) -> Result<CheckpointPolicy, String> {
        let mut p = self.clone();
        if let Some(n) = every_steps {
            p.every_steps = n;
        }
        if let Some(s) = every_secs {
            if !(s.is_finite() && s >= 0.0) {
                return Err(format!("--checkpoint-every-secs must be zero or positive (got {s})"));
            }
            p.every_secs = s;
        }
        Ok(p)
    }
}

impl Default for CheckpointPolicy {
    fn default() -> Self {
        CheckpointPolicy {
            every_steps: default_every_steps(),
            every_secs: default_every_secs(),
            keep: default_keep(),
            zstd_level: default_level(),
        }
    }
}

fn default_every_steps() -> u64 {
    0
}
fn default_every_secs() -> f64 {
    300.0
}
fn default_keep() -> usize {
    3
}
fn default_level() -> i32 {
    3
}
