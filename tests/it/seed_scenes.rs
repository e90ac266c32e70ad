//! The seed's two experiments (MODEL.md §8.3–8.4) as tiny versions of the
//! shipped scene files: coarse l0 and a short time, so they run in CI. They
//! check the inflow rate, the window gauges (finite, non-negative, arrival
//! ordered upstream → downstream), the deposit profiles, the sediment budget
//! closure, and that a resumed run writes the same gauges and profiles.

use std::path::{Path, PathBuf};

use assert_cmd::cargo::CommandCargoExt;
use mpsdf::engine::{self, Outcome, RunOptions};
use mpsdf::output::{AttrValue, MemorySink};
use mpsdf::scene::Case;
use tempfile::TempDir;

use crate::events::event_run;

fn scene(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns").join(name)
}

/// Takahama at l0 = 0.5 cm (n_col = 4, U_in unchanged), 2.2 s: the front
/// reaches the break at about 1.75 s and starts to deposit.
const TAKAHAMA_TINY: [&str; 5] = [
    "scene.spacing=0.005",
    "scene.inflow.columns=4",
    "solver.end_time=2.2",
    "scene.gauges.deposit.0.times=[0.1, 0.3]",
    "solver.output_interval=0.05",
];

fn run_bin(scene: &Path, out: &Path, sets: &[&str], extra: &[&str]) {
    let mut c = std::process::Command::cargo_bin("mpsdf").expect("binary");
    c.env_remove("MPSDF_LOG").env("NO_COLOR", "1");
    c.arg("run").arg(scene).arg("--out").arg(out).args(["--threads", "2"]);
    for s in sets {
        c.args(["--set", s]);
    }
    let o = c.args(extra).output().expect("mpsdf runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn series(f: &hdf5::File, name: &str) -> Vec<f64> {
    f.dataset(&format!("series/{name}")).unwrap_or_else(|e| panic!("{name}: {e}")).read_raw::<f64>().unwrap()
}

fn attr(f: &hdf5::File, group: &str, name: &str) -> f64 {
    f.group(group).unwrap().attr(name).unwrap_or_else(|e| panic!("{group}@{name}: {e}")).read_scalar::<f64>().unwrap()
}

/// The gauges' contract: q finite and ≥ 0, q_s and c_v finite and ≥ 0 (c_v NaN
/// only while the window is empty), c_t finite where q > 0, c_t, c_v ≤ c*.
/// Concentrations carry the transfer limiter's round-off (|c| < 1e-18 below
/// zero for water), hence the −1e-12 floor.
fn check_window(q: &[f64], qs: &[f64], ct: &[f64], cv: &[f64], name: &str) {
    const FLOOR: f64 = -1e-12;
    for k in 0..q.len() {
        assert!(
            q[k].is_finite() && q[k] >= 0.0 && qs[k].is_finite() && qs[k] >= FLOOR,
            "{name} sample {k}: q {} q_s {}",
            q[k],
            qs[k]
        );
        if q[k] > 0.0 {
            assert!(ct[k].is_finite() && (FLOOR..=0.6).contains(&ct[k]), "{name} sample {k}: c_t {}", ct[k]);
        }
        assert!(cv[k].is_nan() || (FLOOR..=0.6).contains(&cv[k]), "{name} sample {k}: c_v {}", cv[k]);
    }
}

#[test]
fn takahama_tiny_feeds_q_deposits_at_the_break_and_resumes_exactly() {
    let dir = TempDir::new().unwrap();
    let straight = dir.path().join("straight");
    run_bin(
        &scene("takahama-2002-deposition.toml"),
        &straight,
        &TAKAHAMA_TINY,
        &["--checkpoint-every-steps", "3000", "--checkpoint-every-secs", "0"],
    );
    let path = straight.join("results.h5");
    let f = hdf5::File::open(&path).unwrap();
    let t = series(&f, "t");

    // Issue 5: the inflow rate over 1 s within 1 % of q = 0.01273 m²/s.
    let k1 = t.iter().position(|&x| x >= 1.0 - 1e-9).unwrap();
    let volume = series(&f, "inflow_volume");
    let rate = volume[k1] / t[k1];
    assert!((rate / 0.01273 - 1.0).abs() < 0.01, "inflow rate {rate} m²/s over {} s", t[k1]);

    for g in ["downstream", "mid18", "break"] {
        let s = |n: &str| series(&f, &format!("{g}/{n}"));
        check_window(&s("q"), &s("q_s"), &s("c_t"), &s("c_v"), g);
    }
    // The flow passes the mid-reach window before the break one.
    let (a_mid, a_break) = (attr(&f, "run", "arrival.mid18"), attr(&f, "run", "arrival.break"));
    assert!(a_mid.is_finite() && a_break.is_finite() && a_mid < a_break, "arrivals mid18 {a_mid} s, break {a_break} s");
    // Upstream of the break the flow carries about c_in (0.349): the transfer
    // has not had time to move much.
    let ct = series(&f, "mid18/c_t");
    let mean: f64 = ct[k1..].iter().sum::<f64>() / (ct.len() - k1) as f64;
    assert!((mean - 0.349).abs() < 0.05, "mean c_t at mid-reach {mean}");

    // The budget closes each output (issue goal 1e-9) and the deposit grows.
    for (k, c) in series(&f, "budget/closure").iter().enumerate() {
        assert!(c.abs() < 1e-9, "sample {k}: budget closure {c:e}");
    }
    let stat = series(&f, "budget/static");
    assert!(*stat.last().unwrap() > 0.0, "debris deposits at the break");
    assert!(
        *series(&f, "budget/deposited").last().unwrap() > 0.0,
        "particles stopped (the transfer also moves sediment across the deposit surface)"
    );

    // Deposit profiles at the two requested times after arrival, with a surface somewhere.
    for k in 0..2 {
        let g = f.group(&format!("profiles/deposit/{k}")).unwrap();
        let after: f64 = g.attr("after_arrival").unwrap().read_scalar().unwrap();
        let time: f64 = g.attr("time").unwrap().read_scalar().unwrap();
        assert!((time - (a_break_deposit(&f) + after)).abs() < 1e-3, "profile {k} at {time} s");
        let z = g.dataset("Z").unwrap().read_raw::<f64>().unwrap();
        assert_eq!(z.len(), g.dataset("X").unwrap().read_raw::<f64>().unwrap().len());
        if k == 1 {
            assert!(z.iter().any(|v| v.is_finite()), "a deposit surface at the later time");
        }
    }

    // Resume from the middle checkpoint: every series (gauges, budget),
    // profile and final particle array is the same.
    let resumed = dir.path().join("resumed");
    std::fs::create_dir_all(resumed.join("checkpoints")).unwrap();
    let mut ckpts: Vec<PathBuf> =
        std::fs::read_dir(straight.join("checkpoints")).unwrap().flatten().map(|e| e.path()).collect();
    ckpts.sort();
    assert!(ckpts.len() >= 2, "{ckpts:?}");
    let mid = &ckpts[ckpts.len() - 2];
    std::fs::copy(mid, resumed.join("checkpoints").join(mid.file_name().unwrap())).unwrap();
    run_bin(
        &scene("takahama-2002-deposition.toml"),
        &resumed,
        &TAKAHAMA_TINY,
        &["--checkpoint-every-steps", "3000", "--checkpoint-every-secs", "0"],
    );
    crate::resume::assert_same_results(&path, &resumed.join("results.h5"));
}

fn a_break_deposit(f: &hdf5::File) -> f64 {
    attr(f, "run", "arrival.deposit")
}

/// Iwata shortened to a 1 m erodible reach (5 cm deep) and a 1 m raised
/// fixed reach, l0 = 0.625 cm (on the lattice of every vertex), n_col = 2,
/// C_u = 0.05, 2.2 s (the front reaches the end at about 2 s).
fn iwata_tiny() -> Case {
    let text = std::fs::read_to_string(scene("iwata-2013-entrainment.toml")).unwrap();
    let set: Vec<(String, String)> = [
        ("scene.spacing", "0.00625"),
        (
            "scene.walls.0.points",
            "[[0.0, 0.3], [0.0, 0.05], [0.1125, 0.05], [0.1125, 0.0], [1.0, 0.0], [1.0, 0.05], [2.0, 0.05]]",
        ),
        ("scene.fluid.0.max", "[1.0, 0.05]"),
        ("scene.inflow.start", "[0.0, 0.05]"),
        ("scene.inflow.columns", "2"),
        ("scene.outflow", "{ x_end = 2.0, bed_y = 0.05 }"),
        ("scene.domain.max", "[2.06, 0.4]"),
        ("scene.gauges.window.1.x_end", "0.5"),
        ("scene.gauges.window.2.x_end", "1.0"),
        ("scene.gauges.window.3.x_end", "1.5"),
        ("solver.courant", "0.05"),
        ("solver.end_time", "2.2"),
    ]
    .iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    Case::from_text(&text, "iwata-2013-entrainment.toml", &set).unwrap()
}

/// Columns entering at the inflow join the neighbour lists without a build
/// (and keep the fixed set's cache), and that changes no bit: the tiny
/// Iwata scene's first 0.3 s with the lists and cache rebuilt after every
/// column, as before, end identical, with more builds.
#[test]
fn inflow_columns_join_the_lists_without_a_build_and_change_no_bit() {
    let case = iwata_tiny();
    let added = |s: &mpsdf::sim::State| s.inflow.totals.particles;
    let (joined, rebuilt) = (event_run(&case, 0.3, false, added), event_run(&case, 0.3, true, added));
    assert!(joined.events > 20, "only {} steps appended a column", joined.events);
    assert_eq!(joined.events, rebuilt.events);
    assert!(joined.bits == rebuilt.bits, "appending to the lists instead of rebuilding them changed some bits");
    assert!(rebuilt.list_builds >= joined.events as u64, "a build after each column");
    let (builds, beds) = ((joined.list_builds, rebuilt.list_builds), (joined.bed_builds, rebuilt.bed_builds));
    assert!(builds.0 < builds.1, "list builds (joined, rebuilt): {builds:?}");
    assert!(beds.0 < beds.1, "cache builds (joined, rebuilt): {beds:?}");
}

#[test]
fn iwata_tiny_entrains_the_bed_and_gauges_see_the_front_in_order() {
    let case = iwata_tiny();
    // Issue 5 (b): the raised fixed bed is wall + dummy particles along its
    // surface only (1 + 2 layers per unit of wall length), not a filled block.
    let p = case.simulation(mpsdf::sim::neighbors::SearchMethod::Cells).state().particles.clone();
    let solid = p.count(mpsdf::sim::particles::Kind::Wall) + p.count(mpsdf::sim::particles::Kind::Dummy);
    let length: f64 =
        case.file.scene.walls[0].points.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
    let layers = solid as f64 / (length / 0.00625);
    assert!(
        (2.5..3.5).contains(&layers),
        "{solid} wall and dummy particles = {layers:.2} layers along {length} m of wall"
    );
    let mut sink = MemorySink::default();
    let s = engine::run(&case, engine::Start::Fresh, &RunOptions::default(), &mut sink, &mut |_| {}).unwrap();
    assert_eq!(s.outcome, Outcome::Completed, "{:?}", s.outcome);
    let get = |n: &str| sink.series(n).unwrap_or_else(|| panic!("series {n}"));
    for g in ["x2m", "x4m", "x7m", "downstream"] {
        check_window(
            &get(&format!("{g}/q")),
            &get(&format!("{g}/q_s")),
            &get(&format!("{g}/c_t")),
            &get(&format!("{g}/c_v")),
            g,
        );
    }
    let arrival = |g: &str| match sink.run.iter().find(|(k, _)| k == &format!("arrival.{g}")) {
        Some((_, AttrValue::Real(t))) => *t,
        other => panic!("arrival.{g}: {other:?}"),
    };
    let order: Vec<f64> = ["x2m", "x4m", "x7m", "downstream"].iter().map(|g| arrival(g)).collect();
    assert!(order.iter().all(|t| t.is_finite()), "the front reaches every window: {order:?}");
    assert!(order.windows(2).all(|w| w[0] < w[1]), "arrival ordered upstream → downstream: {order:?}");
    // The water picks up sediment: the bed loses some and the flow downstream carries it.
    let eroded = get("budget/eroded");
    assert!(*eroded.last().unwrap() > 0.0, "the bed is eroded");
    let qs = get("downstream/q_s");
    assert!(qs.iter().any(|&v| v > 0.0), "sediment reaches the downstream end");
    for (k, c) in get("budget/closure").iter().enumerate() {
        assert!(c.abs() < 1e-9, "sample {k}: budget closure {c:e}");
    }
    // Nothing entered but what the inflow made: in-domain + out = initial + in (particles).
    let (n, out, inflow) = (get("n_particles"), get("outflow_particles"), get("inflow_particles"));
    let last = n.len() - 1;
    let static0 = get("static_volume")[0] / (0.00625 * 0.00625);
    let static1 = get("static_volume")[last] / (0.00625 * 0.00625);
    assert_eq!(
        (n[last] + static1 + out[last]).round(),
        (n[0] + static0 + inflow[last]).round(),
        "particle count closes"
    );
}

/// A hydrograph q(t) rising linearly from 0 to 0.02 m²/s over 0.4 s into a
/// flat channel: the entered volume follows ∫q dt within one column, and the
/// buffer particles move rigidly at U_in(t) = q(t) / (n_col l0) along the bed.
#[test]
fn a_hydrograph_feeds_its_integral_and_the_buffer_moves_rigidly() {
    let text = r#"
[scene]
name = "channel"
spacing = 0.005
domain = { min = [-0.05, -0.05], max = [2.0, 0.3] }
[scene.material]
[[scene.walls]]
points = [[0.0, 0.2], [0.0, 0.0], [1.9, 0.0]]
[scene.inflow]
start = [0.0, 0.0]
hydrograph = [[0.0, 0.0], [0.4, 0.02]]
concentration = 0.0
columns = 4
[solver]
courant = 0.05
end_time = 0.4
output_interval = 0.05
reference_depth = 0.02
"#;
    let case = Case::from_text(text, "channel.toml", &[]).unwrap();
    let mut sim = case.simulation(mpsdf::sim::neighbors::SearchMethod::Cells);
    let rule = sim.params.inflow.clone().unwrap();
    let l0 = sim.params.l0;
    let mut integral = 0.0;
    let mut checked = 0;
    while sim.state().time < 0.4 {
        let (t, first) = (sim.state().time, sim.state().inflow.first_buffer_id);
        let u = rule.speed(t, l0);
        let r = sim.step().unwrap();
        integral += rule.discharge(t) * r.size.dt;
        // Everything that was in the buffer at the start of the step (ids ≥
        // first) was driven at u t̂, and the columns it added entered at u t̂.
        let p = &sim.state().particles;
        for i in (0..p.len()).filter(|&i| p.id[i] >= first) {
            assert_eq!((p.vx[i], p.vy[i]), (u, 0.0), "buffer particle id {} at t = {t} s", p.id[i]);
            checked += 1;
        }
    }
    assert!(checked > 100, "buffer particles seen: {checked}");
    let volume = sim.state().inflow.totals.volume;
    assert!((volume - integral).abs() <= 4.0 * l0 * l0 + 1e-12, "volume {volume} m², ∫q dt = {integral} m²");
    assert!((integral - 0.004).abs() < 2e-4, "∫q dt over 0.4 s ≈ 0.004 m²: {integral}");
}
