//! `mpsdf export --csv|--json` and `mpsdf series` through the real binary:
//! the exported text parses back to exactly the HDF5 series (bit for bit).

use std::path::Path;

use assert_cmd::cargo::CommandCargoExt;
use tempfile::TempDir;

fn mpsdf(args: &[&str]) -> std::process::Output {
    let mut c = std::process::Command::cargo_bin("mpsdf").expect("binary");
    c.env_remove("MPSDF_LOG").env("NO_COLOR", "1").args(args);
    let o = c.output().expect("mpsdf runs");
    assert!(o.status.success(), "{:?}: {}", args, String::from_utf8_lossy(&o.stderr));
    o
}

/// Every series of the file, nested names as `group/name`.
fn hdf5_series(path: &Path) -> Vec<(String, Vec<f64>)> {
    let names = mpsdf::output::hdf5::series_names(path).unwrap();
    names.into_iter().map(|n| (n.clone(), mpsdf::output::hdf5::read_series(path, &n).unwrap())).collect()
}

fn parse(s: &str) -> f64 {
    match s {
        "NaN" => f64::NAN,
        _ => s.parse().unwrap_or_else(|e| panic!("{s:?}: {e}")),
    }
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

#[test]
fn csv_and_json_exports_read_back_to_the_hdf5_series() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("run");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns").join("takahama-2002-deposition.toml");
    // A short inflow run: gauge and budget subgroups, NaN (c_t before arrival), counts.
    mpsdf(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "scene.spacing=0.01",
        "--set",
        "scene.inflow.columns=2",
        "--set",
        "solver.end_time=0.3",
    ]);
    let h5 = out.join("results.h5");
    let series = hdf5_series(&h5);
    assert!(series.iter().any(|(n, _)| n == "downstream/c_t") && series.iter().any(|(n, _)| n == "budget/closure"));

    let csv = dir.path().join("x.csv");
    mpsdf(&["export", h5.to_str().unwrap(), "--csv", "--out", csv.to_str().unwrap()]);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[0], "t");
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(parse).collect()).collect();
    assert_eq!(header.len(), series.len());
    for (name, values) in &series {
        let k = header.iter().position(|h| h == name).unwrap_or_else(|| panic!("{name} not in the CSV header"));
        assert_eq!(rows.len(), values.len(), "{name}: rows");
        for (r, v) in rows.iter().zip(values) {
            assert!(same(r[k], *v), "{name}: CSV {} vs HDF5 {}", r[k], v);
        }
    }

    let o = mpsdf(&["export", h5.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["run"]["status"], "completed");
    assert!(v["run"]["arrival.downstream"].is_null(), "NaN arrival is null: {}", v["run"]);
    // The run was measured when it ended: the metrics come along, and as CSV they read back exactly.
    assert_eq!(v["metrics"]["verdict"], "done");
    let stored = mpsdf::output::results::read_metrics(&h5).unwrap();
    let o = mpsdf(&["export", h5.to_str().unwrap(), "--csv", "--metrics"]);
    let text = String::from_utf8(o.stdout).unwrap();
    assert_eq!(text.lines().next(), Some("name,value"));
    for (k, a) in &stored {
        let row = text
            .lines()
            .find(|l| l.split(',').next() == Some(k.as_str()))
            .unwrap_or_else(|| panic!("{k} missing from the metrics CSV"));
        let value = row.split_once(',').unwrap().1;
        match a {
            mpsdf::output::AttrValue::Real(x) => {
                assert!(same(parse(value), *x), "{k}: CSV {value} vs HDF5 {x}");
                assert!(same(v["metrics"][k].as_f64().unwrap_or(f64::NAN), *x), "{k}: JSON");
            }
            mpsdf::output::AttrValue::Text(t) if !t.contains(',') => assert_eq!(value, t),
            _ => {}
        }
    }
    for (name, values) in &series {
        let arr = v["series"][name].as_array().unwrap_or_else(|| panic!("{name} missing from JSON"));
        for (j, x) in arr.iter().zip(values) {
            let back = j.as_f64().unwrap_or(f64::NAN);
            assert!(same(back, *x), "{name}: JSON {j} vs HDF5 {x}");
        }
    }

    let o = mpsdf(&["series", h5.to_str().unwrap(), "budget/inflow"]);
    let text = String::from_utf8(o.stdout).unwrap();
    let inflow = &series.iter().find(|s| s.0 == "budget/inflow").unwrap().1;
    let printed: Vec<f64> = text.lines().skip(1).map(|l| parse(l.split('\t').nth(1).unwrap())).collect();
    assert_eq!(printed.len(), inflow.len());
    assert!(printed.iter().zip(inflow).all(|(a, b)| same(*a, *b)));
}
