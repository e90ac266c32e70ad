//! The free overfall of MODEL.md §8.2 on the dam break with its right wall
//! removed: particles fall off the end of the floor and leave, and the
//! outflow totals close the volume, sediment and mass budgets exactly.

use mpsdf::engine::{self, Outcome, RunOptions};
use mpsdf::output::MemorySink;
use mpsdf::scene::Case;
use mpsdf::sim::neighbors::SearchMethod;
use mpsdf::sim::particles::{Kind, Particles};

use crate::events::event_run;

const DAM_BREAK: &str = include_str!("../../campaigns/dam-break.toml");

fn case(end: &str) -> Case {
    case_with(end, &[])
}

fn case_with(end: &str, extra: &[(&str, &str)]) -> Case {
    let set: Vec<(String, String)> = [
        ("scene.spacing", "0.0073"),
        ("scene.walls.0.points", "[[0.0, 0.6], [0.0, 0.0], [0.3, 0.0]]"),
        ("scene.domain.min", "[-0.05, -0.2]"),
        ("scene.outflow", "{ x_end = 0.3, bed_y = 0.0 }"),
        ("scene.fluid.0.concentration", "0.3"),
        ("solver.end_time", end),
    ]
    .iter()
    .chain(extra)
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    Case::from_text(DAM_BREAK, "dam-break.toml", &set).unwrap()
}

/// The debris stages on the same collapse, over an erodible bed on a 25°
/// slope, so that a STATIC bed's cache is kept while particles leave.
const DEBRIS: [(&str, &str); 9] = [
    ("scene.physics", "{ rheology = true, transfer = true, deposition_erosion = true }"),
    ("scene.material.sediment_density", "2650.0"),
    ("scene.material.grain_diameter", "0.00342"),
    ("scene.material.friction_angle", "38.5"),
    ("scene.material.packed_concentration", "0.6"),
    ("scene.material.restitution", "0.78"),
    ("scene.gravity", "[4.146, -8.891]"),
    (
        "scene.fluid",
        "[{ min = [0.0, 0.0], max = [0.146, 0.292], concentration = 0.2 }, \
         { min = [0.146, 0.0], max = [0.3, 0.0219], concentration = 0.6, static = true }]",
    ),
    ("solver.reference_depth", "0.1"),
];

fn fluid(p: &Particles) -> (usize, f64, f64) {
    let idx: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid).collect();
    let c: f64 = idx.iter().map(|&i| p.c[i]).sum();
    let m: f64 = idx.iter().map(|&i| 1000.0 + 1650.0 * p.c[i]).sum();
    (idx.len(), c, m)
}

#[test]
fn outflow_removes_particles_past_the_edge_and_closes_the_budgets() {
    let c = case("0.35");
    let mut sim = c.simulation(SearchMethod::Cells);
    let l0 = sim.params.l0;
    let (n0, c0, m0) = fluid(&sim.state().particles);
    while sim.state().time < 0.35 {
        let step = sim.state().step;
        sim.step().unwrap_or_else(|d| panic!("step {step}: {d}"));
    }
    let o = sim.state().outflow;
    let (n1, c1, m1) = fluid(&sim.state().particles);
    assert!(o.particles > 20, "only {} particles left through the outflow", o.particles);
    assert_eq!(n1 + o.particles as usize, n0, "particle count closes exactly");
    assert!((o.volume - o.particles as f64 * l0 * l0).abs() < 1e-15);
    let v0 = l0 * l0;
    assert!(((c1 * v0 + o.sediment) - c0 * v0).abs() <= 1e-12 * c0 * v0, "sediment budget");
    assert!(((m1 * v0 + o.mass) - m0 * v0).abs() <= 1e-12 * m0 * v0, "mass budget");
    assert!(o.momentum[0] > 0.0 && o.momentum[1] < 0.0, "the outflow carries momentum out and down: {:?}", o.momentum);
    let p = &sim.state().particles;
    assert!(
        (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid).all(|i| p.x[i] <= 0.3 + 3.0 * l0 + 0.1 * l0),
        "nobody past the edge"
    );
}

