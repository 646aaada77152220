//! The control period firmware: the control firmware's work for one period, timed piece by piece
//! on the device, with the link frames in RAM instead of on UART0. It builds the same
//! [`ControlFirmware`] around the actor of the policy embedded in flash (`RLFC_POLICY`) as
//! src/bin/control.rs, accepts a `Config`, then for each of [`PROBE_SAMPLES`] probe observations
//! (`rlfc_core::policy::probe`) feeds it the `Observation` frame and the `Tick` frame, each as
//! one slice of bytes (as the board's receive loop hands them over), and times:
//!
//! - `obs`: decoding the observation frame;
//! - `tick`: decoding the tick frame, the control step and encoding and writing the action frame;
//! - `step`: the control step alone (the loop's own timing: checks, actor, saturation);
//! - `forward`: the actor's forward pass alone, on the same observation;
//! - `edges`: the actor's input normalization and action scaling alone.
//!
//! It prints, per period, the action frame's values as f32 bits, then `period` and the slowest of
//! each figure in clock ticks, and exits. `rlfc_firmware_sim::run_period` runs it. The cost
//! outside the layers is `obs + tick - forward + edges`.
#![no_std]
#![no_main]

use cortex_m_semihosting::{debug, hprint, hprintln};
use rlfc_core::control::{Clock, Controller, Serial};
use rlfc_core::firmware::{Board, ControlFirmware};
use rlfc_core::link::{
    Config, FRAME_CAPACITY, FrameDecoder, MAX_FRAME, Message, Mode, Observation, Tick, encode_frame,
};
use rlfc_core::policy::Policy;
use rlfc_core::policy::probe::{PROBE_SAMPLES, PROBE_SEED, next_probe};

mod policy {
    include!(concat!(env!("OUT_DIR"), "/policy.rs"));
}
use policy::{ACT, Actor, Buffers, FIXED_POINT, OBS, POLICY};

/// The actor as the control loop's controller (as in src/bin/control.rs).
struct Net<'b>(Actor, &'b mut Buffers);

impl Controller<OBS, ACT> for Net<'_> {
    fn act(&mut self, obs: &[f32; OBS], action: &mut [f32; ACT]) {
        self.0.forward_with(obs, action, self.1);
    }
}

/// The board's clock, and a serial port that keeps the last frame written in RAM (a
/// word-aligned buffer, as a DMA buffer would be).
struct Memory<'a> {
    clock: &'a rlfc_qemu::Qemu,
    sent: Sent,
    sent_len: usize,
}

#[repr(C, align(4))]
struct Sent([u8; MAX_FRAME]);

impl Clock for Memory<'_> {
    fn hz(&self) -> u32 {
        self.clock.hz()
    }
    fn now(&self) -> u64 {
        self.clock.now()
    }
}

impl Serial for Memory<'_> {
    fn read_byte(&mut self) -> Option<u8> {
        None
    }
    fn write(&mut self, bytes: &[u8]) {
        let n = bytes.len().min(MAX_FRAME);
        self.sent.0[..n].copy_from_slice(&bytes[..n]);
        self.sent_len = n;
    }
}

impl Board for Memory<'_> {}

/// `message` as a frame in `out`; its length.
fn frame(message: &Message, out: &mut [u8; MAX_FRAME]) -> usize {
    match encode_frame(message, out) {
        Ok(n) => n,
        Err(_) => panic!("every message fits a frame"),
    }
}

/// The slowest of each figure, in clock ticks.
#[derive(Default)]
struct Worst {
    obs: u64,
    tick: u64,
    step: u64,
    forward: u64,
    edges: u64,
    /// `obs + tick - forward + edges` of one period.
    outside: u64,
}

#[cortex_m_rt::entry]
fn main() -> ! {
    let clock = rlfc_qemu::Qemu::take();
    let policy = match Policy::decode(POLICY) {
        Ok(p) => p,
        Err(_) => panic!("the policy in flash is damaged"),
    };
    let actor = rlfc_qemu::boot_actor(POLICY, Actor::new);
    let mut pass = Buffers::new();
    let mut firmware = ControlFirmware::<_, OBS, ACT>::new(Net(actor, &mut pass), FIXED_POINT);
    let mut board = Memory {
        clock: &clock,
        sent: Sent([0; MAX_FRAME]),
        sent_len: 0,
    };
    let mut bytes = [0u8; MAX_FRAME];
    let config = Message::Config(Config {
        mode: Mode::Control,
        obs_dim: OBS as u16,
        act_dim: ACT as u16,
        sample_time_us: 25_000,
        deadline_us: 25_000,
        seed: 0,
    });
    let n = frame(&config, &mut bytes);
    firmware.on_bytes(&bytes[..n], &mut board);

    let mut state = PROBE_SEED;
    let mut worst = Worst::default();
    let mut obs = [0.0f32; OBS];
    let mut buffers = Buffers::new();
    for seq in 0..PROBE_SAMPLES as u32 {
        obs.iter_mut().for_each(|o| *o = next_probe(&mut state));
        let mut values = heapless::Vec::new();
        let _ = values.extend_from_slice(&obs);
        let observation = Message::Observation(Observation {
            seq,
            time_us: seq * 25_000,
            sensor_fault: false,
            values,
        });
        let n_obs = frame(&observation, &mut bytes);
        let mut tick = [0u8; MAX_FRAME];
        let n_tick = frame(&Message::Tick(Tick { seq }), &mut tick);
        let before = *firmware.control().stats();

        let start = clock.now();
        firmware.on_bytes(&bytes[..n_obs], &mut board);
        let between = clock.now();
        firmware.on_bytes(&tick[..n_tick], &mut board);
        let end = clock.now();

        let step = firmware.control().stats().total_ticks - before.total_ticks;
        let mut action = [0.0f32; ACT];
        // Buffers of its own, as the controller's: kept from one pass to the next.
        let forward_start = clock.now();
        firmware
            .control()
            .controller()
            .0
            .forward_with(&obs, &mut action, &mut buffers);
        let forward = clock.now() - forward_start;
        let mut x = [0.0f32; OBS];
        let edges_start = clock.now();
        policy.normalization().apply(&obs, &mut x);
        policy.action_scaling().apply(&mut action);
        let edges = clock.now() - edges_start;

        let (obs_ticks, tick_ticks) = (between - start, end - between);
        worst.obs = worst.obs.max(obs_ticks);
        worst.tick = worst.tick.max(tick_ticks);
        worst.step = worst.step.max(step);
        worst.forward = worst.forward.max(forward);
        worst.edges = worst.edges.max(edges);
        worst.outside = worst
            .outside
            .max((obs_ticks + tick_ticks + edges).saturating_sub(forward));

        let mut decoder = FrameDecoder::<FRAME_CAPACITY>::new();
        for &b in &board.sent.0[..board.sent_len] {
            if let Some(Ok(Message::Action(a))) = decoder.push(b) {
                for v in &a.values {
                    hprint!("{:08x} ", v.to_bits());
                }
            }
        }
        hprintln!();
    }
    // u32 (saturated): printing a u64 would link 64-bit division for the digits.
    let t = |v: u64| u32::try_from(v).unwrap_or(u32::MAX);
    hprintln!(
        "period obs {} tick {} step {} forward {} edges {} outside {} hz {} stack {}",
        t(worst.obs),
        t(worst.tick),
        t(worst.step),
        t(worst.forward),
        t(worst.edges),
        t(worst.outside),
        clock.hz(),
        rlfc_qemu::stack_peak()
    );
    debug::exit(debug::EXIT_SUCCESS);
    loop {}
}
