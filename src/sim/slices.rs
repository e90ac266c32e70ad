//! Buffers the parallel stages fill in place, each task its own stretch.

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

#[cfg(test)]
mod tests {
    use super::*;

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
