//! The two scene verifications of MODEL.md §10.3–10.4 at small resolution,
//! and conservation on the shipped scenes. The full-resolution figures come
//! from `mpsdf validate` (see the README).

use mpsdf::engine::{self, Outcome, RunOptions};
use mpsdf::output::MemorySink;
use mpsdf::scene::Case;
use mpsdf::sim::neighbors::SearchMethod;
use mpsdf::validate;

const STILL_WATER: &str = include_str!("../../campaigns/still-water.toml");
const DAM_BREAK: &str = include_str!("../../campaigns/dam-break.toml");

fn set(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
    pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect()
}

#[test]
fn still_water_is_hydrostatic_and_at_rest() {
    // l0 = 1 cm: 20 × 20 fluid particles.
    let case = Case::from_text(STILL_WATER, "still-water.toml", &set(&[("scene.spacing", "0.01")])).unwrap();
    let r = validate::still_water::run(&case, SearchMethod::Cells).unwrap();
    assert_eq!(r.fluid_particles, 400);
    assert!((r.slope_ratio - 1.0).abs() < 0.05, "pressure slope {} ρg", r.slope_ratio);
    assert!(r.zero_level_offset_l0.abs() < 2.0, "zero-pressure level {} l0 from the surface", r.zero_level_offset_l0);
    assert!((r.floor_force_ratio - 1.0).abs() < 0.03, "floor force {} × weight", r.floor_force_ratio);
    assert!(r.rms_speed < 0.02, "rms speed {} √(gH)", r.rms_speed);
    assert!(r.surface_drop.abs() < 0.03, "surface drop {}", r.surface_drop);
    assert!(r.max_displacement_l0 < 3.0, "a particle moved {} l0", r.max_displacement_l0);
    assert_eq!(r.max_behind_wall, 0, "fluid particles behind a wall");
    assert!(
        r.rms_speed_last_fifth < 1.5 * r.rms_speed_first_fifth + 1e-3,
        "rms speed grows: {} → {}",
        r.rms_speed_first_fifth,
        r.rms_speed_last_fifth
    );
}

#[test]
fn dam_break_front_follows_martin_and_moyce() {
    // L/20: 800 fluid particles, to T ≈ 3.5.
    let case =
        Case::from_text(DAM_BREAK, "dam-break.toml", &set(&[("scene.spacing", "0.0073"), ("solver.end_time", "0.3")]))
            .unwrap();
    let r = validate::dam_break::run(&case, SearchMethod::Cells).unwrap();
    let m = &r.metrics;
    assert!(m.shifted_max_rel_error < 0.05, "shifted error {}", m.shifted_max_rel_error);
    assert!((-0.4..=0.0).contains(&m.best_shift));
    assert!(m.front_speed_rel_error < 0.10, "front speed {}", m.front_speed);
    assert!(m.below_shallow_water_bound);
    assert!(m.raw_max_rel_error < 0.25, "raw error {}", m.raw_max_rel_error);
}

