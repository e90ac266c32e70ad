//! Deposition, erosion and the debris stages at the extremes of their
//! parameters (issue 4 items 4–5; MODEL.md §4.7, §6, §7), on the shipped
//! erodible-bed scene at l0 = h/8, cut to fractions of a second.

use mpsdf::engine::{self, Outcome, RunOptions};
use mpsdf::output::MemorySink;
use mpsdf::scene::Case;
use mpsdf::sim::neighbors::SearchMethod;
use mpsdf::sim::particles::{Kind, Particles};
use mpsdf::sim::Simulation;

const ERODIBLE_18: &str = include_str!("../../campaigns/uniform-flow-erodible-18.toml");

fn case(pairs: &[(&str, &str)]) -> Case {
    let set: Vec<(String, String)> = pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    Case::from_text(ERODIBLE_18, "uniform-flow-erodible-18.toml", &set).unwrap()
}

fn count(p: &Particles, kind: Kind) -> usize {
    p.kind.iter().filter(|&&k| k == kind).count()
}

fn sediment(p: &Particles) -> f64 {
    (0..p.len()).filter(|&i| matches!(p.kind[i], Kind::Fluid | Kind::Static)).map(|i| p.c[i]).sum()
}

fn positions_by_id(p: &Particles) -> std::collections::BTreeMap<u64, (f64, f64)> {
    (0..p.len()).map(|i| (p.id[i], (p.x[i], p.y[i]))).collect()
}

fn run_until(sim: &mut Simulation, end: f64) {
    while sim.state().time < end {
        let step = sim.state().step;
        sim.step().unwrap_or_else(|d| panic!("step {step}: {d}"));
    }
}

/// Item 5, c = c*: a saturated layer (c = c* everywhere, 8 mobile rows over
/// the 10 STATIC rows) on 15° must stay at rest for 2 s, no particle moving
/// more than 0.1 l0 (§7.1: stable below 21.6°). It comes to rest by the
/// STATIC state (§7.2), row by row from the bed up.
#[test]
fn a_saturated_bed_on_15_degrees_stays_at_rest_for_2_s() {
    let c = case(&[
        ("scene.slope_deg", "15.0"),
        ("scene.fluid.1.concentration", "0.6"),
        ("scene.physics.deposition_erosion", "true"),
    ]);
    let mut sim = c.simulation(SearchMethod::Cells);
    let l0 = sim.params.l0;
    let start = positions_by_id(&sim.state().particles);
    let mobile = count(&sim.state().particles, Kind::Fluid);
    assert_eq!(mobile, 320);
    run_until(&mut sim, 2.0);
    let p = &sim.state().particles;
    assert_eq!(count(p, Kind::Fluid), 0, "every saturated particle has stopped");
    let mut worst: f64 = 0.0;
    for (id, (x, y)) in positions_by_id(p) {
        let (x0, y0) = start[&id];
        worst = worst.max((x - x0).hypot(y - y0));
    }
    assert!(worst < 0.1 * l0, "a particle moved {:.4} l0", worst / l0);
    assert!(p.vx.iter().chain(&p.vy).all(|v| v.is_finite()));
}

