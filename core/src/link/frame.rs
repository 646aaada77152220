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

use crate::control::SafeReason;

use super::message::{ActionSource, MAX_ACT, MAX_OBS, Message, Observation, Tick};

/// Bytes of the CRC at the end of the decoded payload.
pub const CRC_LEN: usize = 4;

/// Largest postcard encoding of a [`Message`] the link carries, bytes.
pub const MAX_PAYLOAD: usize = 250;

/// Largest COBS-encoded part of a frame (payload and CRC, stuffed), bytes.
pub const MAX_ENCODED: usize = cobs::max_encoding_length(MAX_PAYLOAD + CRC_LEN);

/// Largest whole frame with both delimiters, bytes: the size of an encode buffer.
pub const MAX_FRAME: usize = MAX_ENCODED + 2;

/// CRC-32C's polynomial `0x1EDC6F41`, bit-reversed (the CRC is computed least significant bit
/// first).
const CRC32C_REFLECTED: u32 = 0x82F6_3B78;

/// `CRC32C_Tk[b]`: the CRC register contribution of byte `b` followed by `k` zero bytes
/// (slicing by 4: four table lookups per 32-bit word). 4 KiB, in flash on the device. Four
/// statics rather than one array of four: each then gets a base register of its own in the
/// word loop, and a lookup is one load with a scaled index (not an add and a load at a
/// constant offset from one base).
static CRC32C_T0: [u32; 256] = CRC32C_TABLES[0];
static CRC32C_T1: [u32; 256] = CRC32C_TABLES[1];
static CRC32C_T2: [u32; 256] = CRC32C_TABLES[2];
static CRC32C_T3: [u32; 256] = CRC32C_TABLES[3];
const CRC32C_TABLES: [[u32; 256]; 4] = crc32c_tables();

const fn crc32c_tables() -> [[u32; 256]; 4] {
    let mut t = [[0u32; 256]; 4];
    let mut b = 0;
    while b < 256 {
        let mut c = b as u32;
        let mut bit = 0;
        while bit < 8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ CRC32C_REFLECTED
            } else {
                c >> 1
            };
            bit += 1;
        }
        t[0][b] = c;
        b += 1;
    }
    let mut k = 1;
    while k < 4 {
        let mut b = 0;
        while b < 256 {
            let prev = t[k - 1][b];
            t[k][b] = (prev >> 8) ^ t[0][(prev & 0xFF) as usize];
            b += 1;
        }
        k += 1;
    }
    t
}

/// The CRC-32C register (initial value `0xFFFFFFFF`, no final XOR) after `bytes`, from `crc`.
/// Not inlined, so that the four table addresses stay in registers.
#[inline(never)]
fn crc32c_update(mut crc: u32, bytes: &[u8]) -> u32 {
    let (words, tail) = bytes.as_chunks::<4>();
    for word in words {
        crc = crc32c_word(crc, u32::from_le_bytes(*word));
    }
    for &b in tail {
        crc = crc32c_byte(crc, b);
    }
    crc
}

/// The register after the 4 bytes of `word` (little-endian) from `crc`: slicing by 4.
#[inline(always)]
fn crc32c_word(crc: u32, word: u32) -> u32 {
    let x = crc ^ word;
    CRC32C_T3[(x & 0xFF) as usize]
        ^ CRC32C_T2[((x >> 8) & 0xFF) as usize]
        ^ CRC32C_T1[((x >> 16) & 0xFF) as usize]
        ^ CRC32C_T0[(x >> 24) as usize]
}

/// The register after one byte from `crc`.
#[inline(always)]
fn crc32c_byte(crc: u32, byte: u8) -> u32 {
    CRC32C_T0[((crc ^ u32::from(byte)) & 0xFF) as usize] ^ (crc >> 8)
}

/// Whether any of the 4 bytes of `word` is zero: `b - 1` sets bit 7 of a byte with bit 7 clear
/// only when `b` is zero or a borrow comes from a zero byte below it.
#[inline(always)]
fn has_zero_byte(word: u32) -> bool {
    word.wrapping_sub(0x0101_0101) & !word & 0x8080_8080 != 0
}

/// CRC-32C (Castagnoli) of `bytes`: the CRC at the end of every frame's payload.
pub fn crc32c(bytes: &[u8]) -> u32 {
    !crc32c_update(!0, bytes)
}

/// The register after a payload followed by its CRC (little-endian): the same constant for every
/// payload, so a receiver checks a frame in one pass over payload and CRC.
const CRC32C_RESIDUE: u32 = {
    // The register over `[0, crc32c([0])]`, computed bit by bit (no table in a const).
    let mut crc = !0u32;
    let mut bytes = [0u8; 5];
    let mut i = 0;
    while i < 5 {
        if i == 1 {
            // crc32c([0]) = !register after one zero byte.
            let le = (!crc).to_le_bytes();
            bytes[1] = le[0];
            bytes[2] = le[1];
            bytes[3] = le[2];
            bytes[4] = le[3];
        }
        crc ^= bytes[i] as u32;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ CRC32C_REFLECTED
            } else {
                crc >> 1
            };
            bit += 1;
        }
        i += 1;
    }
    crc
};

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
/// The payload is serialized in place at `out[2..]`, its CRC appended, and the stuffing done in
/// place: every zero becomes the distance to the next one, `out[1]` the distance to the first
/// (a payload with a run of 254 non-zero bytes, which needs extra code bytes, is stuffed by the
/// `cobs` crate from a copy instead).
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
    let room = out.len().saturating_sub(2 + CRC_LEN + 1).min(MAX_PAYLOAD);
    let body = out
        .get_mut(2..2 + room)
        .ok_or(EncodeError::BufferTooSmall)?;
    let used = match postcard::to_slice(message, body) {
        Ok(payload) => payload.len(),
        // Too long for the buffer or for the link: say which.
        Err(_) if room == MAX_PAYLOAD => return Err(EncodeError::PayloadTooLong),
        Err(_) => return Err(EncodeError::BufferTooSmall),
    };
    seal_frame(out, used)
}

