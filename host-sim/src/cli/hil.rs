//! `rlfc hil`: a policy in the simulated MCU loop or as Cortex-M4F firmware under QEMU, and
//! online Q-learning on the device (`--mdp`).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::bail;
use clap::{Args, ValueEnum};
use rlfc_core::firmware::{MdpFirmware, online_options};
use rlfc_core::tabular::{HOMEWORK_ACTIONS, HOMEWORK_STATES};
use rlfc_firmware_sim::{
    BoardConfig, Device, ElfMemory, FaultConfig, FirmwareKind, MdpHilOptions, MdpHilReport,
    QemuDevice, QemuOptions, SimDevice, build_firmware, elf_memory, run_mdp,
};

use crate::deploy::hil::{DeployOptions, deploy, render_stats};
use crate::io::write_json_atomic;
use crate::plant::PlantKind;
use crate::plant::biped::{BipedOptions, PlantFlags};

/// The simulated board's imperfections.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BoardKind {
    /// No quantization, noise, delay or jitter: the loop as the host computes it.
    Ideal,
    /// 12-bit ADC, 4096-count encoders, 10-bit PWM (rlfc-firmware-sim's defaults).
    Default,
}

impl BoardKind {
    /// The board model this choice names.
    pub fn config(self) -> BoardConfig {
        match self {
            BoardKind::Ideal => BoardConfig::ideal(),
            BoardKind::Default => BoardConfig::default(),
        }
    }
}

/// Arguments of `rlfc hil`.
#[derive(Debug, Args)]
pub struct HilArgs {
    /// The policy file to deploy.
    #[arg(long, required_unless_present_any = ["mdp", "write_standing_pd"], conflicts_with = "mdp")]
    pub policy: Option<PathBuf>,
    /// Instead of running, write the biped's scripted standing PD law as an f32 policy file
    /// here (`rlfc_host_sim::deploy::hil::standing_pd_actor`) and exit.
    #[arg(long, conflicts_with_all = ["policy", "mdp"])]
    pub write_standing_pd: Option<PathBuf>,
    /// Run online Q-learning of the homework MDP on the device instead of a policy.
    #[arg(long)]
    pub mdp: bool,
    /// Run the firmware on QEMU's Cortex-M4F (mps2-an386) instead of the host-native board;
    /// builds it first (scripts/build-firmware.sh).
    #[arg(long)]
    pub qemu: bool,
    /// Faults, e.g. `drop=0.01,corrupt=0.01,delay=0.01,dropout=0.001,nan=0.001,stuck=2@100`.
    #[arg(long, default_value = "none")]
    pub faults: FaultConfig,
    /// The plant (policy mode): every plant of `rlfc train --env`, and `noise`.
    #[arg(long, value_enum, default_value_t = PlantKind::Cart)]
    pub plant: PlantKind,
    /// The board model (policy mode; QEMU runs use it for the host-side sensors and
    /// actuators).
    #[arg(long, value_enum, default_value_t = BoardKind::Default)]
    pub board: BoardKind,
    /// Episodes (policy mode: default 5; MDP mode: default 400).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Steps per episode (policy mode; default: the plant's limit, 200 for noise).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// QEMU's `-icount shift=N` (2^N ns of virtual time per instruction).
    #[arg(long, default_value_t = 3)]
    pub icount_shift: u8,
    /// Write the whole report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Biped plant options (with `--plant biped`).
    #[command(flatten)]
    pub biped: PlantFlags,
}

