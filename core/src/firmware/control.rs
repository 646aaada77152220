//! The control firmware: the link-driven control loop.

use crate::control::{
    Actuators, ControlLoop, Controller, LoopConfig, SafeAction, SensorFault, Sensors,
};
use crate::link::{
    ActionSource, Config, ConfigStatus, FRAME_CAPACITY, FrameDecoder, Hello, LinkStats, MAX_ACT,
    MAX_OBS, Message, Mode, ObservationView, PROTOCOL_VERSION, SeqEvent, SeqTracker, Stats, Tick,
    decode_message, encode_action_frame, read_tick,
};

use super::{Board, Firmware, ServiceTimer, TxBuffer, send, ticks_from_us};

/// The firmware of a controller board: it decodes frames as their bytes arrive, keeps the
/// newest observation, and at every [`Tick`] runs one [`ControlLoop`] step on it and sends
/// the [`Action`](crate::link::Action).
///
/// An observation is *fresh* for the tick with the same sequence number. When none is fresh
/// (the frame was lost, corrupted or is late) the loop's sensors report
/// [`SensorFault::Missing`] and the step writes the safe action. An observation whose
/// `sensor_fault` flag is set reads as [`SensorFault::Dropout`]. An observation arriving after
/// its tick is counted late and dropped; one overtaken by a newer one is counted stale.
pub struct ControlFirmware<C, const OBS: usize, const ACT: usize> {
    control: ControlLoop<C, OBS, ACT>,
    decoder: FrameDecoder<FRAME_CAPACITY>,
    link: LinkStats,
    obs_seq: SeqTracker,
    last_tick: Option<u32>,
    /// Two observation slots: the newest accepted one (`latest` names it) and the one the next
    /// frame is decoded into, so that an observation is copied once, from the frame.
    slots: [Latest<OBS>; 2],
    latest: Option<usize>,
    fixed_point: bool,
    service: ServiceTimer,
    /// The reply frame being written.
    tx: TxBuffer,
}

/// An observation received.
#[derive(Clone, Copy)]
struct Latest<const OBS: usize> {
    seq: u32,
    values: [f32; OBS],
    sensor_fault: bool,
}

impl<const OBS: usize> Latest<OBS> {
    const EMPTY: Self = Self {
        seq: 0,
        values: [0.0; OBS],
        sensor_fault: false,
    };
}

/// A frame's content, as the firmware decodes it: small, so that the decoder's result moves in
/// registers (a whole [`Message`], the size of its largest variant, is copied with `memcpy` at
/// every move).
enum Incoming {
    /// An observation, its values decoded into the free slot: its sequence number, sensor flag,
    /// and whether it has `OBS` values.
    Observation {
        seq: u32,
        sensor_fault: bool,
        fits: bool,
    },
    /// A tick.
    Tick(Tick),
    /// Any other message, decoded into the caller's slot.
    Other,
}

/// The loop's view of the newest observation at a tick.
struct LinkSensors<'l, const OBS: usize> {
    latest: Option<&'l Latest<OBS>>,
    tick: u32,
}

impl<const OBS: usize> Sensors<OBS> for LinkSensors<'_, OBS> {
    fn read(&mut self, obs: &mut [f32; OBS]) -> Result<(), SensorFault> {
        match self.latest {
            Some(l) if l.seq == self.tick && l.sensor_fault => Err(SensorFault::Dropout),
            Some(l) if l.seq == self.tick => {
                copy_values(&l.values, obs);
                Ok(())
            }
            _ => Err(SensorFault::Missing),
        }
    }
}

/// `*to = *from`, four values a step: the plain copy is a call to `memcpy`, which takes about
/// twice the instructions for an observation this short.
fn copy_values<const N: usize>(from: &[f32; N], to: &mut [f32; N]) {
    let (to4, to_tail) = to.as_chunks_mut::<4>();
    let (from4, from_tail) = from.as_chunks::<4>();
    for (t, f) in to4.iter_mut().zip(from4) {
        t[0] = f[0];
        t[1] = f[1];
        t[2] = f[2];
        t[3] = f[3];
    }
    for (t, f) in to_tail.iter_mut().zip(from_tail) {
        *t = *f;
    }
}

