//! Parallel passes over per-particle outputs that pass over the idle runs:
//! the active set leaves most of a deep bed with nothing to do, and a
//! closure called per particle only to return cost a few nanoseconds each,
//! pass after pass (a third of a step with 32 mobile particles among 90,000).

use std::ops::Range;

use super::particles::Kind;

/// Per-particle outputs of one pass, split like a slice: one slice, or a
/// tuple of slices of one length, read in lockstep.
pub trait Rows: Send + Sized {
    /// Yields the outputs of one particle after another.
    type Iter: Iterator;
    /// How many particles.
    fn particles(&self) -> usize;
    fn split_at(self, mid: usize) -> (Self, Self);
    fn into_iter(self) -> Self::Iter;
}

impl<'a, T: Send> Rows for &'a mut [T] {
    type Iter = std::slice::IterMut<'a, T>;
    fn particles(&self) -> usize {
        self.len()
    }
    fn split_at(self, mid: usize) -> (Self, Self) {
        self.split_at_mut(mid)
    }
    fn into_iter(self) -> Self::Iter {
        self.iter_mut()
    }
}

/// Inputs read in lockstep with the outputs (a fill then sees which particles it fills).
impl<'a, T: Sync> Rows for &'a [T] {
    type Iter = std::slice::Iter<'a, T>;
    fn particles(&self) -> usize {
        self.len()
    }
    fn split_at(self, mid: usize) -> (Self, Self) {
        <[T]>::split_at(self, mid)
    }
    fn into_iter(self) -> Self::Iter {
        self.iter()
    }
}

impl<A: Rows, B: Rows> Rows for (A, B) {
    type Iter = std::iter::Zip<A::Iter, B::Iter>;
    fn particles(&self) -> usize {
        self.0.particles()
    }
    fn split_at(self, mid: usize) -> (Self, Self) {
        let ((a0, a1), (b0, b1)) = (self.0.split_at(mid), self.1.split_at(mid));
        ((a0, b0), (a1, b1))
    }
    fn into_iter(self) -> Self::Iter {
        self.0.into_iter().zip(self.1.into_iter())
    }
}

/// Calls `f(i, outputs_i)` for every particle i in parallel, in tasks of at
/// most `min_len` consecutive particles split by halves (so the tasks, and
/// each particle's writes, do not depend on the thread count). A range
/// whose particles are all idle (`idle(range)`, asked before a range is
/// split) gets `fill(its outputs)` instead of the calls, so `fill` must
/// write what `f` writes for an idle particle.
pub fn par_rows<O: Rows>(
    out: O,
    min_len: usize,
    idle: impl Fn(Range<usize>) -> bool + Sync,
    fill: impl Fn(O) + Sync,
    f: impl Fn(usize, <O::Iter as Iterator>::Item) + Sync,
) {
    let task = Task { min_len: min_len.max(1), idle: &idle, fill: &fill, f: &f, zero: (), add: &|_, _| {} };
    task.run(0, out);
}

/// [`par_rows`] whose calls each return a count, summed over the pass
/// (an idle particle's is 0; integers, so the sum is exact in any order).
pub fn par_rows_count<O: Rows>(
    out: O,
    min_len: usize,
    idle: impl Fn(Range<usize>) -> bool + Sync,
    f: impl Fn(usize, <O::Iter as Iterator>::Item) -> [usize; 2] + Sync,
) -> [usize; 2] {
    let add = |a: [usize; 2], b: [usize; 2]| [a[0] + b[0], a[1] + b[1]];
    let task = Task { min_len: min_len.max(1), idle: &idle, fill: &keep, f: &f, zero: [0; 2], add: &add };
    task.run(0, out)
}

/// One pass of [`par_rows`]: how to split, what to call, how to sum.
struct Task<'a, I, F, G, R, A> {
    min_len: usize,
    idle: &'a I,
    fill: &'a F,
    f: &'a G,
    zero: R,
    add: &'a A,
}

