//! Where a deposit forms and how long it is, from the deposit profiles a
//! deposit gauge writes (`/profiles/<gauge>/<k>`: the surface Z(X) of the
//! fixed sediment in bins of l0 along the gauge's axis X, NaN where there is
//! none, one profile per time after arrival), and the comparison of two runs
//! of the same scene at the same times after their own arrivals (issue 14:
//! the 1D model's deposit against the particle model's). Both models write
//! the same gauge, so the figures compare like with like.

use serde::Serialize;

use crate::output::hdf5::StoredProfile;

/// One deposit profile's extent along the gauge axis X (m, from the gauge's
/// origin).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Extent {
    /// Time after the flow reached the gauge's arrival section (s).
    pub after_arrival: f64,
    /// Simulation time of the profile (s).
    pub time: f64,
    /// Upstream and downstream ends of the deposit (m): the outer edges of
    /// the first and last bins holding sediment.
    pub x_start: f64,
    pub x_end: f64,
    /// x_end − x_start (m).
    pub length: f64,
    /// Deepest point downstream of the gauge's origin (X ≥ 0, where the
    /// gauge axis is the bed, so Z is the thickness normal to it): Z (m) and
    /// its X (m); NaN when nothing lies there. Upstream of the origin the bed
    /// leaves the axis (the 18° reach above a 4° axis), so Z there is not a
    /// thickness.
    pub top: f64,
    pub x_top: f64,
    /// Bins holding sediment, of all bins (counts).
    pub bins: usize,
    pub of: usize,
    /// The deposit reaches the upstream or downstream end of the gauge's
    /// range, so it may extend farther than `x_start`/`x_end` say.
    pub clipped_upstream: bool,
    pub clipped_downstream: bool,
}

/// The extent of one profile: X the bin centres (m, evenly spaced), Z the
/// surface (m, NaN for an empty bin). `None` when no bin holds sediment.
pub fn extent(x: &[f64], z: &[f64], after_arrival: f64, time: f64) -> Option<Extent> {
    let bin = match x {
        [a, b, ..] => b - a,
        _ => return None,
    };
    let filled: Vec<usize> = (0..x.len().min(z.len())).filter(|&k| z[k].is_finite()).collect();
    let (&first, &last) = (filled.first()?, filled.last()?);
    let downstream = filled.iter().copied().filter(|&k| x[k] >= 0.0);
    let k_top = downstream.fold(None, |best: Option<usize>, k| match best {
        Some(b) if z[b] >= z[k] => Some(b),
        _ => Some(k),
    });
    let (x_start, x_end) = (x[first] - 0.5 * bin, x[last] + 0.5 * bin);
    Some(Extent {
        after_arrival,
        time,
        x_start,
        x_end,
        length: x_end - x_start,
        top: k_top.map_or(f64::NAN, |k| z[k]),
        x_top: k_top.map_or(f64::NAN, |k| x[k]),
        bins: filled.len(),
        of: x.len(),
        clipped_upstream: first == 0,
        clipped_downstream: last + 1 == x.len(),
    })
}

/// The extents of a gauge's stored profiles, in the order stored (empty
/// profiles are left out).
pub fn extents(stored: &[StoredProfile]) -> Result<Vec<Extent>, String> {
    let mut out = Vec::new();
    for p in stored {
        let (Some(x), Some(z)) = (p.dataset("X"), p.dataset("Z")) else {
            return Err(format!("/profiles/{} has no X and Z datasets: not a deposit profile", p.name));
        };
        let after = p.real("after_arrival").unwrap_or(f64::NAN);
        let time = p.real("time").unwrap_or(f64::NAN);
        out.extend(extent(x, z, after, time));
    }
    Ok(out)
}

/// One time after arrival in both runs: `other` minus `base` (m), and the
/// length ratio other/base.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Difference {
    pub after_arrival: f64,
    pub d_start: f64,
    pub d_end: f64,
    pub d_length: f64,
    pub length_ratio: f64,
    pub d_top: f64,
}

