//! Buffers the parallel stages fill in place, each task its own stretch,
//! and sorted runs merged.

/// `v` cut into consecutive stretches of the given lengths, one per task
/// (whatever is left after them is not handed out).
pub fn stretches_mut<T>(mut v: &mut [T], lens: impl IntoIterator<Item = usize>) -> Vec<&mut [T]> {
    lens.into_iter()
        .map(|len| {
            let (part, rest) = std::mem::take(&mut v).split_at_mut(len);
            v = rest;
            part
        })
        .collect()
}

/// Sets `v`'s length to `len`, writing defaults only past its old length:
/// for a buffer kept between steps whose contents are overwritten anyway.
pub fn set_len<T: Clone + Default>(v: &mut Vec<T>, len: usize) {
    if v.len() >= len {
        v.truncate(len);
    } else {
        v.resize(len, T::default());
    }
}

/// `a` and `b`, each sorted by `less` (a strict total order), as one
/// sorted run: the sort of their union exactly, in one pass over both.
pub fn merged<T>(
    a: impl IntoIterator<Item = T>,
    b: impl IntoIterator<Item = T>,
    less: impl Fn(&T, &T) -> bool,
) -> impl Iterator<Item = T> {
    let (mut a, mut b) = (a.into_iter().peekable(), b.into_iter().peekable());
    std::iter::from_fn(move || match (a.peek(), b.peek()) {
        (Some(x), Some(y)) if less(y, x) => b.next(),
        (Some(_), _) => a.next(),
        _ => b.next(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::testing::lcg;

    #[test]
    fn merging_two_sorted_runs_is_sorting_their_union() {
        let mut s = 3u64;
        let mut next = || {
            s = lcg(s);
            (s >> 40) as u32 % 500
        };
        for (na, nb) in [(0, 0), (0, 7), (9, 0), (300, 20), (40, 300)] {
            let mut a: Vec<u32> = (0..na).map(|_| next()).collect();
            a.sort_unstable();
            a.dedup();
            let mut b: Vec<u32> = (0..nb).map(|_| next() + 1000 * (next() % 2)).filter(|v| !a.contains(v)).collect();
            b.sort_unstable();
            b.dedup();
            let keep = |v: &u32| !v.is_multiple_of(3);
            let mut want: Vec<u32> = a.iter().copied().filter(keep).chain(b.iter().copied()).collect();
            want.sort_unstable();
            let got: Vec<u32> = merged(a.iter().copied().filter(keep), b.iter().copied(), |x, y| x < y).collect();
            assert_eq!(got, want, "{na} and {nb}");
        }
    }

    #[test]
    fn stretches_are_consecutive_and_as_long_as_asked() {
        let mut v: Vec<u32> = (0..10).collect();
        let parts = stretches_mut(&mut v, [3, 0, 4]);
        assert_eq!(parts.iter().map(|p| p.to_vec()).collect::<Vec<_>>(), vec![vec![0, 1, 2], vec![], vec![3, 4, 5, 6]]);
        let mut w = vec![7u8; 5];
        set_len(&mut w, 2);
        assert_eq!(w, [7, 7]);
        set_len(&mut w, 4);
        assert_eq!(w, [7, 7, 0, 0]);
    }
}
