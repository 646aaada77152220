//! Fuzz target: `Policy::decode` on arbitrary bytes must return (never panic), and a policy it
//! accepts must run through the runtime-sized forward pass and any typed actor constructor
//! without panicking.
#![no_main]

use libfuzzer_sys::fuzz_target;
use rlfc_core::policy::{Actor1, Actor2, Policy, Scratch};

/// Largest scratch the target allocates on the stack per element type.
const SCRATCH: usize = 3 * 64;

/// Largest input the target reseals (copies to the stack).
const MAX_LEN: usize = 4096;

fuzz_target!(|input: &[u8]| {
    // First byte: the mode. Odd: the rest is taken as is (the CRC guards it). Even: the CRC at
    // the end is recomputed first, so that the fuzzer reaches the value checks and the forward
    // pass behind the checksum.
    let Some((&mode, data)) = input.split_first() else {
        return;
    };
    let mut buffer = [0u8; MAX_LEN];
    let data = if mode % 2 == 0 && data.len() >= 4 && data.len() <= MAX_LEN {
        let bytes = &mut buffer[..data.len()];
        bytes.copy_from_slice(data);
        let body = bytes.len() - 4;
        let crc = rlfc_core::policy::crc32(&bytes[..body]);
        bytes[body..].copy_from_slice(&crc.to_le_bytes());
        &buffer[..data.len()]
    } else {
        data
    };
    let _ = Policy::decode_unverified(data);
    let Ok(policy) = Policy::decode(data) else {
        return;
    };
    let need = policy.scratch_len();
    if need.f32 > SCRATCH || need.i8 > SCRATCH || need.i16 > SCRATCH || need.i32 > SCRATCH {
        return;
    }
    let (mut f, mut q, mut w, mut d) = (
        [0.0f32; SCRATCH],
        [0i8; SCRATCH],
        [0i16; SCRATCH],
        [0i32; SCRATCH],
    );
    let obs = [0.5f32; SCRATCH];
    let mut action = [0.0f32; SCRATCH];
    let (n_obs, n_act) = (policy.observations(), policy.actions());
    let _ = policy.forward_dyn(
        &obs[..n_obs],
        &mut action[..n_act],
        Scratch {
            f32: &mut f,
            i8: &mut q,
            i16: &mut w,
            i32: &mut d,
        },
    );
    if let Ok(actor) = Actor1::<2, 2, 1>::new(&policy) {
        let mut a = [0.0];
        actor.forward(&[0.5, -0.5], &mut a);
    }
    if let Ok(actor) = Actor2::<2, 2, 2, 1>::new(&policy) {
        let mut a = [0.0];
        actor.forward(&[0.5, -0.5], &mut a);
    }
});
