//! The learning firmware: online tabular Q-learning (or SARSA) of a finite MDP whose plant
//! sends (state, reward) frames.

use heapless::Vec;
use rand_core::SeedableRng;
use rand_pcg::Pcg32;

use crate::link::{
    ConfigStatus, FRAME_CAPACITY, FrameDecoder, Hello, LinkStats, MAX_MDP_STATES, MdpAction,
    MdpPolicy, MdpState, MdpStats, Message, Mode, PROTOCOL_VERSION, SeqEvent, SeqTracker, Stats,
    Tick,
};
use crate::tabular::{AgentOptions, MdpError, QValue, TabularAgent, UpdateRule};

/// The options every learning board is built with (the host-native board and the QEMU image
/// alike): the homework's exploration (epsilon 0.9, decay 1e-3 per step, floor 0.1,
/// discount 1) with the textbook update at alpha 0.5, the setting the tabular tests show
/// reaching Q* in 400 episodes.
pub fn online_options() -> AgentOptions {
    AgentOptions {
        rule: UpdateRule::Textbook,
        learn_rate: 0.5,
        ..AgentOptions::homework()
    }
}

use super::{Board, Firmware, ServiceTimer, TxBuffer, send};

/// The firmware of a learning board: a [`TabularAgent`] learning online from the plant's
/// frames, with a [`Pcg32`] for exploration seeded by the session's `Config`.
///
/// Protocol (tick-driven like [`super::ControlFirmware`]): the plant sends an [`MdpState`] and a
/// tick; the device answers every tick with one [`MdpAction`]:
/// - a fresh state with a new transition number is learned from (`start` begins an episode,
///   otherwise `observe(reward, state, terminal)` updates the table) and answered with the
///   next action, tagged with the transition number;
/// - the same transition number again (the plant lost the answer and repeats itself) gets the
///   same action again, without a second update;
/// - no fresh state (lost, damaged, late) gets `transition: None`: the plant repeats.
///
/// So a link fault costs a retransmission, never a wrong update. A non-start state whose
/// number does not follow the last one (the device missed part of the episode) starts a new
/// chain without an update and is counted in [`MdpStats::broken_transitions`].
pub struct MdpFirmware<const MAX_STATES: usize, const MAX_ACTIONS: usize, V = f32> {
    agent: TabularAgent<MAX_STATES, MAX_ACTIONS, V>,
    n_states: usize,
    n_actions: usize,
    options: AgentOptions,
    rng: Pcg32,
    decoder: FrameDecoder<FRAME_CAPACITY>,
    link: LinkStats,
    seq: SeqTracker,
    last_tick: Option<u32>,
    latest: Option<MdpState>,
    /// The last transition acted on and the answer given.
    answered: Option<(u32, u8)>,
    /// The agent has a pending (state, action) of an open episode.
    open: bool,
    stats: MdpStats,
    service: ServiceTimer,
    /// The reply frame being written.
    tx: TxBuffer,
}

