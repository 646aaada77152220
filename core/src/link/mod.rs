//! The link between the plant (host) and the controller (device): postcard messages in
//! COBS frames with a CRC-32C, a streaming decoder with a fixed buffer that never panics, and
//! sequence tracking that counts lost, stale and late frames. The byte layout is in
//! docs/firmware.md.

mod frame;
mod message;
mod sequence;

pub use frame::{
    CRC_LEN, EncodeError, FRAME_CAPACITY, FrameDecoder, FrameError, FrameStats, MAX_ENCODED,
    MAX_FRAME, MAX_PAYLOAD, ObservationView, crc32c, decode_message, encode_action_frame,
    encode_frame, read_tick,
};
pub use message::{
    Action, ActionSource, Config, ConfigStatus, Hello, MAX_ACT, MAX_MDP_STATES, MAX_OBS, MdpAction,
    MdpPolicy, MdpState, MdpStats, Message, Mode, Observation, PROTOCOL_VERSION, ServiceStats,
    Stats, Tick,
};
pub use sequence::{LinkStats, SeqEvent, SeqTracker};
