//! Concentration transfer (MODEL.md §6.2–6.3, seed Fig. 1 and eq. S6): each
//! pair of participating particles within r_e^n exchanges sediment so that
//! the bed-normal gradient relaxes toward the local equilibrium gradient
//! gc_e over the relaxation time T = K Δt.
//!
//! For a pair (i, j): Δn = r_ij · n̂ (n̂ the bed normal of ½(θ_i + θ_j)),
//! D_ij = (c_j − c_i) − ½(gc_e,i + gc_e,j) Δn, W_ij = w (Δn/r)², and the
//! concentration i gains from j is F_ij = W_ij D_ij / (K n0_z). Every term is
//! evaluated so that F_ji = −F_ij bit for bit; the FCT-type limiter scales a
//! pair by a factor both ends agree on, so antisymmetry (and conservation of
//! sediment volume to round-off) survives, and 0 ≤ c ≤ c* after the update.

use rayon::prelude::*;

use super::viscosity::Cloud;
use super::MIN_LEN;
use crate::sim::egashira::{GceMemo, Shared};
use crate::sim::kernel::{pair_block, LANES};
use crate::sim::neighbors::Skipped;
use crate::sim::rows::{par_rows, skipped_by};

/// Per-step inputs besides the geometry.
#[derive(Clone, Copy, Debug)]
pub struct TransferInput<'a> {
    /// Particles that exchange sediment (mobile and static fluid particles).
    pub member: &'a [bool],
    /// Static particles: static–static pairs do not exchange (a packed bed
    /// has no flowing layer's gradient).
    pub fixed: &'a [bool],
    pub c: &'a [f64],
    /// Local equilibrium gradient gc_e (1/m) per particle.
    pub gce: &'a [f64],
    /// Bed normal (sin θ, cos θ) per particle, θ the local bed angle.
    pub normal: &'a [[f64; 2]],
    /// Members that exchange nothing this step and are not visited (the
    /// active set's deep particles: no mobile particle within r_e, and
    /// static–static pairs do not exchange, so all their fluxes are 0).
    pub skip: Option<&'a [bool]>,
    /// Relaxation factor K = T/Δt (≥ 2).
    pub k: f64,
    /// Σ w (Δn/r)² of the lattice with r_e^n (MODEL.md §1.2).
    pub n0_z: f64,
    /// Packed-bed concentration c*.
    pub c_star: f64,
    /// Influence radius r_e^n (m).
    pub re: f64,
}

/// The raw flux F_ij of one pair from its block lane: offsets (dx, dy) = r_j − r_i,
/// weight w and 1/r²; `scale` = 1/(K n0_z). Meaningful inside r_e (w ≠ 0);
/// elsewhere a value the caller discards (F_ij is 0 there).
#[inline(always)]
fn raw_flux(t: &TransferInput, i: usize, j: usize, (dx, dy, w, inv_r2): (f64, f64, f64, f64), scale: f64) -> f64 {
    // The normal of ½(θ_i + θ_j): n_i itself when the angles agree, else the
    // normalised sum. Symmetric in (i, j) (the sum commutes exactly), and
    // negating (dx, dy) negates Δn exactly.
    let (ni, nj) = (t.normal[i], t.normal[j]);
    let n = if ni == nj {
        ni
    } else {
        let (sx, sy) = (ni[0] + nj[0], ni[1] + nj[1]);
        let len = (sx * sx + sy * sy).sqrt();
        [sx / len, sy / len]
    };
    let dn = dx * n[0] + dy * n[1];
    let g = 0.5 * (t.gce[i] + t.gce[j]);
    let d = (t.c[j] - t.c[i]) - g * dn;
    // w (Δn/r)² D / (K n0_z), each factor even or odd in (i ↔ j) exactly.
    w * (dn * dn * inv_r2) * d * scale
}