impl<const MAX_STATES: usize, const MAX_ACTIONS: usize, V: QValue>
    MdpFirmware<MAX_STATES, MAX_ACTIONS, V>
{
    const SIZES_FIT: () = assert!(
        MAX_STATES <= MAX_MDP_STATES && MAX_ACTIONS <= u8::MAX as usize,
        "the link reports at most MAX_MDP_STATES states and 255 actions"
    );

    /// A learner of an `n_states` x `n_actions` MDP with `options`; its table is fresh at every
    /// accepted `Config`.
    pub fn new(n_states: usize, n_actions: usize, options: AgentOptions) -> Result<Self, MdpError> {
        let () = Self::SIZES_FIT;
        Ok(Self {
            agent: TabularAgent::new(n_states, n_actions, options)?,
            n_states,
            n_actions,
            options,
            rng: Pcg32::seed_from_u64(0),
            decoder: FrameDecoder::new(),
            link: LinkStats::default(),
            seq: SeqTracker::new(),
            last_tick: None,
            latest: None,
            answered: None,
            open: false,
            stats: MdpStats::default(),
            service: ServiceTimer::new(),
            tx: TxBuffer::new(),
        })
    }

    /// The agent (its table and exploration state).
    pub fn agent(&self) -> &TabularAgent<MAX_STATES, MAX_ACTIONS, V> {
        &self.agent
    }

    fn configure(&mut self, config: &crate::link::Config, board: &mut impl Board) {
        let status = if config.mode != Mode::Mdp {
            ConfigStatus::WrongMode
        } else if usize::from(config.obs_dim) != self.n_states
            || usize::from(config.act_dim) != self.n_actions
        {
            ConfigStatus::WrongDims
        } else {
            ConfigStatus::Accepted
        };
        if status == ConfigStatus::Accepted {
            // `new` succeeded with the same sizes and options, so this cannot fail.
            if let Ok(agent) = TabularAgent::new(self.n_states, self.n_actions, self.options) {
                self.agent = agent;
            }
            self.agent.reset_exploration();
            self.rng = Pcg32::seed_from_u64(config.seed);
            self.decoder.reset_stats();
            self.link = LinkStats::default();
            self.seq = SeqTracker::new();
            self.last_tick = None;
            self.latest = None;
            self.answered = None;
            self.open = false;
            self.stats = MdpStats::default();
            self.service = ServiceTimer::new();
        }
        let hello = Hello {
            protocol: PROTOCOL_VERSION,
            mode: Mode::Mdp,
            obs_dim: self.n_states as u16,
            act_dim: self.n_actions as u16,
            fixed_point: core::any::type_name::<V>() != "f32",
            status,
        };
        send(board, &Message::Hello(hello), &mut self.tx.0);
    }

    fn receive(&mut self, state: MdpState) {
        let event = self.seq.observe(state.seq);
        self.link.count_seq(event);
        if event == SeqEvent::Stale {
            return;
        }
        if self
            .last_tick
            .is_some_and(|t| t.wrapping_sub(state.seq) <= i32::MAX as u32)
        {
            self.link.late = self.link.late.saturating_add(1);
            return;
        }
        self.latest = Some(state);
    }

    fn tick(&mut self, tick: Tick, board: &mut impl Board) {
        let start = board.now();
        self.last_tick = Some(tick.seq);
        let fresh = self.latest.take().filter(|s| s.seq == tick.seq);
        let answer = match fresh {
            None => {
                self.stats.missing = self.stats.missing.saturating_add(1);
                None
            }
            Some(s) => self.learn(&s).map(|action| (s.transition, action)),
        };
        let reply = MdpAction {
            seq: tick.seq,
            transition: answer.map(|(t, _)| t),
            action: answer.map_or(0, |(_, a)| a),
        };
        send(board, &Message::MdpAction(reply), &mut self.tx.0);
        self.service.record(start, board.now());
    }

    /// Learns from `s` and returns the action to answer, or `None` for a state the agent
    /// refuses (an index out of range, a non-finite reward).
    fn learn(&mut self, s: &MdpState) -> Option<u8> {
        if let Some((t, action)) = self.answered
            && t == s.transition
        {
            self.stats.repeats = self.stats.repeats.saturating_add(1);
            return Some(action);
        }
        let state = usize::from(s.state);
        let follows = self
            .answered
            .is_some_and(|(t, _)| t.wrapping_add(1) == s.transition);
        let result = if s.start || !self.open || !follows {
            if !s.start {
                self.stats.broken_transitions = self.stats.broken_transitions.saturating_add(1);
            }
            self.open = false;
            if s.terminal {
                Ok(None)
            } else {
                self.stats.episodes = self.stats.episodes.saturating_add(u32::from(s.start));
                self.agent.start(state, &mut self.rng).map(Some)
            }
        } else {
            self.stats.updates = self.stats.updates.saturating_add(1);
            self.agent
                .observe(s.reward, state, s.terminal, &mut self.rng)
        };
        match result {
            Ok(next) => {
                self.open = next.is_some();
                let action = next.map_or(0, |a| a as u8);
                self.answered = Some((s.transition, action));
                Some(action)
            }
            Err(_) => {
                self.link.unexpected = self.link.unexpected.saturating_add(1);
                self.open = false;
                None
            }
        }
    }

    /// The greedy action and state value of every state.
    pub fn policy(&self) -> MdpPolicy {
        let mut policy = MdpPolicy {
            greedy: Vec::new(),
            values: Vec::new(),
        };
        for s in 0..self.n_states.min(MAX_MDP_STATES) {
            let _ = policy.greedy.push(self.agent.act(s).map_or(0, |a| a as u8));
            let _ = policy
                .values
                .push(self.agent.q().max(s).map_or(f32::NAN, QValue::to_f32));
        }
        policy
    }

    /// Every counter, as sent in [`Message::Stats`].
    pub fn stats(&self, board: &impl Board) -> Stats {
        let mut link = self.link;
        link.set_frames(self.decoder.stats());
        Stats {
            link,
            mdp: self.stats,
            service: self.service.stats(),
            clock_hz: board.hz(),
            stack_peak_bytes: board.stack_peak_bytes(),
            ..Stats::default()
        }
    }
}

