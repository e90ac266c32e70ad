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
    assert!(r.rms_speed_last_fifth < 1.5 * r.rms_speed_first_fifth + 1e-3, "rms speed grows: {} → {}", r.rms_speed_first_fifth, r.rms_speed_last_fifth);
}

#[test]
fn dam_break_front_follows_martin_and_moyce() {
    // L/20: 800 fluid particles, to T ≈ 3.5.
    let case = Case::from_text(DAM_BREAK, "dam-break.toml", &set(&[("scene.spacing", "0.0073"), ("solver.end_time", "0.3")])).unwrap();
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
    let case = Case::from_text(DAM_BREAK, "dam-break.toml", &set(&[("scene.spacing", "0.0073"), ("solver.end_time", "0.1")])).unwrap();
    let mut sink = MemorySink::default();
    let s = engine::run(&case, engine::Start::Fresh, &RunOptions { search: SearchMethod::Cells, threads: 0, ..Default::default() }, &mut sink, &mut |_| {}).unwrap();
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
/// 0.2 ≤ ζ ≤ 0.9.
#[test]
fn rigid_bed_uniform_flow_matches_the_closed_form() {
    use mpsdf::reference::uniform_flow::{rigid_bed, velocity_scale};
    use mpsdf::sim::egashira::Mixture;
    let text = include_str!("../../campaigns/uniform-flow-rigid-18.toml");
    let case = Case::from_text(text, "uniform-flow-rigid-18.toml", &[]).unwrap();
    let mut sink = MemorySink::default();
    let s = engine::run(&case, engine::Start::Fresh, &RunOptions::default(), &mut sink, &mut |_| {}).unwrap();
    assert_eq!(s.outcome, Outcome::Completed);
    let (_, attrs, data) = sink.profiles.iter().find(|p| p.0 == "steady").expect("a steady profile");
    let attr = |k: &str| match attrs.iter().find(|a| a.0 == k).map(|a| &a.1) {
        Some(mpsdf::output::AttrValue::Real(v)) => *v,
        other => panic!("{k}: {other:?}"),
    };
    let col = |k: &str| data.iter().find(|d| d.0 == k).map(|d| d.2.clone()).unwrap();
    let (h, d) = (attr("depth"), 0.00342);
    assert!((h - 0.02).abs() < 1e-12, "depth {h}");
    let m = Mixture::seed_defaults(2650.0, d);
    let (z, u) = (col("z"), col("u"));
    let zeta: Vec<f64> = z.iter().map(|z| (z / h).min(1.0)).collect();
    let reference = rigid_bed(&m, 18f64.to_radians(), 0.349, &zeta).unwrap();
    let scale = velocity_scale(h, d, 9.81);
    let u_ref = reference.u_mean_star * scale;
    let err = (attr("mean_velocity") - u_ref) / u_ref;
    assert!(err.abs() < 0.10, "U error {:.1} %", 100.0 * err);
    let mut checked = 0;
    for k in 0..z.len() {
        if (0.2..=0.9).contains(&zeta[k]) {
            let e = (u[k] - reference.u_star[k] * scale) / (reference.u_star[k] * scale);
            assert!(e.abs() < 0.15, "ζ = {:.3}: u error {:.1} %", zeta[k], 100.0 * e);
            checked += 1;
        }
    }
    assert!(checked >= 5, "{checked} bins checked");
    // Concentration transfer is off: c stays uniform, sediment volume exact.
    let vol = sink.series("sediment_volume").unwrap();
    assert!(vol.iter().all(|v| v.to_bits() == vol[0].to_bits()));
}

/// MODEL.md §10.6: with the concentration transfer on (rigid 18° bed, no
/// inflow or outflow), total sediment volume is conserved to 1e-12 relative
/// over 10⁴ steps and 0 ≤ c ≤ c* throughout; sediment settles toward the bed.
#[test]
fn transfer_conserves_sediment_over_ten_thousand_steps() {
    let text = include_str!("../../campaigns/uniform-flow-rigid-18.toml");
    let sets = set(&[("scene.physics.transfer", "true"), ("scene.domain.max", "[0.05, 0.1]"), ("scene.fluid.0.max", "[0.05, 0.02]")]);
    let case = Case::from_text(text, "uniform-flow-rigid-18.toml", &sets).unwrap();
    let mut sim = case.simulation(SearchMethod::Cells);
    let fluid: Vec<usize> = (0..sim.state.particles.len()).filter(|&i| sim.state.particles.kind[i] == mpsdf::sim::particles::Kind::Fluid).collect();
    let total = |s: &mpsdf::sim::Simulation| fluid.iter().map(|&i| s.state.particles.c[i]).sum::<f64>();
    let ids0: Vec<u64> = fluid.iter().map(|&i| sim.state.particles.id[i]).collect();
    let c0 = total(&sim);
    for step in 0..10_000 {
        sim.step().unwrap_or_else(|d| panic!("step {step}: {d}"));
        if step % 1000 == 999 {
            let p = &sim.state.particles;
            assert!(p.c.iter().all(|&c| (0.0..=0.6 + 1e-12).contains(&c)), "bounds at step {step}");
        }
    }
    let p = &sim.state.particles;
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

/// MODEL.md §10.5(b), short: over the STATIC bed at c* the transfer relaxes
/// the flowing layer's c(ζ) to the equilibrium profile of §5.5 within ±0.05
/// for 0.1 ≤ ζ ≤ 0.9 (it relaxes in a fraction of a second; the velocity
/// takes seconds and is checked by `mpsdf run` on the full scene), and the
/// layer keeps its sediment inventory within 5 %.
#[test]
fn erodible_bed_concentration_relaxes_to_the_equilibrium_profile() {
    use mpsdf::reference::uniform_flow::{erodible_bed, interpolate};
    use mpsdf::sim::egashira::Mixture;
    let text = include_str!("../../campaigns/uniform-flow-erodible-18.toml");
    let sets = set(&[("solver.end_time", "1.5"), ("scene.gauges.profile.start_time", "1.0")]);
    let case = Case::from_text(text, "uniform-flow-erodible-18.toml", &sets).unwrap();
    let mut sink = MemorySink::default();
    let s = engine::run(&case, engine::Start::Fresh, &RunOptions::default(), &mut sink, &mut |_| {}).unwrap();
    assert_eq!(s.outcome, Outcome::Completed);
    let (_, attrs, data) = sink.profiles.iter().find(|p| p.0 == "steady").expect("a steady profile");
    let depth = match attrs.iter().find(|a| a.0 == "depth").map(|a| &a.1) {
        Some(mpsdf::output::AttrValue::Real(v)) => *v,
        other => panic!("depth: {other:?}"),
    };
    let col = |k: &str| data.iter().find(|d| d.0 == k).map(|d| d.2.clone()).unwrap();
    let reference = erodible_bed(&Mixture::seed_defaults(2650.0, 0.00342), 18f64.to_radians(), 20_000).unwrap();
    let (z, c) = (col("z"), col("c"));
    let mut checked = 0;
    for k in 0..z.len() {
        let zeta = z[k] / depth;
        if (0.1..=0.9).contains(&zeta) {
            let c_ref = interpolate(&reference.zeta, &reference.c, zeta);
            assert!((c[k] - c_ref).abs() < 0.05, "ζ = {zeta:.3}: c = {:.3}, equilibrium {c_ref:.3}", c[k]);
            checked += 1;
        }
    }
    assert!(checked >= 5, "{checked} bins");
    let mobile = sink.series("mobile_sediment_volume").unwrap();
    let total = sink.series("sediment_volume").unwrap();
    assert!((mobile[mobile.len() - 1] - mobile[0]).abs() < 0.05 * mobile[0], "inventory {} → {}", mobile[0], mobile[mobile.len() - 1]);
    assert!((total[total.len() - 1] - total[0]).abs() <= 1e-12 * total[0], "total sediment conserved");
}
