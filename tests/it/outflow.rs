//! The free overfall of MODEL.md §8.2 on the dam break with its right wall
//! removed: particles fall off the end of the floor and leave, and the
//! outflow totals close the volume, sediment and mass budgets exactly.

use mpsdf::engine::{self, Outcome, RunOptions};
use mpsdf::output::MemorySink;
use mpsdf::scene::Case;
use mpsdf::sim::neighbors::SearchMethod;
use mpsdf::sim::particles::{Kind, Particles};

const DAM_BREAK: &str = include_str!("../../campaigns/dam-break.toml");

fn case(end: &str) -> Case {
    let set: Vec<(String, String)> = [
        ("scene.spacing", "0.0073"),
        ("scene.walls.0.points", "[[0.0, 0.6], [0.0, 0.0], [0.3, 0.0]]"),
        ("scene.domain.min", "[-0.05, -0.2]"),
        ("scene.outflow", "{ x_end = 0.3, bed_y = 0.0 }"),
        ("scene.fluid.0.concentration", "0.3"),
        ("solver.end_time", end),
    ]
    .iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    Case::from_text(DAM_BREAK, "dam-break.toml", &set).unwrap()
}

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
