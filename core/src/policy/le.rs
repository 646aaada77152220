//! Little-endian scalars read in place from parameter bytes (no alignment needed, no panics).

/// The f32 whose little-endian bytes are `chunk` (0.0 unless `chunk` has exactly 4 bytes).
#[inline(always)]
pub(crate) fn f32_at(chunk: &[u8]) -> f32 {
    match *chunk {
        [a, b, c, d] => f32::from_le_bytes([a, b, c, d]),
        _ => 0.0,
    }
}

/// The i32 whose little-endian bytes are `chunk` (0 unless `chunk` has exactly 4 bytes).
#[inline(always)]
pub(crate) fn i32_at(chunk: &[u8]) -> i32 {
    match *chunk {
        [a, b, c, d] => i32::from_le_bytes([a, b, c, d]),
        _ => 0,
    }
}

/// The f32 values of a little-endian block, in order.
pub(crate) fn f32s(bytes: &[u8]) -> impl Iterator<Item = f32> + '_ {
    bytes.chunks_exact(4).map(f32_at)
}

/// The i32 values of a little-endian block, in order.
pub(crate) fn i32s(bytes: &[u8]) -> impl Iterator<Item = i32> + '_ {
    bytes.chunks_exact(4).map(i32_at)
}

/// Index of the first non-finite f32 in a little-endian block.
pub(crate) fn first_non_finite(bytes: &[u8]) -> Option<usize> {
    f32s(bytes).position(|v| !v.is_finite())
}

/// The i64 whose little-endian bytes are `chunk` (0 unless `chunk` has exactly 8 bytes).
#[inline(always)]
pub(crate) fn i64_at(chunk: &[u8]) -> i64 {
    match *chunk {
        [a, b, c, d, e, f, g, h] => i64::from_le_bytes([a, b, c, d, e, f, g, h]),
        _ => 0,
    }
}

/// The i64 values of a little-endian block, in order.
pub(crate) fn i64s(bytes: &[u8]) -> impl Iterator<Item = i64> + '_ {
    bytes.chunks_exact(8).map(i64_at)
}