/// Makes the `used` payload bytes at `out[2..]` a frame: appends their CRC, stuffs, and writes
/// the delimiters; the frame's length.
fn seal_frame(out: &mut [u8], used: usize) -> Result<usize, EncodeError> {
    let end = 2 + used + CRC_LEN;
    let crc = crc32c(out.get(2..2 + used).ok_or(EncodeError::BufferTooSmall)?);
    out.get_mut(2 + used..end)
        .ok_or(EncodeError::BufferTooSmall)?
        .copy_from_slice(&crc.to_le_bytes());
    if stuff_in_place(out.get_mut(..end + 1).ok_or(EncodeError::BufferTooSmall)?) {
        Ok(end + 1)
    } else {
        stuff_from_copy(out, used + CRC_LEN)
    }
}

/// The general stuffing of the `body` bytes at `out[2..]` (payload and CRC), from a copy: for
/// runs of 254 non-zero bytes or more, which need a code byte of their own.
fn stuff_from_copy(out: &mut [u8], body: usize) -> Result<usize, EncodeError> {
    let mut copy = [0u8; MAX_PAYLOAD + CRC_LEN];
    let copy = copy.get_mut(..body).ok_or(EncodeError::BufferTooSmall)?;
    copy.copy_from_slice(out.get(2..2 + body).ok_or(EncodeError::BufferTooSmall)?);
    let (first, rest) = out.split_first_mut().ok_or(EncodeError::BufferTooSmall)?;
    *first = 0;
    let stuffed = cobs::try_encode(copy, rest).map_err(|_| EncodeError::BufferTooSmall)?;
    *rest.get_mut(stuffed).ok_or(EncodeError::BufferTooSmall)? = 0;
    Ok(stuffed + 2)
}

