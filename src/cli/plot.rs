//! `mpsdf plot FILE|CASE_ID [SERIES...] [--vs FILE|CASE_ID]... [--vs-data CSV]
//! [--out F.png] [--profiles NAME]`: without series, the list of series;
//! with series, terminal plots against time, or with `--out` a PNG with one
//! panel per series (the case, every `--vs` target, the file's reference
//! curve and the `--vs-data` column of that name). `--profiles NAME --out`
//! draws the deposit profiles `/profiles/NAME/<k>` or the steady u(z), c(z).
//! A case id (or unique prefix) is looked up in the queue database.
//! The charts are built by pure functions (`series_chart`, `profile_charts`)
//! from data read here; `crate::plot` renders them.

use std::path::{Path, PathBuf};

use clap::Args;

use super::export_cmd::Target;
use crate::output::hdf5::{read_profiles, read_reference, read_series, read_series_units, series_names, StoredProfile};
use crate::plot::{render_panels, Axis, Chart, Layer, Style};

#[derive(Args, Debug)]
pub struct PlotArgs {
    #[command(flatten)]
    target: Target,
    /// Series to plot against `t`; without any, list the series.
    series: Vec<String>,
    /// The old spelling of one SERIES (`--series NAME`), still accepted.
    #[arg(long = "series", hide = true)]
    series_flag: Vec<String>,
    /// Another results file or case id whose same series are overlaid (repeatable; with --out).
    #[arg(long, requires = "out")]
    vs: Vec<PathBuf>,
    /// A CSV (first column t in s, header naming the series; `#` comments) whose column of each series is overlaid as markers (with --out).
    #[arg(long, requires = "out")]
    vs_data: Option<PathBuf>,
    /// Write a PNG here instead of drawing in the terminal.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Draw the profiles /profiles/NAME (deposit profiles, or `steady`) instead of series (with --out).
    /// With --vs, the other runs' profiles of the same name are drawn on the same chart.
    #[arg(long, requires = "out", conflicts_with_all = ["series", "series_flag", "vs_data"])]
    profiles: Option<String>,
    /// PNG size in pixels, WIDTHxHEIGHT (default 1000 wide, 380 per panel).
    #[arg(long, value_parser = parse_size)]
    size: Option<(u32, u32)>,
    /// Terminal plot width and height in characters.
    #[arg(long, default_value_t = 72)]
    width: usize,
    #[arg(long, default_value_t = 20)]
    height: usize,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT"))?;
    let n = |v: &str| v.trim().parse::<u32>().map_err(|e| format!("`{s}`: {e}"));
    Ok((n(w)?, n(h)?))
}

