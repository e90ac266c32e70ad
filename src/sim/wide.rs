//! Full blocks of [`LANES`] pairs in AVX registers, for the debris pair
//! loops (the variable viscosity and the strain rate) in builds for CPUs
//! with AVX2.
//!
//! [`pair_block`](super::kernel::pair_block) writes a block's offsets,
//! distances and weights into arrays, and the loops read them back lane by
//! lane, with a bounds check per load. Here a block stays in registers
//! from the partner loads to the terms, and only the terms are stored, for
//! the sums that add them in list order. The same IEEE operations in the
//! same order as the array path, so the same bits (tests:
//! `wide_blocks_are_the_array_path_bit_for_bit` and the stages' own).
//!
//! The water Laplacian and the CMPS gradient stay on the array path: their
//! blocks written this way took 27 % and 26 % fewer instructions
//! (callgrind), but the dam break ran 1.05–1.13× slower on the session's
//! Zen 1 machine in every paired run. Their loops do little besides the
//! square root and division, which bind them. The transfer's raw fluxes
//! written this way took 17 % fewer instructions in its first pass, and the
//! same time (0.98× and 1.03× in the stage bench, paired runs).

use std::arch::x86_64::*;

use super::kernel::{weight_lanes, LANES};
use super::particles::Kind;

/// Four lanes of a block: offsets r_j − r_i (m), weight w(r, r_e) (+0.0 at
/// and beyond r_e and for r² ≤ 0 or not a number) and 1/r² (1/m²), as
/// [`pair_block`](super::kernel::pair_block) gives them.
#[derive(Clone, Copy)]
struct Quad {
    dx: __m256d,
    dy: __m256d,
    w: __m256d,
    inv_r2: __m256d,
}

/// `v[j[k]]` in lane k.
///
/// # Safety
/// Every j[k] < v.len(): the callers check a block once ([`in_bounds`]),
/// where a bounds check per load was 2 of the 4 instructions of a lane's load.
#[inline(always)]
unsafe fn load(v: &[f64], j: [usize; 4]) -> __m256d {
    // SAFETY: the build enables AVX, and the caller keeps j inside v.
    unsafe {
        let at = |k: usize| *v.get_unchecked(j[k]);
        _mm256_set_pd(at(3), at(2), at(1), at(0))
    }
}

/// The block `js` (at most [`LANES`] partners of particle `i`) as a full
/// one, its missing lanes filled with i itself: a partner at r = 0, whose
/// weight is +0.0, so its terms are +0.0 and leave the sums' bits
/// unchanged (a sum that starts at +0.0 is never −0.0). The short lists'
/// last blocks, a third of their entries, take the registers' path too.
#[inline(always)]
pub fn padded(js: &[u32], i: usize) -> [u32; LANES] {
    let mut full = [i as u32; LANES];
    full[..js.len()].copy_from_slice(js);
    full
}

/// Whether every index of the block is below `n`: one packed compare.
#[inline(always)]
pub fn in_bounds(js: &[u32; LANES], n: usize) -> bool {
    let Ok(last) = u32::try_from(n.wrapping_sub(1)) else {
        // n = 0 (nothing is in bounds) or n > 2^32 (everything a u32 can name is).
        return n != 0;
    };
    // SAFETY: the build enables AVX2 (this module exists only then), and
    // the load reads the block's 8 u32, 32 bytes.
    unsafe {
        let j = _mm256_loadu_si256(js.as_ptr().cast());
        let last = _mm256_set1_epi32(last as i32);
        // max(j, last) == last in every lane, unsigned.
        _mm256_movemask_epi8(_mm256_cmpeq_epi32(_mm256_max_epu32(j, last), last)) == -1
    }
}

/// Lanes 0–3 of a block's indices.
#[inline(always)]
fn quarter(js: &[u32; LANES], q: usize) -> [usize; 4] {
    [js[4 * q] as usize, js[4 * q + 1] as usize, js[4 * q + 2] as usize, js[4 * q + 3] as usize]
}