/// COBS-stuffs `frame[2..len - 1]` in place, `frame[1]` being the first code and `frame[0]`
/// and `frame[len - 1]` the delimiters; `false` (frame unchanged but for its delimiters) when a
/// run of non-zero bytes is too long for one code.
fn stuff_in_place(frame: &mut [u8]) -> bool {
    let end = frame.len().saturating_sub(1);
    let mut code_at = 1;
    for at in 2..end {
        if frame.get(at) == Some(&0) {
            let distance = at - code_at;
            if distance > 254 {
                return false;
            }
            if let Some(code) = frame.get_mut(code_at) {
                *code = distance as u8;
            }
            code_at = at;
        }
    }
    let distance = end - code_at;
    if distance > 254 {
        return false;
    }
    if let Some(code) = frame.get_mut(code_at) {
        *code = distance as u8;
    }
    if let Some(first) = frame.first_mut() {
        *first = 0;
    }
    if let Some(last) = frame.last_mut() {
        *last = 0;
    }
    true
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

    fn count<T>(&mut self, result: &Result<T, FrameError>) {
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
/// at a time or in slices; at each delimiter that closes a non-empty run it returns the decoded
/// message or why the run was rejected. Any byte stream is fine: nothing panics, nothing
/// allocates, and every bad run is counted once in [`FrameDecoder::stats`].
///
/// A frame that arrives whole in one slice (from its first code to its delimiter) is unstuffed
/// in bulk, one copy and one CRC pass whatever its number of COBS groups; otherwise the
/// stuffing is undone and the CRC computed as the bytes arrive, four at a time within a group.
/// Either way the buffer holds the decoded payload and CRC, and the results are the same (the
/// tests compare both with a reference decoder).
#[derive(Clone, Debug)]
pub struct FrameDecoder<const CAP: usize = FRAME_CAPACITY> {
    /// The decoded bytes of the frame so far (payload, then CRC).
    buf: [u8; CAP],
    run: Run,
    stats: FrameStats,
}

/// Where the decoder is in the current run of bytes (copied to locals while a slice is fed, so
/// that it stays in registers).
#[derive(Clone, Copy, Debug)]
struct Run {
    /// Decoded bytes in the buffer.
    len: usize,
    /// Stuffed bytes received since the last delimiter (a run of more than `CAP` is oversize).
    stuffed: usize,
    /// Bytes left in the current COBS group (0: the next byte is a code).
    group: u8,
    /// The current group ends in a zero (its code was below `0xFF`); written when another
    /// group follows, dropped at the end of the frame.
    zero: bool,
    /// The CRC-32C register over the decoded bytes so far.
    crc: u32,
}

impl Run {
    const START: Self = Self {
        len: 0,
        stuffed: 0,
        group: 0,
        zero: false,
        crc: !0,
    };

    /// Appends one decoded byte (within the buffer: `len <= stuffed <= CAP`).
    #[inline]
    fn emit(&mut self, buf: &mut [u8], byte: u8) {
        if let Some(slot) = buf.get_mut(self.len) {
            *slot = byte;
            self.len += 1;
            self.crc = crc32c_byte(self.crc, byte);
        }
    }

    /// Appends `data` up to its first zero (a delimiter), adding it to the CRC, and returns
    /// how many bytes it took: four at a time while a word holds no zero ([`copy_words`]), then
    /// byte by byte.
    #[inline]
    fn copy_group_bytes(&mut self, buf: &mut [u8], data: &[u8]) -> usize {
        let room = buf.get_mut(self.len..).unwrap_or_default();
        let n = data.len().min(room.len());
        let (data, room) = (
            data.get(..n).unwrap_or_default(),
            room.get_mut(..n).unwrap_or_default(),
        );
        let (mut crc, mut copied) = copy_words(self.crc, room, data);
        let (room, data) = (
            room.get_mut(copied..).unwrap_or_default(),
            data.get(copied..).unwrap_or_default(),
        );
        for (slot, &b) in room.iter_mut().zip(data) {
            if b == 0 {
                break;
            }
            *slot = b;
            crc = crc32c_byte(crc, b);
            copied += 1;
        }
        self.crc = crc;
        self.len += copied;
        copied
    }

    /// The result of a non-empty run closed at a delimiter, `CAP` the buffer's size.
    fn finish<T, const CAP: usize>(
        self,
        buf: &[u8],
        decode: impl FnOnce(&[u8]) -> Option<T>,
    ) -> Result<T, FrameError> {
        if self.stuffed > CAP {
            Err(FrameError::Oversize)
        } else if self.group != 0 || self.len < CRC_LEN {
            Err(FrameError::Cobs)
        } else if self.crc == CRC32C_RESIDUE {
            decode(buf.get(..self.len - CRC_LEN).unwrap_or_default()).ok_or(FrameError::Decode)
        } else {
            Err(FrameError::Crc)
        }
    }
}

/// Copies `data` to `room` four bytes at a time up to the first word that holds a zero (or the
/// end of either), adding them to the CRC register `crc`; the register and the bytes copied. A
/// function of its own so that the four table addresses stay in registers (inlined into the
/// decoder's loop, they were rebuilt at every word: 29 instructions a word against 21).
#[inline(never)]
fn copy_words(mut crc: u32, room: &mut [u8], data: &[u8]) -> (u32, usize) {
    let mut copied = 0;
    for (slot, word) in room
        .as_chunks_mut::<4>()
        .0
        .iter_mut()
        .zip(data.as_chunks::<4>().0)
    {
        let x = u32::from_le_bytes(*word);
        if has_zero_byte(x) {
            break;
        }
        *slot = *word;
        crc = crc32c_word(crc, x);
        copied += 4;
    }
    (crc, copied)
}

/// A whole frame at the start of `run` (its bytes up to the delimiter, at most `CAP` of them)
/// decoded into `buf` in bulk: `Some((decoded length, stuffed length))` when the delimiter is
/// there and the codes chain to it with no `0xFF` code among them; `None`, with nothing to
/// undo, for anything else (a frame cut by the end of the input, an oversize run, a code
/// running past the delimiter), which the byte-by-byte decoder then takes from the start.
///
/// Without `0xFF` codes every decoded byte sits one place before its stuffed byte, so the
/// frame is one copy of `run[1..]` up to the delimiter, then a zero at each later code's place:
/// the cost does not grow with the number of groups.
#[inline]
fn unstuff_whole<const CAP: usize>(buf: &mut [u8; CAP], run: &[u8]) -> Option<(usize, usize)> {
    let body = run.get(1..run.len().min(CAP + 1)).unwrap_or_default();
    let end = 1 + copy_until_zero(buf, body);
    if end > CAP || run.get(end) != Some(&0) {
        return None;
    }
    let mut at = 0;
    loop {
        let code = usize::from(*run.get(at)?);
        let next = at + code;
        if code == 0xFF || next > end {
            return None;
        }
        if next == end {
            return Some((end - 1, end));
        }
        *buf.get_mut(next - 1)? = 0;
        at = next;
    }
}

/// What the decoder makes of a whole frame's decoded bytes (payload and CRC): the same as the
/// byte-by-byte decoder's [`Run::finish`].
fn whole_frame_result<T>(
    body: &[u8],
    decode: impl FnOnce(&[u8]) -> Option<T>,
) -> Result<T, FrameError> {
    if body.len() < CRC_LEN {
        Err(FrameError::Cobs)
    } else if crc32c_update(!0, body) == CRC32C_RESIDUE {
        decode(body.get(..body.len() - CRC_LEN).unwrap_or_default()).ok_or(FrameError::Decode)
    } else {
        Err(FrameError::Crc)
    }
}

/// Copies `data` to `room` up to the first zero in `data` (or the end of either) and returns
/// how many bytes it copied: four at a time while a word holds no zero, then byte by byte. Not
/// inlined, so that its constant stays in a register.
#[inline(never)]
fn copy_until_zero(room: &mut [u8], data: &[u8]) -> usize {
    let n = data.len().min(room.len());
    let (room, data) = (
        room.get_mut(..n).unwrap_or_default(),
        data.get(..n).unwrap_or_default(),
    );
    let mut copied = 0;
    for (slot, word) in room
        .as_chunks_mut::<4>()
        .0
        .iter_mut()
        .zip(data.as_chunks::<4>().0)
    {
        if has_zero_byte(u32::from_le_bytes(*word)) {
            break;
        }
        *slot = *word;
        copied += 4;
    }
    let (room, data) = (
        room.get_mut(copied..).unwrap_or_default(),
        data.get(copied..).unwrap_or_default(),
    );
    for (slot, &b) in room.iter_mut().zip(data) {
        if b == 0 {
            break;
        }
        *slot = b;
        copied += 1;
    }
    copied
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
            run: Run::START,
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
        self.push_slice(&[byte]).0
    }

    /// Feeds received bytes up to the first delimiter that closes a non-empty run, and returns
    /// that run's message (or why it was rejected) with the bytes not yet fed; `(None, [])` when
    /// every byte was fed without completing a frame.
    pub fn push_slice<'b>(
        &mut self,
        bytes: &'b [u8],
    ) -> (Option<Result<Message, FrameError>>, &'b [u8]) {
        self.push_slice_with(bytes, decode_message)
    }

    /// [`FrameDecoder::push_slice`] with the decoding of the payload left to `decode`: it gets
    /// the postcard payload of each frame whose stuffing and CRC are intact, and returns what it
    /// made of it, or `None` for a payload that is not a valid message (counted as
    /// [`FrameError::Decode`]). A firmware decodes its hot messages in place this way
    /// ([`ObservationView`], [`read_tick`]).
    pub fn push_slice_with<'b, T>(
        &mut self,
        bytes: &'b [u8],
        decode: impl FnOnce(&[u8]) -> Option<T>,
    ) -> (Option<Result<T, FrameError>>, &'b [u8]) {
        let mut run = self.run;
        let mut rest = bytes;
        while let Some((&byte, tail)) = rest.split_first() {
            if byte != 0
                && run.stuffed == 0
                && let Some((len, stuffed)) = unstuff_whole::<CAP>(&mut self.buf, rest)
            {
                let result = whole_frame_result(self.buf.get(..len).unwrap_or_default(), decode);
                self.run = Run::START;
                self.stats.count(&result);
                return (Some(result), rest.get(stuffed + 1..).unwrap_or_default());
            }
            if byte == 0 {
                rest = tail;
                if run.stuffed == 0 {
                    // An empty run (two delimiters in a row).
                    continue;
                }
                let result = run.finish::<T, CAP>(&self.buf, decode);
                self.run = Run::START;
                self.stats.count(&result);
                return (Some(result), rest);
            }
            if run.group == 0 {
                // A code byte: the previous group's zero, then a group of `byte - 1` bytes.
                run.stuffed += 1;
                if run.stuffed <= CAP && run.zero {
                    run.emit(&mut self.buf, 0);
                }
                run.group = byte - 1;
                run.zero = byte != 0xFF;
                rest = tail;
                continue;
            }
            // Data bytes of the current group, up to its end, the input's end or a delimiter.
            let take = usize::from(run.group).min(rest.len());
            let data = rest.get(..take).unwrap_or_default();
            let used = if run.stuffed + take <= CAP {
                run.copy_group_bytes(&mut self.buf, data)
            } else {
                // Oversize: only look for the delimiter.
                data.iter().position(|&b| b == 0).unwrap_or(take)
            };
            run.stuffed += used;
            run.group -= used as u8;
            rest = rest.get(used..).unwrap_or_default();
        }
        self.run = run;
        (None, rest)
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

/// The message a frame's payload holds (`None` if it holds none): postcard, but for the
/// observation, which [`ObservationView`] reads.
pub fn decode_message(payload: &[u8]) -> Option<Message> {
    if let Some(observation) = ObservationView::read(payload) {
        return observation.map(|o| Message::Observation(o.to_observation()));
    }
    if let Some(tick) = read_tick(payload) {
        return tick.map(Message::Tick);
    }
    match postcard::take_from_bytes::<Message>(payload) {
        Ok((message, [])) => Some(message),
        _ => None,
    }
}

/// Variant index of [`Message::Observation`].
const OBSERVATION_TAG: u32 = 2;

/// Variant index of [`Message::Tick`].
const TICK_TAG: u32 = 3;

/// Variant index of [`Message::Action`].
const ACTION_TAG: u8 = 4;

/// A [`Message::Tick`] payload read without serde (the other frame of every control period):
/// `None` when `payload` is another variant, `Some(None)` when it is a malformed tick.
/// Accepts and rejects exactly what `postcard::take_from_bytes::<Message>` with an empty rest
/// does (differential test below).
pub fn read_tick(payload: &[u8]) -> Option<Option<Tick>> {
    let mut rest = payload;
    if varint(&mut rest, 32) != Some(u64::from(TICK_TAG)) {
        return None;
    }
    let seq = varint(&mut rest, 32);
    Some(
        seq.filter(|_| rest.is_empty())
            .map(|seq| Tick { seq: seq as u32 }),
    )
}

/// Writes the frame of `Message::Action(Action { seq, source, values })` at the start of `out`
/// and returns its length: the bytes [`encode_frame`] writes for that message (test below),
/// without building the message or going through serde. `ACT <= MAX_ACT` is checked at compile
/// time.
pub fn encode_action_frame<const ACT: usize>(
    seq: u32,
    source: ActionSource,
    values: &[f32; ACT],
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    const { assert!(ACT <= MAX_ACT, "an action has at most MAX_ACT values") };
    let mut payload = Writer {
        out: out.get_mut(2..).ok_or(EncodeError::BufferTooSmall)?,
        at: 0,
        fits: true,
    };
    payload.put([ACTION_TAG]);
    let mut v = seq;
    while v >= 0x80 {
        payload.put([v as u8 | 0x80]);
        v >>= 7;
    }
    payload.put([v as u8]);
    match source {
        ActionSource::Policy => payload.put([0]),
        ActionSource::Safe(reason) => payload.put([
            1,
            match reason {
                SafeReason::MissingObservation => 0,
                SafeReason::SensorDropout => 1,
                SafeReason::NonFiniteObservation => 2,
                SafeReason::ObservationOutOfRange => 3,
                SafeReason::NonFiniteAction => 4,
            },
        ]),
    }
    payload.put([ACT as u8]);
    for value in values {
        payload.put(value.to_le_bytes());
    }
    match payload {
        Writer { at, fits: true, .. } => seal_frame(out, at),
        _ => Err(EncodeError::BufferTooSmall),
    }
}

/// Bytes written one field after the other into a buffer; `fits` turns false (and stays so)
/// at the first that does not fit.
struct Writer<'o> {
    out: &'o mut [u8],
    at: usize,
    fits: bool,
}

