//! Framing: a [`Message`] on the wire, and a streaming decoder that never panics.
//!
//! A frame is
//!
//! ```text
//! 0x00 | COBS( postcard(message) ++ crc32c(postcard(message)) as 4 bytes little-endian ) | 0x00
//! ```
//!
//! COBS (consistent overhead byte stuffing) removes every zero byte from the encoded part, so
//! `0x00` only ever delimits frames: a receiver that joins in the middle of a stream, or loses
//! bytes, resynchronizes at the next zero. The leading zero closes whatever garbage preceded the
//! frame, so one damaged frame never takes its neighbour down with it; an empty frame (two zeros
//! in a row) is not an error. The CRC is CRC-32C (Castagnoli, the `CRC_32_ISCSI` entry of the
//! `crc` crate's catalog): polynomial `0x1EDC6F41`, reflected input and output, initial value
//! and final XOR `0xFFFFFFFF`, check value `0xE3069283` for `b"123456789"`. Its Hamming distance
//! of 6 on frames this short detects every error of up to 5 bits, and a random corruption with
//! probability `1 - 2^-32`.

use crc::{CRC_32_ISCSI, Crc};

use super::message::Message;

/// The frame CRC: CRC-32C, table-driven (a 1 KiB table, in flash on the device).
pub const FRAME_CRC: Crc<u32> = Crc::<u32>::new(&CRC_32_ISCSI);

/// Bytes of the CRC at the end of the decoded payload.
pub const CRC_LEN: usize = 4;

/// Largest postcard encoding of a [`Message`] the link carries, bytes.
pub const MAX_PAYLOAD: usize = 250;

/// Largest COBS-encoded part of a frame (payload and CRC, stuffed), bytes.
pub const MAX_ENCODED: usize = cobs::max_encoding_length(MAX_PAYLOAD + CRC_LEN);

/// Largest whole frame with both delimiters, bytes: the size of an encode buffer.
pub const MAX_FRAME: usize = MAX_ENCODED + 2;

/// A frame could not be written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum EncodeError {
    /// The message's postcard encoding is longer than [`MAX_PAYLOAD`].
    PayloadTooLong,
    /// The output buffer is shorter than the frame (at most [`MAX_FRAME`] bytes).
    BufferTooSmall,
}

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::PayloadTooLong => write!(f, "message longer than {MAX_PAYLOAD} bytes"),
            Self::BufferTooSmall => write!(f, "frame buffer too small (need {MAX_FRAME} bytes)"),
        }
    }
}

/// A received frame was rejected; each kind is counted in [`FrameStats`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum FrameError {
    /// More bytes than the decoder's buffer arrived before a delimiter; they were discarded up
    /// to the next `0x00`.
    Oversize,
    /// The bytes between two delimiters are not valid COBS, or decode to fewer bytes than a
    /// CRC.
    Cobs,
    /// The CRC does not match the payload.
    Crc,
    /// The CRC matches but the payload is not a postcard [`Message`] (e.g. an unknown variant
    /// or a vector longer than its capacity).
    Decode,
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Oversize => "frame longer than the receive buffer",
            Self::Cobs => "invalid COBS stuffing",
            Self::Crc => "CRC mismatch",
            Self::Decode => "payload is not a valid message",
        })
    }
}

/// Writes `message` as one frame (both delimiters included) at the start of `out` and returns
/// its length in bytes.
///
/// ```
/// use rlfc_core::link::{encode_frame, Message, Tick, MAX_FRAME};
/// let mut out = [0u8; MAX_FRAME];
/// let n = encode_frame(&Message::Tick(Tick { seq: 1 }), &mut out).unwrap();
/// // 0x00, COBS of [3 (variant), 1 (seq), 4 CRC bytes], 0x00.
/// assert_eq!(n, 2 + 1 + 6);
/// assert_eq!((out[0], out[n - 1]), (0, 0));
/// assert!(out[1..n - 1].iter().all(|&b| b != 0));
/// ```
pub fn encode_frame(message: &Message, out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut payload = [0u8; MAX_PAYLOAD + CRC_LEN];
    let used = postcard::to_slice(message, &mut payload[..MAX_PAYLOAD])
        .map_err(|_| EncodeError::PayloadTooLong)?
        .len();
    let crc = FRAME_CRC.checksum(&payload[..used]);
    payload[used..used + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let body = &payload[..used + CRC_LEN];

    let (first, rest) = out.split_first_mut().ok_or(EncodeError::BufferTooSmall)?;
    *first = 0;
    let stuffed = cobs::try_encode(body, rest).map_err(|_| EncodeError::BufferTooSmall)?;
    *rest.get_mut(stuffed).ok_or(EncodeError::BufferTooSmall)? = 0;
    Ok(stuffed + 2)
}

/// Counters of a [`FrameDecoder`]: every non-empty run of bytes between delimiters lands in
/// exactly one of them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameStats {
    /// Frames decoded into a message.
    pub ok: u32,
    /// Runs discarded as [`FrameError::Oversize`].
    pub oversize: u32,
    /// Runs rejected as [`FrameError::Cobs`].
    pub cobs: u32,
    /// Runs rejected as [`FrameError::Crc`].
    pub crc: u32,
    /// Runs rejected as [`FrameError::Decode`].
    pub decode: u32,
}