/// The offsets and weights of four partners `j` of the particle at (xi, yi),
/// or `None` where an x offset is a quarter `period` or more (or not a
/// number): there [`min_image`](super::kernel::min_image) may take another
/// image, and the caller takes the array path. Inside a quarter period (and
/// without a period) the offset is dx + 0.0 (dx), as `min_image` gives it.
///
/// # Safety
/// Every j[k] is below the lengths of x and y.
#[inline(always)]
unsafe fn quad(xi: f64, yi: f64, j: [usize; 4], x: &[f64], y: &[f64], re: f64, period: f64) -> Option<Quad> {
    // SAFETY: the build enables AVX, and the caller keeps j inside x and y.
    unsafe {
        let zero = _mm256_setzero_pd();
        let mut dx = _mm256_sub_pd(load(x, j), _mm256_set1_pd(xi));
        if period > 0.0 {
            let abs = _mm256_andnot_pd(_mm256_set1_pd(-0.0), dx);
            let near = _mm256_cmp_pd::<_CMP_LT_OQ>(abs, _mm256_set1_pd(0.25 * period));
            if _mm256_movemask_pd(near) != 0b1111 {
                return None;
            }
            dx = _mm256_add_pd(dx, zero);
        }
        let dy = _mm256_sub_pd(load(y, j), _mm256_set1_pd(yi));
        let (w, inv_r2) = weight_lanes(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), re);
        Some(Quad { dx, dy, w, inv_r2 })
    }
}

/// All ones in the lanes whose partner is fluid.
///
/// # Safety
/// Every j[k] < kind.len().
#[inline(always)]
unsafe fn fluid(kind: &[Kind], j: [usize; 4]) -> __m256d {
    // SAFETY: the build enables AVX, and the caller keeps j inside kind.
    unsafe {
        let m = |k: usize| -i64::from(*kind.get_unchecked(j[k]) == Kind::Fluid);
        _mm256_castsi256_pd(_mm256_set_epi64x(m(3), m(2), m(1), m(0)))
    }
}

/// Bit k set where lane k of `m` is set, for lanes 0–3.
#[inline(always)]
fn bits(m: __m256d) -> i32 {
    // SAFETY: the build enables AVX (this module exists only then).
    unsafe { _mm256_movemask_pd(m) }
}

/// The two halves of a block as its eight lanes, in order.
#[inline(always)]
fn lanes(lo: __m256d, hi: __m256d) -> [f64; LANES] {
    let mut out = [0.0; LANES];
    // SAFETY: the build enables AVX, and each store writes 4 of the 8 lanes.
    unsafe {
        _mm256_storeu_pd(out.as_mut_ptr(), lo);
        _mm256_storeu_pd(out.as_mut_ptr().add(4), hi);
    }
    out
}

/// The harmonic-mean pair viscosity terms η_ij (u_j − u_i) w of the fluid
/// partners of a full block, +0.0 elsewhere (and where w is 0), with the
/// lanes whose partner is not fluid, for the ghost terms the caller writes
/// over them. η_ij = 2η_i η_j / (η_i + η_j) as
/// [`harmonic_means`](super::kernel::harmonic_means) computes it. `None`
/// where [`quad`] is, or where an index is out of bounds (the caller's
/// array path then panics as it should).
#[inline(always)]
pub fn variable_viscosity_terms(
    (xi, yi, ui, vi, ei): (f64, f64, f64, f64, f64),
    js: &[u32; LANES],
    kind: &[Kind],
    [x, y, u, v, eta]: [&[f64]; 5],
    re: f64,
    period: f64,
) -> Option<Terms> {
    if !in_bounds(js, kind.len().min(x.len()).min(y.len()).min(u.len()).min(v.len()).min(eta.len())) {
        return None;
    }
    let (me, fields) = ((xi, yi, ui, vi, ei), [x, y, u, v, eta]);
    // SAFETY: every index of the block is inside every slice.
    let (lo, hi) = unsafe {
        let lo = viscosity_quad(me, quarter(js, 0), kind, fields, re, period)?;
        (lo, viscosity_quad(me, quarter(js, 1), kind, fields, re, period)?)
    };
    Some(Terms { x: lanes(lo.0, hi.0), y: lanes(lo.1, hi.1), w: lanes(lo.2, hi.2), fixed: !(lo.3 | hi.3 << 4) & 0xff })
}

