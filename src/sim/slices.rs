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

/// The elements of `a` that `keep` holds, and those of `b`, in one sorted
/// run: `a` and `b` are sorted by `less`, a strict total order, so this is
/// the sort of their union exactly, in one pass over `a` instead of a sort.
pub fn merge_kept<T: Copy>(a: &[T], keep: impl Fn(&T) -> bool, b: &[T], less: impl Fn(&T, &T) -> bool) -> Vec<T> {
    let mut out = Vec::with_capacity(a.len() + b.len());
    let mut b = b.iter().peekable();
    for x in a.iter().filter(|x| keep(x)) {
        while let Some(y) = b.next_if(|y| less(y, x)) {
            out.push(*y);
        }
        out.push(*x);
    }
    out.extend(b);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merging_kept_and_new_is_sorting_the_union() {
        let mut s = 3u64;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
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
            assert_eq!(merge_kept(&a, keep, &b, |x, y| x < y), want, "{na} and {nb}");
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
