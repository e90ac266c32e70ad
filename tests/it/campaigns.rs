//! Every shipped file in `campaigns/` really runs: each scene, and each case
//! of each manifest, takes a few solver steps without diverging.

use std::path::{Path, PathBuf};

use mpsdf::scene::Case;
use mpsdf::sim::neighbors::SearchMethod;

fn shipped() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns");
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

fn steps(case: &Case, n: usize, what: &str) {
    let mut sim = case.simulation(SearchMethod::Cells);
    sim.check().unwrap_or_else(|d| panic!("{what}: initial state: {d}"));
    for _ in 0..n {
        sim.step().unwrap_or_else(|d| panic!("{what}: {d}"));
    }
    assert!(sim.state().time > 0.0);
}

#[test]
fn every_shipped_scene_and_manifest_case_runs_a_few_steps() {
    let (mut scenes, mut cases) = (0, 0);
    for path in shipped() {
        let text = std::fs::read_to_string(&path).unwrap();
        let table: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        if table.contains_key("campaign") {
            let campaign = mpsdf::campaign::load(&path, false).unwrap_or_else(|e| panic!("{e}"));
            assert!(!campaign.cases.is_empty(), "{}", path.display());
            for c in &campaign.cases {
                steps(&c.case, 5, &format!("{} case {} ({})", path.display(), c.case_id, c.label));
                cases += 1;
            }
        } else {
            let case = Case::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
            steps(&case, 5, &path.display().to_string());
            scenes += 1;
        }
    }
    assert!(scenes >= 2 && cases >= 4, "{scenes} scenes, {cases} manifest cases");
}
