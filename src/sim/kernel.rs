//! The MPS weight function and the reference constants of a perfect lattice
//! (MODEL.md §1.1–1.2, after Koshizuka & Oka 1996).
//!
//! Invariant: `weight` is zero at and beyond `re` and for r ≤ 0, positive and
//! strictly decreasing on (0, re).

/// MPS weight w(r) = re/r − 1 for 0 < r < re, else 0. `r` and `re` in metres.
#[inline(always)]
pub fn weight(r: f64, re: f64) -> f64 {
    if r > 0.0 && r < re {
        re / r - 1.0
    } else {
        0.0
    }
}

/// Number density and Laplacian constants of a 2D square lattice, all
/// computed around one central particle that is itself excluded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatticeConstants {
    /// Reference number density n0 (dimensionless).
    pub n0: f64,
    /// Laplacian constant λ = Σ w r² / Σ w, in m².
    pub lambda: f64,
    /// Σ w (Δy/r)², the vertical share of n0 (used by concentration transfer).
    pub n0_z: f64,
    /// Number of lattice neighbours strictly inside `re`.
    pub neighbours: usize,
}

/// Sums the weight over a square lattice of spacing `l0` (m) with influence
/// radius `re` (m). The loop bound m = ⌈re/l0⌉ + 1 covers every point with r < re.
pub fn lattice_constants(re: f64, l0: f64) -> LatticeConstants {
    let m = (re / l0).ceil() as i64 + 1;
    let (mut n0, mut wr2, mut n0_z, mut neighbours) = (0.0, 0.0, 0.0, 0usize);
    for i in -m..=m {
        for j in -m..=m {
            if i == 0 && j == 0 {
                continue;
            }
            let (dx, dy) = (i as f64 * l0, j as f64 * l0);
            let r = (dx * dx + dy * dy).sqrt();
            let w = weight(r, re);
            if w > 0.0 {
                n0 += w;
                wr2 += w * r * r;
                n0_z += w * (dy / r) * (dy / r);
                neighbours += 1;
            }
        }
    }
    LatticeConstants { n0, lambda: wr2 / n0, n0_z, neighbours }
}

/// Neighbours are processed in blocks of this many, so that the square roots
/// and divisions of a block run as SIMD instructions.
pub const LANES: usize = 8;

/// Runs `body` for every lane `k` of a block of neighbour indices `js` (at
/// most [`LANES`]), with `j` the neighbour's index as `usize`: a full block
/// as a loop of fixed length, which compiles to straight code with no test
/// per lane, and the last block of a list as it comes. A macro, not a
/// closure: bodies update their loop's sums and blocks in place, and a
/// closure that captured the block by `&mut` kept it in memory (the
/// dam-break step ran 1.7× slower with the gather written that way).
macro_rules! for_lanes {
    ($js:expr, |$k:ident, $j:ident| $body:block) => {{
        let js: &[u32] = $js;
        if let Ok(full) = <&[u32; $crate::sim::kernel::LANES]>::try_from(js) {
            for $k in 0..$crate::sim::kernel::LANES {
                let $j = full[$k] as usize;
                $body
            }
        } else {
            for ($k, &$j) in js.iter().enumerate() {
                let $j = $j as usize;
                $body
            }
        }
    }};
}
pub(crate) use for_lanes;

/// Offsets, squared distances and weights of up to [`LANES`] neighbours of
/// one particle. Entries at or beyond `re` (and padding) have weight exactly 0,
/// so adding their terms leaves a sum's bits unchanged.
///
/// Loops that do more per pair than add a weight write the block's terms
/// into arrays first and then add them to the sums in list order (+0.0 for
/// entries that do not count, which leaves a sum that starts at +0.0 bit for
/// bit unchanged): summed inline, the sums were kept on the stack and every
/// pair waited for a store and a load (the gradient, viscosity and strain
/// rate loops in the profile).
pub struct PairBlock {
    pub len: usize,
    pub dx: [f64; LANES],
    pub dy: [f64; LANES],
    pub r2: [f64; LANES],
    /// 1 / r² (1/m²).
    pub inv_r2: [f64; LANES],
    pub w: [f64; LANES],
}

