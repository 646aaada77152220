//! Probe observations: one deterministic sequence that the device and the host both compute,
//! so that a device's forward passes can be compared with the host's bit for bit (the
//! inference firmware, `firmware-sim/qemu/src/bin/infer.rs`, and
//! `rlfc_firmware_sim::inference_observations`).

/// The generator's starting state.
pub const PROBE_SEED: u32 = 0x2545_F491;

/// Probe observations the inference firmware computes, one forward pass each.
pub const PROBE_SAMPLES: usize = 16;

/// The next probe value: one xorshift32 step of `state`, then `(x >> 8) * 2^-22 - 2`, uniform
/// in `[-2, 2)` and exact in f32.
pub fn next_probe(state: &mut u32) -> f32 {
    let mut x = *state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    *state = x;
    (x >> 8) as f32 * (1.0 / 4_194_304.0) - 2.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probes_are_the_documented_sequence_and_stay_in_range() {
        // The first three, computed independently (Python: xorshift32 13/17/5 from 0x2545F491):
        // states 0xE124B63A, 0x8B9A74AB, 0x64E1B3AC.
        let mut state = PROBE_SEED;
        let first: [f32; 3] = core::array::from_fn(|_| next_probe(&mut state));
        assert_eq!(state, 0x64E1_B3AC);
        assert_eq!(first, [1.517_865_7, 0.181_302_07, -0.423_724_4]);
        for _ in 0..10_000 {
            let v = next_probe(&mut state);
            assert!((-2.0..2.0).contains(&v), "{v}");
        }
    }
}
