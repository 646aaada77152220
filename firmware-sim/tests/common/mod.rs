//! The controller for the board's own tests, and the library's cart re-exported (host-sim's
//! plants are tested against the board in tests/tests/hil_*.rs).

use rlfc_core::control::Controller;
pub use rlfc_firmware_sim::plants::Cart;

/// `u = -2 x - 1.2 x'`: brings the cart home.
pub struct Pd;

impl Controller<2, 1> for Pd {
    fn act(&mut self, obs: &[f32; 2], action: &mut [f32; 1]) {
        action[0] = -2.0 * obs[0] - 1.2 * obs[1];
    }
}
