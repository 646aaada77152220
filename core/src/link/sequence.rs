//! Sequence numbers: which frames were lost, repeated or arrived too late, and the link's
//! counters.

use serde::{Deserialize, Serialize};

use super::frame::FrameStats;

/// What one received sequence number says about the frames before it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SeqEvent {
    /// The first number seen since the tracker was reset.
    First,
    /// The number right after the previous one.
    Next,
    /// `lost` numbers were skipped: those frames never arrived (yet).
    Gap {
        /// How many numbers are missing between the previous one and this one.
        lost: u32,
    },
    /// A number at or before the newest one seen: a duplicate or a frame overtaken by a newer
    /// one. Its content is out of date.
    Stale,
}

/// Follows a stream of `u32` sequence numbers that count up by one per frame and wrap around.
///
/// A number is "newer" than the last one if it is at most `2^31 - 1` ahead (serial number
/// arithmetic, RFC 1982), so wrapping from `u32::MAX` to 0 is [`SeqEvent::Next`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SeqTracker {
    newest: Option<u32>,
}

impl SeqTracker {
    /// A tracker that has seen nothing.
    pub const fn new() -> Self {
        Self { newest: None }
    }

    /// Classifies `seq` and remembers it if it is the newest.
    pub fn observe(&mut self, seq: u32) -> SeqEvent {
        let Some(newest) = self.newest else {
            self.newest = Some(seq);
            return SeqEvent::First;
        };
        let ahead = seq.wrapping_sub(newest);
        if ahead == 0 || ahead > i32::MAX as u32 {
            return SeqEvent::Stale;
        }
        self.newest = Some(seq);
        match ahead {
            1 => SeqEvent::Next,
            _ => SeqEvent::Gap { lost: ahead - 1 },
        }
    }

    /// The newest number seen.
    pub fn newest(&self) -> Option<u32> {
        self.newest
    }
}

/// Every counter of one receiving end of the link.
///
/// A frame that arrives intact counts in `frames_ok`; a damaged one in one of the four
/// rejection counters (twice if a corrupted byte became `0x00` and split it). Sequence numbers
/// then tell what never arrived intact: `lost` counts the numbers skipped, which covers both
/// the frames dropped on the way and those rejected as damaged.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkStats {
    /// Frames decoded into a message.
    pub frames_ok: u32,
    /// Runs longer than the receive buffer, discarded.
    pub oversize: u32,
    /// Runs that were not valid COBS.
    pub cobs: u32,
    /// Runs whose CRC did not match.
    pub crc: u32,
    /// Runs with a good CRC that were not a valid message.
    pub decode: u32,
    /// Sequence numbers skipped: frames dropped on the way or rejected as damaged.
    pub lost: u32,
    /// Frames that arrived after a newer one (duplicates, reordering).
    pub stale: u32,
    /// Frames that arrived in order but after the tick of their period had passed.
    pub late: u32,
    /// Valid messages this end does not take (e.g. an `Action` sent to the device, or
    /// observations while in MDP mode).
    pub unexpected: u32,
}

impl LinkStats {
    /// All frames rejected by the decoder.
    pub fn bad_frames(&self) -> u32 {
        self.oversize
            .saturating_add(self.cobs)
            .saturating_add(self.crc)
            .saturating_add(self.decode)
    }

    /// Copies the frame decoder's counters in.
    pub fn set_frames(&mut self, frames: &FrameStats) {
        self.frames_ok = frames.ok;
        self.oversize = frames.oversize;
        self.cobs = frames.cobs;
        self.crc = frames.crc;
        self.decode = frames.decode;
    }

    /// Counts what a sequence number said (a gap as lost frames, a stale number as stale).
    pub fn count_seq(&mut self, event: SeqEvent) {
        match event {
            SeqEvent::First | SeqEvent::Next => {}
            SeqEvent::Gap { lost } => self.lost = self.lost.saturating_add(lost),
            SeqEvent::Stale => self.stale = self.stale.saturating_add(1),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn consecutive_numbers_are_next_and_a_jump_is_a_gap() {
        let mut t = SeqTracker::new();
        assert_eq!(t.observe(10), SeqEvent::First);
        assert_eq!(t.observe(11), SeqEvent::Next);
        assert_eq!(t.observe(15), SeqEvent::Gap { lost: 3 });
        assert_eq!(t.newest(), Some(15));
    }

    #[test]
    fn repeated_and_older_numbers_are_stale_and_not_remembered() {
        let mut t = SeqTracker::new();
        t.observe(5);
        assert_eq!(t.observe(5), SeqEvent::Stale);
        assert_eq!(t.observe(3), SeqEvent::Stale);
        assert_eq!(t.observe(6), SeqEvent::Next);
    }

    #[test]
    fn the_counter_wraps_around() {
        let mut t = SeqTracker::new();
        t.observe(u32::MAX - 1);
        assert_eq!(t.observe(u32::MAX), SeqEvent::Next);
        assert_eq!(t.observe(0), SeqEvent::Next);
        assert_eq!(t.observe(2), SeqEvent::Gap { lost: 1 });
        assert_eq!(t.observe(u32::MAX), SeqEvent::Stale);
    }

    #[test]
    fn link_stats_count_gaps_and_stale_frames() {
        let mut s = LinkStats::default();
        s.count_seq(SeqEvent::Gap { lost: 2 });
        s.count_seq(SeqEvent::Stale);
        s.count_seq(SeqEvent::Next);
        assert_eq!((s.lost, s.stale), (2, 1));
    }
}