#[test]
fn volume_and_particle_count_are_conserved_exactly() {
    let case =
        Case::from_text(DAM_BREAK, "dam-break.toml", &set(&[("scene.spacing", "0.0073"), ("solver.end_time", "0.1")]))
            .unwrap();
    let mut sink = MemorySink::default();
    let s = engine::run(
        &case,
        engine::Start::Fresh,
        &RunOptions { search: SearchMethod::Cells, threads: 0, ..Default::default() },
        &mut sink,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(s.outcome, Outcome::Completed);
    let n = sink.series("n_particles").unwrap();
    let v = sink.series("total_fluid_volume").unwrap();
    assert_eq!(n[0], 800.0);
    assert!(n.iter().all(|&x| x == n[0]));
    assert!(v.iter().all(|&x| x.to_bits() == v[0].to_bits()));
    assert!((v[0] - 0.146 * 0.292).abs() < 1e-12, "volume {} m²", v[0]);
}

/// MODEL.md §10.5(a): steady uniform flow over a rigid bed at 18°, c = 0.349,
/// h = 2 cm, l0 = h/8 (the shipped scene, 6 s simulated, about a minute),
/// against the closed form of §5.5: U within 10 %, u(ζ) within 15 % for
/// 0.2 ≤ ζ ≤ 0.9 (`mpsdf validate uniform-flow` prints the same figures).
#[test]
fn rigid_bed_uniform_flow_matches_the_closed_form() {
    let text = include_str!("../../campaigns/uniform-flow-rigid-18.toml");
    let case = Case::from_text(text, "uniform-flow-rigid-18.toml", &[]).unwrap();
    let r = validate::uniform_flow::run(&case, SearchMethod::Cells).unwrap();
    assert_eq!(r.bed, "rigid");
    assert!((r.depth - 0.02).abs() < 1e-12, "depth {}", r.depth);
    assert!(r.u_mean_error.abs() < 0.10, "U error {:.1} %", 100.0 * r.u_mean_error);
    assert!(r.u_max_error < 0.15, "u error {:.1} % in 0.2 ≤ ζ ≤ 0.9", 100.0 * r.u_max_error);
    assert!(r.bins.iter().filter(|b| (0.2..=0.9).contains(&b.zeta)).count() >= 5);
    // Concentration transfer is off: c stays uniform, sediment volume exact.
    assert_eq!(r.sediment_change, 0.0);
    assert!(r.c_max_error < 1e-12, "c stays uniform: {:e}", r.c_max_error);
}

/// MODEL.md §10.6: with the concentration transfer on (rigid 18° bed, no
/// inflow or outflow), total sediment volume is conserved to 1e-12 relative
/// over 10⁴ steps and 0 ≤ c ≤ c* throughout; sediment settles toward the bed.
#[test]
fn transfer_conserves_sediment_over_ten_thousand_steps() {
    let text = include_str!("../../campaigns/uniform-flow-rigid-18.toml");
    let sets = set(&[
        ("scene.physics.transfer", "true"),
        ("scene.domain.max", "[0.05, 0.1]"),
        ("scene.fluid.0.max", "[0.05, 0.02]"),
    ]);
    let case = Case::from_text(text, "uniform-flow-rigid-18.toml", &sets).unwrap();
    let mut sim = case.simulation(SearchMethod::Cells);
    let fluid: Vec<usize> = (0..sim.state().particles.len())
        .filter(|&i| sim.state().particles.kind[i] == mpsdf::sim::particles::Kind::Fluid)
        .collect();
    let total = |s: &mpsdf::sim::Simulation| fluid.iter().map(|&i| s.state().particles.c[i]).sum::<f64>();
    let ids0: Vec<u64> = fluid.iter().map(|&i| sim.state().particles.id[i]).collect();
    let c0 = total(&sim);
    for step in 0..10_000 {
        sim.step().unwrap_or_else(|d| panic!("step {step}: {d}"));
        if step % 1000 == 999 {
            let p = &sim.state().particles;
            assert!(p.c.iter().all(|&c| (0.0..=0.6 + 1e-12).contains(&c)), "bounds at step {step}");
        }
    }
    let p = &sim.state().particles;
    // Reordering permutes the arrays: find the fluid particles again.
    let fluid_now: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == mpsdf::sim::particles::Kind::Fluid).collect();
    assert_eq!(fluid_now.len(), ids0.len());
    let c1: f64 = fluid_now.iter().map(|&i| p.c[i]).sum();
    assert!((c1 - c0).abs() <= 1e-12 * c0, "sediment {c1} vs {c0}: relative {:e}", (c1 - c0) / c0);
    // Settling: the lowest rows gained concentration, the top rows lost it.
    let (mut low, mut high, mut nl, mut nh) = (0.0, 0.0, 0, 0);
    for &i in &fluid_now {
        if p.y[i] < 0.005 {
            low += p.c[i];
            nl += 1;
        } else if p.y[i] > 0.015 {
            high += p.c[i];
            nh += 1;
        }
    }
    let (bottom, top) = (low / nl as f64, high / nh as f64);
    assert!(bottom > 0.36 && top < 0.34, "bottom {bottom} top {top}");
}

/// MODEL.md §10.5(b), short: over the STATIC bed at c*, with deposition
/// and erosion on, the transfer relaxes the flowing layer's c(ζ) to the
/// equilibrium profile of §5.5 within ±0.05 for 0.1 ≤ ζ ≤ 0.9 (it relaxes in
/// a fraction of a second; the velocity takes seconds and is checked by
/// `mpsdf validate uniform-flow` on the full scene). At equilibrium the bed
/// neither erodes nor grows: the layer keeps its sediment inventory within
/// 5 % and its particle count within one row.
#[test]
fn erodible_bed_concentration_relaxes_to_the_equilibrium_profile() {
    let text = include_str!("../../campaigns/uniform-flow-erodible-18.toml");
    let sets = set(&[("solver.end_time", "1.5"), ("scene.gauges.profile.start_time", "1.0")]);
    let case = Case::from_text(text, "uniform-flow-erodible-18.toml", &sets).unwrap();
    assert!(case.file.scene.physics.deposition_erosion, "the shipped scene models deposition and erosion");
    let r = validate::uniform_flow::run(&case, SearchMethod::Cells).unwrap();
    assert_eq!(r.bed, "erodible");
    assert!(r.c_max_error < 0.05, "c within {:.3} of the equilibrium profile", r.c_max_error);
    assert!(r.bins.iter().filter(|b| (0.1..=0.9).contains(&b.zeta)).count() >= 5);
    assert!((r.c_mean - r.c_mean_ref).abs() < 0.03, "c̄ {} vs c̄_e {}", r.c_mean, r.c_mean_ref);
    assert!(r.c_t < r.c_mean, "c_t {} below c̄ {}", r.c_t, r.c_mean);
    assert!(r.inventory_change.abs() < 0.05, "inventory changed {:.2} %", 100.0 * r.inventory_change);
    assert!((r.mobile_end - r.mobile_start).abs() <= 40.0, "mobile particles {} → {}", r.mobile_start, r.mobile_end);
    assert!(r.sediment_change.abs() <= 1e-12, "total sediment conserved: {:e}", r.sediment_change);
}