impl<I, F, G, R, A> Task<'_, I, F, G, R, A>
where
    I: Fn(Range<usize>) -> bool + Sync,
    R: Copy + Send + Sync,
    A: Fn(R, R) -> R + Sync,
{
    fn run<O: Rows>(&self, start: usize, out: O) -> R
    where
        F: Fn(O) + Sync,
        G: Fn(usize, <O::Iter as Iterator>::Item) -> R + Sync,
    {
        let len = out.particles();
        // A wholly idle range is filled at once, at any size: a deep bed is
        // then a few ranges, not a task (and a join) per `min_len` particles.
        // It is idle exactly when every task it would split into is, so the
        // same particles are filled and called.
        if (self.idle)(start..start + len) {
            (self.fill)(out);
            return self.zero;
        }
        if len <= self.min_len {
            return out.into_iter().enumerate().fold(self.zero, |sum, (k, o)| (self.add)(sum, (self.f)(start + k, o)));
        }
        let (a, b) = out.split_at(len / 2);
        let (ra, rb) = rayon::join(|| self.run(start, a), || self.run(start + len / 2, b));
        (self.add)(ra, rb)
    }
}

/// [`par_rows`] for a pass whose outputs only fluid particles' readers
/// read (the accelerations, the collision impulses, the strain rate: the
/// predictor, the corrector and the bed rules read them for fluid particles
/// alone). `f` writes 0 or nothing for a non-fluid particle; a task with no fluid
/// particle is passed over and its entries keep what they held, which spares
/// the stores (or the reads that would show them unneeded) of a whole deep
/// bed per pass. So a non-fluid entry is 0 or stale, never read.
pub fn par_fluid_rows<O: Rows>(out: O, kind: &[Kind], f: impl Fn(usize, <O::Iter as Iterator>::Item) + Sync) {
    par_rows(out, super::stages::MIN_LEN, |r| none_fluid(&kind[r]), keep, f);
}

/// The fill of a pass that writes nothing for an idle particle.
pub fn keep<O>(_: O) {}

/// The `idle` of a pass that skips the particles in `skip` (none without it):
/// a run is idle when all of it is in the mask.
pub fn skipped_by(skip: Option<&[bool]>) -> impl Fn(Range<usize>) -> bool + Sync + '_ {
    move |r| skip.is_some_and(|s| all_set(&s[r]))
}

/// Entries per fold of [`all_set`] and [`none_fluid`]: wide compares within
/// a block, an early exit between blocks (a range being tested before it is
/// split, the first busy block ends the test of a busy one).
const TEST_BLOCK: usize = 256;

/// Whether every entry is set: folds, not a search, so that they run as
/// wide compares.
pub fn all_set(mask: &[bool]) -> bool {
    mask.chunks(TEST_BLOCK).all(|block| block.iter().fold(true, |all, &m| all & m))
}