impl Writer<'_> {
    #[inline(always)]
    fn put<const N: usize>(&mut self, bytes: [u8; N]) {
        match self.out.get_mut(self.at..self.at + N) {
            Some(slot) => {
                slot.copy_from_slice(&bytes);
                self.at += N;
            }
            None => self.fits = false,
        }
    }
}

/// A [`Message::Observation`] payload read in place: its fields, and its values still as bytes.
///
/// The observation is the frame every control period brings. Through serde, postcard builds
/// its vector element by element and moves the 132-byte value up through three layers of
/// `Result`, which cost more than half of the frame's decoding on the Cortex-M4F; a firmware
/// copies the values from this view straight to where it keeps them. [`ObservationView::read`]
/// accepts and rejects exactly what `postcard::take_from_bytes::<Message>` with an empty rest
/// does (differential test below): varints as postcard reads them (up to 5 bytes for `u32`,
/// `usize::BITS / 7` rounded up for the length, no more bits than the type), a bool byte 0 or 1,
/// at most [`MAX_OBS`] values.
#[derive(Clone, Copy, Debug)]
pub struct ObservationView<'p> {
    /// [`Observation::seq`].
    pub seq: u32,
    /// [`Observation::time_us`].
    pub time_us: u32,
    /// [`Observation::sensor_fault`].
    pub sensor_fault: bool,
    values: &'p [[u8; 4]],
}

