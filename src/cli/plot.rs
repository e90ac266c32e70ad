//! `mpsdf plot FILE|CASE_ID [--series NAME]`: a terminal plot of one series
//! against time, or the list of series in the file. A case id (or unique
//! prefix) is looked up in the queue database.

use clap::Args;

use crate::output::hdf5::{read_series, series_names};

#[derive(Args, Debug)]
pub struct PlotArgs {
    #[command(flatten)]
    target: super::export_cmd::Target,
    /// Series to plot against `t`; without it, list the series.
    #[arg(long)]
    series: Option<String>,
    /// Plot width and height in characters.
    #[arg(long, default_value_t = 72)]
    width: usize,
    #[arg(long, default_value_t = 20)]
    height: usize,
}

pub fn run(a: PlotArgs) -> anyhow::Result<u8> {
    let file = a.target.resolve()?;
    let Some(name) = a.series else {
        for n in series_names(&file)? {
            println!("{n}");
        }
        return Ok(0);
    };
    let t = read_series(&file, "t")?;
    let y = read_series(&file, &name)?;
    print!("{}", ascii_plot(&t, &y, &name, a.width.max(16), a.height.max(4)));
    Ok(0)
}

/// Renders y(t) as text with labelled axes.
pub fn ascii_plot(t: &[f64], y: &[f64], name: &str, width: usize, height: usize) -> String {
    let pts: Vec<(f64, f64)> = t.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (*a, *b)).collect();
    if pts.is_empty() {
        return format!("{name}: no finite samples\n");
    }
    let (t0, t1) = pts.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| (lo.min(p.0), hi.max(p.0)));
    let (mut y0, mut y1) = pts.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    if y1 - y0 < 1e-300 {
        y0 -= 0.5;
        y1 += 0.5;
    }
    let mut grid = vec![vec![' '; width]; height];
    for (a, b) in &pts {
        let cx = if t1 > t0 { ((a - t0) / (t1 - t0) * (width - 1) as f64).round() as usize } else { 0 };
        let cy = ((b - y0) / (y1 - y0) * (height - 1) as f64).round() as usize;
        grid[height - 1 - cy.min(height - 1)][cx.min(width - 1)] = '*';
    }
    let mut out = format!("{name} against t (s)\n");
    for (k, row) in grid.iter().enumerate() {
        let label = if k == 0 {
            format!("{y1:>11.4e}")
        } else if k == height - 1 {
            format!("{y0:>11.4e}")
        } else {
            " ".repeat(11)
        };
        out.push_str(&format!("{label} |{}\n", row.iter().collect::<String>()));
    }
    out.push_str(&format!("{} +{}\n", " ".repeat(11), "-".repeat(width)));
    out.push_str(&format!("{} {:<w$.4}{:>8.4}\n", " ".repeat(11), t0, t1, w = width - 8));
    out
}