pub fn run(a: PlotArgs) -> anyhow::Result<u8> {
    let file = a.target.resolve()?;
    let mut names = a.series.clone();
    names.extend(a.series_flag.iter().cloned());
    if let Some(profile) = &a.profiles {
        let out = a.out.as_deref().expect("clap requires --out with --profiles");
        let mut runs = vec![(label_for(&a.target.file), read_profiles(&file, profile)?)];
        for v in &a.vs {
            let other = Target { file: v.clone(), db: a.target.db.clone() }.resolve()?;
            runs.push((label_for(v), read_profiles(&other, profile)?));
        }
        let charts = profile_charts(profile, &runs).map_err(super::invalid)?;
        let size = a.size.unwrap_or((1000, 420 * charts.len() as u32));
        render_panels(&charts, out, size)?;
        eprintln!("wrote {}", out.display());
        return Ok(0);
    }
    if names.is_empty() {
        if a.out.is_some() {
            return Err(super::invalid("name the series to draw (`mpsdf plot FILE` lists them)"));
        }
        for n in series_names(&file)? {
            println!("{n}");
        }
        return Ok(0);
    }
    let t = read_series(&file, "t")?;
    let read = |name: &str| read_series(&file, name).map_err(|e| super::invalid(format!("series {name:?}: {e}")));
    let Some(out) = &a.out else {
        for name in &names {
            let y = read(name)?;
            print!("{}", ascii_plot(&t, &y, name, a.width.max(16), a.height.max(4)));
        }
        return Ok(0);
    };
    let others: Vec<(String, PathBuf)> =
        a.vs.iter()
            .map(|v| {
                let target = Target { file: v.clone(), db: a.target.db.clone() };
                Ok((label_for(v), target.resolve()?))
            })
            .collect::<anyhow::Result<_>>()?;
    let data = match &a.vs_data {
        Some(p) => Some((file_label(p), read_vs_data(p).map_err(super::invalid)?)),
        None => None,
    };
    let mut charts = Vec::new();
    for name in &names {
        let main = Curve { label: label_for(&a.target.file), t: t.clone(), y: read(name)? };
        let units = read_series_units(&file, name).unwrap_or_default();
        let mut vs = Vec::new();
        for (label, path) in &others {
            match read_series(path, "t").and_then(|t| Ok((t, read_series(path, name)?))) {
                Ok((t, y)) => vs.push(Curve { label: label.clone(), t, y }),
                Err(e) => eprintln!("warning: {label}: no series {name:?} ({e}); not drawn"),
            }
        }
        let reference = read_reference(&file, name).map(|(source, t, y)| Curve {
            label: if source.is_empty() { "reference".into() } else { source },
            t,
            y,
        });
        let measured = data.as_ref().and_then(|(label, csv)| {
            csv.column(name).map(|y| Curve { label: label.clone(), t: csv.t.clone(), y: y.to_vec() })
        });
        charts.push(series_chart(name, &units, &main, &vs, reference.as_ref(), measured.as_ref()));
    }
    let size = a.size.unwrap_or((1000, 380 * charts.len() as u32));
    render_panels(&charts, out, size)?;
    eprintln!("wrote {}", out.display());
    Ok(0)
}

/// One named curve y(t).
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    pub label: String,
    pub t: Vec<f64>,
    pub y: Vec<f64>,
}

impl Curve {
    fn points(&self) -> Vec<(f64, f64)> {
        self.t.iter().copied().zip(self.y.iter().copied()).collect()
    }
}

/// The y-axis label: the series name with its unit ("u_max (m/s)").
pub fn axis_label(name: &str, units: &str) -> String {
    if units.is_empty() {
        name.to_string()
    } else {
        format!("{name} ({units})")
    }
}

/// One series panel: the case as a line, each `vs` case as a line, the
/// reference curve dashed and measured data as markers, against t (s).
pub fn series_chart(
    name: &str,
    units: &str,
    main: &Curve,
    vs: &[Curve],
    reference: Option<&Curve>,
    data: Option<&Curve>,
) -> Chart {
    let layer = |c: &Curve, style| Layer { label: c.label.clone(), points: c.points(), style, emphasis: false };
    let mut layers = vec![layer(main, Style::Line)];
    layers.extend(vs.iter().map(|c| layer(c, Style::Line)));
    layers.extend(reference.map(|c| layer(c, Style::Dashed)));
    layers.extend(data.map(|c| layer(c, Style::Markers)));
    // A lone curve needs no legend.
    if layers.len() == 1 {
        layers[0].label.clear();
    }
    Chart {
        title: name.to_string(),
        x: Axis { label: "t (s)".into(), log: false },
        y: Axis { label: axis_label(name, units), log: false },
        layers,
    }
}