impl FrameStats {
    /// All rejected runs.
    pub fn bad(&self) -> u32 {
        self.oversize
            .saturating_add(self.cobs)
            .saturating_add(self.crc)
            .saturating_add(self.decode)
    }

    fn count(&mut self, result: &Result<Message, FrameError>) {
        let counter = match result {
            Ok(_) => &mut self.ok,
            Err(FrameError::Oversize) => &mut self.oversize,
            Err(FrameError::Cobs) => &mut self.cobs,
            Err(FrameError::Crc) => &mut self.crc,
            Err(FrameError::Decode) => &mut self.decode,
        };
        *counter = counter.saturating_add(1);
    }
}

/// Receive buffer size that holds any frame the link sends.
pub const FRAME_CAPACITY: usize = MAX_ENCODED;

/// Streaming frame decoder with a fixed `CAP`-byte buffer: feed it bytes as they arrive, one
/// at a time; at each delimiter that closes a non-empty run it returns the decoded message or
/// why the run was rejected. Any byte stream is fine: nothing panics, nothing allocates, and
/// every bad run is counted once in [`FrameDecoder::stats`].
#[derive(Clone, Debug)]
pub struct FrameDecoder<const CAP: usize = FRAME_CAPACITY> {
    buf: [u8; CAP],
    len: usize,
    overflowed: bool,
    stats: FrameStats,
}

impl<const CAP: usize> Default for FrameDecoder<CAP> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const CAP: usize> FrameDecoder<CAP> {
    /// An empty decoder (a `const fn`, so it can live in a `static`).
    pub const fn new() -> Self {
        Self {
            buf: [0; CAP],
            len: 0,
            overflowed: false,
            stats: FrameStats {
                ok: 0,
                oversize: 0,
                cobs: 0,
                crc: 0,
                decode: 0,
            },
        }
    }

    /// Feeds one received byte. Returns `Some` when the byte is a delimiter closing a non-empty
    /// run: the message, or the reason it was rejected.
    pub fn push(&mut self, byte: u8) -> Option<Result<Message, FrameError>> {
        if byte != 0 {
            match self.buf.get_mut(self.len) {
                Some(slot) if !self.overflowed => {
                    *slot = byte;
                    self.len += 1;
                }
                _ => self.overflowed = true,
            }
            return None;
        }
        if self.len == 0 && !self.overflowed {
            return None;
        }
        let result = if self.overflowed {
            Err(FrameError::Oversize)
        } else {
            decode_run(&mut self.buf[..self.len])
        };
        self.len = 0;
        self.overflowed = false;
        self.stats.count(&result);
        Some(result)
    }

    /// Counters since creation or the last [`FrameDecoder::reset_stats`].
    pub fn stats(&self) -> &FrameStats {
        &self.stats
    }

    /// Zeroes the counters (a partly received frame is kept).
    pub fn reset_stats(&mut self) {
        self.stats = FrameStats::default();
    }
}

