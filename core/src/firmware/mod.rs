//! The firmware that runs on the controller board, written once for every board: the
//! simulated one (rlfc-firmware-sim, on the host) and the emulated Cortex-M4F
//! (firmware-sim/qemu). A board feeds it received bytes with `on_byte`; it answers over the
//! board's serial port.
//!
//! - [`ControlFirmware`]: a policy in the [`crate::control::ControlLoop`], driven by
//!   observation and tick frames.
//! - [`MdpFirmware`]: online tabular Q-learning of a finite MDP from (state, reward) frames.

mod control;
mod mdp;

pub use control::ControlFirmware;
pub use mdp::{MdpFirmware, online_options};

use crate::control::{Clock, Serial};
use crate::link::{MAX_FRAME, Message, ServiceStats, encode_frame};

/// What the firmware needs from its board: a clock and a serial port, and optionally a stack
/// measurement.
pub trait Board: Clock + Serial {
    /// Peak stack use so far, bytes, or 0 when the board cannot measure it.
    fn stack_peak_bytes(&self) -> u32 {
        0
    }
}

/// Firmware driven by the bytes its board receives.
pub trait Firmware {
    /// Handles received bytes, in order; at the end of each frame, acts on it and writes any
    /// reply to the board's serial port. A frame may be split across calls.
    fn on_bytes<B: Board>(&mut self, bytes: &[u8], board: &mut B);

    /// [`Firmware::on_bytes`] for one byte.
    fn on_byte<B: Board>(&mut self, byte: u8, board: &mut B) {
        self.on_bytes(&[byte], board);
    }
}

/// Encodes `message` into `frame` and writes it to the serial port. A message that does not fit
/// a frame is a bug in this crate (every message is tested to fit); it is dropped rather than
/// panicking, and the host notices the missing reply. The buffer belongs to the firmware, so
/// that a reply costs no zeroing of a fresh one.
fn send(board: &mut impl Board, message: &Message, frame: &mut [u8; MAX_FRAME]) {
    if let Ok(n) = encode_frame(message, frame) {
        board.write(frame.get(..n).unwrap_or_default());
    }
}

/// The buffer a firmware writes its reply frames in, word-aligned: a board that copies a frame
/// out (to a DMA buffer, or RAM in the period firmware) then copies whole words from the start.
#[repr(C, align(4))]
struct TxBuffer([u8; MAX_FRAME]);

impl TxBuffer {
    const fn new() -> Self {
        Self([0; MAX_FRAME])
    }
}

/// `us` microseconds in ticks of a `hz` clock, rounded down.
fn ticks_from_us(us: u32, hz: u32) -> u64 {
    u64::from(us) * u64::from(hz) / 1_000_000
}

/// Times the answers to ticks.
#[derive(Clone, Copy, Debug)]
struct ServiceTimer(ServiceStats);

impl ServiceTimer {
    const fn new() -> Self {
        Self(ServiceStats {
            count: 0,
            worst_ticks: 0,
            total_ticks: 0,
        })
    }

    fn record(&mut self, start: u64, end: u64) {
        let ticks = end.saturating_sub(start);
        let s = &mut self.0;
        s.count = s.count.saturating_add(1);
        s.worst_ticks = s.worst_ticks.max(ticks);
        s.total_ticks = s.total_ticks.saturating_add(ticks);
    }

    fn stats(&self) -> ServiceStats {
        self.0
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::link::FrameDecoder;
    use core::cell::Cell;

    /// A board whose clock advances 7 ticks per read and whose serial port records what the
    /// firmware writes.
    #[derive(Default)]
    pub(crate) struct TestBoard {
        pub now: Cell<u64>,
        pub written: std::vec::Vec<u8>,
        pub stack: u32,
    }

    impl TestBoard {
        /// Decodes and takes everything written so far.
        pub fn replies(&mut self) -> std::vec::Vec<Message> {
            let mut decoder = FrameDecoder::<{ crate::link::FRAME_CAPACITY }>::new();
            let out = self
                .written
                .iter()
                .filter_map(|&b| decoder.push(b))
                .map(|r| r.unwrap())
                .collect();
            self.written.clear();
            out
        }
    }

    impl Clock for TestBoard {
        fn hz(&self) -> u32 {
            1_000_000
        }
        fn now(&self) -> u64 {
            let t = self.now.get();
            self.now.set(t + 7);
            t
        }
    }

    impl Serial for TestBoard {
        fn read_byte(&mut self) -> Option<u8> {
            None
        }
        fn write(&mut self, bytes: &[u8]) {
            self.written.extend_from_slice(bytes);
        }
    }

    impl Board for TestBoard {
        fn stack_peak_bytes(&self) -> u32 {
            self.stack
        }
    }

    #[test]
    fn microseconds_convert_to_ticks() {
        assert_eq!(ticks_from_us(25_000, 25_000_000), 625_000);
        assert_eq!(ticks_from_us(u32::MAX, u32::MAX), 18_446_744_065_119);
    }
}
