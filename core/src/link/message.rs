//! The messages exchanged between the plant (host) and the controller (device).
//!
//! Every message is one variant of [`Message`], serialized with postcard: the variant index as a
//! varint (one byte for all variants below), then the fields in declaration order. postcard's
//! rules that matter here: `u8` and `bool` are one byte, `u16`/`u32`/`u64` are LEB128 varints,
//! `f32` is its IEEE-754 bits little-endian (4 bytes), an `Option` is a `0`/`1` byte then the
//! value, and a `heapless::Vec` is a varint length then its elements. The variant indices are
//! part of the protocol: new variants go at the end and [`PROTOCOL_VERSION`] is bumped when an
//! existing one changes. docs/firmware.md lists every message byte by byte.

use heapless::Vec;
use serde::{Deserialize, Serialize};

use crate::control::{LoopStats, SafeReason};

use super::sequence::LinkStats;

/// Version of this message set, sent in [`Hello`]. Bumped whenever a message changes.
pub const PROTOCOL_VERSION: u8 = 1;

/// Most observation elements an [`Observation`] can carry.
pub const MAX_OBS: usize = 32;

/// Most action elements an [`Action`] can carry.
pub const MAX_ACT: usize = 8;

/// Most states an [`MdpPolicy`] can report.
pub const MAX_MDP_STATES: usize = 32;

/// One message of the link protocol. The comment on each variant gives its direction and its
/// postcard variant index.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Message {
    /// Index 0, device -> host: who the device is, in reply to [`Message::Config`].
    Hello(Hello),
    /// Index 1, host -> device: the session's settings; resets the device's statistics.
    Config(Config),
    /// Index 2, host -> device: the plant's measured observation for one control period.
    Observation(Observation),
    /// Index 3, host -> device: a sample instant. The device runs one control (or learning)
    /// step per tick and answers with exactly one [`Message::Action`] (or
    /// [`Message::MdpAction`]). In a real board this is the timer interrupt; over the link it
    /// is what keeps plant and emulated device in lock step.
    Tick(Tick),
    /// Index 4, device -> host: the actuator command of one control step.
    Action(Action),
    /// Index 5, host -> device: asks for a [`Message::Stats`].
    StatsRequest,
    /// Index 6, device -> host: the device's counters.
    Stats(Stats),
    /// Index 7, host -> device: the state of the finite MDP and the reward of the transition
    /// into it (online Q-learning on the device).
    MdpState(MdpState),
    /// Index 8, device -> host: the action the learning device takes in that state.
    MdpAction(MdpAction),
    /// Index 9, host -> device: asks for the device's greedy policy ([`Message::MdpPolicy`]).
    MdpPolicyRequest,
    /// Index 10, device -> host: the greedy policy and state values of the device's Q-table.
    MdpPolicy(MdpPolicy),
}

/// What the device runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// A policy in a control loop: [`Observation`] in, [`Action`] out.
    Control,
    /// Online tabular Q-learning: [`MdpState`] in, [`MdpAction`] out.
    Mdp,
}

/// Host -> device: the settings of a session. The device checks them against what it was built
/// for and answers with a [`Hello`] whose `status` says whether it accepted them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// What the host expects the device to run.
    pub mode: Mode,
    /// Observation elements the plant sends (control mode) or states of the MDP (MDP mode).
    pub obs_dim: u16,
    /// Action elements the plant takes (control mode) or actions of the MDP (MDP mode).
    pub act_dim: u16,
    /// Control period Ts, microseconds.
    pub sample_time_us: u32,
    /// Deadline of one step after its sample instant, microseconds (at most Ts). A step that
    /// ends later counts as an overrun.
    pub deadline_us: u32,
    /// Seed of the device's random number generator (exploration in MDP mode).
    pub seed: u64,
}

/// Why the device refused a [`Config`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ConfigStatus {
    /// The device accepted the settings and reset its statistics.
    Accepted,
    /// The device was built for the other [`Mode`].
    WrongMode,
    /// `obs_dim` or `act_dim` differ from the sizes the device was built for.
    WrongDims,
    /// `sample_time_us` is 0 or `deadline_us` is 0 or above it.
    BadTiming,
}