/// The loop's actuators: the command staged for the action frame.
struct Staged<const ACT: usize>([f32; ACT]);

impl<const ACT: usize> Actuators<ACT> for Staged<ACT> {
    fn write(&mut self, action: &[f32; ACT]) {
        self.0 = *action;
    }
}

impl<C: Controller<OBS, ACT>, const OBS: usize, const ACT: usize> ControlFirmware<C, OBS, ACT> {
    const SIZES_FIT: () = assert!(
        OBS <= MAX_OBS && ACT <= MAX_ACT && OBS > 0 && ACT > 0,
        "OBS and ACT must fit the link's MAX_OBS and MAX_ACT"
    );

    /// Firmware around `controller`; `fixed_point` is reported in [`Hello`]. It answers
    /// observations only after a [`Config`] it accepts.
    pub const fn new(controller: C, fixed_point: bool) -> Self {
        let () = Self::SIZES_FIT;
        Self {
            control: ControlLoop::new(
                controller,
                LoopConfig {
                    safe_action: SafeAction::HoldLast { max_steps: 4 },
                    obs_limit: 1e6,
                    deadline_ticks: 0,
                },
            ),
            decoder: FrameDecoder::new(),
            link: LinkStats {
                frames_ok: 0,
                oversize: 0,
                cobs: 0,
                crc: 0,
                decode: 0,
                lost: 0,
                stale: 0,
                late: 0,
                unexpected: 0,
            },
            obs_seq: SeqTracker::new(),
            last_tick: None,
            slots: [Latest::EMPTY; 2],
            latest: None,
            fixed_point,
            service: ServiceTimer::new(),
            tx: TxBuffer::new(),
        }
    }

    /// Handles received bytes, in order; at the end of each frame, acts on it and writes any
    /// reply to the board's serial port.
    pub fn on_bytes(&mut self, bytes: &[u8], board: &mut impl Board) {
        let mut rest = bytes;
        while !rest.is_empty() {
            // The slot the latest observation is not in.
            let free = &mut self.slots[usize::from(self.latest == Some(0))];
            let mut other = None;
            let (frame, tail) = self.decoder.push_slice_with(rest, |payload| {
                if let Some(view) = ObservationView::read(payload) {
                    return view.map(|o| {
                        let fits = o.len() == OBS;
                        if fits {
                            o.copy_to(&mut free.values);
                        }
                        Incoming::Observation {
                            seq: o.seq,
                            sensor_fault: o.sensor_fault,
                            fits,
                        }
                    });
                }
                if let Some(tick) = read_tick(payload) {
                    return tick.map(Incoming::Tick);
                }
                other = decode_message(payload);
                other.as_ref().map(|_| Incoming::Other)
            });
            rest = tail;
            match frame {
                Some(Ok(Incoming::Observation {
                    seq,
                    sensor_fault,
                    fits,
                })) => self.receive(seq, sensor_fault, fits),
                Some(Ok(Incoming::Tick(tick))) => self.tick(tick, board),
                Some(Ok(Incoming::Other)) => {
                    if let Some(message) = other {
                        self.handle(message, board);
                    }
                }
                _ => {}
            }
        }
    }

    /// [`ControlFirmware::on_bytes`] for one byte.
    pub fn on_byte(&mut self, byte: u8, board: &mut impl Board) {
        self.on_bytes(&[byte], board);
    }

