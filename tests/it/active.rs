//! The active set (`sim::stages::active`, `solver.active_set`): deep fixed
//! particles (an erodible bed, its walls) get no neighbour list and no per-particle
//! work, and the run gives the same bits as with it off, while clear water
//! erodes the bed and bed particles that were deep become active.

use mpsdf::engine::{self, RunOptions};
use mpsdf::output::MemorySink;
use mpsdf::scene::Case;
use mpsdf::sim::neighbors::SearchMethod;
use mpsdf::sim::particles::{Kind, Particles};
use mpsdf::sim::Simulation;

const ERODIBLE_18: &str = include_str!("../../campaigns/uniform-flow-erodible-18.toml");

/// The shipped erodible 18° scene (l0 = h/8, 40 strips) with clear water
/// (c = 0.01, the seed's "water") over a bed 40 rows deep (0.1 m, 1 600 STATIC
/// particles) instead of 10, cut to 0.15 s: the water erodes the top row.
/// Everything is raised by 3 l0, so the lowest water row lies just above a
/// boundary of the active set's cells (R_a = 6.5 l0 = 0.01625 m, the second
/// at y = 0.0325 m): the first eroded row then makes bed particles that
/// were deep active.
fn deep_bed(active: bool, extra: &[(&str, &str)]) -> Case {
    let mut set = vec![
        ("scene.domain.min", "[0.0, -0.1]"),
        ("scene.walls.0.points", "[[-0.05, -0.0675], [0.15, -0.0675]]"),
        ("scene.fluid.0.min", "[0.0, -0.0675]"),
        ("scene.fluid.0.max", "[0.1, 0.0325]"),
        ("scene.fluid.1.min", "[0.0, 0.0325]"),
        ("scene.fluid.1.max", "[0.1, 0.0525]"),
        ("scene.fluid.1.concentration", "0.01"),
        ("scene.physics.deposition_erosion", "true"),
        ("solver.end_time", "0.15"),
        ("solver.output_interval", "0.01"),
    ];
    // Explicit both ways: unset means on here (the scene has a static block).
    set.push(("solver.active_set", if active { "true" } else { "false" }));
    set.extend_from_slice(extra);
    let set: Vec<(String, String)> = set.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    Case::from_text(ERODIBLE_18, "uniform-flow-erodible-18.toml", &set).unwrap()
}

/// Every particle field bit for bit, kind and id included.
fn particle_bits(p: &Particles) -> Vec<u64> {
    let mut bits: Vec<u64> = p.kind.iter().map(|&k| k.code() as u64).collect();
    bits.extend(&p.id);
    for v in [&p.x, &p.y, &p.vx, &p.vy, &p.c, &p.n, &p.p] {
        bits.extend(v.iter().map(|x| x.to_bits()));
    }
    bits
}

/// The evolving state besides the particles, bit for bit.
fn state_bits(sim: &Simulation) -> Vec<u64> {
    let s = &sim.state();
    let mut bits = vec![s.time.to_bits(), s.step, s.accel_max.to_bits()];
    for (k, d) in &s.erosion {
        bits.extend([*k as u64, d.to_bits()]);
    }
    let o = &s.outflow;
    bits.extend([
        o.particles,
        o.volume.to_bits(),
        o.sediment.to_bits(),
        o.mass.to_bits(),
        o.momentum[0].to_bits(),
        o.momentum[1].to_bits(),
    ]);
    bits
}

struct Stepped {
    bits: Vec<u64>,
    /// Deep particles per step, and the other quiet ones (`StepReport::quiet`).
    deep: Vec<usize>,
    quiet: Vec<usize>,
    mobilised: usize,
    static_start: usize,
    static_end: usize,
    fallbacks: u64,
}

fn step_through(case: &Case, threads: usize, search: SearchMethod) -> Stepped {
    step_through_with(case, threads, search, |_, _| ())
}

/// The lists and the fixed-set cache (`sim::static_bed`) dropped before every step.
fn drop_caches(sim: &mut Simulation, _: u64) {
    sim.invalidate_lists();
}

