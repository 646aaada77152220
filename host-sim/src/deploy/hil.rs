//! A policy file in the closed loop: the host reference run and the run on the simulated MCU
//! board or QEMU's Cortex-M4F ([`deploy`]), with the figures `rlfc hil` prints; and the biped's
//! scripted standing law as a policy file ([`standing_pd_actor`]).

use std::fmt::Write as _;
use std::path::Path;

use rlfc_core::link::Stats;
use rlfc_firmware_sim::{
    BoardConfig, DirectEpisode, ElfMemory, FaultConfig, FirmwareKind, HilOptions, HilReport, Plant,
    PolicyController, QemuDevice, QemuOptions, SimDevice, build_firmware, elf_memory, run_control,
    run_direct,
};
use serde::Serialize;

use crate::io::write_json_atomic;
use crate::plant::biped::BipedOptions;
use crate::plant::{PlantKind, make_hil};

/// Why a policy could not be deployed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DeployError {
    /// The policy file does not decode.
    #[error("{}: {error}", .path.display())]
    Decode {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        error: rlfc_core::policy::PolicyError,
    },
    /// The policy file's contents are unusable.
    #[error(transparent)]
    Format(#[from] rlfc_core::policy::PolicyError),
    /// The policy's sizes are not the plant's, or not a size the host reference is built for.
    #[error("{0}")]
    Sizes(String),
    /// The plant could not be built.
    #[error(transparent)]
    Make(#[from] crate::plant::MakeError),
    /// The host-side controller refused the policy.
    #[error(transparent)]
    Controller(#[from] rlfc_firmware_sim::PolicyControllerError),
    /// The HIL session failed (or its options are unusable).
    #[error(transparent)]
    Hil(#[from] rlfc_firmware_sim::HilError),
    /// The firmware could not be built or read.
    #[error(transparent)]
    Firmware(#[from] rlfc_firmware_sim::FirmwareError),
    /// QEMU could not be started.
    #[error(transparent)]
    Device(#[from] rlfc_firmware_sim::DeviceError),
    /// A file could not be read or written.
    #[error(transparent)]
    File(#[from] crate::io::FileError),
}

/// Where and how [`deploy`] runs a policy: what `rlfc hil`'s policy mode takes.
#[derive(Clone, Debug)]
pub struct DeployOptions {
    /// The plant the loop closes around.
    pub plant: PlantKind,
    /// The biped's options (the plant flags); the other plants take only the defaults.
    pub biped: BipedOptions,
    /// The board model (on QEMU: the host-side sensors and actuators).
    pub board: BoardConfig,
    /// Faults injected on the link and the sensors.
    pub faults: FaultConfig,
    /// Episodes.
    pub episodes: usize,
    /// Steps per episode at most (`None`: the plant's limit; the noise plant's is 200).
    pub steps: Option<usize>,
    /// Seed of the first episode.
    pub seed: u64,
    /// Run the firmware on QEMU's Cortex-M4F with these options (building it first) instead of
    /// on the host-native board.
    pub qemu: Option<QemuOptions>,
}

/// Runs the policy file at `path` on the host and on the board `options` selects (the
/// simulated MCU, or the firmware under QEMU), closing the loop around `options.plant`.
pub fn deploy(path: &Path, options: &DeployOptions) -> Result<Deployment, DeployError> {
    let bytes = crate::io::step(std::fs::read(path), || {
        format!("reading {}", path.display())
    })?;
    let file =
        rlfc_firmware_sim::PolicyBytes::new(&bytes).map_err(|error| DeployError::Decode {
            path: path.to_path_buf(),
            error,
        })?;
    let policy = file.policy()?;
    let (obs, act) = (policy.observations(), policy.actions());
    let noise_steps = options.steps.unwrap_or(200);
    let mut plant = make_hil(options.plant, &options.biped, obs, act, noise_steps)?;
    if plant.obs_dim() != obs || plant.act_dim() != act {
        return Err(DeployError::Sizes(format!(
            "the policy is {obs} -> {act}, the {} plant {} -> {}",
            plant.name(),
            plant.obs_dim(),
            plant.act_dim()
        )));
    }
    let hil = HilOptions {
        episodes: options.episodes,
        seed: options.seed,
        board: options.board,
        faults: options.faults,
        max_steps: options.steps,
        ..HilOptions::default()
    };
    // Before the host reference run and the firmware build: both would start the work.
    hil.validate(&*plant)?;
    let native = options.qemu.is_none();
    let (host, native_report) = policy_runs_dyn(obs, act, &bytes, &mut *plant, &hil, native)?;
    let (report, qemu) = match (native_report, &options.qemu) {
        (Some(report), _) => (report, None),
        (None, qemu) => {
            let elf = build_firmware(&FirmwareKind::Control(path.to_path_buf()))?;
            let mut device = QemuDevice::spawn(&elf, &qemu.clone().unwrap_or_default())?;
            let report = run_control(&mut *plant, &mut device, &hil)?;
            let memory = elf_memory(&elf)?;
            (report, Some((device, memory)))
        }
    };
    let figures = PolicyFigures::new(&report, &host, qemu.as_ref());
    Ok(Deployment {
        figures,
        host,
        report,
    })
}

/// A policy deployed by [`deploy`]: the headline figures and the runs behind them.
pub struct Deployment {
    /// The headline figures.
    pub figures: PolicyFigures,
    host: Vec<DirectEpisode>,
    report: HilReport,
}

impl Deployment {
    /// The text `rlfc hil` prints.
    pub fn render(&self) -> String {
        self.figures.render(&self.report)
    }

    /// Writes what `rlfc hil --json` writes: figures, host episodes, device report.
    pub fn write_json(&self, path: &Path) -> Result<(), crate::io::FileError> {
        write_json_atomic(
            path,
            &PolicyJson {
                figures: &self.figures,
                host: &self.host,
                report: &self.report,
            },
        )?;
        Ok(())
    }
}

/// The host reference run and, unless on QEMU, the host-native board's run of a policy of
/// compile-time size.
fn policy_runs<const OBS: usize, const ACT: usize>(
    bytes: &[u8],
    plant: &mut dyn Plant,
    options: &HilOptions,
    native: bool,
) -> Result<(Vec<DirectEpisode>, Option<HilReport>), DeployError> {
    let mut controller = PolicyController::<OBS, ACT>::new(bytes.to_vec())?;
    let host = run_direct(
        plant,
        &mut controller,
        options.episodes,
        options.seed,
        options.max_steps,
        None,
    )?;
    if !native {
        return Ok((host, None));
    }
    let fixed = controller.fixed_point();
    let mut device = SimDevice::control(controller, fixed, 0);
    Ok((host, Some(run_control(plant, &mut device, options)?)))
}

/// [`policy_runs`] at the policy's size: the sizes of rlfc's plants (cart 2 -> 1, pendulum
/// 3 -> 1, biped 23 or 25 -> 6, MATLAB's biped 29 -> 6) and a few small ones.
fn policy_runs_dyn(
    obs: usize,
    act: usize,
    bytes: &[u8],
    plant: &mut dyn Plant,
    options: &HilOptions,
    native: bool,
) -> Result<(Vec<DirectEpisode>, Option<HilReport>), DeployError> {
    macro_rules! sizes {
        ($(($o:literal, $a:literal)),*) => {
            match (obs, act) {
                $(($o, $a) => policy_runs::<$o, $a>(bytes, plant, options, native),)*
                _ => Err(DeployError::Sizes(format!(
                    "the host reference is built for policies of sizes 2->1, 3->1, 4->1, \
                     8->2, 23->6, 25->6 and 29->6; this one is {obs} -> {act}"
                ))),
            }
        };
    }
    sizes!((2, 1), (3, 1), (4, 1), (8, 2), (23, 6), (25, 6), (29, 6))
}

/// The report's headline figures.
#[derive(Debug, Serialize)]
pub struct PolicyFigures {
    /// Where the policy ran (the simulated board or QEMU's Cortex-M4F).
    pub device: String,
    episodes: usize,
    /// Mean return on the device.
    pub mean_return: f32,
    /// Mean return of the host reference run.
    pub host_mean_return: f32,
    /// `mean_return / host_mean_return` (NaN when the host's return is 0).
    pub return_ratio: f32,
    /// Mean distance walked on the device (the biped), metres.
    pub mean_distance: f32,
    host_mean_distance: f32,
    /// Instructions per policy step (QEMU only, from -icount).
    instructions_per_step: Option<f64>,
    /// Instructions of the worst control step (QEMU only).
    worst_step_instructions: Option<f64>,
    /// Instructions of the worst tick service: step, encoding and sending the answer.
    worst_service_instructions: Option<f64>,
    memory: Option<ElfMemory>,
    stack_peak_bytes: u32,
}

impl PolicyFigures {
    fn new(
        report: &HilReport,
        host: &[DirectEpisode],
        qemu: Option<&(QemuDevice, ElfMemory)>,
    ) -> Self {
        let mean = |v: Vec<f32>| v.iter().sum::<f32>() / v.len().max(1) as f32;
        let host_return = mean(host.iter().map(|e| e.episode_return).collect());
        let mean_return = report.mean_return();
        let d = &report.device_stats;
        let c = &d.control;
        let ins = |ticks: u64| qemu.map(|(q, _)| q.instructions(ticks, d.clock_hz));
        Self {
            device: report.device.clone(),
            episodes: report.episodes.len(),
            mean_return,
            host_mean_return: host_return,
            return_ratio: if host_return != 0.0 {
                mean_return / host_return
            } else {
                f32::NAN
            },
            mean_distance: report.mean_distance(),
            host_mean_distance: mean(host.iter().map(|e| e.distance).collect()),
            instructions_per_step: ins(c.policy_ticks)
                .map(|i| i / f64::from(c.policy_steps.max(1))),
            worst_step_instructions: ins(c.worst_ticks),
            worst_service_instructions: ins(d.service.worst_ticks),
            memory: qemu.map(|(_, m)| *m),
            stack_peak_bytes: d.stack_peak_bytes,
        }
    }

    fn render(&self, report: &HilReport) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "device: {}", self.device);
        let _ = writeln!(
            s,
            "plant: {}, {} episodes, {} steps; policy: {} ({})",
            report.plant,
            self.episodes,
            report.episodes.iter().map(|e| e.steps).sum::<usize>(),
            if report.hello.fixed_point {
                "fixed point"
            } else {
                "f32"
            },
            report.hello.obs_dim
        );
        // A host return of 0 (the noise plant's) has no ratio to give.
        let ratio = if self.return_ratio.is_finite() {
            format!("{:.1} %", 100.0 * self.return_ratio)
        } else {
            "no ratio: the host's return is 0".to_string()
        };
        let _ = writeln!(
            s,
            "return: {:.3} on the device, {:.3} on the host ({ratio}); distance {:.3} m vs {:.3} m",
            self.mean_return, self.host_mean_return, self.mean_distance, self.host_mean_distance
        );
        if let (Some(per), Some(worst), Some(service)) = (
            self.instructions_per_step,
            self.worst_step_instructions,
            self.worst_service_instructions,
        ) {
            let _ = writeln!(
                s,
                "instructions: {per:.0} per policy step, worst control step {worst:.0}, \
                 worst tick service {service:.0}"
            );
        }
        if let Some(m) = self.memory {
            let _ = writeln!(
                s,
                "memory: flash {} B, RAM static {} B, stack peak {} B (of {} B RAM)",
                m.flash, m.ram_static, self.stack_peak_bytes, m.ram_total
            );
        }
        render_stats(&mut s, &report.device_stats);
        let f = &report.faults;
        let _ = writeln!(
            s,
            "faults injected: obs dropped {}, corrupted {}, delayed {}; actions dropped {}, \
             corrupted {}; sensor dropouts {}, NaNs {}; stuck steps {}",
            f.obs_dropped,
            f.obs_corrupted,
            f.obs_delayed,
            f.action_dropped,
            f.action_corrupted,
            f.sensor_dropouts,
            f.sensor_nans,
            f.stuck_steps
        );
        let missing: u32 = report.episodes.iter().map(|e| e.actions_missing).sum();
        let _ = writeln!(
            s,
            "host side: {missing} periods without an intact action (held the last command), \
             {} damaged action frames rejected",
            report.host_link.bad_frames()
        );
        s
    }
}

/// The device's link and control-loop counters, two lines.
pub fn render_stats(s: &mut String, d: &Stats) {
    let (l, c) = (&d.link, &d.control);
    let _ = writeln!(
        s,
        "device link: {} frames ok, {} bad (cobs {}, crc {}, decode {}, oversize {}), {} lost, \
         {} late, {} stale",
        l.frames_ok,
        l.bad_frames(),
        l.cobs,
        l.crc,
        l.decode,
        l.oversize,
        l.lost,
        l.late,
        l.stale
    );
    let _ = writeln!(
        s,
        "device loop: {} steps, {} policy, {} safe (missing {}, dropout {}, non-finite {}, \
         out of range {}), {} saturated, {} overruns",
        c.steps,
        c.policy_steps,
        c.safe_steps(),
        c.missing,
        c.dropout,
        c.nonfinite_obs,
        c.out_of_range,
        c.saturated,
        c.overruns
    );
}

#[derive(Serialize)]
struct PolicyJson<'a> {
    figures: &'a PolicyFigures,
    host: &'a [DirectEpisode],
    report: &'a HilReport,
}

/// The biped's scripted [`StandingPd`] written as a policy: a `obs -> 6 -> 6` actor whose
/// identity hidden layer computes `kp (q_rest_j - q_j) - kd qd_j` for each joint and whose
/// identity output passes it on (the control loop saturates to `[-1, 1]`). `q_rest` is the
/// rest pose's joint angles (where `StandingPd` takes the angles at each reset instead), read
/// from a reset of the plant with `options` and `randomize_reset` off. Not trained: a
/// baseline that stands (the device tests' policy that needs no training).
///
/// [`StandingPd`]: crate::plant::biped::StandingPd
pub fn standing_pd_actor(
    options: &crate::plant::biped::BipedOptions,
) -> Result<crate::deploy::ActorDesc, crate::plant::EnvError> {
    use crate::deploy::{ActorDesc, DenseLayer};
    use crate::plant::Env;
    use crate::plant::biped::{Biped, N_JOINTS, StandingPd, obs};
    use rlfc_core::policy::Activation;

    let rest_options = crate::plant::biped::BipedOptions {
        randomize_reset: false,
        ..*options
    };
    let mut biped = Biped::new(rest_options)?;
    let n_obs = biped.spec().obs_dim();
    let mut o = vec![0.0f32; n_obs];
    biped.reset(0, &mut o)?;
    let pd = StandingPd::default();
    let mut weights = vec![0.0f32; N_JOINTS * n_obs];
    let mut bias = vec![0.0f32; N_JOINTS];
    for j in 0..N_JOINTS {
        weights[j * n_obs + obs::joint_angle(j)] = -pd.kp;
        weights[j * n_obs + obs::joint_speed(j)] = -pd.kd;
        bias[j] = pd.kp * o[obs::joint_angle(j)];
    }
    let mut identity = vec![0.0f32; N_JOINTS * N_JOINTS];
    for j in 0..N_JOINTS {
        identity[j * N_JOINTS + j] = 1.0;
    }
    let mut desc = ActorDesc::new(vec![
        DenseLayer::new(n_obs, N_JOINTS, weights, bias, Activation::Identity),
        DenseLayer::new(
            N_JOINTS,
            N_JOINTS,
            identity,
            vec![0.0; N_JOINTS],
            Activation::Identity,
        ),
    ]);
    desc.metadata.name = "biped standing PD (scripted, rest-pose reference)".into();
    desc.metadata.algorithm = "scripted".into();
    Ok(desc)
}
