//! The biped on the host side of the link, a policy file on the device. So that the test needs
//! no training run, the policy is the biped's scripted standing PD law written as a policy file
//! (`rlfc_host_sim::deploy::hil::standing_pd_actor`, f32) and quantized from it (int16,
//! calibrated on its own rollouts).

use rlfc_core::policy::NumberFormat;
use rlfc_e2e::qemu_or_skip;
use rlfc_firmware_sim::{
    BoardConfig, FirmwareKind, HilOptions, HilReport, Plant, PolicyController, QemuDevice,
    QemuOptions, SimDevice, build_firmware, elf_memory, run_control, run_direct,
};
use rlfc_host_sim::deploy::hil::standing_pd_actor;
use rlfc_host_sim::deploy::{QuantizeOptions, encode_f32, quantize};
use rlfc_host_sim::plant::EnvPlant;
use rlfc_host_sim::plant::biped::{Biped, BipedOptions, N_JOINTS};

const OBS: usize = 25;
type Pd = PolicyController<OBS, N_JOINTS>;

fn plant() -> EnvPlant<Biped> {
    EnvPlant::new(Biped::new(BipedOptions::default()).unwrap())
}

/// The f32 file, and the int16 one calibrated on 3 of its episodes.
fn policies() -> [(NumberFormat, Vec<u8>); 2] {
    let desc = standing_pd_actor(&BipedOptions::default()).unwrap();
    let f32_bytes = encode_f32(&desc).unwrap();
    let mut calibration = Vec::new();
    let mut p = plant();
    let mut controller = Pd::new(f32_bytes.clone()).unwrap();
    for seed in 100..103 {
        let mut obs = [0.0f32; OBS];
        p.reset(seed, &mut obs).unwrap();
        for _ in 0..p.max_steps() {
            calibration.extend_from_slice(&obs);
            let mut action = [0.0f32; N_JOINTS];
            rlfc_core::control::Controller::act(&mut controller, &obs, &mut action);
            let clipped = action.map(|a| a.clamp(-1.0, 1.0));
            if p.step(&clipped, &mut obs).unwrap().done() {
                break;
            }
        }
    }
    assert_eq!(controller.policy().observations(), OBS);
    let int16 = quantize(&desc, &calibration, &QuantizeOptions::default())
        .unwrap()
        .bytes;
    [(NumberFormat::F32, f32_bytes), (NumberFormat::Int16, int16)]
}

fn native(bytes: &[u8], options: &HilOptions) -> HilReport {
    let c = Pd::new(bytes.to_vec()).unwrap();
    let fixed = c.fixed_point();
    run_control(&mut plant(), &mut SimDevice::control(c, fixed, 0), options).unwrap()
}

fn host_return(bytes: &[u8], episodes: usize, seed: u64) -> f32 {
    let mut c = Pd::new(bytes.to_vec()).unwrap();
    let direct = run_direct(&mut plant(), &mut c, episodes, seed, None, None).unwrap();
    direct.iter().map(|e| e.episode_return).sum::<f32>() / episodes as f32
}

#[test]
fn on_the_host_native_board_the_biped_policy_keeps_90_percent_and_survives_bad_frames() {
    for (format, bytes) in policies() {
        let options = HilOptions {
            episodes: 2,
            seed: 40,
            ..HilOptions::default()
        };
        let host = host_return(&bytes, 2, 40);
        let board = native(&bytes, &options);
        assert!(
            board.mean_return() >= 0.9 * host,
            "{format}: board {} vs host {host}",
            board.mean_return()
        );
        let faulty = native(
            &bytes,
            &HilOptions {
                faults: "drop=0.01,corrupt=0.01".parse().unwrap(),
                ..options
            },
        );
        let (f, d) = (faulty.faults, faulty.device_stats);
        assert_eq!(faulty.episodes.len(), 2);
        assert_eq!(d.control.missing, f.obs_dropped + f.obs_corrupted);
        let missing: u32 = faulty.episodes.iter().map(|e| e.actions_missing).sum();
        assert_eq!(missing, f.action_dropped + f.action_corrupted);
        assert!(
            d.link.bad_frames() >= f.obs_corrupted && d.link.bad_frames() <= 2 * f.obs_corrupted
        );
        assert!(
            faulty.mean_return() >= 0.9 * host,
            "{format} with faults: {} vs host {host}",
            faulty.mean_return()
        );
    }
}

#[test]
fn a_full_biped_episode_on_qemu_takes_the_host_native_actions_bit_for_bit() {
    if !qemu_or_skip("a_full_biped_episode_on_qemu_takes_the_host_native_actions_bit_for_bit") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for (format, bytes) in policies() {
        let path = dir.path().join(format!("biped-stand-{format}.rlfp"));
        std::fs::write(&path, &bytes).unwrap();
        let elf = build_firmware(&FirmwareKind::Control(path)).unwrap();
        let options = HilOptions {
            episodes: 1,
            seed: 3,
            board: BoardConfig::ideal(),
            record_actions: true,
            ..HilOptions::default()
        };
        let started = std::time::Instant::now();
        let mut device = QemuDevice::spawn(&elf, &QemuOptions::default()).unwrap();
        let emulated = run_control(&mut plant(), &mut device, &options).unwrap();
        let seconds = started.elapsed().as_secs_f32();
        let reference = native(&bytes, &options);
        let bits = |r: &HilReport| {
            r.actions
                .iter()
                .flat_map(|a| a.iter().map(|x| x.to_bits()))
                .collect::<Vec<_>>()
        };
        let e = &emulated.episodes[0];
        assert_eq!(
            (e.steps, e.terminated),
            (400, false),
            "{format}: a full episode"
        );
        assert_eq!(bits(&emulated), bits(&reference), "{format}");
        assert_eq!(
            e.episode_return.to_bits(),
            reference.episodes[0].episode_return.to_bits()
        );
        let d = &emulated.device_stats;
        let c = &d.control;
        let per_step = device.instructions(c.policy_ticks, d.clock_hz) / f64::from(c.policy_steps);
        let memory = elf_memory(&elf).unwrap();
        eprintln!(
            "QEMU biped standing PD {format}: 400 steps in {seconds:.1} s, return {:.3}, \
             distance {:.3} m; {per_step:.0} instructions per policy step, worst step {:.0}; \
             flash {} B, RAM static {} B, stack peak {} B",
            e.episode_return,
            e.distance,
            device.instructions(c.worst_ticks, d.clock_hz),
            memory.flash,
            memory.ram_static,
            d.stack_peak_bytes
        );
        assert_eq!((c.policy_steps, c.overruns), (400, 0));
        assert!(u64::from(d.stack_peak_bytes) + memory.ram_static < 64 * 1024);
    }
}