impl<'p> ObservationView<'p> {
    /// `None` when `payload` is another variant; `Some(None)` when it is a malformed
    /// observation (a decode error).
    pub fn read(payload: &'p [u8]) -> Option<Option<Self>> {
        let mut rest = payload;
        if varint(&mut rest, 32) != Some(u64::from(OBSERVATION_TAG)) {
            return None;
        }
        Some(Self::fields(rest))
    }

    fn fields(mut rest: &'p [u8]) -> Option<Self> {
        let seq = varint(&mut rest, 32)? as u32;
        let time_us = varint(&mut rest, 32)? as u32;
        let (&flag, tail) = rest.split_first()?;
        let sensor_fault = match flag {
            0 => false,
            1 => true,
            _ => return None,
        };
        rest = tail;
        let len = varint(&mut rest, usize::BITS)?;
        if len > MAX_OBS as u64 || rest.len() as u64 != 4 * len {
            return None;
        }
        Some(Self {
            seq,
            time_us,
            sensor_fault,
            values: rest.as_chunks::<4>().0,
        })
    }

    /// Number of values.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether there are no values.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Writes the values into `out` (as many as both have).
    ///
    /// Four values a step: an element-by-element loop is turned into a call to `memcpy`, which
    /// on the Cortex-M4F copies from these unaligned bytes with shifts, about 3.5 instructions
    /// a byte (against about 1 here).
    pub fn copy_to(&self, out: &mut [f32]) {
        let n = out.len().min(self.values.len());
        let out = out.get_mut(..n).unwrap_or_default();
        let values = self.values.get(..n).unwrap_or_default();
        let (out4, out_tail) = out.as_chunks_mut::<4>();
        let (values4, values_tail) = values.as_chunks::<4>();
        for (o, [v0, v1, v2, v3]) in out4.iter_mut().zip(values4) {
            o[0] = f32::from_le_bytes(*v0);
            o[1] = f32::from_le_bytes(*v1);
            o[2] = f32::from_le_bytes(*v2);
            o[3] = f32::from_le_bytes(*v3);
        }
        for (o, v) in out_tail.iter_mut().zip(values_tail) {
            *o = f32::from_le_bytes(*v);
        }
    }

