//! The board-independent control loop and the hardware abstraction it runs on.
//!
//! [`hal`] holds the traits a board implements (clock, sensors, actuators, serial);
//! [`ControlLoop`] runs a [`Controller`] on them with input checks, saturation, a safe action
//! and deadline accounting.

pub mod hal;

mod control_loop;

pub use control_loop::{
    ControlLoop, Controller, LoopConfig, LoopStats, SafeAction, SafeReason, StepReport,
};
pub use hal::{Actuators, Clock, SensorFault, Sensors, Serial};
