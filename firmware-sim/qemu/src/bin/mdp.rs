//! The learning firmware: online Q-learning of the homework MDP (8 states, 2 actions) from the
//! (state, reward) frames the host plant sends on UART0.
#![no_std]
#![no_main]

use rlfc_core::firmware::{MdpFirmware, online_options};
use rlfc_core::tabular::{HOMEWORK_ACTIONS, HOMEWORK_STATES};

#[cortex_m_rt::entry]
fn main() -> ! {
    let firmware = match MdpFirmware::<HOMEWORK_STATES, HOMEWORK_ACTIONS>::new(
        HOMEWORK_STATES,
        HOMEWORK_ACTIONS,
        online_options(),
    ) {
        Ok(f) => f,
        Err(_) => panic!("the homework sizes and options are valid"),
    };
    rlfc_qemu::run(firmware)
}