#[test]
fn outflow_series_are_cumulative_and_survive_a_resume() {
    let c = case("0.3");
    let mut sink = MemorySink::default();
    let s = engine::run(&c, engine::Start::Fresh, &RunOptions::default(), &mut sink, &mut |_| {}).unwrap();
    assert_eq!(s.outcome, Outcome::Completed);
    let out = sink.series("outflow_particles").unwrap();
    assert!(out.windows(2).all(|w| w[1] >= w[0]) && out[out.len() - 1] > 0.0);
    let n = sink.series("n_particles").unwrap();
    for k in 0..n.len() {
        assert_eq!(n[k] + out[k], n[0], "sample {k}: in-domain + removed = initial");
    }
    // A checkpoint in the middle of the outflow resumes bit for bit.
    let mut straight = c.simulation(SearchMethod::Cells);
    let mut first = c.simulation(SearchMethod::Cells);
    while first.state().outflow.particles < 10 {
        first.step().unwrap();
    }
    let split = first.state().step;
    let bytes = mpsdf::checkpoint::encode(first.state(), &Default::default(), &[], "case", 3);
    let mut resumed = c.simulation(SearchMethod::Cells);
    resumed.set_state(mpsdf::checkpoint::decode(&bytes, std::path::Path::new("mem")).unwrap().state);
    for _ in 0..200 {
        resumed.step().unwrap();
    }
    for _ in 0..split + 200 {
        straight.step().unwrap();
    }
    assert_eq!(resumed.state().outflow, straight.state().outflow);
    let bits = |p: &Particles| p.x.iter().chain(&p.y).chain(&p.vx).map(|v| v.to_bits()).collect::<Vec<_>>();
    assert!(bits(&resumed.state().particles) == bits(&straight.state().particles));
}

/// Removing particles at the outflow renumbers the neighbour lists and the
/// fixed set's cache instead of building them again, and changes no bit: the
/// same run with both rebuilt after every removal (as before) ends identical,
/// with fewer list builds and a single build of the cache.
#[test]
fn outflow_removal_renumbers_the_lists_and_changes_no_bit() {
    let (water, debris) = (case("0.3"), case_with("0.3", &DEBRIS));
    let removed = |s: &mpsdf::sim::State| s.outflow.particles;
    for (c, bed) in [(&water, false), (&debris, true)] {
        let (kept, rebuilt) = (event_run(c, 0.3, false, removed), event_run(c, 0.3, true, removed));
        let name = if bed { "debris" } else { "water" };
        assert!(kept.events > 10, "{name}: only {} steps removed particles", kept.events);
        assert_eq!(kept.events, rebuilt.events);
        assert_eq!(kept.sim.state().outflow, rebuilt.sim.state().outflow);
        assert!(kept.bits == rebuilt.bits, "{name}: renumbering instead of rebuilding changed some bits");
        assert!(rebuilt.list_builds >= kept.events as u64, "{name}: a rebuild after each removing step");
        let builds = (kept.list_builds, rebuilt.list_builds);
        assert!(builds.0 < builds.1, "{name}: list builds (renumbered, rebuilt): {builds:?}");
        let beds = (kept.bed_builds, rebuilt.bed_builds);
        if bed {
            let fixed = kept.sim.state().particles.count(Kind::Static);
            assert!(fixed > 0, "{name}: a STATIC bed must stay for the cache to mean anything");
            assert!(beds.0 < beds.1, "{name}: cache builds (renumbered, rebuilt): {beds:?}");
            assert!(beds.1 >= kept.events as u64, "{name}: a cache build after each removing step");
        } else {
            assert_eq!(beds, (0, 0), "{name}: water keeps no fixed-set cache");
        }
    }
}
