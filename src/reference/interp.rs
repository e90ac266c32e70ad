//! Linear interpolation of a tabulated curve (x ascending): the one
//! definition the reference profiles, the validations and the metrics use.

/// y at `at`, linear between the bracketing samples (a sample's own value at
/// its abscissa); None outside [x₀, x_last] or with no samples.
pub fn linear(x: &[f64], y: &[f64], at: f64) -> Option<f64> {
    let n = x.len().min(y.len());
    if n == 0 || !(x[0]..=x[n - 1]).contains(&at) {
        return None;
    }
    let k = x[..n].partition_point(|&v| v < at);
    Some(if x[k] == at || k == 0 { y[k] } else { y[k - 1] + (y[k] - y[k - 1]) * (at - x[k - 1]) / (x[k] - x[k - 1]) })
}

/// As [`linear`], with the end values held beyond the ends (NaN with no samples).
pub fn linear_held(x: &[f64], y: &[f64], at: f64) -> f64 {
    let n = x.len().min(y.len());
    match n {
        0 => f64::NAN,
        _ if at < x[0] => y[0],
        _ if at > x[n - 1] => y[n - 1],
        _ => linear(x, y, at).unwrap_or(f64::NAN),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inside_between_samples_at_samples_and_outside() {
        let (x, y) = ([0.0, 1.0, 3.0], [0.0, 2.0, 6.0]);
        assert_eq!(linear(&x, &y, 2.0), Some(4.0));
        assert_eq!(linear(&x, &y, 0.0), Some(0.0));
        assert_eq!(linear(&x, &y, 1.0), Some(2.0));
        assert_eq!(linear(&x, &y, 3.0), Some(6.0));
        assert_eq!(linear(&x, &y, 3.5), None);
        assert_eq!(linear(&x, &y, -0.1), None);
        assert_eq!(linear(&[], &[], 0.0), None);
        assert_eq!(linear_held(&x, &y, -1.0), 0.0);
        assert_eq!(linear_held(&x, &y, 9.0), 6.0);
        assert_eq!(linear_held(&x, &y, 0.5), 1.0);
        assert!(linear_held(&[], &[], 0.0).is_nan());
        assert!(linear(&x, &[0.0, f64::NAN, 6.0], 0.5).unwrap().is_nan(), "a NaN sample gives NaN between");
    }
}