/// [`variable_viscosity_terms`] of four lanes, with the weights and the
/// fluid lanes' bits.
///
/// # Safety
/// Every j[k] is below the lengths of `kind` and all five slices.
#[inline(always)]
unsafe fn viscosity_quad(
    (xi, yi, ui, vi, ei): (f64, f64, f64, f64, f64),
    j: [usize; 4],
    kind: &[Kind],
    [x, y, u, v, eta]: [&[f64]; 5],
    re: f64,
    period: f64,
) -> Option<(__m256d, __m256d, __m256d, i32)> {
    // SAFETY: the build enables AVX, and the caller keeps j inside every slice.
    unsafe {
        let b = quad(xi, yi, j, x, y, re, period)?;
        let ej = load(eta, j);
        let eij = _mm256_div_pd(_mm256_mul_pd(_mm256_set1_pd(2.0 * ei), ej), _mm256_add_pd(_mm256_set1_pd(ei), ej));
        let du = _mm256_sub_pd(load(u, j), _mm256_set1_pd(ui));
        let dv = _mm256_sub_pd(load(v, j), _mm256_set1_pd(vi));
        let fluid = fluid(kind, j);
        // `w != 0.0`: unordered or unequal, as Rust's `!=`.
        let counts = _mm256_and_pd(fluid, _mm256_cmp_pd::<_CMP_NEQ_UQ>(b.w, _mm256_setzero_pd()));
        let tx = _mm256_and_pd(counts, _mm256_mul_pd(_mm256_mul_pd(eij, du), b.w));
        let ty = _mm256_and_pd(counts, _mm256_mul_pd(_mm256_mul_pd(eij, dv), b.w));
        Some((tx, ty, b.w, bits(fluid)))
    }
}

/// The velocity-gradient terms (du dx, du dy, dv dx, dv dy) w/r² of a full
/// block of fluid partners, +0.0 where w is 0; `None` where a partner is
/// not fluid (the caller's array path adds its ghost velocity) or as for
/// [`variable_viscosity_terms`].
#[inline(always)]
pub fn strain_terms(
    (xi, yi, ui, vi): (f64, f64, f64, f64),
    js: &[u32; LANES],
    kind: &[Kind],
    [x, y, u, v]: [&[f64]; 4],
    re: f64,
    period: f64,
) -> Option<[[f64; LANES]; 4]> {
    if !in_bounds(js, kind.len().min(x.len()).min(y.len()).min(u.len()).min(v.len())) {
        return None;
    }
    let (me, fields) = ((xi, yi, ui, vi), [x, y, u, v]);
    // SAFETY: every index of the block is inside every slice.
    let (lo, hi) = unsafe {
        if bits(fluid(kind, quarter(js, 0))) & bits(fluid(kind, quarter(js, 1))) != 0b1111 {
            return None;
        }
        let lo = strain_quad(me, quarter(js, 0), fields, re, period)?;
        (lo, strain_quad(me, quarter(js, 1), fields, re, period)?)
    };
    Some([0, 1, 2, 3].map(|c| lanes(lo[c], hi[c])))
}

/// [`strain_terms`] of four fluid lanes.
///
/// # Safety
/// Every j[k] is below the lengths of all four slices.
#[inline(always)]
unsafe fn strain_quad(
    (xi, yi, ui, vi): (f64, f64, f64, f64),
    j: [usize; 4],
    [x, y, u, v]: [&[f64]; 4],
    re: f64,
    period: f64,
) -> Option<[__m256d; 4]> {
    // SAFETY: the build enables AVX, and the caller keeps j inside every slice.
    unsafe {
        let b = quad(xi, yi, j, x, y, re, period)?;
        let du = _mm256_sub_pd(load(u, j), _mm256_set1_pd(ui));
        let dv = _mm256_sub_pd(load(v, j), _mm256_set1_pd(vi));
        // +0.0 where w is 0, as the array path's skipped lane.
        let counts = _mm256_cmp_pd::<_CMP_NEQ_UQ>(b.w, _mm256_setzero_pd());
        let f = _mm256_mul_pd(b.w, b.inv_r2);
        let term = |d: __m256d, e: __m256d| _mm256_and_pd(counts, _mm256_mul_pd(_mm256_mul_pd(d, e), f));
        Some([term(du, b.dx), term(du, b.dy), term(dv, b.dx), term(dv, b.dy)])
    }
}

