//! `rlfc robustness`: how far from the nominal biped policy files keep walking (per-axis
//! sweeps, pairs, a grid; margins with confidence intervals; heat maps).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::plant::Axis;
use crate::plant::biped::PlantFlags;
use crate::progress::Progress;
use crate::robustness::plan::{self, DEFAULT_PAIRS};
use crate::robustness::{self, Board, PairSweep, Plan, PolicyEntry, Study, Sweep};

/// Arguments of `rlfc robustness`.
#[derive(Debug, Args)]
pub struct RobustnessArgs {
    /// A policy file (f32 or fixed point), as `FILE` or `LABEL=FILE`; repeat to compare
    /// several side by side.
    #[arg(long = "policy", required = true)]
    pub policies: Vec<String>,
    /// Axes swept one at a time over their default ranges: mass, torso-mass, friction, slope,
    /// push, push-time, noise, bias, delay, lag, strength, gravity; `none` for no single-axis
    /// sweep. Default: all but push-time.
    #[arg(long, value_delimiter = ',')]
    pub axes: Vec<String>,
    /// A sweep with a chosen range, `AXIS=LO:HI[:N]` (N points, both ends included);
    /// replaces the axis's default range; repeat for several axes.
    #[arg(long)]
    pub sweep: Vec<String>,
    /// Pairs swept on a grid, `X:Y,...`: each axis over its --sweep range if given, else a
    /// default grid of 7 or 8 values; `none` for no pair. Default: mass:friction,
    /// push:push-time.
    #[arg(long, value_delimiter = ',')]
    pub pairs: Vec<String>,
    /// A full grid over several axes, `AXIS=LO:HI:N,...`: every combination, each axis over
    /// its N values plus the nominal one (e.g. the floor
    /// `mass=0.7:1.3:3,friction=0.4:1:3,slope=-5:5:3,push=-0.3:0.08:3`).
    #[arg(long, value_delimiter = ',')]
    pub grid: Vec<String>,
    /// Episodes per point, each from another initial state (at least 20).
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Where the policies run: `host` (core kernels, no board), `sim` (the simulated MCU
    /// board: ADC, encoders, PWM, link) or `sim-delayed` (the same with a one-sample compute
    /// delay).
    #[arg(long, value_enum, default_value_t = Board::Host)]
    pub board: Board,
    /// Worker threads (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output directory (created if missing).
    #[arg(long, default_value = "rlfc-robustness")]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// The nominal plant the axes vary (default: MATLAB's robot).
    #[command(flatten)]
    pub plant: PlantFlags,
}

impl RobustnessArgs {
    /// The study these arguments ask for, checked.
    pub fn study(&self) -> anyhow::Result<Study> {
        let base = self.plant.options()?;
        let policies = self
            .policies
            .iter()
            .map(String::as_str)
            .map(policy_entry)
            .collect::<Vec<_>>();
        let chosen: Vec<Sweep> = self
            .sweep
            .iter()
            .map(|t| Sweep::parse(t, &base).with_context(|| format!("--sweep {t}")))
            .collect::<anyhow::Result<_>>()?;
        let range_of = |axis: Axis| {
            chosen
                .iter()
                .find(|s| s.range.axis == axis)
                .copied()
                .unwrap_or_else(|| plan::default_sweep(axis))
        };
        let axes: Vec<Axis> = match self.axes.as_slice() {
            [] => plan::default_axes(),
            [none] if none == "none" => Vec::new(),
            names => names
                .iter()
                .map(|n| n.parse::<Axis>().with_context(|| format!("--axes {n}")))
                .collect::<anyhow::Result<_>>()?,
        };
        let mut sweeps: Vec<Sweep> = axes.iter().map(|&a| range_of(a)).collect();
        for s in &chosen {
            if !axes.contains(&s.range.axis) {
                sweeps.push(*s);
            }
        }
        let pairs: Vec<(Axis, Axis)> = match self.pairs.as_slice() {
            [] => DEFAULT_PAIRS.to_vec(),
            [none] if none == "none" => Vec::new(),
            texts => texts
                .iter()
                .map(String::as_str)
                .map(parse_pair)
                .collect::<anyhow::Result<_>>()?,
        };
        let pair_range = |axis: Axis| {
            chosen
                .iter()
                .find(|s| s.range.axis == axis)
                .copied()
                .unwrap_or_else(|| plan::default_pair_sweep(axis))
        };
        let pairs = pairs
            .into_iter()
            .map(|(x, y)| PairSweep {
                x: pair_range(x),
                y: pair_range(y),
            })
            .collect();
        let grid = self
            .grid
            .iter()
            .map(|t| Sweep::parse(t, &base).with_context(|| format!("--grid {t}")))
            .collect::<anyhow::Result<_>>()?;
        let study = Study {
            policies,
            base,
            plan: Plan {
                sweeps,
                pairs,
                grid,
            },
            episodes: self.episodes,
            board: self.board,
            jobs: self
                .jobs
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from)),
            out: self.out.clone(),
            command: super::task13::command_line(),
        };
        study.validate()?;
        Ok(study)
    }
}

fn policy_entry(text: &str) -> PolicyEntry {
    let (label, path) = match text.split_once('=') {
        Some((label, path)) if !label.is_empty() => (label.to_string(), PathBuf::from(path)),
        _ => {
            let path = PathBuf::from(text);
            let label = path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("policy")
                .to_string();
            (label, path)
        }
    };
    PolicyEntry { label, path }
}

fn parse_pair(text: &str) -> anyhow::Result<(Axis, Axis)> {
    let (x, y) = text
        .split_once(':')
        .with_context(|| format!("--pairs {text}: give two axes as X:Y, e.g. mass:friction"))?;
    Ok((
        x.parse().with_context(|| format!("--pairs {text}"))?,
        y.parse().with_context(|| format!("--pairs {text}"))?,
    ))
}

/// Runs `rlfc robustness`.
pub fn run(args: RobustnessArgs) -> anyhow::Result<()> {
    let study = args.study()?;
    let progress = if args.quiet {
        Progress::hidden()
    } else {
        Progress::new("robustness", 0, "episodes")
    };
    let outcome = robustness::run(&study, progress)?;
    let analysis = outcome.analysis();
    for (p, policy) in study.policies.iter().enumerate() {
        if let Some(Some(n)) = analysis.nominal.get(p) {
            outln!(
                "{}: nominal walk rate {:.0} % ({} of {}), {:.2} m",
                policy.label,
                100.0 * n.walk.rate,
                n.walk.k,
                n.walk.n,
                n.mean_distance
            );
        }
        if let Some(g) = analysis.grid.get(p) {
            outln!(
                "{}: grid walk rate {:.1} % ({} of {} episodes), {} of {} points >= 90 %",
                policy.label,
                100.0 * g.pooled.rate,
                g.pooled.k,
                g.pooled.n,
                g.points_at_floor,
                g.points
            );
        }
    }
    outln!(
        "report: {} ({:.0} s)",
        study.out.join("report.md").display(),
        outcome.wall_seconds
    );
    Ok(())
}