/// Whether none of these particles is fluid (the same folds).
pub fn none_fluid(kind: &[Kind]) -> bool {
    kind.chunks(TEST_BLOCK).all(|block| block.iter().fold(true, |none, &k| none & (k != Kind::Fluid)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Idle runs get the fill and nothing else does: with a fill that
    /// writes what `f` writes for an idle particle, every output is the one
    /// a call per particle gives, for one slice and for two in lockstep,
    /// and the calls left out are those of the idle block's tasks.
    #[test]
    fn idle_runs_are_filled_and_the_rest_called() {
        let n = 5000;
        let idle_at = |i: usize| (1000..4200).contains(&i) && i != 2500 || i % 11 == 4;
        let write = |i: usize| if idle_at(i) { -1.0 } else { i as f64 * 0.5 };
        let idle = |r: Range<usize>| r.clone().all(idle_at);
        for min_len in [1, 7, 64, 512, n] {
            let calls = AtomicUsize::new(0);
            let mut a = vec![9.0; n];
            par_rows(
                a.as_mut_slice(),
                min_len,
                idle,
                |o: &mut [f64]| o.fill(-1.0),
                |i, o| {
                    calls.fetch_add(1, Ordering::Relaxed);
                    *o = write(i);
                },
            );
            assert!(a.iter().enumerate().all(|(i, &v)| v == write(i)), "min_len {min_len}: one slice");
            let calls = calls.into_inner();
            // Exactly the particles of the tasks of at most min_len (halves) that are not idle.
            fn busy(start: usize, len: usize, min_len: usize, idle: &impl Fn(Range<usize>) -> bool) -> usize {
                match len {
                    _ if len <= min_len => {
                        if idle(start..start + len) {
                            0
                        } else {
                            len
                        }
                    }
                    _ => busy(start, len / 2, min_len, idle) + busy(start + len / 2, len - len / 2, min_len, idle),
                }
            }
            assert_eq!(calls, busy(0, n, min_len.max(1), &idle), "min_len {min_len}: the calls of the busy tasks");
            // Of the idle block (3200 long), all but the tasks at its two ends and
            // the one with its busy particle: at least 3200 − 3·512 left out.
            if min_len <= 512 {
                assert!(calls <= n - 1600, "min_len {min_len}: the idle block is left out ({calls} calls)");
            }
            assert!(
                calls >= (0..n).filter(|&i| !idle_at(i)).count(),
                "min_len {min_len}: every busy particle is called"
            );
            let (mut b, mut c) = (vec![9.0; n], vec![9u8; n]);
            let fill = |(b, c): (&mut [f64], &mut [u8])| {
                b.fill(-1.0);
                c.fill(0);
            };
            par_rows((b.as_mut_slice(), c.as_mut_slice()), min_len, idle, fill, |i, (b, c)| {
                *b = write(i);
                *c = u8::from(!idle_at(i));
            });
            assert_eq!(a, b, "min_len {min_len}: two slices");
            assert!(
                c.iter().enumerate().all(|(i, &v)| v == u8::from(!idle_at(i))),
                "min_len {min_len}: the second slice"
            );
        }
    }

    /// A fluid pass computes every fluid particle and leaves the tasks with
    /// none alone: their entries keep what they held (stale, never read).
    #[test]
    fn fluid_rows_leave_runs_without_fluid_alone() {
        let n = 4000;
        let kind: Vec<Kind> =
            (0..n).map(|i| if i < 1000 || (2500..2510).contains(&i) { Kind::Fluid } else { Kind::Static }).collect();
        let mut out = vec![7.0; n];
        par_fluid_rows(out.as_mut_slice(), &kind, |i, o| *o = if kind[i] == Kind::Fluid { 1.0 } else { 0.0 });
        assert!((0..n).filter(|&i| kind[i] == Kind::Fluid).all(|i| out[i] == 1.0), "every fluid particle");
        assert!(
            out[1000..].iter().filter(|&&v| v == 7.0).count() > 2000,
            "the runs with no fluid particle keep theirs"
        );
        assert!(out[..1000].iter().all(|&v| v == 1.0), "a fluid run");
    }

    /// The counts of a pass are the sums over the particles called, with
    /// the idle tasks' as 0, whatever the split.
    #[test]
    fn counts_are_summed_over_the_busy_particles() {
        let n = 3000;
        let idle_at = |i: usize| (500..2600).contains(&i);
        let expect = [(0..n).filter(|&i| !idle_at(i)).count(), (0..n).filter(|&i| !idle_at(i) && i % 3 == 0).count()];
        for min_len in [1, 100, 512, n] {
            let mut out = vec![0u8; n];
            let idle = |r: Range<usize>| r.clone().all(idle_at);
            let counts = par_rows_count(out.as_mut_slice(), min_len, idle, |i, o| {
                *o = 1;
                if idle_at(i) {
                    [0, 0]
                } else {
                    [1, usize::from(i % 3 == 0)]
                }
            });
            assert_eq!(counts, expect, "min_len {min_len}");
        }
    }

    #[test]
    fn the_folds_answer_as_their_searches() {
        for mask in [vec![], vec![true; 9], vec![true, false, true], vec![false]] {
            assert_eq!(all_set(&mask), mask.iter().all(|&m| m), "{mask:?}");
        }
        let kinds =
            [vec![], vec![Kind::Wall, Kind::Static], vec![Kind::Dummy, Kind::Fluid], vec![Kind::Wall, Kind::Fluid]];
        for kind in &kinds {
            assert_eq!(none_fluid(kind), kind.iter().all(|&k| k != Kind::Fluid), "{kind:?}");
            for other in &kinds {
                assert_eq!(Kind::same(kind, other), kind == other, "{kind:?} {other:?}");
            }
        }
    }
}