/// The x offset of the nearest periodic image (`period` > 0, m), or `dx`
/// itself in a non-periodic domain (`period` = 0).
#[inline(always)]
pub fn min_image(dx: f64, period: f64) -> f64 {
    if period > 0.0 {
        // Well inside half a period (every neighbour pair): dx/period rounds
        // to ±0, so the formula gives dx − (±0) = dx + 0.0 exactly (−0.0
        // becomes +0.0 there too), without its division per pair.
        if dx.abs() < 0.25 * period {
            return dx + 0.0;
        }
        dx - period * round(dx / period)
    } else {
        dx
    }
}

/// All ones if `yes`, else 0: a lane mask for [`masked`].
#[inline(always)]
pub fn lane_mask(yes: bool) -> u64 {
    u64::from(yes).wrapping_neg()
}

/// `if mask != 0 { v } else { 0.0 }` bit for bit, for a [`lane_mask`], as a
/// bitwise and, for the pair loops' selects on data (a partner's kind, an
/// entry inside r_e): the variable viscosity measured faster with it; the
/// strain rate, the transfer and the gradient did not.
#[inline(always)]
pub fn masked(v: f64, mask: u64) -> f64 {
    f64::from_bits(v.to_bits() & mask)
}

/// `v.floor() as i64`, bit for bit (saturating, NaN → 0), without the
/// library call that `floor` compiles to on baseline x86-64 (no SSE4.1):
/// it sat in every strip and cell lookup of a step.
#[inline(always)]
pub fn floor_i64(v: f64) -> i64 {
    let t = v as i64;
    if (t as f64) > v {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// `q.round()` (half away from zero), bit for bit, without the library
/// call: the pair loops of periodic scenes round every offset.
#[inline(always)]
pub fn round(q: f64) -> f64 {
    // 2^52: beyond it every f64 is an integer; NaN and ±∞ go to the library.
    if !(q.abs() < 4503599627370496.0) {
        return q.round();
    }
    let t = q as i64 as f64; // toward zero, exact here
    let r = if (q - t).abs() >= 0.5 { t + q.signum() } else { t };
    // -0.3 rounds to -0.0, as f64::round does.
    r.copysign(q)
}

/// Fills a [`PairBlock`] for particle at (xi, yi) and neighbours `js`
/// (at most [`LANES`]); positions in m, `re` and `period` in m.
#[inline(always)]
pub fn pair_block(xi: f64, yi: f64, js: &[u32], x: &[f64], y: &[f64], re: f64, period: f64) -> PairBlock {
    let re2 = re * re;
    let mut b = PairBlock {
        len: js.len(),
        dx: [0.0; LANES],
        dy: [0.0; LANES],
        r2: [4.0 * re2; LANES],
        inv_r2: [0.0; LANES],
        w: [0.0; LANES],
    };
    // One length for both, so that the compiler may share their bounds checks.
    let y = &y[..x.len()];
    // The period is tested once per block, not per lane: an offset is
    // `min_image(dx, period)` either way, and that is dx without a period.
    if period > 0.0 {
        gather(&mut b, xi, yi, js, x, y, |dx| min_image(dx, period));
    } else {
        gather(&mut b, xi, yi, js, x, y, |dx| dx);
    }
    weights(&b.r2, re, &mut b.w, &mut b.inv_r2);
    b
}

/// The offsets and squared distances of a block.
#[inline(always)]
fn gather(b: &mut PairBlock, xi: f64, yi: f64, js: &[u32], x: &[f64], y: &[f64], image: impl Fn(f64) -> f64) {
    for_lanes!(js, |k, j| {
        let (dx, dy) = (image(x[j] - xi), y[j] - yi);
        (b.dx[k], b.dy[k], b.r2[k]) = (dx, dy, dx * dx + dy * dy);
    });
}

/// w = re/r − 1 inside (0, re) and 0 elsewhere, with 1/r² beside it, from r²:
/// one square root and one division per pair, as `re * (1/√r²) − 1`. Four
/// lanes per instruction where the CPU has AVX, else two (SSE2, every
/// x86-64): left to itself the compiler made every lane's square root and
/// division scalar (`sqrtsd`, `divsd` in the profile of the viscous loop),
/// and these two operations bind the pair loops. The same IEEE operations in
/// the same order either way, so the same bits (test:
/// `packed_weights_are_the_scalar_formula_bit_for_bit`).
#[inline(always)]
fn weights(r2: &[f64; LANES], re: f64, w: &mut [f64; LANES], inv_r2: &mut [f64; LANES]) {
    #[cfg(target_arch = "x86_64")]
    {
        #[cfg(target_feature = "avx")]
        weights_avx(r2, re, w, inv_r2);
        #[cfg(not(target_feature = "avx"))]
        weights_sse2(r2, re, w, inv_r2);
    }
    #[cfg(not(target_arch = "x86_64"))]
    weights_scalar(r2, re, w, inv_r2);
}

/// [`weights`] two lanes at a time (kept in AVX builds for its test).
#[cfg(target_arch = "x86_64")]
#[cfg_attr(target_feature = "avx", allow(dead_code))]
#[inline(always)]
fn weights_sse2(r2: &[f64; LANES], re: f64, w: &mut [f64; LANES], inv_r2: &mut [f64; LANES]) {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is part of the x86-64 baseline, and k + 1 < LANES
    // keeps both lanes of each store inside the arrays.
    unsafe {
        let (one, re_v, re2_v, zero) = (_mm_set1_pd(1.0), _mm_set1_pd(re), _mm_set1_pd(re * re), _mm_setzero_pd());
        for k in (0..LANES).step_by(2) {
            let r2_v = _mm_set_pd(r2[k + 1], r2[k]);
            let inv_r = _mm_div_pd(one, _mm_sqrt_pd(r2_v));
            let inside = _mm_and_pd(_mm_cmpgt_pd(r2_v, zero), _mm_cmplt_pd(r2_v, re2_v));
            // The mask gives +0.0 outside, as the scalar branch does.
            let w_v = _mm_and_pd(inside, _mm_sub_pd(_mm_mul_pd(re_v, inv_r), one));
            let inv_r2_v = _mm_mul_pd(inv_r, inv_r);
            _mm_storeu_pd(w.as_mut_ptr().add(k), w_v);
            _mm_storeu_pd(inv_r2.as_mut_ptr().add(k), inv_r2_v);
        }
    }
}

/// [`weights`] four lanes at a time, in a build for CPUs with AVX.
#[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
#[inline(always)]
fn weights_avx(r2: &[f64; LANES], re: f64, w: &mut [f64; LANES], inv_r2: &mut [f64; LANES]) {
    use std::arch::x86_64::*;
    // SAFETY: the build enables AVX (this function exists only then), and
    // k + 3 < LANES keeps the four lanes of each load and store inside the arrays.
    unsafe {
        for k in (0..LANES).step_by(4) {
            let (w_v, inv_r2_v) = weight_lanes(_mm256_loadu_pd(r2.as_ptr().add(k)), re);
            _mm256_storeu_pd(w.as_mut_ptr().add(k), w_v);
            _mm256_storeu_pd(inv_r2.as_mut_ptr().add(k), inv_r2_v);
        }
    }
}

/// w and 1/r² of four lanes of r², the formula of [`weights`] in AVX
/// registers (also `sim::wide`'s, which keeps a block in registers).
#[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
#[inline(always)]
pub(crate) fn weight_lanes(
    r2: std::arch::x86_64::__m256d,
    re: f64,
) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
    use std::arch::x86_64::*;
    // SAFETY: the build enables AVX (this function exists only then).
    unsafe {
        let (one, zero) = (_mm256_set1_pd(1.0), _mm256_setzero_pd());
        let inv_r = _mm256_div_pd(one, _mm256_sqrt_pd(r2));
        // Ordered, quiet compares: false for NaN, as SSE2's cmpgt/cmplt and the scalar tests.
        let inside = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GT_OQ>(r2, zero),
            _mm256_cmp_pd::<_CMP_LT_OQ>(r2, _mm256_set1_pd(re * re)),
        );
        let w = _mm256_and_pd(inside, _mm256_sub_pd(_mm256_mul_pd(_mm256_set1_pd(re), inv_r), one));
        (w, _mm256_mul_pd(inv_r, inv_r))
    }
}

