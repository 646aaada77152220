//! The inference firmware: the smallest image that runs the policy embedded in flash at build
//! time (`RLFC_POLICY`). It decodes the policy in place (every check, CRC included), computes
//! the actions of [`PROBE_SAMPLES`] probe observations (`rlfc_core::policy::probe`), prints
//! each action's f32 bits over semihosting, then the clock ticks of the slowest forward pass
//! (SysTick) and the stack peak, and exits. No link, no control loop: its flash is the policy
//! plus what inference needs (`rlfc_firmware_sim::run_inference` runs it and compares the bits
//! with the host's forward pass).
#![no_std]
#![no_main]

use cortex_m_semihosting::{debug, hprint, hprintln};
use rlfc_core::control::Clock;
use rlfc_core::policy::probe::{PROBE_SAMPLES, PROBE_SEED, next_probe};

mod policy {
    include!(concat!(env!("OUT_DIR"), "/policy.rs"));
}
use policy::{ACT, Actor, Buffers, FIXED_POINT, OBS, POLICY};

#[cortex_m_rt::entry]
fn main() -> ! {
    let clock = rlfc_qemu::Qemu::take();
    let actor = rlfc_qemu::boot_actor(POLICY, Actor::new);
    let mut state = PROBE_SEED;
    let (mut obs, mut action) = ([0.0f32; OBS], [0.0f32; ACT]);
    let mut buffers = Buffers::new();
    let mut worst = 0;
    for _ in 0..PROBE_SAMPLES {
        obs.iter_mut().for_each(|o| *o = next_probe(&mut state));
        let start = clock.now();
        actor.forward_with(&obs, &mut action, &mut buffers);
        worst = worst.max(clock.now() - start);
        for a in &action {
            hprint!("{:08x} ", a.to_bits());
        }
        hprintln!();
    }
    // u32 (saturated): printing a u64 would link 64-bit division for the digits.
    hprintln!(
        "ticks {} hz {} stack {} fixed {}",
        u32::try_from(worst).unwrap_or(u32::MAX),
        clock.hz(),
        rlfc_qemu::stack_peak(),
        FIXED_POINT
    );
    debug::exit(debug::EXIT_SUCCESS);
    loop {}
}