/// `before` runs before every step (with the step number): e.g. [`drop_caches`].
fn step_through_with(case: &Case, threads: usize, search: SearchMethod, before: fn(&mut Simulation, u64)) -> Stepped {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let mut sim = case.simulation(search);
        let static_start = sim.state().particles.count(Kind::Static);
        let (mut deep, mut quiet, mut mobilised) = (Vec::new(), Vec::new(), 0);
        while sim.state().time < case.file.solver.end_time {
            let step = sim.state().step;
            before(&mut sim, step);
            let r = sim.step().unwrap_or_else(|d| panic!("step {step}: {d}"));
            deep.push(r.deep);
            quiet.push(r.quiet);
            mobilised += r.mobilised;
            // Output samples refresh n and P of every particle in between.
            if step.is_multiple_of(97) {
                sim.refresh_pressure();
            }
        }
        sim.refresh_pressure();
        let mut bits = particle_bits(&sim.state().particles);
        bits.extend(state_bits(&sim));
        Stepped {
            bits,
            deep,
            quiet,
            mobilised,
            static_start,
            static_end: sim.state().particles.count(Kind::Static),
            fallbacks: sim.active_fallbacks(),
        }
    })
}

#[test]
fn the_active_set_skips_the_deep_bed_and_changes_no_bit_while_the_bed_erodes() {
    let off = step_through(&deep_bed(false, &[]), 2, SearchMethod::Cells);
    let on = step_through(&deep_bed(true, &[]), 2, SearchMethod::Cells);
    assert!(off.deep.iter().all(|&d| d == 0) && off.quiet.iter().all(|&q| q == 0), "off means off");
    assert_eq!(on.fallbacks, 0, "a step of this flow never moves a particle 2 l0");
    // Not vacuous: most of the 40-row bed is skipped, the bed erodes, and the
    // deep region shrinks as it does, so bed particles that were deep became active.
    assert_eq!(on.static_start, 1600);
    let (first, last) = (on.deep[0], on.deep[on.deep.len() - 1]);
    assert!(first > 1000, "{first} of 1600 bed particles deep at the start");
    // The bed rows the 3×3 cells keep active but no mobile particle is near skip their pair stages too.
    assert!(on.quiet.iter().all(|&q| q > 100), "quiet per step: {:?}", &on.quiet[..5]);
    assert!(on.mobilised > 0 && on.static_end < on.static_start, "the bed must erode for this test to mean anything");
    assert!(
        last < first,
        "the deep region shrinks as the bed erodes ({first} → {last}; bed {} → {})",
        on.static_start,
        on.static_end
    );
    assert_eq!(on.mobilised, off.mobilised);
    assert_eq!(on.bits.len(), off.bits.len());
    assert!(on.bits == off.bits, "the active set changed some bits");
}

#[test]
fn with_the_active_set_threads_and_search_methods_still_change_no_bit() {
    let off = step_through(&deep_bed(false, &[]), 2, SearchMethod::Cells);
    let one = step_through(&deep_bed(true, &[]), 1, SearchMethod::Cells);
    let brute = step_through(&deep_bed(true, &[]), 2, SearchMethod::Brute);
    assert!(one.bits == off.bits, "1 thread with the active set");
    assert!(brute.bits == off.bits, "brute force with the active set");
    assert_eq!(one.deep, brute.deep, "the mask does not depend on threads or the search");
}

/// The skin sets the active set's cell size (R_a = r_e^L + r_e^n + skin) and
/// how often lists are built: at 0.12 l0 (just short of the bed lattice's
/// √17 l0 and √5 l0 shells, so the bed's lists lose 12 of 60 and 8 of 20
/// entries) the deep region and the builds differ from the default 0.4 l0,
/// the bits do not.
#[test]
fn with_the_active_set_the_verlet_skin_still_changes_no_bit() {
    let off = step_through(&deep_bed(false, &[]), 2, SearchMethod::Cells);
    let wide = step_through(&deep_bed(true, &[]), 2, SearchMethod::Cells);
    let thin = step_through(&deep_bed(true, &[("solver.neighbor_skin", "0.12")]), 2, SearchMethod::Cells);
    assert_ne!(thin.deep, wide.deep, "another R_a must give another deep region for this test to mean anything");
    assert!(thin.deep.iter().all(|&d| d > 0));
    assert!(thin.bits == off.bits, "the active set with a skin of 0.12 l0 changed some bits");
}