/// The formula of [`weights`], one lane at a time.
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
#[inline(always)]
fn weights_scalar(r2: &[f64; LANES], re: f64, w: &mut [f64; LANES], inv_r2: &mut [f64; LANES]) {
    let re2 = re * re;
    for k in 0..LANES {
        let inv_r = 1.0 / r2[k].sqrt();
        let inside = r2[k] > 0.0 && r2[k] < re2;
        w[k] = if inside { re * inv_r - 1.0 } else { 0.0 };
        inv_r2[k] = inv_r * inv_r;
    }
}

/// The harmonic mean pair viscosity 2 a b_k / (a + b_k) of every lane, as
/// `2.0 * a * b / (a + b)`: four lanes per division where the CPU has AVX,
/// else two. The compiler kept this division scalar (`vdivsd`) in the
/// variable-viscosity loop, whatever the loop's shape. Same IEEE operations
/// in the same order as the scalar formula, so the same bits (test:
/// `packed_harmonic_means_are_the_scalar_formula_bit_for_bit`).
#[inline(always)]
pub fn harmonic_means(a: f64, b: &[f64; LANES]) -> [f64; LANES] {
    #[cfg(target_arch = "x86_64")]
    {
        #[cfg(target_feature = "avx")]
        return harmonic_means_avx(a, b);
        #[cfg(not(target_feature = "avx"))]
        return harmonic_means_sse2(a, b);
    }
    #[cfg(not(target_arch = "x86_64"))]
    harmonic_means_scalar(a, b)
}

