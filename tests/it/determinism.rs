//! Determinism (DEVELOPERS brief, issue 2 item 4): the same case gives the
//! same bits on 1 and 2 threads, with cell-list or brute-force neighbour
//! search, and whatever the Verlet skin (i.e. however often lists are rebuilt).

use mpsdf::engine::{self, RunOptions};
use mpsdf::output::hdf5::Hdf5Sink;
use mpsdf::output::MemorySink;
use mpsdf::scene::Case;
use mpsdf::sim::neighbors::SearchMethod;

const DAM_BREAK: &str = include_str!("../../campaigns/dam-break.toml");

/// The shipped dam break at L/40 (3 200 fluid particles, enough for rayon
/// to split every stage across threads), cut to `end` seconds.
fn case(end: f64, extra: &[(&str, &str)]) -> Case {
    let mut set =
        vec![("solver.end_time".to_string(), end.to_string()), ("solver.output_interval".into(), "0.002".into())];
    set.extend(extra.iter().map(|(k, v)| (k.to_string(), v.to_string())));
    Case::from_text(DAM_BREAK, "dam-break.toml", &set).unwrap()
}

fn run(case: &Case, threads: usize, search: SearchMethod) -> MemorySink {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let mut sink = MemorySink::default();
    pool.install(|| {
        engine::run(
            case,
            engine::Start::Fresh,
            &RunOptions { search, threads, ..Default::default() },
            &mut sink,
            &mut |_| {},
        )
    })
    .unwrap();
    sink
}

fn bits(sink: &MemorySink) -> Vec<Vec<u64>> {
    let mut rows: Vec<Vec<u64>> = sink.rows.iter().map(|r| r.iter().map(|v| v.to_bits()).collect()).collect();
    let p = sink.last.as_ref().unwrap();
    for v in [&p.x, &p.y, &p.vx, &p.vy, &p.p, &p.n] {
        rows.push(v.iter().map(|x| x.to_bits()).collect());
    }
    rows
}

#[test]
fn one_and_two_threads_give_identical_bits() {
    let c = case(0.06, &[]);
    let a = run(&c, 1, SearchMethod::Cells);
    let b = run(&c, 2, SearchMethod::Cells);
    assert!(a.rows.len() > 20);
    assert_eq!(bits(&a), bits(&b));
}

#[test]
fn cells_and_brute_force_give_identical_bits() {
    let c = case(0.03, &[]);
    let a = run(&c, 2, SearchMethod::Cells);
    let b = run(&c, 2, SearchMethod::Brute);
    assert_eq!(bits(&a), bits(&b));
}

#[test]
fn the_verlet_skin_changes_speed_not_results() {
    let a = run(&case(0.06, &[("solver.neighbor_skin", "0.4")]), 2, SearchMethod::Cells);
    let b = run(&case(0.06, &[("solver.neighbor_skin", "0.1")]), 2, SearchMethod::Cells);
    // The skin is a resolved parameter and so appears in /case, but not in the series.
    assert_eq!(bits(&a), bits(&b));
}

#[test]
fn results_files_have_identical_series_on_1_and_2_threads() {
    let c = case(0.02, &[]);
    let dir = tempfile::tempdir().unwrap();
    let mut names = Vec::new();
    for threads in [1, 2] {
        let path = dir.path().join(format!("t{threads}.h5"));
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut sink = Hdf5Sink::create(&path).unwrap();
        pool.install(|| {
            engine::run(
                &c,
                engine::Start::Fresh,
                &RunOptions { search: SearchMethod::Cells, threads, ..Default::default() },
                &mut sink,
                &mut |_| {},
            )
        })
        .unwrap();
        drop(sink);
        names.push(path);
    }
    let series = mpsdf::output::hdf5::series_names(&names[0]).unwrap();
    assert!(series.contains(&"front_x".to_string()));
    for s in series {
        let a = mpsdf::output::hdf5::read_series(&names[0], &s).unwrap();
        let b = mpsdf::output::hdf5::read_series(&names[1], &s).unwrap();
        assert_eq!(
            a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            b.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "series {s}"
        );
    }
}