    /// The messages other than the two of every period. Not inlined, so that the hot path
    /// (`on_bytes` with the observation and the tick) does not set up their stack frame.
    #[inline(never)]
    fn handle(&mut self, message: Message, board: &mut impl Board) {
        match message {
            Message::Config(config) => self.configure(&config, board),
            Message::Observation(obs) => {
                let fits = obs.values.len() == OBS;
                let free = &mut self.slots[usize::from(self.latest == Some(0))];
                if fits {
                    free.values.copy_from_slice(&obs.values);
                }
                self.receive(obs.seq, obs.sensor_fault, fits);
            }
            Message::Tick(tick) => self.tick(tick, board),
            Message::StatsRequest => {
                let stats = self.stats(board);
                send(board, &Message::Stats(stats), &mut self.tx.0);
            }
            _ => self.link.unexpected = self.link.unexpected.saturating_add(1),
        }
    }

    fn configure(&mut self, config: &Config, board: &mut impl Board) {
        let status = if config.mode != Mode::Control {
            ConfigStatus::WrongMode
        } else if usize::from(config.obs_dim) != OBS || usize::from(config.act_dim) != ACT {
            ConfigStatus::WrongDims
        } else if config.sample_time_us == 0
            || config.deadline_us == 0
            || config.deadline_us > config.sample_time_us
        {
            ConfigStatus::BadTiming
        } else {
            ConfigStatus::Accepted
        };
        if status == ConfigStatus::Accepted {
            let loop_config = LoopConfig {
                deadline_ticks: ticks_from_us(config.deadline_us, board.hz()),
                ..*self.control.config()
            };
            self.control.reset(loop_config);
            self.decoder.reset_stats();
            self.link = LinkStats::default();
            self.obs_seq = SeqTracker::new();
            self.last_tick = None;
            self.latest = None;
            self.service = ServiceTimer::new();
        }
        let hello = Hello {
            protocol: PROTOCOL_VERSION,
            mode: Mode::Control,
            obs_dim: OBS as u16,
            act_dim: ACT as u16,
            fixed_point: self.fixed_point,
            status,
        };
        send(board, &Message::Hello(hello), &mut self.tx.0);
    }

    /// Takes the observation just decoded into the free slot as the latest, unless it has the
    /// wrong size, is stale (overtaken) or late (after its tick).
    fn receive(&mut self, seq: u32, sensor_fault: bool, fits: bool) {
        if !fits {
            self.link.unexpected = self.link.unexpected.saturating_add(1);
            return;
        }
        let event = self.obs_seq.observe(seq);
        self.link.count_seq(event);
        if event == SeqEvent::Stale {
            return;
        }
        let after_its_tick = self
            .last_tick
            .is_some_and(|t| t.wrapping_sub(seq) <= i32::MAX as u32);
        if after_its_tick {
            self.link.late = self.link.late.saturating_add(1);
            return;
        }
        let free = usize::from(self.latest == Some(0));
        if let Some(slot) = self.slots.get_mut(free) {
            slot.seq = seq;
            slot.sensor_fault = sensor_fault;
        }
        self.latest = Some(free);
    }

    fn tick(&mut self, tick: Tick, board: &mut impl Board) {
        let release = board.now();
        self.last_tick = Some(tick.seq);
        let mut sensors = LinkSensors {
            latest: self.latest.take().and_then(|k| self.slots.get(k)),
            tick: tick.seq,
        };
        let mut staged = Staged([0.0; ACT]);
        let report = self.control.step(release, board, &mut sensors, &mut staged);
        let source = match report.safe {
            None => ActionSource::Policy,
            Some(reason) => ActionSource::Safe(reason),
        };
        // ACT <= MAX_ACT is checked at compile time and MAX_FRAME holds every message, so this
        // never fails.
        if let Ok(n) = encode_action_frame(tick.seq, source, &staged.0, &mut self.tx.0) {
            board.write(self.tx.0.get(..n).unwrap_or_default());
        }
        self.service.record(release, board.now());
    }