/// F_ij for one pair from positions (tests).
#[cfg(test)]
fn pair_flux(cloud: &Cloud, t: &TransferInput, i: usize, j: usize) -> f64 {
    let b = pair_block(cloud.x[i], cloud.y[i], &[j as u32], cloud.x, cloud.y, t.re, cloud.period);
    let f = raw_flux(t, i, j, (b.dx[0], b.dy[0], b.w[0], b.inv_r2[0]), 1.0 / (t.k * t.n0_z));
    if b.w[0] != 0.0 {
        f
    } else {
        0.0
    }
}

fn pair_active(t: &TransferInput, i: usize, j: usize) -> bool {
    t.member[j] && !(t.fixed[i] && t.fixed[j])
}

/// The equilibrium concentration gradient g c_e,i of every exchanging
/// particle (MODEL.md §5.2; 0 for others), from its c, P_e (Pa) and bed
/// angle θ (rad); `g` is |gravity| (m/s²), `l0` (m). Skipped particles (the
/// active set's deep ones) are read by no pair that exchanges. `known`: per
/// particle, α and (1 − c)^(1/3) where the viscosity computed them (used
/// where their c matches).
#[expect(clippy::too_many_arguments, reason = "plain slices in, one slice out, like every stage")]
pub fn equilibrium_gradients(
    m: &crate::sim::egashira::Mixture,
    member: &[bool],
    known: &[Shared],
    c: &[f64],
    pe: &[f64],
    theta: &[f64],
    g: f64,
    l0: f64,
    skip: Option<&[bool]>,
    out: &mut [f64],
) {
    // One memo per task: neighbouring particles share θ, and the bed's c*.
    // Runs of skipped particles are passed over whole (a deep bed's), not
    // one call each.
    out.par_chunks_mut(MIN_LEN).enumerate().for_each_init(GceMemo::default, |memo, (k, chunk)| {
        let first = k * MIN_LEN;
        if skipped_by(skip)(first..first + chunk.len()) {
            return;
        }
        for (i, gce) in (first..).zip(chunk) {
            if skip.is_some_and(|s| s[i]) {
                continue;
            }
            *gce = if member[i] { m.gce_memo(memo, &known[i], c[i], pe[i], theta[i], g, l0) } else { 0.0 };
        }
    });
}

/// The transfer's scratch, kept between steps: per short-list entry the raw
/// pair flux, per particle the limiter factors (R⁺, R⁻).
#[derive(Debug, Default)]
pub struct TransferScratch {
    flux: Vec<f64>,
    factors: Vec<(f64, f64)>,
}