impl<const MAX_STATES: usize, const MAX_ACTIONS: usize, V: QValue> Firmware
    for MdpFirmware<MAX_STATES, MAX_ACTIONS, V>
{
    fn on_bytes<B: Board>(&mut self, bytes: &[u8], board: &mut B) {
        let mut rest = bytes;
        while !rest.is_empty() {
            let (frame, tail) = self.decoder.push_slice(rest);
            rest = tail;
            let Some(Ok(message)) = frame else {
                continue;
            };
            match message {
                Message::Config(config) => self.configure(&config, board),
                Message::MdpState(state) => self.receive(state),
                Message::Tick(tick) => self.tick(tick, board),
                Message::MdpPolicyRequest => {
                    let policy = self.policy();
                    send(board, &Message::MdpPolicy(policy), &mut self.tx.0);
                }
                Message::StatsRequest => {
                    let stats = self.stats(board);
                    send(board, &Message::Stats(stats), &mut self.tx.0);
                }
                _ => self.link.unexpected = self.link.unexpected.saturating_add(1),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::firmware::tests::TestBoard;
    use crate::link::{Config, MAX_FRAME, encode_frame};
    use crate::tabular::homework::{HOMEWORK_ACTIONS, HOMEWORK_STATES};

    type Fw = MdpFirmware<HOMEWORK_STATES, HOMEWORK_ACTIONS>;

    fn feed(fw: &mut Fw, board: &mut TestBoard, m: &Message) {
        let mut out = [0u8; MAX_FRAME];
        let n = encode_frame(m, &mut out).unwrap();
        for &b in &out[..n] {
            fw.on_byte(b, board);
        }
    }

    fn configured() -> (Fw, TestBoard) {
        let mut fw = Fw::new(8, 2, AgentOptions::homework()).unwrap();
        let mut board = TestBoard::default();
        feed(
            &mut fw,
            &mut board,
            &Message::Config(Config {
                mode: Mode::Mdp,
                obs_dim: 8,
                act_dim: 2,
                sample_time_us: 1000,
                deadline_us: 1000,
                seed: 7,
            }),
        );
        let replies = board.replies();
        assert!(matches!(
            replies[..],
            [Message::Hello(Hello {
                status: ConfigStatus::Accepted,
                mode: Mode::Mdp,
                ..
            })]
        ));
        (fw, board)
    }

    fn state(seq: u32, transition: u32, s: u16, reward: f32, start: bool) -> Message {
        Message::MdpState(MdpState {
            seq,
            transition,
            state: s,
            reward,
            start,
            terminal: s == 0 || s == 7,
        })
    }

    fn answers(board: &mut TestBoard) -> std::vec::Vec<MdpAction> {
        board
            .replies()
            .into_iter()
            .map(|m| match m {
                Message::MdpAction(a) => a,
                other => panic!("unexpected {other:?}"),
            })
            .collect()
    }

    #[test]
    fn a_repeated_transition_gets_the_same_answer_without_a_second_update() {
        let (mut fw, mut board) = configured();
        feed(&mut fw, &mut board, &state(0, 0, 3, 0.0, true));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 0 }));
        feed(&mut fw, &mut board, &state(1, 1, 4, -1.0, false));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 1 }));
        let q_after_one = fw.agent().q().clone();
        feed(&mut fw, &mut board, &state(2, 1, 4, -1.0, false));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 2 }));
        let a = answers(&mut board);
        assert_eq!(a.len(), 3);
        assert_eq!(a[1].transition, Some(1));
        assert_eq!((a[2].transition, a[2].action), (Some(1), a[1].action));
        assert_eq!(fw.agent().q(), &q_after_one);
        let s = fw.stats(&board).mdp;
        assert_eq!((s.episodes, s.updates, s.repeats), (1, 1, 1));
    }

    #[test]
    fn a_tick_without_a_fresh_state_answers_no_transition() {
        let (mut fw, mut board) = configured();
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 0 }));
        let a = answers(&mut board);
        assert_eq!(a[0].transition, None);
        assert_eq!(fw.stats(&board).mdp.missing, 1);
    }

    #[test]
    fn a_terminal_state_ends_the_episode_and_a_gap_breaks_the_chain() {
        let (mut fw, mut board) = configured();
        feed(&mut fw, &mut board, &state(0, 0, 1, 0.0, true));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 0 }));
        feed(&mut fw, &mut board, &state(1, 1, 0, 10.0, false));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 1 }));
        // Transition 5 does not follow 1 and is no start: no update, a new chain.
        feed(&mut fw, &mut board, &state(2, 5, 3, -1.0, false));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 2 }));
        let a = answers(&mut board);
        assert_eq!(
            a.iter().map(|a| a.transition).collect::<std::vec::Vec<_>>(),
            [Some(0), Some(1), Some(5)]
        );
        let s = fw.stats(&board).mdp;
        assert_eq!((s.updates, s.broken_transitions), (1, 1));
    }

    #[test]
    fn an_out_of_range_state_is_refused_not_a_panic() {
        let (mut fw, mut board) = configured();
        feed(&mut fw, &mut board, &state(0, 0, 200, 0.0, true));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 0 }));
        assert_eq!(answers(&mut board)[0].transition, None);
        assert_eq!(fw.stats(&board).link.unexpected, 1);
    }

    #[test]
    fn the_policy_reports_every_state() {
        let (mut fw, mut board) = configured();
        feed(&mut fw, &mut board, &Message::MdpPolicyRequest);
        let Message::MdpPolicy(p) = board.replies().pop().unwrap() else {
            panic!("no policy")
        };
        assert_eq!((p.greedy.len(), p.values.len()), (8, 8));
    }
}