/// The charts of `/profiles/<name>` of `runs` (label, profiles; the first is
/// the file plotted, the rest `--vs`): one chart of every deposit profile
/// Z(X) labelled by its time after arrival (and by its run when there are
/// several, the others dashed), or for a steady profile (z, u, c datasets)
/// the two panels u(z) and c(z).
pub fn profile_charts(name: &str, runs: &[(String, Vec<StoredProfile>)]) -> Result<Vec<Chart>, String> {
    let stored = runs.first().map_or(&[][..], |r| r.1.as_slice());
    if stored.is_empty() {
        return Err(format!("no profiles /profiles/{name} in this file"));
    }
    if let [steady] = stored {
        if let (Some(z), Some(u), Some(c)) = (steady.dataset("z"), steady.dataset("u"), steady.dataset("c")) {
            let panel = |title: &str, x_label: &str, v: &[f64]| Chart {
                title: title.to_string(),
                x: Axis { label: x_label.into(), log: false },
                y: Axis { label: "z (m)".into(), log: false },
                layers: vec![Layer {
                    label: String::new(),
                    points: v.iter().copied().zip(z.iter().copied()).collect(),
                    style: Style::LineMarkers,
                    emphasis: false,
                }],
            };
            return Ok(vec![
                panel(&format!("{name}: velocity profile"), "u (m/s)", u),
                panel(&format!("{name}: concentration profile"), "c (1)", c),
            ]);
        }
    }
    let mut layers = Vec::new();
    for (k, (run, profiles)) in runs.iter().enumerate() {
        for p in profiles {
            let (Some(x), Some(z)) = (p.dataset("X"), p.dataset("Z")) else {
                return Err(format!("/profiles/{} has no X and Z datasets", p.name));
            };
            let time = match p.real("after_arrival") {
                Some(dt) => format!("t_a + {} s", crate::plot::scale::tick_label(dt)),
                None => p.name.clone(),
            };
            layers.push(Layer {
                label: if runs.len() > 1 { format!("{run}: {time}") } else { time },
                points: x.iter().copied().zip(z.iter().copied()).collect(),
                style: if k > 0 { Style::Dashed } else { Style::Line },
                emphasis: false,
            });
        }
    }
    Ok(vec![Chart {
        title: format!("deposit profiles: {name}"),
        x: Axis { label: "X (m)".into(), log: false },
        y: Axis { label: "Z (m)".into(), log: false },
        layers,
    }])
}

/// A `--vs-data` CSV: the first column is t (s), the others named series.
#[derive(Clone, Debug, PartialEq)]
pub struct VsData {
    pub t: Vec<f64>,
    pub columns: Vec<(String, Vec<f64>)>,
}

impl VsData {
    /// The column named `series` (a header `u_max (m/s)` also matches `u_max`).
    pub fn column(&self, series: &str) -> Option<&[f64]> {
        let bare = |h: &str| h.split_once(" (").map_or(h, |(n, _)| n).trim().to_string();
        self.columns.iter().find(|(h, _)| h == series || bare(h) == series).map(|c| c.1.as_slice())
    }
}

/// Parses a `--vs-data` CSV: `#` lines and blank lines skipped, the first
/// remaining line is the header; empty or unparsable cells are NaN.
pub fn parse_vs_data(text: &str) -> Result<VsData, String> {
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#'));
    let header: Vec<String> = lines.next().ok_or("no header line")?.split(',').map(|h| h.trim().to_string()).collect();
    if header.len() < 2 {
        return Err("the header names no series after the time column".into());
    }
    let mut t = Vec::new();
    let mut columns: Vec<(String, Vec<f64>)> = header[1..].iter().map(|h| (h.clone(), Vec::new())).collect();
    for line in lines {
        let cells: Vec<f64> = line.split(',').map(|c| c.trim().parse::<f64>().unwrap_or(f64::NAN)).collect();
        t.push(cells.first().copied().unwrap_or(f64::NAN));
        for (k, col) in columns.iter_mut().enumerate() {
            col.1.push(cells.get(k + 1).copied().unwrap_or(f64::NAN));
        }
    }
    Ok(VsData { t, columns })
}

fn read_vs_data(path: &Path) -> Result<VsData, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    parse_vs_data(&text).map_err(|e| format!("{}: {e}", path.display()))
}