/// A block's terms from [`variable_viscosity_terms`].
pub struct Terms {
    pub x: [f64; LANES],
    pub y: [f64; LANES],
    /// The weights, for the ghost terms.
    pub w: [f64; LANES],
    /// Bit k set where partner k is not fluid.
    pub fixed: i32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::kernel::{harmonic_means, lane_mask, masked, pair_block};
    use crate::sim::testing::uniform;

    /// Partners of particle 0 at r² on either side of r_e² and of 0 to the
    /// bit, coincident, not a number, and at random; fluid or not.
    fn cloud(re: f64, seed: u64) -> (Vec<Kind>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut rnd = uniform(seed);
        let (mut x, mut y) = (vec![0.3], vec![-0.2]);
        for d in [re, re.next_down(), re.next_up(), 0.0, 1e-300, 4.0 * re] {
            x.push(0.3 + d);
            y.push(-0.2);
        }
        x.push(f64::NAN);
        y.push(0.0);
        while x.len() < 8 * 60 + 1 {
            x.push(0.3 + (2.0 * rnd() - 1.0) * 1.2 * re);
            y.push(-0.2 + (2.0 * rnd() - 1.0) * 1.2 * re);
        }
        // Mostly fluid, so that some blocks are all fluid.
        let kind = (0..x.len())
            .map(|i| match rnd() {
                _ if i < 200 => Kind::Fluid,
                r if r < 0.97 => Kind::Fluid,
                r if r < 0.985 => Kind::Static,
                _ => Kind::Dummy,
            })
            .collect();
        let eta = (0..x.len()).map(|_| 1e-3 * 10f64.powf(4.0 * rnd())).collect();
        (kind, x, y, eta)
    }

    /// The wide blocks give the bits of the array path (`pair_block` and
    /// the stages' lane loops), with and without a period, and decline the
    /// blocks where an offset may wrap (a period of 4 r_e here) or is not a number.
    #[test]
    fn wide_blocks_are_the_array_path_bit_for_bit() {
        let re = 4e-3;
        for (seed, period) in [(1, 0.0), (2, 0.0), (3, 1.0), (4, 4.0 * re)] {
            let (kind, x, y, eta) = cloud(re, seed);
            let u: Vec<f64> = x.iter().map(|x| (x * 977.0).sin()).collect();
            let v: Vec<f64> = y.iter().map(|y| (y * 631.0).cos()).collect();
            let (xi, yi, ui, vi, ei) = (x[0], y[0], u[0], v[0], eta[0]);
            let js: Vec<u32> = (1..x.len() as u32).collect();
            let mut declined = 0;
            for block in js.chunks(LANES) {
                let block: &[u32; LANES] = block.try_into().expect("whole blocks");
                let b = pair_block(xi, yi, block, &x, &y, re, period);
                let var =
                    variable_viscosity_terms((xi, yi, ui, vi, ei), block, &kind, [&x, &y, &u, &v, &eta], re, period);
                let st = strain_terms((xi, yi, ui, vi), block, &kind, [&x, &y, &u, &v], re, period);
                let Some(t) = var else {
                    assert!(st.is_none(), "both decline the blocks that may wrap");
                    assert!(period > 0.0, "only a period makes a block decline");
                    declined += 1;
                    continue;
                };
                let all_fluid = block.iter().all(|&j| kind[j as usize] == Kind::Fluid);
                assert_eq!(st.is_some(), all_fluid, "strain terms for the blocks of fluid partners only");
                let ej = block.map(|j| eta[j as usize]);
                let eij = harmonic_means(ei, &ej);
                for (k, &j) in block.iter().enumerate() {
                    let j = j as usize;
                    let same = |a: f64, b: f64, what: &str| {
                        assert_eq!(
                            a.to_bits(),
                            b.to_bits(),
                            "{what}, period {period}, partner {j}: {a:e} against {b:e}"
                        )
                    };
                    let fluid = kind[j] == Kind::Fluid;
                    let counts = lane_mask(fluid) & lane_mask(b.w[k] != 0.0);
                    same(t.x[k], masked(eij[k] * (u[j] - ui) * b.w[k], counts), "viscosity x");
                    same(t.y[k], masked(eij[k] * (v[j] - vi) * b.w[k], counts), "viscosity y");
                    same(t.w[k], b.w[k], "weight");
                    assert_eq!(t.fixed & 1 << k != 0, !fluid, "fixed lane {k}");
                    if let Some(st) = &st {
                        let (du, dv, f) = (u[j] - ui, v[j] - vi, b.w[k] * b.inv_r2[k]);
                        let expected = if b.w[k] == 0.0 {
                            [0.0; 4]
                        } else {
                            [du * b.dx[k] * f, du * b.dy[k] * f, dv * b.dx[k] * f, dv * b.dy[k] * f]
                        };
                        for c in 0..4 {
                            same(st[c][k], expected[c], "strain term");
                        }
                    }
                }
            }
            // The block with the partner at x = NaN declines with any period.
            let expected = if period == 0.0 {
                0..1
            } else if period == 1.0 {
                1..2
            } else {
                2..usize::MAX
            };
            assert!(expected.contains(&declined), "{declined} blocks declined at period {period}");
        }
    }

