//! Hardware abstraction: what the control loop needs from a board.
//!
//! Each trait is small and states its contract in MUST terms (as embassy-time-driver does), so a
//! simulated board, an emulated one and real hardware are interchangeable behind it. Nothing here
//! allocates or returns an error the loop cannot handle.

/// A monotonic time source.
pub trait Clock {
    /// Ticks per second of [`Clock::now`].
    ///
    /// MUST be constant for the life of the clock and non-zero.
    fn hz(&self) -> u32;

    /// The current time in ticks since an arbitrary origin.
    ///
    /// MUST be monotonic (never smaller than a value returned before), MUST NOT wrap within the
    /// life of the device (64 bits of ticks), MUST NOT fail or block, and SHOULD be cheap: the
    /// loop reads it twice per step.
    fn now(&self) -> u64;
}

/// Why a sensor read gave no usable measurement.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum SensorFault {
    /// No new measurement since the last read (e.g. its frame was lost or is late).
    Missing,
    /// The sensor reported a failure (dropout, disconnected, out of its range).
    Dropout,
}

impl core::fmt::Display for SensorFault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Missing => "no new measurement",
            Self::Dropout => "sensor dropout",
        })
    }
}

/// The board's measurements, already converted to the observation the policy takes.
pub trait Sensors<const OBS: usize> {
    /// Writes the newest measurement into `obs`.
    ///
    /// MUST NOT block beyond the conversion time of the sensors. On `Err`, the contents of `obs`
    /// are unspecified and the loop does not use them. The values MAY be non-finite: the loop
    /// checks them, so a broken sensor never reaches the policy.
    fn read(&mut self, obs: &mut [f32; OBS]) -> Result<(), SensorFault>;
}

/// The board's actuators.
pub trait Actuators<const ACT: usize> {
    /// Applies `action` until the next write.
    ///
    /// The loop guarantees every element is finite and in `[-1, 1]`; the board scales it to its
    /// physical range. MUST NOT fail (an actuator that cannot follow is the plant's problem,
    /// not the controller's) and MUST NOT block beyond queuing the command.
    fn write(&mut self, action: &[f32; ACT]);
}

/// A byte stream to the other end of the link (a UART).
pub trait Serial {
    /// The next received byte, if one is waiting.
    ///
    /// MUST NOT block. Bytes MUST come out in the order they arrived; a byte lost in the
    /// hardware (overrun) is simply absent, and the link's framing detects the damage.
    fn read_byte(&mut self) -> Option<u8>;

    /// Sends `bytes` in order.
    ///
    /// MAY block until every byte is queued to the hardware. MUST NOT fail: a byte that cannot
    /// be delivered is lost, and the far end's framing detects it.
    fn write(&mut self, bytes: &[u8]);
}