/// Runs `rlfc hil`.
pub fn run(args: HilArgs) -> anyhow::Result<()> {
    if args.mdp {
        return run_mdp_session(&args);
    }
    if let Some(out) = &args.write_standing_pd {
        let desc = crate::deploy::hil::standing_pd_actor(&BipedOptions::default())?;
        crate::io::write_atomic(out, &crate::deploy::encode_f32(&desc)?)?;
        outln!("wrote {}", out.display());
        return Ok(());
    }
    let Some(path) = args.policy.clone() else {
        bail!("--policy FILE or --mdp is required");
    };
    if args.plant != PlantKind::Biped && !args.biped.is_default() {
        bail!("the plant flags (--friction, --push, ...) are the biped's: add --plant biped");
    }
    let options = DeployOptions {
        plant: args.plant,
        biped: args.biped.options()?,
        board: args.board.config(),
        faults: args.faults,
        episodes: args.episodes.unwrap_or(5),
        steps: args.steps,
        seed: args.seed,
        qemu: args.qemu.then(|| qemu_options(&args)),
    };
    let deployment = deploy(&path, &options)?;
    out!("{}", deployment.render());
    if let Some(json) = &args.json {
        deployment.write_json(json)?;
        outln!("report: {}", json.display());
    }
    Ok(())
}

fn qemu_options(args: &HilArgs) -> QemuOptions {
    QemuOptions {
        icount_shift: args.icount_shift,
        ..QemuOptions::default()
    }
}

fn run_mdp_session(args: &HilArgs) -> anyhow::Result<()> {
    let options = MdpHilOptions {
        episodes: args.episodes.unwrap_or(400),
        seed: args.seed,
        faults: args.faults,
        ..MdpHilOptions::default()
    };
    options.validate()?;
    let (report, qemu): (MdpHilReport, Option<(QemuDevice, ElfMemory)>) = if args.qemu {
        let elf = build_firmware(&FirmwareKind::Mdp)?;
        let mut device = QemuDevice::spawn(&elf, &qemu_options(args))?;
        let report = run_mdp(&mut device, &options)?;
        (report, Some((device, elf_memory(&elf)?)))
    } else {
        let firmware = MdpFirmware::<HOMEWORK_STATES, HOMEWORK_ACTIONS>::new(
            HOMEWORK_STATES,
            HOMEWORK_ACTIONS,
            online_options(),
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
        let mut device = SimDevice::new(firmware);
        (run_mdp(&mut device as &mut dyn Device, &options)?, None)
    };
    let mut s = String::new();
    let _ = writeln!(s, "device: {}", report.device);
    let _ = writeln!(
        s,
        "online Q-learning of the homework MDP: {} episodes, {} transitions in {} periods",
        report.returns.len(),
        report.transitions,
        report.periods
    );
    let _ = writeln!(
        s,
        "greedy policy {:?} (0 = left, 1 = right), optimal {:?}: {}",
        &report.policy.greedy[..],
        report.optimal,
        if report.learned_optimal {
            "optimal in every non-terminal state"
        } else {
            "NOT optimal"
        }
    );
    let _ = writeln!(
        s,
        "values {:?}; worst |V - V*| {:.4}",
        &report.policy.values[..],
        report.worst_value_error
    );
    let m = &report.device_stats.mdp;
    let _ = writeln!(
        s,
        "device: {} updates, {} repeats answered without update, {} ticks without a state, \
         {} broken transitions",
        m.updates, m.repeats, m.missing, m.broken_transitions
    );
    let d = &report.device_stats;
    if let Some((device, memory)) = &qemu {
        let per = device.instructions(d.service.total_ticks, d.clock_hz)
            / f64::from(d.service.count.max(1));
        let worst = device.instructions(d.service.worst_ticks, d.clock_hz);
        let _ = writeln!(
            s,
            "instructions per tick (learn, act, answer): {per:.0} on average, worst {worst:.0}"
        );
        let _ = writeln!(
            s,
            "memory: flash {} B, RAM static {} B, stack peak {} B (of {} B RAM)",
            memory.flash, memory.ram_static, d.stack_peak_bytes, memory.ram_total
        );
    }
    render_stats(&mut s, d);
    out!("{s}");
    if let Some(json) = &args.json {
        write_json_atomic(json, &report)?;
        outln!("report: {}", json.display());
    }
    if !report.learned_optimal {
        bail!("the device did not learn the optimal policy");
    }
    Ok(())
}
