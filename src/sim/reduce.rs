//! Deterministic reductions. Maxima are exact in any order; sums run in a
//! fixed sequential order so they never depend on the thread count.

use rayon::prelude::*;

use super::particles::Kind;

/// max over fluid particles of √(ax² + ay²); 0 if there are none.
pub fn fluid_max_norm(kind: &[Kind], ax: &[f64], ay: &[f64]) -> f64 {
    fluid_max_norm_by(kind, |i| (ax[i], ay[i]))
}

/// max over fluid particles i of √(a² + b²) for (a, b) = `f(i)`; 0 if there
/// are none. The largest square, then one root: √ is monotone and correctly
/// rounded, so that is the largest root bit for bit (a NaN is passed over
/// either way). Runs without a fluid particle (a deep bed) are passed over
/// whole, the rest is taken in lanes of independent maxima (one running
/// maximum is a chain of dependent selects).
pub fn fluid_max_norm_by(kind: &[Kind], f: impl Fn(usize) -> (f64, f64) + Sync) -> f64 {
    const CHUNK: usize = 512;
    const LANES: usize = 8;
    let largest = kind
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(c, kind)| {
            if crate::sim::rows::none_fluid(kind) {
                return 0.0;
            }
            let mut lanes = [0.0f64; LANES];
            for (b, block) in kind.chunks(LANES).enumerate() {
                for (k, &kind) in block.iter().enumerate() {
                    let (x, y) = f(c * CHUNK + b * LANES + k);
                    let s = if kind == Kind::Fluid { x * x + y * y } else { 0.0 };
                    // Not a NaN's lane: the comparison is false, the maximum stays.
                    lanes[k] = if s > lanes[k] { s } else { lanes[k] };
                }
            }
            lanes.into_iter().fold(0.0, f64::max)
        })
        .reduce(|| 0.0, f64::max);
    largest.sqrt()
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::testing::{lcg, unit};

    /// The largest square's root is the largest root, bit for bit: over
    /// more than one chunk, with non-fluid particles faster than every
    /// fluid one, NaN and infinite entries, and no fluid particle at all.
    #[test]
    fn the_largest_norm_is_the_root_of_the_largest_square() {
        let mut s = 5u64;
        let mut rnd = move || {
            s = lcg(s);
            unit(s) - 0.5
        };
        let n = 10_000;
        let kind: Vec<Kind> = (0..n).map(|i| if i % 3 == 0 { Kind::Static } else { Kind::Fluid }).collect();
        let mut ax: Vec<f64> = (0..n).map(|i| rnd() * if i % 3 == 0 { 1e6 } else { 7.0 }).collect();
        let mut ay: Vec<f64> = (0..n).map(|_| rnd() * 3.0).collect();
        let roots = |kind: &[Kind], ax: &[f64], ay: &[f64]| {
            (0..kind.len())
                .filter(|&i| kind[i] == Kind::Fluid)
                .map(|i| (ax[i] * ax[i] + ay[i] * ay[i]).sqrt())
                .fold(0.0, f64::max)
        };
        assert_eq!(fluid_max_norm(&kind, &ax, &ay).to_bits(), roots(&kind, &ax, &ay).to_bits());
        ax[5000] = f64::NAN;
        assert_eq!(fluid_max_norm(&kind, &ax, &ay).to_bits(), roots(&kind, &ax, &ay).to_bits());
        ay[7001] = f64::INFINITY;
        assert_eq!(fluid_max_norm(&kind, &ax, &ay), f64::INFINITY);
        let bed = vec![Kind::Static; n];
        assert_eq!(fluid_max_norm(&bed, &ax, &ay).to_bits(), 0f64.to_bits());
        assert_eq!(fluid_max_norm(&[], &[], &[]).to_bits(), 0f64.to_bits());
    }
}
