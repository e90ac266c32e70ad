//! Reproducible inputs for the unit tests: one generator, so that every
//! test's random cloud, mask or order comes from the same few lines.

/// One step of Knuth's MMIX linear congruential generator.
pub fn lcg(s: u64) -> u64 {
    s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407)
}

/// A number in [0, 1) from the top 53 bits of a generator state.
pub fn unit(s: u64) -> f64 {
    (s >> 11) as f64 / (1u64 << 53) as f64
}

/// Numbers in [0, 1), one per call, from `seed`.
pub fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = lcg(s);
        unit(s)
    }
}