/// [`harmonic_means`] two lanes at a time (kept in AVX builds for its test).
#[cfg(target_arch = "x86_64")]
#[cfg_attr(target_feature = "avx", allow(dead_code))]
#[inline(always)]
fn harmonic_means_sse2(a: f64, b: &[f64; LANES]) -> [f64; LANES] {
    use std::arch::x86_64::*;
    let mut out = [0.0; LANES];
    // SAFETY: SSE2 is part of the x86-64 baseline, and k + 1 < LANES keeps
    // both lanes of each load and store inside the arrays.
    unsafe {
        let (a_v, two_a) = (_mm_set1_pd(a), _mm_set1_pd(2.0 * a));
        for k in (0..LANES).step_by(2) {
            let b_v = _mm_loadu_pd(b.as_ptr().add(k));
            let m = _mm_div_pd(_mm_mul_pd(two_a, b_v), _mm_add_pd(a_v, b_v));
            _mm_storeu_pd(out.as_mut_ptr().add(k), m);
        }
    }
    out
}

/// [`harmonic_means`] four lanes at a time, in a build for CPUs with AVX.
#[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
#[inline(always)]
fn harmonic_means_avx(a: f64, b: &[f64; LANES]) -> [f64; LANES] {
    use std::arch::x86_64::*;
    let mut out = [0.0; LANES];
    // SAFETY: the build enables AVX (this function exists only then), and
    // k + 3 < LANES keeps the four lanes of each load and store inside the arrays.
    unsafe {
        let (a_v, two_a) = (_mm256_set1_pd(a), _mm256_set1_pd(2.0 * a));
        for k in (0..LANES).step_by(4) {
            let b_v = _mm256_loadu_pd(b.as_ptr().add(k));
            let m = _mm256_div_pd(_mm256_mul_pd(two_a, b_v), _mm256_add_pd(a_v, b_v));
            _mm256_storeu_pd(out.as_mut_ptr().add(k), m);
        }
    }
    out
}

