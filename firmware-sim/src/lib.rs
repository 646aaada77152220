//! The simulated microcontroller: a board that runs rlfc-core's control loop against a plant,
//! with quantized sensors and actuators, link faults and a compute budget (issue #7).
