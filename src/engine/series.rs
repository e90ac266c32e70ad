//! The series table: each model lists its `/series` once, as groups of
//! (when present, names with unit and long name, how measured), and both
//! the column declaration ([`Plan::columns`]) and every sample row
//! ([`Plan::sample`]) are read from that one list, so the two cannot drift
//! apart in order or in presence.
//!
//! The particle model's table is [`super::measure::SERIES`], the 1D model's
//! [`super::one_d::SERIES`]; the window-gauge and budget series both share
//! are [`super::gauges::WINDOW`] and [`super::gauges::BUDGET`].

use crate::output::Column;
use crate::scene::config::SceneFile;
use crate::sim::stages::timestep::Limit;

/// One series: its name under `/series`, unit (SI, "1" when dimensionless)
/// and long name; `count` ones are stored as integers.
#[derive(Clone, Copy, Debug)]
pub struct Series {
    pub name: &'static str,
    pub unit: &'static str,
    pub long: &'static str,
    pub count: bool,
}

impl Series {
    pub const fn real(name: &'static str, unit: &'static str, long: &'static str) -> Self {
        Series { name, unit, long, count: false }
    }

    pub const fn count(name: &'static str, long: &'static str) -> Self {
        Series { name, unit: "1", long, count: true }
    }

    fn column(&self, name: &str) -> Column {
        if self.count {
            Column::count(name, self.long)
        } else {
            Column::real(name, self.unit, self.long)
        }
    }
}

/// The names a group writes.
#[derive(Clone, Copy, Debug)]
pub enum Names {
    /// These series, once.
    Fixed(&'static [Series]),
    /// `steps_<limit>` for every stability limit, in [`Limit::ALL`] order:
    /// the steps since the previous sample that limit bound (counts).
    PerLimit,
    /// These series under every window gauge of the scene, in scene order:
    /// `<gauge>/<name>`.
    PerWindow(&'static [Series]),
}

/// Series that are present together and measured together.
pub struct Group<R: 'static, M: 'static> {
    /// Whether a scene writes them.
    pub present: fn(&SceneFile) -> bool,
    pub names: Names,
    /// Appends their values at a sample, in the order of `names`: recorder
    /// `R` (what has accumulated since the last sample), model state `M`.
    pub measure: fn(&mut R, &M, &mut Vec<f64>),
}

/// Where every run's rows start, both models: the clock.
pub const CLOCK: &[Series] = &[
    Series::real("t", "s", "simulated time"),
    Series::count("step", "time steps taken"),
    Series::real("dt", "s", "time step of the last step"),
];

/// A scene is always given these.
pub fn always(_: &SceneFile) -> bool {
    true
}

/// The groups one scene writes and their columns, from a model's table.
pub struct Plan<R: 'static, M: 'static> {
    /// The present groups and how many values each writes.
    groups: Vec<(&'static Group<R, M>, usize)>,
    columns: Vec<Column>,
}

impl<R, M> Plan<R, M> {
    pub fn new(table: &'static [Group<R, M>], f: &SceneFile) -> Self {
        let mut groups = Vec::new();
        let mut columns = Vec::new();
        for g in table.iter().filter(|g| (g.present)(f)) {
            let before = columns.len();
            match g.names {
                Names::Fixed(series) => columns.extend(series.iter().map(|s| s.column(s.name))),
                Names::PerLimit => columns.extend(Limit::ALL.iter().map(|l| {
                    Column::count(
                        &format!("steps_{}", l.name()),
                        &format!("steps since the previous sample bound by the {} limit", l.name()),
                    )
                })),
                Names::PerWindow(series) => {
                    for w in &f.scene.gauges.window {
                        columns.extend(series.iter().map(|s| s.column(&format!("{}/{}", w.name, s.name))));
                    }
                }
            }
            groups.push((g, columns.len() - before));
        }
        Plan { groups, columns }
    }

    /// The columns, in row order.
    pub fn columns(&self) -> &[Column] {
        &self.columns
    }

    /// One row: every present group measured in table order.
    pub fn sample(&self, recorder: &mut R, model: &M) -> Vec<f64> {
        let mut row = Vec::with_capacity(self.columns.len());
        for (g, width) in &self.groups {
            let before = row.len();
            (g.measure)(recorder, model, &mut row);
            // A group that writes other than its names would shift every later series.
            assert_eq!(row.len() - before, *width, "a series group wrote the wrong number of values");
        }
        row
    }
}
