//! Particle number density n_i = Σ_j w(r_ij, r_e^n) over all kinds
//! (MODEL.md §1.2), for particles that gather (fluid and wall).

use rayon::prelude::*;

use super::viscosity::Cloud;
use super::MIN_LEN;
use crate::sim::egashira::Mixture;
use crate::sim::kernel::{pair_block, LANES};
use crate::sim::neighbors::{gathers, Near};

/// Writes n_i for fluid and wall particles, 0 for dummies. `re` in m.
/// Particles in `skip` (the active set's deep particles) keep their n.
/// Fills `near` with each particle's entries closer than `re` (r² < re²,
/// the weight's own test, so every entry of nonzero weight), for the
/// stages that follow at these positions; skipped particles and dummies
/// get empty rows. A row touches ([`Near::touches`]) where an entry is
/// closer than `contact` (m; the collision distance, ≤ `re`) or at a
/// distance that is not a number: no other row has a colliding pair.
pub fn number_density(re: f64, contact: f64, cloud: Cloud, skip: Option<&[bool]>, n: &mut [f64], near: &mut Near) {
    let (re2, contact2) = (re * re, contact * contact);
    cloud.lists.par_near_rows(near, contact, n, MIN_LEN, skip, |i, row, n_i| {
        if skip.is_some_and(|s| s[i]) {
            return (0, false);
        }
        *n_i = 0.0;
        if !gathers(cloud.kind[i]) {
            return (0, false);
        }
        let (xi, yi) = (cloud.x[i], cloud.y[i]);
        let (mut sum, mut kept, mut touch) = (0.0, 0, false);
        for js in cloud.lists.short(i).chunks(LANES) {
            let b = pair_block(xi, yi, js, cloud.x, cloud.y, re, cloud.period);
            // Padding lanes have w = +0.0, which leaves the sum's bits unchanged.
            for w in b.w {
                sum += w;
            }
            // A store and an add, not a branch: whether a pair is inside is
            // data. kept ≤ the entry's own place, so the store is in the row.
            for (k, &j) in js.iter().enumerate() {
                row[kept] = j;
                kept += usize::from(b.r2[k] < re2);
                touch |= !(b.r2[k] >= contact2);
            }
        }
        *n_i = sum;
        (kept, touch)
    });
}

/// Mixture density ρ_i (kg/m³; ρ for water) of every particle, by `Mixture::mixture_density`.
pub fn mixture_density(m: &Mixture, c: &[f64], out: &mut [f64]) {
    c.par_iter().zip(out.par_iter_mut()).for_each(|(&c, r)| *r = m.mixture_density(c));
}
