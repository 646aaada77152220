//! A policy file deployed: on the host-native board (the firmware in process) and as
//! Cortex-M4F firmware under QEMU, against the cart on the host side of the link (issue #7,
//! "Done when"). The policy is the cart's scripted PD law written exactly as a policy file
//! (f32) and quantized from it (int16): the real file format, the real kernels.

use rlfc_core::policy::NumberFormat;
use rlfc_e2e::{Cart, pd_policy, qemu_or_skip};
use rlfc_firmware_sim::{
    BoardConfig, FirmwareKind, HilOptions, HilReport, PolicyController, QemuDevice, QemuOptions,
    SensorConfig, SimDevice, TimingConfig, build_firmware, elf_memory, run_control, run_direct,
};

fn controller(bytes: &[u8]) -> PolicyController<2, 1> {
    PolicyController::new(bytes.to_vec()).unwrap()
}

fn native(bytes: &[u8], options: &HilOptions) -> HilReport {
    let c = controller(bytes);
    let fixed = c.fixed_point();
    run_control(
        &mut Cart::default(),
        &mut SimDevice::control(c, fixed, 0),
        options,
    )
    .unwrap()
}

fn host_return(bytes: &[u8], episodes: usize, seed: u64) -> f32 {
    let direct = run_direct(
        &mut Cart::default(),
        &mut controller(bytes),
        episodes,
        seed,
        None,
        None,
    )
    .unwrap();
    direct.iter().map(|e| e.episode_return).sum::<f32>() / episodes as f32
}

const FORMATS: [NumberFormat; 2] = [NumberFormat::F32, NumberFormat::Int16];

#[test]
fn the_deployed_policy_keeps_90_percent_of_its_host_return() {
    let board = BoardConfig {
        sensors: SensorConfig {
            noise_std: 0.01,
            ..SensorConfig::default()
        },
        timing: TimingConfig {
            compute_delay: true,
            jitter: 0.2,
            compute: 0.1,
        },
        ..BoardConfig::default()
    };
    for format in FORMATS {
        let bytes = pd_policy(format);
        let options = HilOptions {
            episodes: 5,
            seed: 21,
            board,
            ..HilOptions::default()
        };
        let report = native(&bytes, &options);
        let host = host_return(&bytes, 5, 21);
        let deployed = report.mean_return();
        assert!(
            deployed >= 0.9 * host,
            "{format}: board {deployed} vs host {host}"
        );
        assert!(
            deployed != host,
            "the board's imperfections change something"
        );
        assert_eq!(report.hello.fixed_point, format != NumberFormat::F32);
        assert_eq!(report.device_stats.control.policy_steps, 1000);
    }
}

#[test]
fn one_percent_bad_frames_are_all_counted_and_the_episodes_complete() {
    for format in FORMATS {
        let bytes = pd_policy(format);
        let options = HilOptions {
            episodes: 10,
            seed: 300,
            faults: "drop=0.01,corrupt=0.01".parse().unwrap(),
            ..HilOptions::default()
        };
        let report = native(&bytes, &options);
        let (f, d) = (report.faults, report.device_stats);
        assert!(
            report
                .episodes
                .iter()
                .all(|e| e.steps == 200 && !e.terminated)
        );
        assert!(f.obs_dropped + f.obs_corrupted > 0 && f.action_dropped + f.action_corrupted > 0);
        assert_eq!(d.control.missing, f.obs_dropped + f.obs_corrupted);
        assert!(
            d.link.bad_frames() >= f.obs_corrupted && d.link.bad_frames() <= 2 * f.obs_corrupted
        );
        let missing: u32 = report.episodes.iter().map(|e| e.actions_missing).sum();
        assert_eq!(missing, f.action_dropped + f.action_corrupted);
        assert!(report.mean_return() >= 0.9 * host_return(&bytes, 10, 300));
    }
}

#[test]
fn the_qemu_firmware_computes_the_host_native_actions_bit_for_bit() {
    if !qemu_or_skip("the_qemu_firmware_computes_the_host_native_actions_bit_for_bit") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for format in FORMATS {
        let path = dir.path().join(format!("cart-pd-{format}.rlfp"));
        let bytes = pd_policy(format);
        std::fs::write(&path, &bytes).unwrap();
        let elf = build_firmware(&FirmwareKind::Control(path)).unwrap();
        let options = HilOptions {
            episodes: 2,
            seed: 7,
            board: BoardConfig::ideal(),
            faults: "drop=0.01,corrupt=0.01".parse().unwrap(),
            record_actions: true,
            ..HilOptions::default()
        };
        let started = std::time::Instant::now();
        let mut device = QemuDevice::spawn(&elf, &QemuOptions::default()).unwrap();
        let emulated = run_control(&mut Cart::default(), &mut device, &options).unwrap();
        let seconds = started.elapsed().as_secs_f32();
        let reference = native(&bytes, &options);
        let bits = |r: &HilReport| {
            r.actions
                .iter()
                .flat_map(|a| a.iter().map(|x| x.to_bits()))
                .collect::<Vec<_>>()
        };
        assert_eq!(emulated.actions.len(), 400);
        assert_eq!(bits(&emulated), bits(&reference), "{format}");
        assert_eq!(emulated.device_stats.link, reference.device_stats.link);
        assert_eq!(emulated.hello.fixed_point, format != NumberFormat::F32);
        let d = &emulated.device_stats;
        let c = &d.control;
        let per_step = device.instructions(c.policy_ticks, d.clock_hz) / f64::from(c.policy_steps);
        let worst = device.instructions(c.worst_ticks, d.clock_hz);
        let memory = elf_memory(&elf).unwrap();
        eprintln!(
            "QEMU cart PD {format}: {} steps in {seconds:.1} s, policy {per_step:.0} \
             instructions per step, worst step {worst:.0}; flash {} B, RAM static {} B, \
             stack peak {} B",
            emulated.actions.len(),
            memory.flash,
            memory.ram_static,
            d.stack_peak_bytes
        );
        assert!(per_step > 10.0 && worst >= per_step);
        assert!(u64::from(d.stack_peak_bytes) + memory.ram_static < 64 * 1024);
        assert_eq!(c.overruns, 0);
    }
}
