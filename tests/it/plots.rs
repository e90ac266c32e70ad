//! `mpsdf plot … --out F.png` through the real binary on a tiny, short dam
//! break: one PNG with a panel per series.

use std::path::Path;

use assert_cmd::cargo::CommandCargoExt;
use tempfile::TempDir;

fn mpsdf(args: &[&str]) -> std::process::Output {
    let mut c = std::process::Command::cargo_bin("mpsdf").expect("binary");
    c.env_remove("MPSDF_LOG").env("NO_COLOR", "1").args(args);
    c.output().expect("mpsdf runs")
}

#[test]
fn plot_out_writes_a_png_with_a_panel_per_series() {
    let dir = TempDir::new().unwrap();
    let run = dir.path().join("run");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns").join("dam-break.toml");
    let o = mpsdf(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
        "--threads",
        "2",
        "--set",
        "scene.spacing=0.0146",
        "--set",
        "solver.end_time=0.03",
    ]);
    assert!(o.status.success(), "run: {}", String::from_utf8_lossy(&o.stderr));
    let h5 = run.join("results.h5");
    let png = dir.path().join("x.png");
    let o = mpsdf(&[
        "plot",
        h5.to_str().unwrap(),
        "u_max",
        "kinetic_energy",
        "--vs",
        h5.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "plot: {}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
    assert!(bytes.len() > 10_000, "a near-empty PNG: {} bytes", bytes.len());
    // IHDR: width and height (big-endian) at bytes 16..24; two panels of 380 px.
    let be = |k: usize| u32::from_be_bytes(bytes[k..k + 4].try_into().unwrap());
    assert_eq!((be(16), be(20)), (1000, 760));

    // Without series there is nothing to draw; an unknown series is invalid input.
    assert_eq!(mpsdf(&["plot", h5.to_str().unwrap(), "--out", png.to_str().unwrap()]).status.code(), Some(2));
    assert_eq!(
        mpsdf(&["plot", h5.to_str().unwrap(), "no_such_series", "--out", png.to_str().unwrap()]).status.code(),
        Some(2)
    );
    // A file without deposit profiles says so.
    assert_eq!(
        mpsdf(&["plot", h5.to_str().unwrap(), "--profiles", "downstream", "--out", png.to_str().unwrap()])
            .status
            .code(),
        Some(2)
    );
}