#[test]
fn a_run_with_the_active_set_writes_the_same_series_and_final_state() {
    let run = |active: bool| {
        let mut sink = MemorySink::default();
        let c = deep_bed(active, &[("solver.end_time", "0.08")]);
        engine::run(&c, engine::Start::Fresh, &RunOptions { threads: 2, ..Default::default() }, &mut sink, &mut |_| {})
            .unwrap();
        sink
    };
    let (off, on) = (run(false), run(true));
    let rows = |s: &MemorySink| s.rows.iter().flatten().map(|v| v.to_bits()).collect::<Vec<u64>>();
    assert!(off.rows.len() >= 8);
    assert!(rows(&on) == rows(&off), "series differ");
    assert!(
        particle_bits(on.last.as_ref().unwrap()) == particle_bits(off.last.as_ref().unwrap()),
        "final particles differ"
    );
    // The flag is a resolved parameter, so it shows in /case (and in the case id) when set.
    assert!(
        on.case.iter().any(|(k, _)| k == "solver.active_set") && off.case.iter().any(|(k, _)| k == "solver.active_set")
    );
    let unset = Case::from_text(ERODIBLE_18, "uniform-flow-erodible-18.toml", &[]).unwrap();
    assert!(
        !unset.flat_parameters().iter().any(|(k, _)| k == "solver.active_set"),
        "unset stays out of /case and the case id"
    );
    assert!(unset.simulation(SearchMethod::Cells).params.active_set, "unset is on in a scene with a static block");
}

/// The fixed-set cache (strip tops, no-slip distances, column keys of the
/// bed) kept across steps gives the bits of rebuilding it every step, while
/// the bed erodes (so the cache is dropped and rebuilt at each transition).
#[test]
fn the_cached_bed_changes_no_bit_while_particles_start_and_stop() {
    let kept = step_through(&deep_bed(true, &[]), 2, SearchMethod::Cells);
    let rebuilt = step_through_with(&deep_bed(true, &[]), 2, SearchMethod::Cells, drop_caches);
    assert!(kept.mobilised > 0, "the bed must erode for this test to mean anything");
    assert_eq!(kept.deep, rebuilt.deep);
    assert!(kept.bits == rebuilt.bits, "the cache changed some bits");
}

/// `mpsdf bench` times a step with a forced list build and one with a
/// forced fixed-set refresh: each does what it says, and neither changes a bit.
#[test]
fn forced_list_builds_and_bed_refreshes_change_no_bit() {
    let case = deep_bed(true, &[]);
    let kept = step_through(&case, 2, SearchMethod::Cells);
    let forced = step_through_with(&case, 2, SearchMethod::Cells, |sim, step| {
        if step % 2 == 0 {
            sim.force_list_build();
        } else {
            sim.force_bed_refresh();
        }
    });
    assert!(kept.mobilised > 0, "the bed must erode for this test to mean anything");
    assert_eq!(kept.deep, forced.deep);
    assert!(kept.bits == forced.bits, "a forced build or refresh changed some bits");
    // Ten steps from the same state, plain and with each event forced.
    let mut start = case.simulation(SearchMethod::Cells);
    start.step().unwrap();
    let window = |force: fn(&mut Simulation)| {
        let mut sim = start.clone();
        let (builds, beds) = (sim.list_builds(), sim.fixed_bed_builds());
        for _ in 0..10 {
            force(&mut sim);
            sim.step().unwrap();
        }
        (sim.list_builds() - builds, sim.fixed_bed_builds() - beds)
    };
    let (plain, built, refreshed) =
        (window(|_| ()), window(Simulation::force_list_build), window(Simulation::force_bed_refresh));
    assert!(
        plain.0 < 10 && plain.1 < 10,
        "the plain steps must not build every step for this to mean anything: {plain:?}"
    );
    assert!(built.0 >= 10, "each forced build builds the lists: {built:?}");
    assert!(refreshed.1 >= 10, "each forced refresh rebuilds the fixed set's cache: {refreshed:?}");
}
