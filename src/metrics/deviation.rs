//! Error measures between a computed curve and a reference, and the two
//! summaries a convergence study needs: the observed order of a log–log fit
//! and the Pareto front of (cost, error).

use serde::Serialize;

/// Relative errors of a curve against reference samples.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Deviation {
    /// √(Σ (y − r)² / Σ r²) over the compared points.
    pub l2: f64,
    /// max |y − r| / max |r|: normalised by the reference's amplitude, so a
    /// reference that passes through 0 (a front at rest, c_t before arrival)
    /// does not make it infinite.
    pub max: f64,
    /// Reference points compared (inside the computed curve's range, both finite).
    pub points: usize,
}

/// Linear interpolation of (x ascending, y) at `at`; None outside [x₀, x_last]
/// or where a bracketing value is not finite.
pub fn interpolate(x: &[f64], y: &[f64], at: f64) -> Option<f64> {
    crate::reference::interp::linear(x, y, at).filter(|v| v.is_finite())
}

/// Compares the computed curve (x, y), interpolated linearly at the
/// reference's abscissae, with the reference (rx, ry). Reference points
/// outside the computed range or where either value is not finite are left
/// out; None when no point is left or the reference is all zero.
pub fn deviation(x: &[f64], y: &[f64], rx: &[f64], ry: &[f64]) -> Option<Deviation> {
    let (mut sq, mut sq_ref, mut worst, mut amp, mut points) = (0.0, 0.0, 0.0f64, 0.0f64, 0);
    for (&at, &r) in rx.iter().zip(ry) {
        let Some(v) = interpolate(x, y, at) else { continue };
        if !r.is_finite() {
            continue;
        }
        sq += (v - r) * (v - r);
        sq_ref += r * r;
        worst = worst.max((v - r).abs());
        amp = amp.max(r.abs());
        points += 1;
    }
    (points > 0 && amp > 0.0).then(|| Deviation { l2: (sq / sq_ref).sqrt(), max: worst / amp, points })
}

/// Least-squares slope of log(error) against log(h): the observed order p
/// of error ∝ hᵖ, with the prefactor. Needs two or more distinct positive h
/// with positive finite errors.
pub fn observed_order(h: &[f64], error: &[f64]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = h
        .iter()
        .zip(error)
        .filter(|(h, e)| **h > 0.0 && **e > 0.0 && h.is_finite() && e.is_finite())
        .map(|(h, e)| (h.ln(), e.ln()))
        .collect();
    let n = pts.len() as f64;
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if pts.len() < 2 || sxx <= 1e-24 {
        return None;
    }
    let slope = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / sxx;
    Some((slope, (my - slope * mx).exp()))
}

/// Indices of the Pareto-optimal points of (cost, error): no other point is
/// at least as cheap and at least as accurate and better in one. Sorted by
/// cost. Non-finite points are never on the front.
pub fn pareto_front(cost: &[f64], error: &[f64]) -> Vec<usize> {
    let mut idx: Vec<usize> =
        (0..cost.len().min(error.len())).filter(|&k| cost[k].is_finite() && error[k].is_finite()).collect();
    idx.sort_by(|&a, &b| cost[a].total_cmp(&cost[b]).then(error[a].total_cmp(&error[b])).then(a.cmp(&b)));
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for k in idx {
        if error[k] < best {
            best = error[k];
            front.push(k);
        }
    }
    front
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_known_offset_gives_known_errors() {
        // y = r + 0.1 on r = 1 … 2: L2 = 0.1 √n / √Σr², max = 0.1 / 2.
        let rx: Vec<f64> = (0..11).map(|k| k as f64 * 0.1).collect();
        let ry: Vec<f64> = rx.iter().map(|x| 1.0 + x).collect();
        let x: Vec<f64> = (0..101).map(|k| k as f64 * 0.01).collect();
        let y: Vec<f64> = x.iter().map(|x| 1.1 + x).collect();
        let d = deviation(&x, &y, &rx, &ry).unwrap();
        let norm: f64 = ry.iter().map(|r| r * r).sum::<f64>().sqrt();
        assert!((d.l2 - 0.1 * 11f64.sqrt() / norm).abs() < 1e-12, "{d:?}");
        assert!((d.max - 0.05).abs() < 1e-12);
        assert_eq!(d.points, 11);
    }

    #[test]
    fn interpolation_is_exact_for_lines_and_skips_outside_and_nan() {
        let x = [0.0, 1.0, 3.0];
        let y = [0.0, 2.0, 6.0];
        assert_eq!(interpolate(&x, &y, 2.0), Some(4.0));
        assert_eq!(interpolate(&x, &y, 0.0), Some(0.0));
        assert_eq!(interpolate(&x, &y, 3.0), Some(6.0));
        assert_eq!(interpolate(&x, &y, 3.5), None);
        assert_eq!(interpolate(&x, &[0.0, f64::NAN, 6.0], 0.5), None);
        // Reference points outside the computed range are not compared.
        let d = deviation(&x, &y, &[-1.0, 1.0, 2.0, 9.0], &[5.0, 2.0, 5.0, 5.0]).unwrap();
        assert_eq!(d.points, 2);
        assert!((d.max - 0.2).abs() < 1e-12);
        assert!(deviation(&x, &y, &[9.0], &[1.0]).is_none());
    }

    #[test]
    fn order_of_a_power_law_is_recovered() {
        let h = [0.04, 0.02, 0.01, 0.005];
        let e: Vec<f64> = h.iter().map(|h: &f64| 3.0 * h.powf(1.5)).collect();
        let (p, a) = observed_order(&h, &e).unwrap();
        assert!((p - 1.5).abs() < 1e-12 && (a - 3.0).abs() < 1e-9, "{p} {a}");
        assert!(observed_order(&[0.01, 0.01], &[0.1, 0.2]).is_none());
        assert!(observed_order(&[0.01], &[0.1]).is_none());
    }

    #[test]
    fn pareto_front_keeps_only_undominated_points() {
        let cost = [1.0, 2.0, 3.0, 4.0, 2.5, f64::NAN];
        let err = [0.5, 0.3, 0.35, 0.1, 0.3, 0.0];
        assert_eq!(pareto_front(&cost, &err), vec![0, 1, 3]);
    }
}
