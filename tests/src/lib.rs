//! End-to-end tests live in `tests/tests/*.rs`; this library holds their shared fixtures: a
//! small plant, the policy files they deploy, and the QEMU check.

use rlfc_core::policy::{Activation, NumberFormat};
pub use rlfc_firmware_sim::plants::{Cart, NoisePlant};
use rlfc_firmware_sim::{QemuOptions, qemu_test_gate};
use rlfc_host_sim::deploy::{ActorDesc, DenseLayer, QuantizeOptions, encode_f32, quantize};

/// The cart's scripted PD law `u = -2 x - 1.2 x'` written as a policy file exactly: a 2-2-1
/// actor with an identity hidden layer and an identity output (the control loop saturates
/// to [-1, 1]). `format`: `F32`, or a fixed-point format quantized on cart-sized
/// observations.
pub fn pd_policy(format: NumberFormat) -> Vec<u8> {
    let layers = vec![
        DenseLayer::new(
            2,
            2,
            vec![1.0, 0.0, 0.0, 1.0],
            vec![0.0, 0.0],
            Activation::Identity,
        ),
        DenseLayer::new(2, 1, vec![-2.0, -1.2], vec![0.0], Activation::Identity),
    ];
    let mut desc = ActorDesc::new(layers);
    desc.metadata.name = "cart PD (scripted, exact)".into();
    if format == NumberFormat::F32 {
        return encode_f32(&desc).expect("the PD actor is valid");
    }
    // Calibration over the cart's range: x in [-1.5, 1.5] m, x' in [-2, 2] m/s.
    let mut calibration = Vec::new();
    for i in 0..=30 {
        for j in 0..=20 {
            calibration.push(-1.5 + 0.1 * i as f32);
            calibration.push(-2.0 + 0.2 * j as f32);
        }
    }
    let options = QuantizeOptions {
        format,
        ..QuantizeOptions::default()
    };
    quantize(&desc, &calibration, &options)
        .expect("the PD actor quantizes")
        .bytes
}

/// Whether QEMU can run here; prints a visible SKIPPED line when it cannot, and fails the test
/// instead under `CI=true` (`qemu_test_gate`).
pub fn qemu_or_skip(test: &str) -> bool {
    match qemu_test_gate(&QemuOptions::default()) {
        Ok(true) => true,
        Ok(false) => {
            eprintln!(
                "SKIPPED {test}: qemu-system-arm is not installed (apt-get install qemu-system-arm)"
            );
            false
        }
        Err(reason) => panic!("{test}: {reason}"),
    }
}
