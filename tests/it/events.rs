//! Runs that rebuild, or not, the neighbour lists and the fixed set's cache
//! after each step with an event (particles leaving or entering), for the
//! tests that show keeping them changes no bit (`outflow`, `seed_scenes`).

use mpsdf::scene::Case;
use mpsdf::sim::neighbors::SearchMethod;
use mpsdf::sim::{Simulation, State};

/// A run to `end` (s) and what it counted.
pub struct EventRun {
    /// Bits of every particle's x, y, vx, vy, p, n and c at the end.
    pub bits: Vec<u64>,
    /// Steps that raised `count`.
    pub events: usize,
    pub list_builds: u64,
    pub bed_builds: u64,
    pub sim: Simulation,
}

/// Steps `case` to `end`; with `rebuild`, drops the lists and the cache
/// after each step that raised `count` (particles removed or added so far),
/// as the step itself did before it renumbered and extended them.
pub fn event_run(case: &Case, end: f64, rebuild: bool, count: impl Fn(&State) -> u64) -> EventRun {
    let mut sim = case.simulation(SearchMethod::Cells);
    let mut events = 0;
    while sim.state().time < end {
        let before = count(sim.state());
        sim.step().unwrap();
        if count(sim.state()) > before {
            events += 1;
            if rebuild {
                sim.invalidate_lists();
            }
        }
    }
    let p = &sim.state().particles;
    let bits =
        [&p.x, &p.y, &p.vx, &p.vy, &p.p, &p.n, &p.c].iter().flat_map(|v| v.iter()).map(|v| v.to_bits()).collect();
    EventRun { bits, events, list_builds: sim.list_builds(), bed_builds: sim.fixed_bed_builds(), sim }
}