    /// The message's observation.
    pub fn to_observation(&self) -> Observation {
        let mut values = heapless::Vec::new();
        for v in self.values {
            // At most MAX_OBS values (checked in `read`).
            let _ = values.push(f32::from_le_bytes(*v));
        }
        Observation {
            seq: self.seq,
            time_us: self.time_us,
            sensor_fault: self.sensor_fault,
            values,
        }
    }
}

/// postcard's varint of a `bits`-bit unsigned integer from the front of `rest`: 7 bits per byte,
/// least significant first, at most `ceil(bits / 7)` bytes, the last with no bits beyond the
/// type's (`None` otherwise, or at the end of the input).
fn varint(rest: &mut &[u8], bits: u32) -> Option<u64> {
    let max_bytes = bits.div_ceil(7);
    let last_max = (1u8 << (bits % 7)) - 1;
    let mut out = 0u64;
    for i in 0..max_bytes {
        let (&byte, tail) = rest.split_first()?;
        *rest = tail;
        out |= u64::from(byte & 0x7F) << (7 * i);
        if byte & 0x80 == 0 {
            return (i + 1 < max_bytes || byte <= last_max).then_some(out);
        }
    }
    None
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

    /// `bytes` fed in slices of `chunk` bytes (whole frames in one slice take the bulk path).
    fn feed_slices<const CAP: usize>(
        decoder: &mut FrameDecoder<CAP>,
        bytes: &[u8],
        chunk: usize,
    ) -> std::vec::Vec<Result<Message, FrameError>> {
        let mut got = std::vec::Vec::new();
        for piece in bytes.chunks(chunk.max(1)) {
            let mut rest = piece;
            while !rest.is_empty() {
                let (result, tail) = decoder.push_slice(rest);
                got.extend(result);
                rest = tail;
            }
        }
        got
    }

    #[test]
    fn crc_is_crc32c_with_its_catalog_check_value() {
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        let catalog = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);
        let mut state = 0x1234_5678u32;
        for len in 0..300 {
            let bytes: std::vec::Vec<u8> = (0..len)
                .map(|_| {
                    state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    (state >> 24) as u8
                })
                .collect();
            assert_eq!(crc32c(&bytes), catalog.checksum(&bytes), "{len} bytes");
            let mut sealed = bytes.clone();
            sealed.extend(crc32c(&bytes).to_le_bytes());
            assert_eq!(crc32c_update(!0, &sealed), CRC32C_RESIDUE, "{len} bytes");
        }
    }

    /// The decoder as it was first written (the whole run buffered, then the `cobs` crate's
    /// in-place decoding and the catalog CRC): the reference the streaming decoder must match.
    fn reference_decode<const CAP: usize>(
        bytes: &[u8],
    ) -> std::vec::Vec<Result<Message, FrameError>> {
        let catalog = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);
        let mut out = std::vec::Vec::new();
        let mut run = std::vec::Vec::new();
        let mut overflowed = false;
        for &b in bytes {
            if b != 0 {
                if run.len() < CAP && !overflowed {
                    run.push(b);
                } else {
                    overflowed = true;
                }
                continue;
            }
            if run.is_empty() && !overflowed {
                continue;
            }
            let result = if overflowed {
                Err(FrameError::Oversize)
            } else {
                (|| {
                    let len = cobs::decode_in_place(&mut run).map_err(|_| FrameError::Cobs)?;
                    let split = len.checked_sub(CRC_LEN).ok_or(FrameError::Cobs)?;
                    let (payload, crc) = run[..len].split_at(split);
                    if catalog.checksum(payload) != u32::from_le_bytes(crc.try_into().unwrap()) {
                        return Err(FrameError::Crc);
                    }
                    match postcard::take_from_bytes::<Message>(payload) {
                        Ok((m, [])) => Ok(m),
                        _ => Err(FrameError::Decode),
                    }
                })()
            };
            out.push(result);
            run.clear();
            overflowed = false;
        }
        out
    }

    /// A frame as it was first written: payload and CRC copied, stuffed by the `cobs` crate.
    fn reference_frame(message: &Message) -> std::vec::Vec<u8> {
        let mut buffer = [0u8; MAX_PAYLOAD];
        let payload = postcard::to_slice(message, &mut buffer).unwrap().to_vec();
        let mut body = payload.clone();
        body.extend(crc32c(&payload).to_le_bytes());
        let mut stuffed = vec![0u8; cobs::max_encoding_length(body.len())];
        let n = cobs::encode(&body, &mut stuffed);
        let mut frame = vec![0u8];
        frame.extend_from_slice(&stuffed[..n]);
        frame.push(0);
        frame
    }

    #[test]
    fn tick_frame_has_the_documented_bytes() {
        // postcard: variant 3, seq 300 as varint [0xAC, 0x02].
        let payload = [3u8, 0xAC, 0x02];
        let crc = crc32c(&payload).to_le_bytes();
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
            assert_eq!(bytes, reference_frame(&m));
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
        body.extend_from_slice(&crc32c(&payload).to_le_bytes());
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

    #[test]
    fn long_runs_of_non_zero_bytes_are_stuffed_like_the_cobs_crate() {
        // 250 payload bytes: the MdpPolicy below has runs of up to 250 non-zero bytes once its
        // CRC is appended, past what one COBS code covers.
        for fill in [1u8, 0x7F, 0xFE] {
            let m = Message::MdpPolicy(MdpPolicy {
                greedy: Vec::from_slice(&[fill; MAX_MDP_STATES]).unwrap(),
                values: Vec::from_slice(
                    &[f32::from_bits(u32::from_ne_bytes([fill; 4])); MAX_MDP_STATES],
                )
                .unwrap(),
            });
            assert_eq!(frame(&m), reference_frame(&m));
            let mut decoder = FrameDecoder::<FRAME_CAPACITY>::new();
            assert_eq!(feed(&mut decoder, &frame(&m)), [Ok(m)]);
        }
    }

    #[test]
    fn a_run_too_long_for_one_code_is_stuffed_from_a_copy() {
        // No message has such a run today; a body of 254 bytes without a zero needs two codes.
        for (run, zero_at) in [(254usize, None), (253, Some(100)), (254, Some(253))] {
            let mut body: std::vec::Vec<u8> = (0..run).map(|i| (i % 255 + 1) as u8).collect();
            if let Some(z) = zero_at {
                body[z] = 0;
            }
            let mut out = [0u8; MAX_FRAME];
            out[2..2 + run].copy_from_slice(&body);
            let mut trial = out;
            let in_place = stuff_in_place(&mut trial[..run + 3]);
            let n = stuff_from_copy(&mut out, run).unwrap();
            let mut expected = vec![0u8; cobs::max_encoding_length(run)];
            let m = cobs::encode(&body, &mut expected);
            assert_eq!(&out[1..n - 1], &expected[..m]);
            assert_eq!((out[0], out[n - 1]), (0, 0));
            assert_eq!(
                in_place,
                zero_at.is_some(),
                "run {run}, zero at {zero_at:?}"
            );
        }
    }

    #[test]
    fn slices_and_single_bytes_decode_the_same_frames() {
        let mut stream = std::vec::Vec::new();
        for seq in 0..20u32 {
            stream.extend(frame(&observation(seq, &[seq as f32; 29])));
            stream.extend(frame(&Message::Tick(Tick { seq })));
        }
        let mut one = FrameDecoder::<FRAME_CAPACITY>::new();
        let singles = feed(&mut one, &stream);
        for chunk in [1usize, 3, 7, 64, 1000] {
            let mut decoder = FrameDecoder::<FRAME_CAPACITY>::new();
            let mut got = std::vec::Vec::new();
            for piece in stream.chunks(chunk) {
                let mut rest = piece;
                while !rest.is_empty() {
                    let (result, tail) = decoder.push_slice(rest);
                    got.extend(result);
                    rest = tail;
                }
            }
            assert_eq!(got, singles, "chunks of {chunk}");
        }
        assert_eq!(singles.len(), 40);
    }

    proptest! {
        #[test]
        fn the_streaming_decoder_matches_the_reference_on_any_stream(
            bytes in proptest::collection::vec(any::<u8>(), 0..600),
            zeros in proptest::collection::vec(any::<usize>(), 0..30),
            chunk in 1usize..300,
        ) {
            // Random bytes with zeros sprinkled in, so that short runs end in delimiters.
            let mut bytes = bytes;
            for z in zeros {
                if !bytes.is_empty() {
                    let at = z % bytes.len();
                    bytes[at] = 0;
                }
            }
            let mut small = FrameDecoder::<16>::new();
            prop_assert_eq!(feed(&mut small, &bytes), reference_decode::<16>(&bytes));
            let mut large = FrameDecoder::<FRAME_CAPACITY>::new();
            prop_assert_eq!(feed(&mut large, &bytes), reference_decode::<FRAME_CAPACITY>(&bytes));
            for chunk in [chunk, bytes.len()] {
                let mut small = FrameDecoder::<16>::new();
                prop_assert_eq!(feed_slices(&mut small, &bytes, chunk), reference_decode::<16>(&bytes));
                let mut large = FrameDecoder::<FRAME_CAPACITY>::new();
                prop_assert_eq!(
                    feed_slices(&mut large, &bytes, chunk),
                    reference_decode::<FRAME_CAPACITY>(&bytes)
                );
            }
        }

        #[test]
        fn frames_have_the_reference_bytes_and_mutated_ones_decode_as_the_reference(
            seq in any::<u32>(),
            values in proptest::collection::vec(any::<f32>(), 0..MAX_OBS),
            mutations in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..6),
        ) {
            let m = observation(seq, &values);
            let mut bytes = frame(&m);
            prop_assert_eq!(&bytes, &reference_frame(&m));
            for (at, value) in mutations {
                let at = at % bytes.len();
                bytes[at] = value;
            }
            let mut decoder = FrameDecoder::<FRAME_CAPACITY>::new();
            prop_assert_eq!(feed(&mut decoder, &bytes), reference_decode::<FRAME_CAPACITY>(&bytes));
            // Whole, as a firmware that receives a frame at a time gets it, and twice over.
            let twice = [bytes.clone(), bytes.clone()].concat();
            let mut decoder = FrameDecoder::<FRAME_CAPACITY>::new();
            prop_assert_eq!(
                feed_slices(&mut decoder, &twice, twice.len()),
                reference_decode::<FRAME_CAPACITY>(&twice)
            );
        }

        #[test]
        fn observation_payloads_decode_as_postcard_decodes_them(
            seq in any::<u32>(),
            time in any::<u32>(),
            values in proptest::collection::vec(any::<f32>(), 0..MAX_OBS + 3),
            edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..4),
            cut in any::<usize>(),
            long_tag in any::<bool>(),
        ) {
            // A well-formed observation (its vector may be too long), then edits and a cut.
            let mut payload = if long_tag { vec![0x82, 0x00] } else { vec![2u8] };
            let mut buffer = [0u8; 16];
            payload.extend(postcard::to_slice(&seq, &mut buffer).unwrap().iter());
            payload.extend(postcard::to_slice(&time, &mut buffer).unwrap().iter());
            payload.push(0);
            payload.extend(postcard::to_slice(&(values.len() as u32), &mut buffer).unwrap().iter());
            payload.extend(values.iter().flat_map(|v| v.to_le_bytes()));
            for (at, value) in edits {
                let at = at % payload.len();
                payload[at] = value;
            }
            payload.truncate(cut % (payload.len() + 1));
            let reference = match postcard::take_from_bytes::<Message>(&payload) {
                Ok((m, [])) => Ok(m),
                _ => Err(FrameError::Decode),
            };
            let fast = ObservationView::read(&payload)
                .map(|r| r.map(|o| Message::Observation(o.to_observation())).ok_or(FrameError::Decode));
            match fast {
                // Bits, so that NaN values compare.
                Some(got) => prop_assert_eq!(
                    format!("{:?}", got.map(|m| postcard::to_slice(&m, &mut [0u8; 300]).map(|b| b.to_vec()))),
                    format!("{:?}", reference.map(|m| postcard::to_slice(&m, &mut [0u8; 300]).map(|b| b.to_vec())))
                ),
                None => prop_assert!(
                    !matches!(reference, Ok(Message::Observation(_))),
                    "postcard decoded an observation the fast path did not recognize"
                ),
            }
        }

        #[test]
        fn tick_payloads_decode_as_postcard_decodes_them(
            seq in any::<u32>(),
            edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..3),
            extra in proptest::collection::vec(any::<u8>(), 0..3),
            cut in any::<usize>(),
            long_tag in any::<bool>(),
        ) {
            // A well-formed tick, then edits, trailing bytes and a cut.
            let mut payload = if long_tag { vec![0x83, 0x00] } else { vec![3u8] };
            payload.extend(postcard::to_slice(&seq, &mut [0u8; 8]).unwrap().iter());
            for (at, value) in edits {
                let at = at % payload.len();
                payload[at] = value;
            }
            payload.extend(extra);
            payload.truncate(cut % (payload.len() + 1));
            let reference = match postcard::take_from_bytes::<Message>(&payload) {
                Ok((m, [])) => Some(m),
                _ => None,
            };
            match read_tick(&payload) {
                Some(got) => prop_assert_eq!(got.map(Message::Tick), reference),
                None => prop_assert!(
                    !matches!(reference, Some(Message::Tick(_))),
                    "postcard decoded a tick the fast path did not recognize"
                ),
            }
        }

        #[test]
        fn action_frames_are_the_bytes_encode_frame_writes(
            seq in any::<u32>(),
            source in 0usize..6,
            bits in proptest::collection::vec(any::<u32>(), 8),
        ) {
            let reasons = [
                SafeReason::MissingObservation,
                SafeReason::SensorDropout,
                SafeReason::NonFiniteObservation,
                SafeReason::ObservationOutOfRange,
                SafeReason::NonFiniteAction,
            ];
            let source = reasons.get(source).map_or(ActionSource::Policy, |&r| ActionSource::Safe(r));
            let values: std::vec::Vec<f32> = bits.iter().map(|&b| f32::from_bits(b)).collect();
            fn check<const ACT: usize>(seq: u32, source: ActionSource, values: &[f32]) {
                let values: [f32; ACT] = values[..ACT].try_into().unwrap();
                let message = Message::Action(Action {
                    seq,
                    source,
                    values: Vec::from_slice(&values).unwrap(),
                });
                let mut out = [0u8; MAX_FRAME];
                let n = encode_action_frame(seq, source, &values, &mut out).unwrap();
                assert_eq!(&out[..n], &frame(&message)[..], "{ACT} values");
                // A buffer one byte short is refused, as encode_frame refuses it.
                let mut short = vec![0u8; n - 1];
                assert_eq!(
                    encode_action_frame(seq, source, &values, &mut short),
                    Err(EncodeError::BufferTooSmall)
                );
                assert_eq!(encode_frame(&message, &mut short), Err(EncodeError::BufferTooSmall));
            }
            check::<1>(seq, source, &values);
            check::<2>(seq, source, &values);
            check::<6>(seq, source, &values);
            check::<8>(seq, source, &values);
        }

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
