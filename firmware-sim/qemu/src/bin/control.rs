//! The control firmware: rlfc-core's control loop around the actor of the policy file embedded
//! in flash at build time (`RLFC_POLICY`), driven by observation and tick frames on UART0.
#![no_std]
#![no_main]

use rlfc_core::control::Controller;
use rlfc_core::firmware::ControlFirmware;

mod policy {
    include!(concat!(env!("OUT_DIR"), "/policy.rs"));
}
use policy::{ACT, Actor, Buffers, FIXED_POINT, OBS, POLICY};

/// The actor as the control loop's controller: weights read in place from flash.
struct Net(Actor, Buffers);

impl Controller<OBS, ACT> for Net {
    fn act(&mut self, obs: &[f32; OBS], action: &mut [f32; ACT]) {
        self.0.forward_with(obs, action, &mut self.1);
    }
}

#[cortex_m_rt::entry]
fn main() -> ! {
    // Every check of the file, CRC included, once at boot.
    let actor = rlfc_qemu::boot_actor(POLICY, Actor::new);
    rlfc_qemu::run(ControlFirmware::<_, OBS, ACT>::new(Net(actor, Buffers::new()), FIXED_POINT))
}