fn file_label(path: &Path) -> String {
    path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// A legend label for a target as typed: a case id prefix (at most 12
/// digits), the directory of a `results.h5`, else the file name.
fn label_for(arg: &Path) -> String {
    let s = arg.display().to_string();
    if !arg.is_file() && !s.is_empty() && s.chars().all(|c| c.is_ascii_hexdigit()) {
        return s.chars().take(12).collect();
    }
    match (arg.file_name(), arg.parent().and_then(|p| p.file_name())) {
        (Some(f), Some(dir)) if f == "results.h5" => dir.to_string_lossy().into_owned(),
        _ => file_label(arg),
    }
}

/// Renders y(t) as text with labelled axes.
pub fn ascii_plot(t: &[f64], y: &[f64], name: &str, width: usize, height: usize) -> String {
    let pts: Vec<(f64, f64)> =
        t.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (*a, *b)).collect();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::AttrValue;
    use crate::plot::scale;

    fn curve(label: &str, t: &[f64], y: &[f64]) -> Curve {
        Curve { label: label.into(), t: t.to_vec(), y: y.to_vec() }
    }

    #[test]
    fn a_series_chart_holds_the_case_the_vs_cases_the_reference_and_the_data() {
        let main = curve("run-a", &[0.0, 1.0, 2.0], &[1.0, f64::NAN, 3.0]);
        let vs = [curve("0123abcd", &[0.0, 1.0], &[2.0, 2.5])];
        let reference = curve("Martin & Moyce (1952)", &[0.0, 2.0], &[1.5, 2.0]);
        let data = curve("front.csv", &[0.5], &[1.7]);
        let c = series_chart("front_x", "m", &main, &vs, Some(&reference), Some(&data));
        assert_eq!(c.title, "front_x");
        assert_eq!(c.x.label, "t (s)");
        assert_eq!(c.y.label, "front_x (m)");
        let summary: Vec<(&str, Style)> = c.layers.iter().map(|l| (l.label.as_str(), l.style)).collect();
        assert_eq!(
            summary,
            [
                ("run-a", Style::Line),
                ("0123abcd", Style::Line),
                ("Martin & Moyce (1952)", Style::Dashed),
                ("front.csv", Style::Markers)
            ]
        );
        assert_eq!(c.layers[1].points, vec![(0.0, 2.0), (1.0, 2.5)]);
        assert_eq!(c.layers[2].points, vec![(0.0, 1.5), (2.0, 2.0)]);
        assert_eq!(c.layers[3].points, vec![(0.5, 1.7)]);
        // The NaN sample is kept in the data and dropped when drawn.
        let drawn = scale::prepare_chart(&c).unwrap();
        assert_eq!(drawn.layers[0].points, vec![(0.0, 1.0), (2.0, 3.0)]);
        assert!(drawn.legend);
    }

    #[test]
    fn a_lone_series_has_no_legend() {
        let c = series_chart("u_max", "m/s", &curve("run", &[0.0], &[1.0]), &[], None, None);
        assert_eq!(c.layers.len(), 1);
        assert!(!scale::prepare_chart(&c).unwrap().legend);
        assert_eq!(axis_label("n", ""), "n");
    }

    fn stored(name: &str, attrs: &[(&str, f64)], data: &[(&str, &[f64])]) -> StoredProfile {
        StoredProfile {
            name: name.into(),
            attributes: attrs.iter().map(|(k, v)| (k.to_string(), AttrValue::Real(*v))).collect(),
            datasets: data.iter().map(|(k, v)| (k.to_string(), v.to_vec())).collect(),
        }
    }

    #[test]
    fn deposit_profiles_are_labelled_by_their_time_after_arrival() {
        let x: &[f64] = &[0.0, 0.1, 0.2];
        let profiles = [
            stored(
                "downstream/0",
                &[("after_arrival", 0.5), ("time", 3.2)],
                &[("X", x), ("Z", &[0.01, f64::NAN, 0.02])],
            ),
            stored("downstream/1", &[("after_arrival", 2.0), ("time", 4.7)], &[("X", x), ("Z", &[0.03, 0.02, 0.01])]),
        ];
        let one = |p: &[StoredProfile]| vec![("case".to_string(), p.to_vec())];
        let charts = profile_charts("downstream", &one(&profiles)).unwrap();
        assert_eq!(charts.len(), 1);
        let c = &charts[0];
        assert_eq!((c.x.label.as_str(), c.y.label.as_str()), ("X (m)", "Z (m)"));
        assert_eq!(c.layers.iter().map(|l| l.label.as_str()).collect::<Vec<_>>(), ["t_a + 0.5 s", "t_a + 2 s"]);
        assert_eq!(scale::prepare_chart(c).unwrap().layers[0].points, vec![(0.0, 0.01), (0.2, 0.02)]);
        assert!(profile_charts("downstream", &one(&[])).is_err());
        assert!(profile_charts("x", &one(&[stored("x/0", &[], &[("X", x)])])).is_err());
        // Another run's profiles join the chart dashed; every layer names its run.
        let mut both = one(&profiles);
        both.push(("1d".to_string(), profiles[..1].to_vec()));
        let chart = &profile_charts("downstream", &both).unwrap()[0];
        let (first, last) = (&chart.layers[0], chart.layers.last().unwrap());
        assert_eq!((first.label.as_str(), first.style), ("case: t_a + 0.5 s", Style::Line));
        assert_eq!((chart.layers.len(), last.label.as_str(), last.style), (3, "1d: t_a + 0.5 s", Style::Dashed));
    }

    #[test]
    fn a_steady_profile_is_two_panels_against_z() {
        let steady =
            stored("steady", &[("depth", 0.1)], &[("z", &[0.01, 0.03]), ("u", &[0.2, 0.4]), ("c", &[0.4, 0.3])]);
        let charts = profile_charts("steady", &[("case".to_string(), vec![steady])]).unwrap();
        assert_eq!(
            charts.iter().map(|c| (c.x.label.as_str(), c.y.label.as_str())).collect::<Vec<_>>(),
            [("u (m/s)", "z (m)"), ("c (1)", "z (m)")]
        );
        assert_eq!(charts[0].layers[0].points, vec![(0.2, 0.01), (0.4, 0.03)]);
        assert_eq!(charts[1].layers[0].points, vec![(0.4, 0.01), (0.3, 0.03)]);
    }

    #[test]
    fn vs_data_csv_skips_comments_and_matches_columns_by_name() {
        let d =
            parse_vs_data("# measured\nt,front_x (m),u_max\n\n0.0,0.1,1\n# mid comment\n0.5,,2\n1.0,0.3\n").unwrap();
        assert_eq!(d.t, vec![0.0, 0.5, 1.0]);
        let front = d.column("front_x").unwrap();
        assert_eq!(front[0], 0.1);
        assert!(front[1].is_nan());
        assert_eq!(front[2], 0.3);
        assert!(d.column("u_max").unwrap()[2].is_nan());
        assert!(d.column("p_max").is_none());
        assert!(parse_vs_data("# only\n").is_err());
        assert!(parse_vs_data("t\n1\n").is_err());
    }

    #[test]
    fn a_series_panel_renders_to_png() {
        let dir = tempfile::tempdir().unwrap();
        let t: Vec<f64> = (0..50).map(|k| k as f64 * 0.02).collect();
        let main = Curve { label: "run".into(), y: t.iter().map(|v| v * v).collect(), t: t.clone() };
        let vs = Curve { label: "other".into(), y: t.iter().map(|v| 0.9 * v * v).collect(), t };
        let c = series_chart("front_x", "m", &main, &[vs], None, None);
        let path = dir.path().join("x.png");
        render_panels(&[c.clone(), c], &path, (800, 700)).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"));
        assert!(bytes.len() > 5000, "{} bytes", bytes.len());
    }
}
