//! The tests' inputs: one generator for the unit tests (`conv::tests::values`) and the
//! integration tests, which include this file by path (they cannot reach `#[cfg(test)]`
//! items of the library).

/// A deterministic value in [-1, 1) per index (no tie structure, reproducible).
pub(crate) fn values(n: usize, salt: u64) -> Vec<f32> {
    let mut s = salt.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        })
        .collect()
}