/// Item 5, c → 0: clear water over the erodible 18° bed, as pure water
/// (c = 0, Newtonian) and as the seed's c = 0.01, entrains the bed (§7.3:
/// erosion starts as soon as water covers it) at a finite rate: after
/// 0.1 s some bed rows but not all are mobile, at most as many per strip as
/// the erosion velocity bound u_max tan θ allows, and sediment is conserved.
#[test]
fn clear_water_erodes_the_bed_at_a_finite_rate() {
    for c_water in ["0.0", "0.01"] {
        let c = case(&[("scene.fluid.1.concentration", c_water), ("scene.physics.deposition_erosion", "true")]);
        let mut sim = c.simulation(SearchMethod::Cells);
        let (bed0, s0) = (count(&sim.state().particles, Kind::Static), sediment(&sim.state().particles));
        let l0 = sim.params.l0;
        let (mut bound, mut t_prev) = (0.0, 0.0);
        while sim.state().time < 0.1 {
            bound += sim.u_max() * 18f64.to_radians().tan() * (sim.state().time - t_prev);
            t_prev = sim.state().time;
            sim.step().unwrap_or_else(|d| panic!("c = {c_water}: {d}"));
        }
        let p = &sim.state().particles;
        let eroded = bed0 - count(p, Kind::Static);
        assert!(eroded > 0, "c = {c_water}: nothing eroded in 0.1 s");
        assert!(eroded < bed0, "c = {c_water}: the whole bed went at once");
        // Per strip ⌊x/l0⌋ (10 bed rows each at the start): the most eroded strip.
        let mut rows = std::collections::BTreeMap::new();
        for i in (0..p.len()).filter(|&i| p.kind[i] == Kind::Static) {
            *rows.entry((p.x[i] / l0).floor() as i64).or_insert(0usize) += 1;
        }
        let worst = (0..40).map(|k| 10 - rows.get(&k).copied().unwrap_or(0)).max().unwrap();
        assert!(
            worst as f64 <= bound / l0 + 1.0,
            "c = {c_water}: a strip lost {worst} rows, the rate allows {:.2}",
            bound / l0 + 1.0
        );
        let s1 = sediment(p);
        assert!((s1 - s0).abs() <= 1e-12 * s0, "c = {c_water}: sediment {s0} → {s1}");
        // The limiter keeps c in bounds up to round-off (the debug-build assertion
        // of the step uses the same tolerance).
        assert!(p.c.iter().all(|&c| (-1e-12..=0.6 + 1e-12).contains(&c)));
    }
}

/// Item 5, K: at the smallest accepted K = 2 and just past the seed's bound
/// K < 1/(2 C_u) = 10 (C_u = 0.05), the erodible-bed flow stays physical for
/// 0.5 s: it completes, 0 ≤ c ≤ c*, sediment conserved, finite series.
#[test]
fn relaxation_k_at_2_and_past_the_seed_bound_stays_physical() {
    for k in ["2.0", "10.5"] {
        let c = case(&[
            ("solver.relaxation_k", k),
            ("solver.end_time", "0.5"),
            ("scene.physics.deposition_erosion", "true"),
        ]);
        let mut sink = MemorySink::default();
        let s = engine::run(&c, engine::Start::Fresh, &RunOptions::default(), &mut sink, &mut |_| {}).unwrap();
        assert_eq!(s.outcome, Outcome::Completed, "K = {k}");
        assert!(sink.rows.iter().flatten().all(|v| v.is_finite()), "K = {k}: a series value is not finite");
        let total = sink.series("sediment_volume").unwrap();
        let drift = (total[total.len() - 1] - total[0]).abs() / total[0];
        assert!(drift <= 1e-12, "K = {k}: sediment drift {drift:e}");
        let c_max = sink.series("c_max").unwrap();
        assert!(c_max.iter().all(|&c| c <= 0.6 + 1e-12));
        let p = sink.last.as_ref().unwrap();
        assert!(p.c.iter().all(|&c| c >= -1e-12));
    }
}

/// Determinism with every debris stage on, deposition and erosion included
/// (particles change kind): 1 vs 2 threads and cells vs brute force give the
/// same bits, kinds and concentrations included.
#[test]
fn erosion_is_deterministic_across_threads_and_search_methods() {
    let c = case(&[("scene.fluid.1.concentration", "0.01"), ("scene.physics.deposition_erosion", "true")]);
    let run = |threads: usize, search: SearchMethod| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut sim = c.simulation(search);
            run_until(&mut sim, 0.15);
            let p = &sim.state().particles;
            let mut bits: Vec<u64> = p.kind.iter().map(|&k| k.code() as u64).collect();
            for v in [&p.x, &p.y, &p.vx, &p.vy, &p.c] {
                bits.extend(v.iter().map(|x| x.to_bits()));
            }
            bits.extend(sim.state().erosion.values().map(|d| d.to_bits()));
            (bits, count(p, Kind::Static))
        })
    };
    let (a, bed) = run(1, SearchMethod::Cells);
    assert!(bed < 400, "the run must erode for this test to mean anything");
    assert_eq!(a, run(2, SearchMethod::Cells).0);
    assert_eq!(a, run(2, SearchMethod::Brute).0);
}