/// Writes the updated concentrations into `out` (non-members keep theirs).
///
/// Every pair is evaluated from both ends. Evaluating each pair once, at its
/// lower index, and reading it back negated at the other (through a per-entry
/// index of the reverse entry, kept per lists version) keeps the bits, but
/// when tried it was no faster: the stage bench's transfer 0.98× the time,
/// its transfer with a bed 1.13× (Zen 1, 2026-12-24). The pass that reads the
/// reverses back and the second flux array cost what the halved fluxes saved,
/// and a STATIC row's blocks with no mobile partner are skipped anyway.
pub fn transfer(cloud: Cloud, t: &TransferInput, scratch: &mut TransferScratch, out: &mut [f64]) {
    let n = t.c.len();
    let lists = cloud.lists;
    let TransferScratch { flux, factors } = scratch;
    flux.resize(lists.short_offset(n), 0.0);
    factors.resize(n, (1.0, 1.0));
    let scale = 1.0 / (t.k * t.n0_z);
    // Pass 1: the raw pair fluxes (kept for pass 2), then gains and losses →
    // limiter factors R⁺ (room to c*) and R⁻ (what there is to give). In
    // blocks of particles, each with its own stretch of `flux`.
    let limits = |i: usize, row: &mut [f64], factor: &mut (f64, f64)| {
        // A skipped particle has no flux, so no limit; nobody reads its row.
        if !t.member[i] || t.skip.is_some_and(|s| s[i]) {
            *factor = (1.0, 1.0);
            return;
        }
        let (mut gain, mut loss) = (0.0, 0.0);
        let (xi, yi, fixed_i) = (cloud.x[i], cloud.y[i], t.fixed[i]);
        for (slots, js) in row.chunks_mut(LANES).zip(lists.short(i).chunks(LANES)) {
            // A STATIC particle exchanges only with mobile members: a block with
            // none has only zero fluxes, which leave both sums' bits unchanged
            // (whole blocks of bed partners, in the rows below the bed's face).
            if fixed_i && !js.iter().any(|&j| t.member[j as usize] && !t.fixed[j as usize]) {
                slots.fill(0.0);
                continue;
            }
            let b = pair_block(xi, yi, js, cloud.x, cloud.y, t.re, cloud.period);
            for (k, (slot, &j)) in slots.iter_mut().zip(js).enumerate() {
                let j = j as usize;
                // A select, not a branch: which pairs are inside r_e is data (a
                // third of a short list is not), and a branch on it mispredicts.
                let f = raw_flux(t, i, j, (b.dx[k], b.dy[k], b.w[k], b.inv_r2[k]), scale);
                let f = if pair_active(t, i, j) & (b.w[k] != 0.0) { f } else { 0.0 };
                *slot = f;
                // Selects, not branches: the sign of a flux is data, so a branch
                // mispredicts. Adding +0.0 leaves both sums' bits unchanged (they
                // start at +0.0 and are never −0.0).
                gain += if f > 0.0 { f } else { 0.0 };
                loss -= if f > 0.0 { 0.0 } else { f };
            }
        }
        let up = if gain > 0.0 { ((t.c_star - t.c[i]) / gain).clamp(0.0, 1.0) } else { 1.0 };
        let down = if loss > 0.0 { (t.c[i] / loss).clamp(0.0, 1.0) } else { 1.0 };
        *factor = (up, down);
    };
    // A skipped particle's factors are (1, 1), as `limits` writes them;
    // stored only where they are not already (a read is cheaper).
    let ones = |f: &mut [(f64, f64)]| {
        let one = 1f64.to_bits();
        if f.iter().fold(0, |d, (a, b)| d | (a.to_bits() ^ one) | (b.to_bits() ^ one)) != 0 {
            f.fill((1.0, 1.0));
        }
    };
    let skipped = Skipped { mask: t.skip, fill: ones };
    lists.par_short_rows(flux, factors, MIN_LEN, skipped, limits);
    let factors = &*factors;
    // Pass 2: limited fluxes, each pair scaled by the factor both ends agree on.
    let flux = &*flux;
    // A skipped particle's fluxes are all zero: a member's sum stays +0.0,
    // and c + 0.0 is what the full loop gives (it also turns −0.0 into
    // +0.0); a non-member keeps its c. Runs of them are filled so, without a
    // call per particle (most of a deep bed's cost in this pass).
    let fill = |(out, (c, member)): (&mut [f64], (&[f64], &[bool]))| {
        for ((o, &c), &m) in out.iter_mut().zip(c).zip(member) {
            *o = if m { c + 0.0 } else { c };
        }
    };
    par_rows((out, (t.c, t.member)), MIN_LEN, skipped_by(t.skip), fill, |i, (o, (&c, &m))| {
        *o = c;
        if !m {
            return;
        }
        let mut sum = 0.0;
        if !t.skip.is_some_and(|s| s[i]) {
            let row = &flux[lists.short_offset(i)..lists.short_offset(i + 1)];
            for (&f, &j) in row.iter().zip(lists.short(i)) {
                // Selects again (the sign is data); a zero flux adds +0.0, which
                // leaves the sum's bits unchanged, and reads no factor into it.
                let (fi, fj) = (factors[i], factors[j as usize]);
                let limit = if f > 0.0 { fi.0.min(fj.1) } else { fi.1.min(fj.0) };
                sum += if f != 0.0 { f * limit } else { 0.0 };
            }
        }
        *o = c + sum;
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::kernel::lattice_constants;
    use crate::sim::neighbors::{NeighborLists, SearchMethod};
    use crate::sim::particles::Kind;
    use crate::sim::testing::{lcg, unit};

    const L0: f64 = 0.01;

    struct Column {
        kind: Vec<Kind>,
        x: Vec<f64>,
        y: Vec<f64>,
        lists: NeighborLists,
    }

    /// A block `cols` wide and `rows` high of fluid particles, periodic in
    /// nothing (edges are free).
    fn block(cols: usize, rows: usize, jitter: f64) -> Column {
        let mut s = 3u64;
        let mut rnd = move || {
            s = lcg(s);
            unit(s) - 0.5
        };
        let (mut kind, mut x, mut y) = (vec![], vec![], vec![]);
        for r in 0..rows {
            for c in 0..cols {
                kind.push(Kind::Fluid);
                x.push((c as f64 + 0.5) * L0 + jitter * L0 * rnd());
                y.push((r as f64 + 0.5) * L0 + jitter * L0 * rnd());
            }
        }
        let mut lists = NeighborLists::new(4.0 * L0, 2.1 * L0, 0.4 * L0);
        lists.build(SearchMethod::Cells, &kind, &x, &y);
        Column { kind, x, y, lists }
    }

    fn input<'a>(
        member: &'a [bool],
        fixed: &'a [bool],
        c: &'a [f64],
        gce: &'a [f64],
        normal: &'a [[f64; 2]],
        k: f64,
    ) -> TransferInput<'a> {
        TransferInput {
            member,
            fixed,
            c,
            gce,
            normal,
            skip: None,
            k,
            n0_z: lattice_constants(2.1 * L0, L0).n0_z,
            c_star: 0.6,
            re: 2.1 * L0,
        }
    }

    #[test]
    fn sediment_is_conserved_and_bounded_over_ten_thousand_steps() {
        let col = block(12, 10, 0.3);
        let n = col.x.len();
        let mut s = 17u64;
        let mut c: Vec<f64> = (0..n)
            .map(|_| {
                s = lcg(s);
                0.6 * (unit(s))
            })
            .collect();
        let member = vec![true; n];
        let fixed: Vec<bool> = (0..n).map(|i| col.y[i] < 1.2 * L0).collect(); // bottom row static
        let theta = vec![[15f64.to_radians().sin(), 15f64.to_radians().cos()]; n];
        let gce = vec![-20.0; n]; // 1/m: steep, so the limiter works hard
        let total0: f64 = c.iter().sum();
        let cloud = Cloud { kind: &col.kind, x: &col.x, y: &col.y, lists: &col.lists, period: 0.0 };
        let mut next = vec![0.0; n];
        for _ in 0..10_000 {
            transfer(cloud, &input(&member, &fixed, &c, &gce, &theta, 2.0), &mut TransferScratch::default(), &mut next);
            std::mem::swap(&mut c, &mut next);
            assert!(c.iter().all(|&v| (-1e-15..=0.6 + 1e-15).contains(&v)), "bounds");
        }
        let total: f64 = c.iter().sum();
        assert!((total - total0).abs() <= 1e-12 * total0, "{total} vs {total0}");
    }

    #[test]
    fn a_column_relaxes_to_the_equilibrium_gradient() {
        // Tall narrow block, flat bed: the interior gradient dc/dz tends to gc_e.
        let col = block(8, 16, 0.0);
        let n = col.x.len();
        let mut c = vec![0.3; n];
        let member = vec![true; n];
        let fixed = vec![false; n];
        let theta = vec![[0.0, 1.0]; n];
        let gce = vec![-1.0; n]; // 1/m: c drops 0.01 per row of 1 cm
        let cloud = Cloud { kind: &col.kind, x: &col.x, y: &col.y, lists: &col.lists, period: 0.0 };
        let mut next = vec![0.0; n];
        for _ in 0..20_000 {
            transfer(cloud, &input(&member, &fixed, &c, &gce, &theta, 5.0), &mut TransferScratch::default(), &mut next);
            std::mem::swap(&mut c, &mut next);
        }
        // Central column, rows away from the top and bottom (kernel truncation there).
        let at = |row: usize| c[row * 8 + 4];
        for row in 3..12 {
            let grad = (at(row + 1) - at(row)) / L0;
            assert!((grad - (-1.0)).abs() < 0.02, "row {row}: gradient {grad} 1/m");
        }
    }

    #[test]
    fn the_pair_flux_is_exactly_antisymmetric() {
        let col = block(6, 6, 0.4);
        let n = col.x.len();
        let c: Vec<f64> = (0..n).map(|i| 0.1 + 0.4 * ((i * 7919) % 13) as f64 / 13.0).collect();
        let gce: Vec<f64> = (0..n).map(|i| -3.0 - (i % 5) as f64).collect();
        let theta: Vec<[f64; 2]> =
            (0..n).map(|i| (4.0 + (i % 3) as f64 * 7.0f64).to_radians()).map(|a| [a.sin(), a.cos()]).collect();
        let member = vec![true; n];
        let fixed = vec![false; n];
        let t = input(&member, &fixed, &c, &gce, &theta, 3.0);
        let cloud = Cloud { kind: &col.kind, x: &col.x, y: &col.y, lists: &col.lists, period: 0.0 };
        for i in 0..n {
            for &j in col.lists.short(i) {
                let j = j as usize;
                // Equal as numbers (a zero flux may come out as −0 one way).
                let (a, b) = (pair_flux(&cloud, &t, i, j), -pair_flux(&cloud, &t, j, i));
                assert!(a == b, "{i} {j}: {a:e} vs {b:e}");
            }
        }
    }

    #[test]
    fn static_rows_give_the_pair_by_pair_bits() {
        // Six static rows under six mobile ones: the bottom rows see no mobile
        // partner at all, the rows at the face a mix, so the pass skips whole
        // blocks of a static row and evaluates the rest.
        let col = block(10, 12, 0.3);
        let n = col.x.len();
        let c: Vec<f64> =
            (0..n).map(|i| if i < 60 { 0.6 } else { 0.05 + 0.5 * ((i * 7919) % 17) as f64 / 17.0 }).collect();
        let gce: Vec<f64> = (0..n).map(|i| -5.0 - (i % 3) as f64).collect();
        let theta = vec![[10f64.to_radians().sin(), 10f64.to_radians().cos()]; n];
        let member = vec![true; n];
        let fixed: Vec<bool> = (0..n).map(|i| i < 60).collect();
        let t = input(&member, &fixed, &c, &gce, &theta, 2.0);
        let cloud = Cloud { kind: &col.kind, x: &col.x, y: &col.y, lists: &col.lists, period: 0.0 };
        let mut next = vec![0.0; n];
        transfer(cloud, &t, &mut TransferScratch::default(), &mut next);

        assert_same_bits(&next, &pair_by_pair(&cloud, &t));
        let skipped_rows =
            (0..n).filter(|&i| fixed[i] && col.lists.short(i).iter().all(|&j| fixed[j as usize])).count();
        assert!(skipped_rows >= 10, "static rows with no mobile partner: {skipped_rows}");
        assert!(next[..60].iter().zip(&c).any(|(a, b)| a != b), "the bed's face exchanges");
    }

    /// Asserts that two results agree bit for bit, naming the first particle that does not.
    fn assert_same_bits(got: &[f64], want: &[f64]) {
        assert_eq!(got.len(), want.len());
        if let Some(i) = (0..got.len()).find(|&i| got[i].to_bits() != want[i].to_bits()) {
            panic!("particle {i}: {:e} against {:e}", got[i], want[i]);
        }
    }

    /// The transfer's result evaluated one pair at a time from both ends, in
    /// list order, with nothing skipped: the bits `transfer` must give.
    fn pair_by_pair(cloud: &Cloud, t: &TransferInput) -> Vec<f64> {
        let n = t.c.len();
        let flux = |i: usize, j: usize| if pair_active(t, i, j) { pair_flux(cloud, t, i, j) } else { 0.0 };
        let factor = |i: usize| {
            let (mut gain, mut loss) = (0.0, 0.0);
            for &j in cloud.lists.short(i) {
                let f = flux(i, j as usize);
                gain += if f > 0.0 { f } else { 0.0 };
                loss -= if f > 0.0 { 0.0 } else { f };
            }
            let up = if gain > 0.0 { ((t.c_star - t.c[i]) / gain).clamp(0.0, 1.0) } else { 1.0 };
            let down = if loss > 0.0 { (t.c[i] / loss).clamp(0.0, 1.0) } else { 1.0 };
            (up, down)
        };
        let factors: Vec<(f64, f64)> = (0..n).map(|i| if t.member[i] { factor(i) } else { (1.0, 1.0) }).collect();
        (0..n)
            .map(|i| {
                if !t.member[i] {
                    return t.c[i];
                }
                let mut sum = 0.0;
                for &j in cloud.lists.short(i) {
                    let (f, j) = (flux(i, j as usize), j as usize);
                    let limit = if f > 0.0 { factors[i].0.min(factors[j].1) } else { factors[i].1.min(factors[j].0) };
                    sum += if f != 0.0 { f * limit } else { 0.0 };
                }
                t.c[i] + sum
            })
            .collect()
    }

    #[test]
    fn skipped_and_periodic_rows_give_the_pair_by_pair_bits() {
        // A periodic block with mixed bed angles, a few non-members, and a
        // static bed whose lowest rows are skipped (the active set's deep
        // particles) and were built without rows of their own.
        let (cols, rows) = (12, 12);
        let mut col = block(cols, rows, 0.3);
        let n = col.x.len();
        let fixed: Vec<bool> = (0..n).map(|i| i < 5 * cols).collect();
        // Deep: static rows that no mobile particle comes within the short lists' radius of.
        let skip: Vec<bool> = (0..n).map(|i| i < 2 * cols).collect();
        col.lists = NeighborLists::new(4.0 * L0, 2.1 * L0, 0.4 * L0);
        col.lists.set_period(0.0, cols as f64 * L0);
        col.lists.build_with(SearchMethod::Cells, &col.kind, &col.x, &col.y, Some(&skip));
        let c: Vec<f64> =
            (0..n).map(|i| if fixed[i] { 0.6 } else { 0.02 + 0.5 * ((i * 7919) % 23) as f64 / 23.0 }).collect();
        let gce: Vec<f64> = (0..n).map(|i| -2.0 - (i % 7) as f64).collect();
        let theta: Vec<[f64; 2]> =
            (0..n).map(|i| (3.0 + ((i * 31) % 4) as f64 * 5.0f64).to_radians()).map(|a| [a.sin(), a.cos()]).collect();
        let member: Vec<bool> = (0..n).map(|i| i % 17 != 5).collect();
        let mut t = input(&member, &fixed, &c, &gce, &theta, 2.0);
        t.skip = Some(&skip);
        let cloud = Cloud { kind: &col.kind, x: &col.x, y: &col.y, lists: &col.lists, period: cols as f64 * L0 };
        let mut next = vec![0.0; n];
        transfer(cloud, &t, &mut TransferScratch::default(), &mut next);
        assert_same_bits(&next, &pair_by_pair(&cloud, &t));
        // Non-members neither change nor exchange: the members' sediment is conserved.
        let members = |v: &[f64]| (0..n).filter(|&i| member[i]).map(|i| v[i]).sum::<f64>();
        assert!((members(&next) - members(&c)).abs() <= 1e-12 * members(&c), "members' sediment conserved");
        assert!((0..n).filter(|&i| !member[i]).all(|i| next[i] == c[i]), "non-members keep their c");
        // What the test covers: pairs across the period, skipped particles
        // in others' rows though they have none of their own, and exchange.
        let pairs = |keep: &dyn Fn(usize, usize) -> bool| {
            (0..n).map(|i| col.lists.short(i).iter().filter(|&&j| keep(i, j as usize)).count()).sum::<usize>()
        };
        assert!(pairs(&|i, j| (col.x[j] - col.x[i]).abs() > 0.5 * cols as f64 * L0) > 0, "pairs across the period");
        assert!(pairs(&|_, j| skip[j]) > 0, "skipped partners");
        assert!((0..n).filter(|&i| skip[i]).all(|i| col.lists.short(i).is_empty()), "skipped rows not built");
        assert!(next.iter().zip(&c).filter(|(a, b)| a != b).count() > n / 2, "most particles exchange");
    }
}