/// Pairs the extents of two runs by their time after arrival (to 1 ms) and
/// gives the differences; times only one run has are left out.
pub fn differences(base: &[Extent], other: &[Extent]) -> Vec<Difference> {
    base.iter()
        .filter_map(|b| {
            let o = other.iter().find(|o| (o.after_arrival - b.after_arrival).abs() < 1e-3)?;
            Some(Difference {
                after_arrival: b.after_arrival,
                d_start: o.x_start - b.x_start,
                d_end: o.x_end - b.x_end,
                d_length: o.length - b.length,
                length_ratio: o.length / b.length,
                d_top: o.top - b.top,
            })
        })
        .collect()
}

/// Deposits of several runs: each run's extents, and every run after the
/// first against the first.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    pub runs: Vec<Run>,
    /// `differences[k]`: run k + 1 minus run 0.
    pub differences: Vec<Vec<Difference>>,
}

/// One run's deposit gauge.
#[derive(Clone, Debug, Serialize)]
pub struct Run {
    pub label: String,
    pub extents: Vec<Extent>,
}

/// Compares `runs` (label, stored profiles of the same gauge), the first
/// being the base.
pub fn compare(runs: &[(String, Vec<StoredProfile>)]) -> Result<Comparison, String> {
    let runs = runs
        .iter()
        .map(|(label, stored)| Ok(Run { label: label.clone(), extents: extents(stored)? }))
        .collect::<Result<Vec<Run>, String>>()?;
    let differences = match runs.split_first() {
        Some((base, rest)) => rest.iter().map(|r| differences(&base.extents, &r.extents)).collect(),
        None => Vec::new(),
    };
    Ok(Comparison { runs, differences })
}

#[cfg(test)]
mod tests {
    use super::*;

    const NAN: f64 = f64::NAN;

    fn centres(n: usize, from: f64, bin: f64) -> Vec<f64> {
        (0..n).map(|k| from + (k as f64 + 0.5) * bin).collect()
    }

    #[test]
    fn the_extent_runs_from_the_first_to_the_last_filled_bin_edge() {
        let x = centres(8, -0.3, 0.1);
        let z = [NAN, NAN, 0.09, 0.05, NAN, 0.03, NAN, NAN];
        let e = extent(&x, &z, 1.0, 2.5).unwrap();
        assert!((e.x_start - -0.1).abs() < 1e-12 && (e.x_end - 0.3).abs() < 1e-12, "{e:?}");
        assert!((e.length - 0.4).abs() < 1e-12);
        assert_eq!((e.top, e.bins, e.of), (0.05, 3, 8));
        assert!((e.x_top - 0.05).abs() < 1e-12);
        assert!(!e.clipped_upstream && !e.clipped_downstream);
    }

    #[test]
    fn a_deposit_at_the_range_ends_is_flagged_clipped_and_an_empty_one_has_no_extent() {
        let x = centres(4, 0.0, 0.01);
        let e = extent(&x, &[0.01, NAN, NAN, 0.0], 0.5, 1.0).unwrap();
        assert!(e.clipped_upstream && e.clipped_downstream);
        let upstream = extent(&centres(4, -0.04, 0.01), &[NAN, 0.01, 0.02, NAN], 0.5, 1.0).unwrap();
        assert!(upstream.top.is_nan(), "no depth upstream of the origin, where Z is not a thickness");
        assert_eq!(extent(&x, &[NAN; 4], 0.5, 1.0), None);
        assert_eq!(extent(&x[..1], &[0.01], 0.5, 1.0), None, "one bin has no spacing");
    }

    #[test]
    fn differences_pair_profiles_by_time_after_arrival() {
        let x = centres(10, 0.0, 0.1);
        let mut z = [NAN; 10];
        z[2..5].fill(0.04);
        let base = vec![extent(&x, &z, 0.5, 2.0).unwrap(), extent(&x, &z, 1.0, 2.5).unwrap()];
        z[5..8].fill(0.06);
        let other = vec![extent(&x, &z, 1.0, 2.2).unwrap(), extent(&x, &z, 3.0, 4.2).unwrap()];
        let d = differences(&base, &other);
        assert_eq!(d.len(), 1, "only t_a + 1 s is in both");
        assert_eq!(d[0].after_arrival, 1.0);
        assert!(d[0].d_start.abs() < 1e-12 && (d[0].d_end - 0.3).abs() < 1e-12);
        assert!((d[0].length_ratio - 2.0).abs() < 1e-12 && (d[0].d_top - 0.02).abs() < 1e-12);
    }
}
