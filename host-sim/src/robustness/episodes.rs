//! Episodes of a policy file on a varied biped: on the host (the core kernels, f32 or fixed
//! point, as `rlfc policy eval`) or through the simulated MCU board (sensors, link, one-sample
//! compute delay and actuators of `rlfc hil`).

use anyhow::{Context, bail};
use rlfc_firmware_sim::{
    BoardConfig, Device, HilOptions, PolicyController, SimDevice, run_control,
};
use serde::{Deserialize, Serialize};

use crate::deploy::LoadedPolicy;
use crate::plant::EnvPlant;
use crate::plant::biped::{Biped, BipedOptions};
use crate::plant::{Axis, Env, EnvError, EnvSpec, Step};
use crate::study::eval::EpisodeEval;

/// Where the policy runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Board {
    /// On the host: the plant's observation in, the action out, nothing in between.
    Host,
    /// On the simulated MCU board with its defaults (`BoardConfig::default`): 12-bit ADC,
    /// 4096-count encoders, 10-bit PWM and the link protocol; the command lands in the period
    /// of its sample (docs/firmware.md).
    Sim,
    /// The same board with a one-sample compute delay: the command computed from sample `k`
    /// lands one period (25 ms) later, as in a loop that writes its output at the next timer
    /// interrupt (`TimingConfig::compute_delay`).
    SimDelayed,
}

impl Board {
    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Board::Host => "host",
            Board::Sim => "sim",
            Board::SimDelayed => "sim-delayed",
        }
    }
}

/// Runs policies on varied plants; one per worker thread, reused across points.
pub struct Runner<'a> {
    base: BipedOptions,
    policy: &'a LoadedPolicy,
    board: Board,
    device: Option<Box<dyn Device>>,
}

impl<'a> Runner<'a> {
    /// A runner of `policy` on `board` around the plant `base`; refuses a policy whose sizes
    /// are not the plant's.
    pub fn new(policy: &'a LoadedPolicy, base: BipedOptions, board: Board) -> anyhow::Result<Self> {
        let spec = Biped::new(base)?.spec().clone();
        if policy.observations() != spec.obs_dim() || policy.actions() != spec.act_dim() {
            bail!(
                "the policy maps {} observations to {} actions; the biped has {} and {} \
                 (--no-contact-flags drops the 2 contact flags)",
                policy.observations(),
                policy.actions(),
                spec.obs_dim(),
                spec.act_dim()
            );
        }
        let device = match board {
            Board::Host => None,
            Board::Sim | Board::SimDelayed => Some(sim_device(policy)?),
        };
        Ok(Self {
            base,
            policy,
            board,
            device,
        })
    }

    /// One episode per seed of `starts` on the base plant varied by `variation`.
    pub fn run(
        &mut self,
        variation: &[(Axis, f32)],
        starts: &[u64],
    ) -> anyhow::Result<Vec<EpisodeEval>> {
        let mut biped = Biped::new(self.base)?;
        biped.vary(variation)?;
        match self.board {
            Board::Host => self.on_host(&mut biped, starts),
            Board::Sim | Board::SimDelayed => self.on_board(biped, starts),
        }
    }

    fn on_host(&self, biped: &mut Biped, starts: &[u64]) -> anyhow::Result<Vec<EpisodeEval>> {
        let mut runner = self.policy.runner()?;
        let spec = biped.spec().clone();
        let mut obs = vec![0.0; spec.obs_dim()];
        let mut action = vec![0.0; spec.act_dim()];
        let mut out = Vec::with_capacity(starts.len());
        for &seed in starts {
            biped.reset(seed, &mut obs)?;
            let (mut ret, mut steps, mut fell) = (0.0f64, 0, false);
            while steps < spec.max_steps {
                runner.forward(&obs, &mut action)?;
                let step = biped.step(&action, &mut obs)?;
                steps += 1;
                ret += f64::from(step.reward);
                if step.done() {
                    fell = step.terminated;
                    break;
                }
            }
            out.push(EpisodeEval {
                seed,
                ret,
                distance: f64::from(biped.distance()),
                steps,
                fell,
                start: None,
            });
        }
        Ok(out)
    }

    fn on_board(&mut self, biped: Biped, starts: &[u64]) -> anyhow::Result<Vec<EpisodeEval>> {
        let device = self
            .device
            .as_deref_mut()
            .context("the simulated board was not built")?;
        let mut plant = EnvPlant::new(StartSeeds {
            env: biped,
            seeds: starts.to_vec(),
        });
        // Episode i resets the plant with seed i, which `StartSeeds` maps to `starts[i]`; the
        // board's sensor noise and timing derive from i.
        let mut board = BoardConfig::default();
        board.timing.compute_delay = self.board == Board::SimDelayed;
        let options = HilOptions {
            episodes: starts.len(),
            seed: 0,
            board,
            ..HilOptions::default()
        };
        let report = run_control(&mut plant, device, &options)?;
        Ok(report
            .episodes
            .iter()
            .zip(starts)
            .map(|(e, &seed)| EpisodeEval {
                seed,
                ret: f64::from(e.episode_return),
                distance: f64::from(e.distance),
                steps: e.steps,
                fell: e.terminated,
                start: None,
            })
            .collect())
    }
}

/// The simulated board running `policy`, at the sizes of rlfc's bipeds (25 or 23
/// observations, 6 actions).
fn sim_device(policy: &LoadedPolicy) -> anyhow::Result<Box<dyn Device>> {
    fn build<const OBS: usize, const ACT: usize>(bytes: &[u8]) -> anyhow::Result<Box<dyn Device>> {
        let controller = PolicyController::<OBS, ACT>::new(bytes.to_vec())?;
        let fixed = controller.fixed_point();
        Ok(Box::new(SimDevice::control(controller, fixed, 0)))
    }
    match (policy.observations(), policy.actions()) {
        (25, 6) => build::<25, 6>(policy.bytes()),
        (23, 6) => build::<23, 6>(policy.bytes()),
        (o, a) => bail!("the simulated board runs biped policies (25 or 23 -> 6), not {o} -> {a}"),
    }
}

/// A plant whose episode `i` starts from the seed `seeds[i]` (the HIL session numbers its
/// episodes 0, 1, ...).
struct StartSeeds<E> {
    env: E,
    seeds: Vec<u64>,
}

impl<E: Env> Env for StartSeeds<E> {
    fn spec(&self) -> &EnvSpec {
        self.env.spec()
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), EnvError> {
        let mapped = usize::try_from(seed)
            .ok()
            .and_then(|i| self.seeds.get(i))
            .copied()
            .unwrap_or(seed);
        self.env.reset(mapped, obs)
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Step, EnvError> {
        self.env.step(action, obs)
    }

    fn distance(&self) -> f32 {
        self.env.distance()
    }
}