/// The formula of [`harmonic_means`], one lane at a time.
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
#[inline(always)]
fn harmonic_means_scalar(a: f64, b: &[f64; LANES]) -> [f64; LANES] {
    b.map(|b| 2.0 * a * b / (a + b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::testing::{lcg, unit};

    #[test]
    fn floor_and_round_match_the_library_bit_for_bit() {
        let mut cases = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.49999999999999994,
            -0.49999999999999994,
            1e-300,
            -1e-300,
        ];
        cases.extend([
            4503599627370495.5,
            -4503599627370495.5,
            4503599627370496.0,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ]);
        cases.extend([
            f64::EPSILON,
            1.0 - f64::EPSILON,
            -1.0 + f64::EPSILON,
            i64::MAX as f64,
            i64::MIN as f64,
            -9.3e18,
        ]);
        let mut s = 12345u64;
        for _ in 0..100_000 {
            s = lcg(s);
            let u = unit(s);
            cases.push((u - 0.5) * 10f64.powi((s % 40) as i32 - 20));
            cases.push(((s >> 3) % 2001) as f64 * 0.5 - 500.0);
        }
        for v in cases {
            assert_eq!(floor_i64(v), v.floor() as i64, "floor of {v:e}");
            assert_eq!(round(v).to_bits(), v.round().to_bits(), "round of {v:e}");
        }
    }

    /// The shortcut for offsets inside a quarter period gives the bits of
    /// the rounding formula, signed zeros and the edges of the shortcut included.
    #[test]
    fn min_image_is_the_rounding_formula_bit_for_bit() {
        let formula = |dx: f64, p: f64| dx - p * round(dx / p);
        for p in [0.3f64, 1.0, 5.0, 7.123e-3] {
            let q = 0.25 * p;
            let mut cases = vec![0.0, -0.0, 1e-300, -1e-300, q, -q, 0.5 * p, -0.5 * p, 0.75 * p, 3.3 * p, -2.7 * p];
            cases.extend([q.next_down(), (-q).next_up(), q.next_up(), 1e-3 * p, -0.2 * p]);
            for k in 0..1000 {
                cases.push((k as f64 / 500.0 - 1.0) * 0.6 * p);
            }
            for dx in cases {
                assert_eq!(min_image(dx, p).to_bits(), formula(dx, p).to_bits(), "dx {dx:e}, period {p}");
            }
            assert!(min_image(f64::NAN, p).is_nan());
        }
        assert_eq!(min_image(-0.0, 0.0).to_bits(), (-0.0f64).to_bits(), "not periodic: dx itself");
    }

    #[test]
    fn packed_weights_are_the_scalar_formula_bit_for_bit() {
        let re: f64 = 3.1e-3;
        let re2 = re * re;
        let mut r2s = vec![0.0, -0.0, re2, re2.next_down(), re2.next_up(), 4.0 * re2, 1e-300, f64::MIN_POSITIVE / 4.0];
        r2s.extend([f64::INFINITY, f64::NAN, -1e-9, f64::MAX]);
        let mut s = 7u64;
        for _ in 0..10_000 {
            s = lcg(s);
            r2s.push(unit(s) * 1.5 * re2);
        }
        for block in r2s.chunks(LANES) {
            let mut r2 = [4.0 * re2; LANES];
            r2[..block.len()].copy_from_slice(block);
            let (mut w_ref, mut inv_ref) = ([2.0; LANES], [2.0; LANES]);
            weights_scalar(&r2, re, &mut w_ref, &mut inv_ref);
            // The build's path, and on x86-64 both packed paths it may take.
            type Path = fn(&[f64; LANES], f64, &mut [f64; LANES], &mut [f64; LANES]);
            let mut paths: Vec<Path> = vec![weights];
            #[cfg(target_arch = "x86_64")]
            paths.push(weights_sse2);
            #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
            paths.push(weights_avx);
            for path in paths {
                let (mut w, mut inv) = ([1.0; LANES], [1.0; LANES]);
                path(&r2, re, &mut w, &mut inv);
                for k in 0..LANES {
                    assert_eq!(w[k].to_bits(), w_ref[k].to_bits(), "w at r² = {:e}", r2[k]);
                    assert!(inv[k].to_bits() == inv_ref[k].to_bits() || inv[k].is_nan() && inv_ref[k].is_nan());
                }
            }
        }
    }

    #[test]
    fn masked_lanes_are_the_select_bit_for_bit() {
        for v in [1.5, -2.25e-300, 0.0, -0.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MIN_POSITIVE / 4.0] {
            for yes in [true, false] {
                let select = if yes { v } else { 0.0 };
                assert_eq!(masked(v, lane_mask(yes)).to_bits(), select.to_bits(), "{v:e} {yes}");
            }
        }
    }

    #[test]
    fn packed_harmonic_means_are_the_scalar_formula_bit_for_bit() {
        let mut values = vec![1e-3, 1.0, 0.5, 1e300, f64::MAX, f64::MIN_POSITIVE, 1e-310, 0.0, -0.0, f64::INFINITY];
        values.push(f64::NAN);
        let mut s = 11u64;
        for _ in 0..10_000 {
            s = lcg(s);
            values.push(unit(s) * 10f64.powi((s % 12) as i32 - 6));
        }
        for (n, block) in values.chunks(LANES).enumerate() {
            let mut b = [1.0; LANES];
            b[..block.len()].copy_from_slice(block);
            for a in [values[n % values.len()], 1e-3, 0.7] {
                let want = harmonic_means_scalar(a, &b);
                type Path = fn(f64, &[f64; LANES]) -> [f64; LANES];
                let mut paths: Vec<Path> = vec![harmonic_means];
                #[cfg(target_arch = "x86_64")]
                paths.push(harmonic_means_sse2);
                #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
                paths.push(harmonic_means_avx);
                for path in paths {
                    let got = path(a, &b);
                    for k in 0..LANES {
                        let same = got[k].to_bits() == want[k].to_bits() || got[k].is_nan() && want[k].is_nan();
                        assert!(same, "2·{a:e}·{:e}/({a:e} + {:e}): {:e} against {:e}", b[k], b[k], got[k], want[k]);
                    }
                }
            }
        }
        // A scalar formula in its own words, so the test cannot pass on a shared mistake.
        assert_eq!(harmonic_means_scalar(1.0, &[3.0; LANES])[0], 1.5);
    }

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn weight_vanishes_outside_support_and_decreases_inside() {
        let re = 2.1;
        assert_eq!(weight(0.0, re), 0.0);
        assert_eq!(weight(re, re), 0.0);
        assert_eq!(weight(3.0, re), 0.0);
        assert_eq!(weight(-1.0, re), 0.0);
        let mut last = f64::INFINITY;
        for k in 1..200 {
            let w = weight(k as f64 * re / 200.0, re);
            assert!(w > 0.0 && w < last);
            last = w;
        }
    }

    #[test]
    fn lattice_constants_match_model_table() {
        // MODEL.md §1.2 table; the spacing must not matter once λ is scaled by l0².
        for l0 in [1.0, 0.0025, 0.00365] {
            for (re, n0, lam, count, n0_z) in [
                (2.1, 6.539697, 1.388351, 12, 3.269848),
                (3.1, 18.976417, 2.448472, 28, 9.488208),
                (4.0, 35.609223, 3.707100, 44, 17.804611),
            ] {
                let c = lattice_constants(re * l0, l0);
                assert!(rel(c.n0, n0) < 1e-6, "n0 {} vs {}", c.n0, n0);
                assert!(rel(c.lambda / (l0 * l0), lam) < 1e-6, "λ {}", c.lambda);
                assert!(rel(c.n0_z, n0_z) < 1e-6);
                assert_eq!(c.neighbours, count);
            }
        }
    }
}
