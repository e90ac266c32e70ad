//! Divergence checks. A diverging run is data: the first offending particle
//! (lowest index) is reported with the step, the time and the check.

use rayon::prelude::*;
use serde::Serialize;

use super::geometry::{signed_distance, Polyline};
use super::params::SolverParams;
use super::particles::{Kind, Particles};

/// Which check stopped the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Check {
    NonFinite,
    OutOfDomain,
    ThroughWall,
    SpeedLimit,
}

impl Check {
    /// Stable machine-readable name.
    pub fn code(self) -> &'static str {
        match self {
            Check::NonFinite => "non_finite",
            Check::OutOfDomain => "out_of_domain",
            Check::ThroughWall => "through_wall",
            Check::SpeedLimit => "speed_limit",
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Check::NonFinite => "non-finite position or velocity",
            Check::OutOfDomain => "particle left the domain",
            Check::ThroughWall => "particle passed through a wall",
            Check::SpeedLimit => "speed above the divergence limit",
        }
    }
}

/// A stopped run: where and why.
#[derive(Clone, Debug, PartialEq, Serialize, thiserror::Error)]
#[error("diverged at step {step}, t = {time:.6} s: {} (particle id {id} at ({x:.6}, {y:.6}) m, speed {speed:.4} m/s)", check.name())]
pub struct Divergence {
    pub step: u64,
    /// Simulated time (s).
    pub time: f64,
    /// Array index of the particle at that step.
    pub particle: usize,
    /// Stable particle id.
    pub id: u64,
    pub check: Check,
    pub x: f64,
    pub y: f64,
    pub speed: f64,
}

/// Checks every fluid particle for non-finite values, leaving the domain and
/// exceeding the speed limit; with `walls` also for being behind a wall
/// (more than l0/2 beyond the wall surface, i.e. past the wall particles).
pub fn check(
    params: &SolverParams,
    p: &Particles,
    walls: Option<&[Polyline]>,
    step: u64,
    time: f64,
) -> Result<(), Divergence> {
    check_mobile(params, p, walls, step, time, None)
}

/// [`check`], given the mobile (kind Fluid) particles in ascending order
/// when the caller has them: only they can fail, so the lowest failing index
/// is the same.
pub fn check_mobile(
    params: &SolverParams,
    p: &Particles,
    walls: Option<&[Polyline]>,
    step: u64,
    time: f64,
    mobile: Option<&[u32]>,
) -> Result<(), Divergence> {
    let max2 = params.max_speed * params.max_speed;
    let behind = -0.5 * params.l0;
    let failed = |i: usize| -> Option<Check> {
        if p.kind[i] != Kind::Fluid {
            return None;
        }
        let (x, y, u, v) = (p.x[i], p.y[i], p.vx[i], p.vy[i]);
        if !(x.is_finite() && y.is_finite() && u.is_finite() && v.is_finite()) {
            return Some(Check::NonFinite);
        }
        if x < params.domain_min[0] || x > params.domain_max[0] || y < params.domain_min[1] || y > params.domain_max[1]
        {
            return Some(Check::OutOfDomain);
        }
        if u * u + v * v > max2 {
            return Some(Check::SpeedLimit);
        }
        if let Some(w) = walls {
            if signed_distance(w, [x, y]).is_some_and(|d| d < behind) {
                return Some(Check::ThroughWall);
            }
        }
        None
    };
    // The lowest failing index: the first chunk with a failure, then the
    // first in it (a per-item parallel search paid its bookkeeping on every
    // particle, walls and bed included).
    const CHUNK: usize = 4096;
    let first = match mobile {
        Some(list) => {
            list.par_chunks(CHUNK).find_map_first(|c| c.iter().map(|&i| i as usize).find(|&i| failed(i).is_some()))
        }
        None => (0..p.len().div_ceil(CHUNK))
            .into_par_iter()
            .find_map_first(|c| (c * CHUNK..((c + 1) * CHUNK).min(p.len())).find(|&i| failed(i).is_some())),
    };
    match first {
        None => Ok(()),
        Some(i) => Err(Divergence {
            step,
            time,
            particle: i,
            id: p.id[i],
            check: failed(i).unwrap_or(Check::NonFinite),
            x: p.x[i],
            y: p.y[i],
            speed: p.vx[i].hypot(p.vy[i]),
        }),
    }
}