    /// Every counter, as sent in [`Message::Stats`].
    pub fn stats(&self, board: &impl Board) -> Stats {
        let mut link = self.link;
        link.set_frames(self.decoder.stats());
        Stats {
            link,
            control: *self.control.stats(),
            service: self.service.stats(),
            clock_hz: board.hz(),
            stack_peak_bytes: board.stack_peak_bytes(),
            ..Stats::default()
        }
    }

    /// The control loop (its action, statistics and controller).
    pub fn control(&self) -> &ControlLoop<C, OBS, ACT> {
        &self.control
    }
}

impl<C: Controller<OBS, ACT>, const OBS: usize, const ACT: usize> Firmware
    for ControlFirmware<C, OBS, ACT>
{
    fn on_bytes<B: Board>(&mut self, bytes: &[u8], board: &mut B) {
        ControlFirmware::on_bytes(self, bytes, board);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{Clock, SafeReason};
    use crate::firmware::tests::TestBoard;
    use crate::link::{Action, MAX_FRAME, Observation, encode_frame};
    use heapless::Vec;

    struct Double;
    impl Controller<2, 1> for Double {
        fn act(&mut self, obs: &[f32; 2], action: &mut [f32; 1]) {
            action[0] = 2.0 * obs[0] + obs[1];
        }
    }

    fn bytes(m: &Message) -> std::vec::Vec<u8> {
        let mut out = [0u8; MAX_FRAME];
        let n = encode_frame(m, &mut out).unwrap();
        out[..n].to_vec()
    }

    fn config() -> Message {
        Message::Config(Config {
            mode: Mode::Control,
            obs_dim: 2,
            act_dim: 1,
            sample_time_us: 25_000,
            deadline_us: 25_000,
            seed: 0,
        })
    }

    fn obs(seq: u32, values: [f32; 2]) -> Message {
        Message::Observation(Observation {
            seq,
            time_us: 0,
            sensor_fault: false,
            values: Vec::from_slice(&values).unwrap(),
        })
    }

    fn feed(fw: &mut ControlFirmware<Double, 2, 1>, board: &mut TestBoard, m: &Message) {
        for b in bytes(m) {
            fw.on_byte(b, board);
        }
    }

    fn actions(board: &mut TestBoard) -> std::vec::Vec<Action> {
        board
            .replies()
            .into_iter()
            .filter_map(|m| match m {
                Message::Action(a) => Some(a),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_config_is_answered_with_hello_and_wrong_sizes_are_refused() {
        let mut fw = ControlFirmware::<_, 2, 1>::new(Double, true);
        let mut board = TestBoard::default();
        feed(&mut fw, &mut board, &config());
        let mut wrong = config();
        if let Message::Config(c) = &mut wrong {
            c.obs_dim = 3;
        }
        feed(&mut fw, &mut board, &wrong);
        let hellos: std::vec::Vec<_> = board
            .replies()
            .into_iter()
            .map(|m| match m {
                Message::Hello(h) => (h.status, h.fixed_point, h.obs_dim),
                other => panic!("unexpected {other:?}"),
            })
            .collect();
        assert_eq!(
            hellos,
            [
                (ConfigStatus::Accepted, true, 2),
                (ConfigStatus::WrongDims, true, 2)
            ]
        );
    }

    #[test]
    fn each_tick_answers_one_action_from_its_fresh_observation() {
        let mut fw = ControlFirmware::<_, 2, 1>::new(Double, false);
        let mut board = TestBoard::default();
        feed(&mut fw, &mut board, &config());
        board.replies();
        for k in 0..3u32 {
            feed(&mut fw, &mut board, &obs(k, [0.1 * k as f32, 0.05]));
            feed(&mut fw, &mut board, &Message::Tick(Tick { seq: k }));
        }
        let a = actions(&mut board);
        assert_eq!(a.len(), 3);
        for (k, a) in a.iter().enumerate() {
            assert_eq!(a.seq, k as u32);
            assert_eq!(a.source, ActionSource::Policy);
            assert_eq!(a.values[0], 2.0 * (0.1 * k as f32) + 0.05);
        }
        assert_eq!(fw.stats(&board).control.policy_steps, 3);
    }

    #[test]
    fn lost_late_and_corrupted_observations_give_the_safe_action_and_are_counted() {
        let mut fw = ControlFirmware::<_, 2, 1>::new(Double, false);
        let mut board = TestBoard::default();
        feed(&mut fw, &mut board, &config());
        board.replies();
        // Period 0: fine. Period 1: lost. Period 2: corrupted. Period 3: late (after its tick).
        feed(&mut fw, &mut board, &obs(0, [0.25, 0.0]));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 0 }));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 1 }));
        let mut corrupted = bytes(&obs(2, [0.3, 0.0]));
        corrupted[4] ^= 0x40;
        for b in corrupted {
            fw.on_byte(b, &mut board);
        }
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 2 }));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 3 }));
        feed(&mut fw, &mut board, &obs(3, [0.4, 0.0]));
        feed(&mut fw, &mut board, &obs(4, [0.1, 0.0]));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 4 }));
        let a = actions(&mut board);
        let sources: std::vec::Vec<_> = a.iter().map(|a| a.source).collect();
        let missing = ActionSource::Safe(SafeReason::MissingObservation);
        assert_eq!(
            sources,
            [
                ActionSource::Policy,
                missing,
                missing,
                missing,
                ActionSource::Policy
            ]
        );
        // Held the last good action while the observations were missing.
        assert!(a[1..4].iter().all(|a| a.values[0] == 0.5));
        let s = fw.stats(&board);
        assert_eq!(s.link.lost, 2, "periods 1 and 2 never arrived intact");
        assert_eq!(s.link.late, 1);
        assert_eq!(s.link.bad_frames(), 1);
        assert_eq!(s.control.missing, 3);
    }

    #[test]
    fn sensor_fault_and_nan_observations_are_dropouts_and_non_finite_steps() {
        let mut fw = ControlFirmware::<_, 2, 1>::new(Double, false);
        let mut board = TestBoard::default();
        feed(&mut fw, &mut board, &config());
        board.replies();
        let mut dropout = obs(0, [0.0, 0.0]);
        if let Message::Observation(o) = &mut dropout {
            o.sensor_fault = true;
        }
        feed(&mut fw, &mut board, &dropout);
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 0 }));
        feed(&mut fw, &mut board, &obs(1, [f32::NAN, 0.0]));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 1 }));
        let s: std::vec::Vec<_> = actions(&mut board).iter().map(|a| a.source).collect();
        assert_eq!(
            s,
            [
                ActionSource::Safe(SafeReason::SensorDropout),
                ActionSource::Safe(SafeReason::NonFiniteObservation)
            ]
        );
    }

    #[test]
    fn stats_report_the_board_clock_and_stack() {
        let mut fw = ControlFirmware::<_, 2, 1>::new(Double, false);
        let mut board = TestBoard {
            stack: 1234,
            ..TestBoard::default()
        };
        feed(&mut fw, &mut board, &config());
        feed(&mut fw, &mut board, &obs(0, [0.0, 0.0]));
        feed(&mut fw, &mut board, &Message::Tick(Tick { seq: 0 }));
        board.replies();
        feed(&mut fw, &mut board, &Message::StatsRequest);
        let Message::Stats(s) = board.replies().pop().unwrap() else {
            panic!("no stats")
        };
        assert_eq!((s.clock_hz, s.stack_peak_bytes), (board.hz(), 1234));
        assert_eq!(s.control.steps, 1);
        assert_eq!(s.service.count, 1);
        // The test board's clock moves on every read: the step took time.
        assert!(s.control.worst_ticks > 0 && s.service.worst_ticks >= s.control.worst_ticks);
    }
}