    /// Padding lanes (the particle itself) give terms of +0.0 exactly, and
    /// the other lanes the terms they give in a full block.
    #[test]
    fn padding_lanes_add_positive_zero() {
        let re = 4e-3;
        let (kind, x, y, eta) = cloud(re, 5);
        let (u, v) = (vec![0.7; x.len()], vec![-0.2; x.len()]);
        // A fluid particle of the random part and the eight (fluid) partners after it.
        let i = 150;
        let me = (x[i], y[i], u[i], v[i]);
        let all: [u32; LANES] = std::array::from_fn(|k| 151 + k as u32);
        let (me_eta, fields): (_, [&[f64]; 5]) = ((me.0, me.1, me.2, me.3, eta[i]), [&x, &y, &u, &v, &eta]);
        let t_all = variable_viscosity_terms(me_eta, &all, &kind, fields, re, 0.0).expect("in bounds, no period");
        let st_all = strain_terms(me, &all, &kind, [&x, &y, &u, &v], re, 0.0);
        for len in 0..LANES {
            let block = padded(&all[..len], i);
            let t = variable_viscosity_terms(me_eta, &block, &kind, fields, re, 0.0).expect("in bounds");
            for k in 0..LANES {
                if k < len {
                    assert_eq!(
                        (t.x[k].to_bits(), t.y[k].to_bits()),
                        (t_all.x[k].to_bits(), t_all.y[k].to_bits()),
                        "lane {k}"
                    );
                } else {
                    let zero = 0f64.to_bits();
                    assert_eq!([t.x[k], t.y[k], t.w[k]].map(f64::to_bits), [zero; 3], "padding lane {k}");
                    assert_eq!(t.fixed & 1 << k, 0, "a padding lane is fluid");
                }
            }
            if let (Some(st), Some(all)) = (strain_terms(me, &block, &kind, [&x, &y, &u, &v], re, 0.0), &st_all) {
                for c in 0..4 {
                    for k in 0..LANES {
                        let expected = if k < len { all[c][k] } else { 0.0 };
                        assert_eq!(st[c][k].to_bits(), expected.to_bits(), "strain term {c}, lane {k}");
                    }
                }
            }
        }
    }

    /// The packed bounds test is `every j < n`, at the edges of u32 too.
    #[test]
    fn in_bounds_is_every_index_below_n() {
        let mut block = [3u32, 0, 7, 1, 2, 6, 5, 4];
        assert!(in_bounds(&block, 8));
        assert!(!in_bounds(&block, 7));
        assert!(!in_bounds(&block, 0));
        block[5] = u32::MAX;
        assert!(!in_bounds(&block, u32::MAX as usize));
        assert!(in_bounds(&block, u32::MAX as usize + 1));
        assert!(in_bounds(&block, usize::MAX));
    }
}