/// Decodes the stuffed bytes of one frame (without delimiters) in place.
fn decode_run(run: &mut [u8]) -> Result<Message, FrameError> {
    let len = cobs::decode_in_place(run).map_err(|_| FrameError::Cobs)?;
    let body = run.get(..len).ok_or(FrameError::Cobs)?;
    let split = len.checked_sub(CRC_LEN).ok_or(FrameError::Cobs)?;
    let (payload, crc) = body.split_at(split);
    let crc = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    if FRAME_CRC.checksum(payload) != crc {
        return Err(FrameError::Crc);
    }
    let (message, rest) =
        postcard::take_from_bytes::<Message>(payload).map_err(|_| FrameError::Decode)?;
    if !rest.is_empty() {
        return Err(FrameError::Decode);
    }
    Ok(message)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::message::*;
    use heapless::Vec;
    use proptest::prelude::*;

    fn frame(message: &Message) -> std::vec::Vec<u8> {
        let mut out = [0u8; MAX_FRAME];
        let n = encode_frame(message, &mut out).unwrap();
        out[..n].to_vec()
    }

    #[test]
    fn a_tick_frame_is_the_bytes_docs_firmware_md_shows() {
        // postcard 03 05, CRC-32C 0xF077CB57 little-endian, COBS, delimiters.
        assert_eq!(
            frame(&Message::Tick(Tick { seq: 5 })),
            [0x00, 0x07, 0x03, 0x05, 0x57, 0xCB, 0x77, 0xF0, 0x00]
        );
    }

    fn observation(seq: u32, values: &[f32]) -> Message {
        Message::Observation(Observation {
            seq,
            time_us: seq.wrapping_mul(25_000),
            sensor_fault: false,
            values: Vec::from_slice(values).unwrap(),
        })
    }

    fn feed<const CAP: usize>(
        decoder: &mut FrameDecoder<CAP>,
        bytes: &[u8],
    ) -> std::vec::Vec<Result<Message, FrameError>> {
        bytes.iter().filter_map(|&b| decoder.push(b)).collect()
    }

    #[test]
    fn crc_is_crc32c_with_its_catalog_check_value() {
        assert_eq!(FRAME_CRC.checksum(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn tick_frame_has_the_documented_bytes() {
        // postcard: variant 3, seq 300 as varint [0xAC, 0x02].
        let payload = [3u8, 0xAC, 0x02];
        let crc = FRAME_CRC.checksum(&payload).to_le_bytes();
        let mut body = payload.to_vec();
        body.extend_from_slice(&crc);
        let mut stuffed = [0u8; 16];
        let n = cobs::encode(&body, &mut stuffed);
        let mut expected = vec![0u8];
        expected.extend_from_slice(&stuffed[..n]);
        expected.push(0);
        assert_eq!(frame(&Message::Tick(Tick { seq: 300 })), expected);
    }

    #[test]
    fn every_message_kind_round_trips() {
        let messages = [
            Message::Hello(Hello {
                protocol: PROTOCOL_VERSION,
                mode: Mode::Control,
                obs_dim: 22,
                act_dim: 6,
                fixed_point: true,
                status: ConfigStatus::WrongDims,
            }),
            Message::Config(Config {
                mode: Mode::Mdp,
                obs_dim: 8,
                act_dim: 2,
                sample_time_us: 25_000,
                deadline_us: 20_000,
                seed: u64::MAX,
            }),
            observation(7, &[0.0, -1.5, f32::MAX, 1e-30]),
            Message::Tick(Tick { seq: u32::MAX }),
            Message::Action(Action {
                seq: 7,
                source: ActionSource::Safe(crate::control::SafeReason::NonFiniteObservation),
                values: Vec::from_slice(&[0.25; MAX_ACT]).unwrap(),
            }),
            Message::StatsRequest,
            Message::Stats(Stats::default()),
            Message::MdpState(MdpState {
                seq: 1,
                transition: 2,
                state: 3,
                reward: -1.0,
                start: false,
                terminal: true,
            }),
            Message::MdpAction(MdpAction {
                seq: 1,
                transition: None,
                action: 1,
            }),
            Message::MdpPolicyRequest,
            Message::MdpPolicy(MdpPolicy {
                greedy: Vec::from_slice(&[1; MAX_MDP_STATES]).unwrap(),
                values: Vec::from_slice(&[-3.5; MAX_MDP_STATES]).unwrap(),
            }),
        ];
        let mut stream = std::vec::Vec::new();
        for m in &messages {
            stream.extend(frame(m));
        }
        let mut decoder = FrameDecoder::<FRAME_CAPACITY>::new();
        let decoded: std::vec::Vec<_> = feed(&mut decoder, &stream)
            .into_iter()
            .map(Result::unwrap)
            .collect();
        assert_eq!(decoded, messages);
        assert_eq!(decoder.stats().ok as usize, messages.len());
        assert_eq!(decoder.stats().bad(), 0);
    }

    #[test]
    fn largest_messages_fit_the_payload_limit() {
        let mut stats = Stats {
            clock_hz: u32::MAX,
            stack_peak_bytes: u32::MAX,
            ..Stats::default()
        };
        stats.link.frames_ok = u32::MAX;
        stats.link.oversize = u32::MAX;
        stats.link.cobs = u32::MAX;
        stats.link.crc = u32::MAX;
        stats.link.decode = u32::MAX;
        stats.link.lost = u32::MAX;
        stats.link.stale = u32::MAX;
        stats.link.late = u32::MAX;
        stats.link.unexpected = u32::MAX;
        stats.control = crate::control::LoopStats::saturated_for_tests();
        stats.mdp = MdpStats {
            episodes: u32::MAX,
            updates: u32::MAX,
            repeats: u32::MAX,
            missing: u32::MAX,
            broken_transitions: u32::MAX,
        };
        stats.service = ServiceStats {
            count: u32::MAX,
            worst_ticks: u64::MAX,
            total_ticks: u64::MAX,
        };
        let full_obs = observation(u32::MAX, &[f32::MIN; MAX_OBS]);
        for m in [Message::Stats(stats), full_obs] {
            let bytes = frame(&m);
            assert!(bytes.len() <= MAX_FRAME);
            let mut decoder = FrameDecoder::<FRAME_CAPACITY>::new();
            assert_eq!(feed(&mut decoder, &bytes), [Ok(m)]);
        }
    }

    #[test]
    fn a_too_short_output_buffer_is_an_error() {
        let mut out = [0u8; 5];
        assert_eq!(
            encode_frame(&observation(1, &[1.0; 4]), &mut out),
            Err(EncodeError::BufferTooSmall)
        );
        assert_eq!(
            encode_frame(&Message::StatsRequest, &mut []),
            Err(EncodeError::BufferTooSmall)
        );
    }

    #[test]
    fn a_flipped_byte_is_a_crc_or_cobs_error_and_the_next_frame_survives() {
        let good = frame(&observation(1, &[0.5, 0.25]));
        for i in 1..good.len() - 1 {
            let mut bad = good.clone();
            bad[i] ^= 0x10;
            let mut stream = bad;
            stream.extend(frame(&Message::Tick(Tick { seq: 1 })));
            let mut decoder = FrameDecoder::<FRAME_CAPACITY>::new();
            let results = feed(&mut decoder, &stream);
            assert_eq!(results.len(), 2, "byte {i}");
            assert!(matches!(
                results[0],
                Err(FrameError::Crc | FrameError::Cobs)
            ));
            assert_eq!(results[1], Ok(Message::Tick(Tick { seq: 1 })));
        }
    }

    #[test]
    fn an_oversize_run_is_counted_once_and_the_decoder_recovers() {
        let mut decoder = FrameDecoder::<16>::new();
        let mut stream = vec![0x55u8; 100];
        stream.extend(frame(&Message::Tick(Tick { seq: 9 })));
        let results = feed(&mut decoder, &stream);
        assert_eq!(
            results,
            [
                Err(FrameError::Oversize),
                Ok(Message::Tick(Tick { seq: 9 }))
            ]
        );
        assert_eq!(decoder.stats().oversize, 1);
        assert_eq!(decoder.stats().ok, 1);
    }

    #[test]
    fn a_valid_crc_over_an_unknown_variant_is_a_decode_error() {
        let payload = [200u8, 1, 2];
        let mut body = payload.to_vec();
        body.extend_from_slice(&FRAME_CRC.checksum(&payload).to_le_bytes());
        let mut stuffed = [0u8; 16];
        let n = cobs::encode(&body, &mut stuffed);
        let mut decoder = FrameDecoder::<FRAME_CAPACITY>::new();
        let mut stream = stuffed[..n].to_vec();
        stream.push(0);
        assert_eq!(feed(&mut decoder, &stream), [Err(FrameError::Decode)]);
    }

    #[test]
    fn empty_frames_are_ignored() {
        let mut decoder = FrameDecoder::<FRAME_CAPACITY>::new();
        assert!(feed(&mut decoder, &[0, 0, 0, 0]).is_empty());
        assert_eq!(*decoder.stats(), FrameStats::default());
    }

    proptest! {
        #[test]
        fn random_bytes_never_panic_and_every_run_is_counted(
            bytes in proptest::collection::vec(any::<u8>(), 0..2000)
        ) {
            let mut decoder = FrameDecoder::<64>::new();
            let results = feed(&mut decoder, &bytes);
            let s = *decoder.stats();
            prop_assert_eq!(results.len() as u32, s.ok + s.bad());
        }

        #[test]
        fn mutated_streams_never_panic_and_intact_frames_all_arrive(
            seqs in proptest::collection::vec(any::<u32>(), 1..40),
            mutations in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..20),
        ) {
            let mut stream = std::vec::Vec::new();
            let mut spans = std::vec::Vec::new();
            for &seq in &seqs {
                let start = stream.len();
                stream.extend(frame(&observation(seq, &[seq as f32, -1.0, 0.5])));
                spans.push(start..stream.len());
            }
            let mut touched = vec![false; seqs.len()];
            for &(at, value) in &mutations {
                let at = at % stream.len();
                stream[at] = value;
                if let Some(i) = spans.iter().position(|r| r.contains(&at)) {
                    touched[i] = true;
                }
            }
            let mut decoder = FrameDecoder::<FRAME_CAPACITY>::new();
            let results = feed(&mut decoder, &stream);
            let s = *decoder.stats();
            prop_assert_eq!(results.len() as u32, s.ok + s.bad());
            let received: std::vec::Vec<u32> = results
                .iter()
                .filter_map(|r| match r {
                    Ok(Message::Observation(o)) => Some(o.seq),
                    _ => None,
                })
                .collect();
            // Every frame nobody touched arrives, in order.
            let mut it = received.iter();
            for (i, &seq) in seqs.iter().enumerate() {
                if !touched[i] {
                    prop_assert!(it.any(|&r| r == seq), "frame {} lost", i);
                }
            }
        }
    }
}
