//! Free overfall at the downstream end (MODEL.md §8.2): mobile particles
//! that have fallen past the end of the bed leave the simulation, and what
//! they carried is added to the outflow totals (for the budgets, §10.6).

use super::Carried;
use crate::sim::egashira::Mixture;
use crate::sim::params::OutflowRule;
use crate::sim::particles::{Kind, Particles};

/// The keep-mask of one step (false: the particle leaves) and adds the
/// leavers to `totals`, in index order. `None` when nobody leaves. Only
/// fluid particles leave: `mobile`, where known, lists them (ascending),
/// and only they are looked at (a scan of every particle per step was 6 %
/// of a step with 32 mobile particles among 90,000).
pub fn leaving(
    p: &Particles,
    rule: &OutflowRule,
    l0: f64,
    mixture: &Mixture,
    totals: &mut Carried,
    mobile: Option<&[u32]>,
) -> Option<Vec<bool>> {
    let (x_max, y_min) = (rule.x_end + 3.0 * l0, rule.bed_y - 10.0 * l0);
    // The drop test applies past the edge only: upstream, the bed itself may
    // lie below the end's level (a bed that rises in the frame, e.g. the
    // 4° reach of an 18°-aligned frame).
    let gone = |i: usize| p.kind[i] == Kind::Fluid && (p.x[i] > x_max || (p.x[i] > rule.x_end && p.y[i] < y_min));
    debug_assert!(mobile.is_none_or(|m| m.len() == p.kind.iter().filter(|&&k| k == Kind::Fluid).count()));
    let anyone = match mobile {
        Some(m) => m.iter().any(|&i| gone(i as usize)),
        None => (0..p.len()).any(gone),
    };
    if !anyone {
        return None;
    }
    let v0 = l0 * l0;
    let keep: Vec<bool> = (0..p.len()).map(|i| !gone(i)).collect();
    for i in (0..p.len()).filter(|&i| !keep[i]) {
        let m = mixture.mixture_density(p.c[i]) * v0;
        totals.add(v0, p.c[i], m, [p.vx[i], p.vy[i]]);
    }
    Some(keep)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn particles_past_the_edge_or_below_the_drop_leave_and_are_counted() {
        let l0 = 0.01;
        let mut p = Particles::default();
        for (k, (x, y)) in
            [(0.5, 0.05), (1.02, 0.05), (1.04, 0.05), (1.01, -0.2), (1.2, 0.0), (0.9, -0.2)].into_iter().enumerate()
        {
            p.push(if k == 4 { Kind::Wall } else { Kind::Fluid }, x, y);
            p.vx[k] = 1.0;
            p.c[k] = 0.5;
        }
        let rule = OutflowRule { x_end: 1.0, bed_y: 0.0 };
        let mut t = Carried::default();
        let mixture = Mixture::seed_defaults(2650.0, 0.00342);
        let keep = leaving(&p, &rule, l0, &mixture, &mut t, None).unwrap();
        // Given the mobile particles, the same mask and the same totals.
        let mut given = Carried::default();
        assert_eq!(leaving(&p, &rule, l0, &mixture, &mut given, Some(&[0, 1, 2, 3, 5])), Some(keep.clone()));
        assert_eq!(given, t);
        // 1.02 < x_end + 3 l0 stays; 1.04 is past it; y = −0.2 past the edge is
        // below bed − 10 l0; walls never leave; upstream of the edge a low y stays.
        assert_eq!(keep, vec![true, true, false, false, true, true]);
        assert_eq!(t.particles, 2);
        assert!((t.volume - 2e-4).abs() < 1e-18);
        assert!((t.sediment - 1e-4).abs() < 1e-18);
        let m = 1825.0 * 1e-4;
        assert!((t.mass - 2.0 * m).abs() < 1e-12 && (t.momentum[0] - 2.0 * m).abs() < 1e-12 && t.momentum[1] == 0.0);
        assert!(leaving(&p, &OutflowRule { x_end: 2.0, bed_y: -1.0 }, l0, &mixture, &mut t, None).is_none());
    }
}