/// Device -> host: identity and built-in sizes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// [`PROTOCOL_VERSION`] of the device.
    pub protocol: u8,
    /// What the device runs.
    pub mode: Mode,
    /// Observation elements (control) or states (MDP) the device was built for.
    pub obs_dim: u16,
    /// Action elements (control) or actions (MDP) the device was built for.
    pub act_dim: u16,
    /// The policy computes in fixed point (`false`: f32).
    pub fixed_point: bool,
    /// Whether the device accepted the [`Config`] it answers.
    pub status: ConfigStatus,
}

/// Host -> device: one observation of the plant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Control period index `k` this observation belongs to; the matching [`Tick`] has the same.
    pub seq: u32,
    /// Plant time of the measurement, microseconds since the start of the episode.
    pub time_us: u32,
    /// The sensor front end flagged a failure (dropout): `values` are not measurements.
    pub sensor_fault: bool,
    /// The observation elements, in the plant's units.
    pub values: Vec<f32, MAX_OBS>,
}

/// Host -> device: the sample instant of control period `seq`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tick {
    /// Control period index `k`.
    pub seq: u32,
}

/// How a control step produced its action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ActionSource {
    /// The policy's output (saturated to `[-1, 1]`).
    Policy,
    /// The safe action, for the reason given.
    Safe(SafeReason),
}

/// Device -> host: the actuator command of control period `seq`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Action {
    /// The period index of the [`Tick`] this answers.
    pub seq: u32,
    /// Where the action came from.
    pub source: ActionSource,
    /// Action elements in `[-1, 1]`.
    pub values: Vec<f32, MAX_ACT>,
}

/// Device -> host: every counter of the device since the last accepted [`Config`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Frames and sequence numbers seen on the link.
    pub link: LinkStats,
    /// The control loop's steps, safe actions and timing.
    pub control: LoopStats,
    /// Online learning (MDP mode only).
    pub mdp: MdpStats,
    /// Whole tick service: from the tick's arrival to the reply written to the serial port.
    pub service: ServiceStats,
    /// Frequency of the clock that timed the steps, hertz (`LoopStats` times are in its ticks).
    pub clock_hz: u32,
    /// Peak stack use measured by the device, bytes (0 when the board cannot measure it).
    pub stack_peak_bytes: u32,
}

/// Time the device spends answering ticks, in ticks of its clock: the control step plus
/// encoding and writing the reply frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ServiceStats {
    /// Ticks answered.
    pub count: u32,
    /// Longest answer.
    pub worst_ticks: u64,
    /// Sum of all answers.
    pub total_ticks: u64,
}

/// Counters of the online Q-learner.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MdpStats {
    /// Episodes started.
    pub episodes: u32,
    /// Q-table updates made.
    pub updates: u32,
    /// States received a second time (the host repeats a transition whose action it lost);
    /// answered with the same action, without a second update.
    pub repeats: u32,
    /// Ticks without a fresh state; answered without an action.
    pub missing: u32,
    /// Transitions the device could not learn from because states in between were lost.
    pub broken_transitions: u32,
}

/// Host -> device: where the MDP is after transition `transition`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MdpState {
    /// Control period index `k` (one per tick; a retransmission gets a new one).
    pub seq: u32,
    /// The plant's transition counter: the same number when the host repeats a state.
    pub transition: u32,
    /// The current state index.
    pub state: u16,
    /// Reward of the transition into `state` (ignored when `start`).
    pub reward: f32,
    /// `state` is the first state of an episode.
    pub start: bool,
    /// `state` is terminal: the episode ended without bootstrap.
    pub terminal: bool,
}

/// Device -> host: the answer to the tick of period `seq`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MdpAction {
    /// The period index of the [`Tick`] this answers.
    pub seq: u32,
    /// The transition counter of the state acted on; `None` when no fresh state had arrived.
    pub transition: Option<u32>,
    /// The action index (0 in a terminal state or without a state).
    pub action: u8,
}

/// Device -> host: what the device has learned.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MdpPolicy {
    /// Greedy action per state (ties to the lowest index).
    pub greedy: Vec<u8, MAX_MDP_STATES>,
    /// `max_a Q(s, a)` per state.
    pub values: Vec<f32, MAX_MDP_STATES>,
}
