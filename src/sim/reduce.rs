//! Deterministic reductions. Maxima are exact in any order; sums run in a
//! fixed sequential order so they never depend on the thread count.

use rayon::prelude::*;

use super::particles::Kind;

/// max over fluid particles of √(ax² + ay²); 0 if there are none.
pub fn fluid_max_norm(kind: &[Kind], ax: &[f64], ay: &[f64]) -> f64 {
    (0..kind.len())
        .into_par_iter()
        .with_min_len(4096)
        .filter(|&i| kind[i] == Kind::Fluid)
        .map(|i| (ax[i] * ax[i] + ay[i] * ay[i]).sqrt())
        .reduce(|| 0.0, f64::max)
}

/// Σ f(i) over fluid particles, in index order.
pub fn fluid_sum(kind: &[Kind], f: impl Fn(usize) -> f64) -> f64 {
    let mut s = 0.0;
    for (i, &k) in kind.iter().enumerate() {
        if k == Kind::Fluid {
            s += f(i);
        }
    }
    s
}
