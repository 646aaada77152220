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

/// The actor as the control loop's controller: weights read in place from flash, the pass
/// buffers kept from one step to the next (in `main`'s frame: the firmware moves by value into
/// its loop, and buffers inside it would be copied on the way).
struct Net<'b>(Actor, &'b mut Buffers);

impl Controller<OBS, ACT> for Net<'_> {
    fn act(&mut self, obs: &[f32; OBS], action: &mut [f32; ACT]) {
        self.0.forward_with(obs, action, self.1);
    }
}

#[cortex_m_rt::entry]
fn main() -> ! {
    // Every check of the file, CRC included, once at boot.
    let actor = rlfc_qemu::boot_actor(POLICY, Actor::new);
    let mut buffers = Buffers::new();
    rlfc_qemu::run(ControlFirmware::<_, OBS, ACT>::new(
        Net(actor, &mut buffers),
        FIXED_POINT,
    ))
}
