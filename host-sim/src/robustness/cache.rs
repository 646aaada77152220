//! Measured points kept in the output directory (`cache/<key>.json`), so that a study given the
//! same `--out` again (interrupted, or extended by another policy or axis) reads the points it
//! already ran instead of running them again. A point's episodes follow from the policy file's
//! bytes, the board, the plant's options and the reset seeds; the key hashes all four.

use std::path::{Path, PathBuf};

use super::Board;
use crate::plant::biped::BipedOptions;
use crate::study::eval::EpisodeEval;

/// Where the episodes of one policy on one plant from `seeds` are kept under `out`.
pub fn path(
    out: &Path,
    policy: &[u8],
    board: Board,
    plant: &BipedOptions,
    seeds: &[u64],
) -> PathBuf {
    let mut h = Fnv::new();
    h.write(policy);
    h.write(board.name().as_bytes());
    // The options' JSON names every field: a field added later changes the key.
    h.write(&serde_json::to_vec(plant).unwrap_or_default());
    for s in seeds {
        h.write(&s.to_le_bytes());
    }
    out.join("cache").join(format!("{:016x}.json", h.finish()))
}

/// The episodes kept at `path`, if they are there and read back whole.
pub fn read(path: &Path, episodes: usize) -> Option<Vec<EpisodeEval>> {
    let text = std::fs::read_to_string(path).ok()?;
    let e: Vec<EpisodeEval> = serde_json::from_str(&text).ok()?;
    (e.len() == episodes).then_some(e)
}

/// Keeps `episodes` at `path` (atomically).
pub fn write(path: &Path, episodes: &[EpisodeEval]) -> anyhow::Result<()> {
    crate::io::write_json_atomic(path, episodes)?;
    Ok(())
}

/// 64-bit FNV-1a (Fowler, Noll, Vo): a stable hash across runs and platforms.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }

    fn write(&mut self, bytes: &[u8]) {
        // A length prefix keeps ("ab", "c") and ("a", "bc") apart.
        for b in (bytes.len() as u64).to_le_bytes().iter().chain(bytes) {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_key_follows_every_input() {
        let out = Path::new("o");
        let base = BipedOptions::default();
        let pushed = BipedOptions {
            push_impulse: 0.01,
            ..base
        };
        let key = path(out, b"p", Board::Host, &base, &[1, 2]);
        assert_eq!(key, path(out, b"p", Board::Host, &base, &[1, 2]));
        for other in [
            path(out, b"q", Board::Host, &base, &[1, 2]),
            path(out, b"p", Board::Sim, &base, &[1, 2]),
            path(out, b"p", Board::Host, &pushed, &[1, 2]),
            path(out, b"p", Board::Host, &base, &[1, 3]),
        ] {
            assert_ne!(key, other);
        }
    }
}
