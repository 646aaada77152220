//! `rlfc train`: train DDPG or TD3 on a plant, from a preset plus overrides.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};

use crate::agent::{ActorObjective, Algorithm, CriticLoss, CriticTopology, Preset};
use crate::nn::Init;
use crate::nn::gemm::Precision;
use crate::noise::NoiseOptions;
use crate::plant::{PlantKind, Randomization, make};
use crate::progress::Progress;
use crate::train::{self, RunConfig, Start, StopCriterion};

/// Exploration noise kinds on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum NoiseKind {
    /// Independent Gaussian per step.
    Gaussian,
    /// Ornstein-Uhlenbeck (MATLAB's discretization).
    Ou,
    /// No noise.
    None,
}

/// Arguments of `rlfc train`. Every option of the preset can be overridden; the resolved options
/// are written to `OUT/options.json`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The plant.
    #[arg(long, value_enum, default_value = "pendulum")]
    pub env: PlantKind,
    /// The algorithm.
    #[arg(long = "algo", value_enum, default_value = "td3")]
    pub algorithm: Algorithm,
    /// Option preset: matlab-biped, sb3, zoo (rl-zoo Pendulum/BipedalWalker) or rltools.
    #[arg(long, value_enum, default_value = "zoo")]
    pub preset: Preset,
    /// Run seed (default 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory (must not hold a run yet).
    #[arg(long, required_unless_present = "resume")]
    pub out: Option<PathBuf>,
    /// Continue the run in this directory from its resume state (same options; only the
    /// episode budget, checkpoints and resume cadence may change).
    #[arg(long, conflicts_with = "out")]
    pub resume: Option<PathBuf>,
    /// Episode counts at which to keep a checkpoint, e.g. 3000,4000,5000,6000.
    #[arg(long, value_delimiter = ',')]
    pub checkpoints: Vec<usize>,
    /// Threads: 1 (default) or 2 (twin critics side by side; same numbers).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,

    // --- Agent (rlTD3AgentOptions / rlDDPGAgentOptions) ---
    /// Actor hidden widths, e.g. 400,300.
    #[arg(long, value_delimiter = ',')]
    pub actor_hidden: Option<Vec<usize>>,
    /// Critic hidden widths, e.g. 400,300.
    #[arg(long, value_delimiter = ',')]
    pub critic_hidden: Option<Vec<usize>>,
    /// Where the action enters the critic.
    #[arg(long, value_enum)]
    pub critic_topology: Option<CriticTopology>,
    /// Parameter initialisation: matlab or torch.
    #[arg(long, value_parser = parse_init)]
    pub init: Option<Init>,
    /// Number of critics (1 or 2).
    #[arg(long)]
    pub num_critics: Option<usize>,
    /// Discount factor (MATLAB DiscountFactor).
    #[arg(long, alias = "discount-factor")]
    pub gamma: Option<f32>,
    /// Minibatch size (MATLAB MiniBatchSize).
    #[arg(long, alias = "mini-batch-size")]
    pub batch_size: Option<usize>,
    /// Replay capacity (MATLAB ExperienceBufferLength).
    #[arg(long, alias = "experience-buffer-length")]
    pub buffer_size: Option<usize>,
    /// Target Polyak factor (MATLAB TargetSmoothFactor).
    #[arg(long, alias = "target-smooth-factor")]
    pub tau: Option<f32>,
    /// Critic updates between target updates (MATLAB TargetUpdateFrequency).
    #[arg(long)]
    pub target_update_frequency: Option<usize>,
    /// Critic updates between actor updates (MATLAB PolicyUpdateFrequency).
    #[arg(long, alias = "policy-update-frequency")]
    pub policy_delay: Option<usize>,
    /// Target policy smoothing std (0 = off).
    #[arg(long)]
    pub target_policy_noise: Option<f32>,
    /// Target policy smoothing clip.
    #[arg(long)]
    pub target_noise_clip: Option<f32>,
    /// Exploration noise kind.
    #[arg(long, value_enum)]
    pub noise: Option<NoiseKind>,
    /// Exploration noise std (Gaussian std, or OU StandardDeviation).
    #[arg(long)]
    pub noise_std: Option<f32>,
    /// OU MeanAttractionConstant, 1/s.
    #[arg(long)]
    pub ou_theta: Option<f32>,
    /// Actor learning rate.
    #[arg(long)]
    pub actor_lr: Option<f32>,
    /// Critic learning rate.
    #[arg(long)]
    pub critic_lr: Option<f32>,
    /// Learning rate of both (SB3 learning_rate).
    #[arg(long)]
    pub lr: Option<f32>,
    /// Actor GradientThreshold (inf = off).
    #[arg(long)]
    pub actor_grad_threshold: Option<f32>,
    /// Critic GradientThreshold (inf = off).
    #[arg(long)]
    pub critic_grad_threshold: Option<f32>,
    /// Actor L2RegularizationFactor.
    #[arg(long)]
    pub actor_l2: Option<f32>,
    /// Critic L2RegularizationFactor.
    #[arg(long)]
    pub critic_l2: Option<f32>,
    /// Critic loss.
    #[arg(long, value_enum)]
    pub critic_loss: Option<CriticLoss>,
    /// Which critic value the actor ascends.
    #[arg(long, value_enum)]
    pub actor_objective: Option<ActorObjective>,
    /// Arithmetic of the large training products: f32, or bf16 operands with f32 sums on the
    /// AMX tile unit (Xeon Sapphire Rapids or later). Acting and exported policies stay f32.
    #[arg(long, value_enum)]
    pub precision: Option<Precision>,

    // --- Training loop (rlTrainingOptions) ---
    /// MATLAB MaxEpisodes.
    #[arg(long)]
    pub max_episodes: Option<usize>,
    /// MATLAB MaxStepsPerEpisode (0 = the plant's limit).
    #[arg(long)]
    pub max_steps_per_episode: Option<usize>,
    /// MATLAB ScoreAveragingWindowLength.
    #[arg(long, alias = "score-averaging-window-length")]
    pub window: Option<usize>,
    /// MATLAB StopTrainingCriteria.
    #[arg(long, value_enum)]
    pub stop_criteria: Option<StopCriterion>,
    /// MATLAB StopTrainingValue.
    #[arg(long)]
    pub stop_value: Option<f64>,
    /// Uniform random steps before learning (SB3 learning_starts).
    #[arg(long, alias = "learning-starts")]
    pub warmup_steps: Option<usize>,
    /// Greedy evaluation every N episodes (0 = off).
    #[arg(long)]
    pub eval_every: Option<usize>,
    /// Episodes per evaluation.
    #[arg(long)]
    pub eval_episodes: Option<usize>,
    /// Write the resume state every N episodes.
    #[arg(long)]
    pub resume_every_episodes: Option<usize>,
    /// Write the resume state every S seconds.
    #[arg(long)]
    pub resume_every_secs: Option<f64>,
    /// Leave the replay buffer out of the resume state (smaller; a resumed run then differs).
    #[arg(long)]
    pub resume_without_replay: bool,

    // --- Plant ---
    /// Domain randomization (biped): per episode, each AXIS drawn uniformly from LO:HI, e.g.
    /// `mass=0.7:1.3,friction=0.4:1,slope=-5:5,push=-0.05:0.05`; axes: mass (x), torso-mass
    /// (kg), friction, slope (deg), push (N s), push-time (s), noise, bias, delay (s), lag (s),
    /// strength (x), gravity (m/s^2).
    #[arg(long)]
    pub randomize: Option<Randomization>,
}

fn parse_init(s: &str) -> Result<Init, String> {
    match s {
        "matlab" => Ok(Init::Matlab),
        "torch" => Ok(Init::Torch),
        _ => Err(format!("unknown init {s:?}: matlab or torch")),
    }
}

impl TrainArgs {
    /// Applies the overrides to `c`.
    pub fn apply(&self, c: &mut RunConfig) {
        let a = &mut c.agent;
        macro_rules! set {
            ($field:expr, $v:expr) => {
                if let Some(v) = $v.clone() {
                    $field = v;
                }
            };
        }
        set!(a.actor_hidden, self.actor_hidden);
        set!(a.critic_hidden, self.critic_hidden);
        set!(a.critic_topology, self.critic_topology);
        set!(a.init, self.init);
        set!(a.num_critics, self.num_critics);
        set!(a.discount_factor, self.gamma);
        set!(a.mini_batch_size, self.batch_size);
        set!(a.experience_buffer_length, self.buffer_size);
        set!(a.target_smooth_factor, self.tau);
        set!(a.target_update_frequency, self.target_update_frequency);
        set!(a.policy_update_frequency, self.policy_delay);
        set!(a.target_policy_noise, self.target_policy_noise);
        set!(a.target_noise_clip, self.target_noise_clip);
        set!(a.actor_optimizer.learn_rate, self.lr);
        set!(a.critic_optimizer.learn_rate, self.lr);
        set!(a.actor_optimizer.learn_rate, self.actor_lr);
        set!(a.critic_optimizer.learn_rate, self.critic_lr);
        set!(
            a.actor_optimizer.gradient_threshold,
            self.actor_grad_threshold
        );
        set!(
            a.critic_optimizer.gradient_threshold,
            self.critic_grad_threshold
        );
        set!(a.actor_optimizer.l2_regularization, self.actor_l2);
        set!(a.critic_optimizer.l2_regularization, self.critic_l2);
        set!(a.critic_loss, self.critic_loss);
        set!(a.actor_objective, self.actor_objective);
        set!(a.precision, self.precision);
        let noise_given =
            self.noise.is_some() || self.noise_std.is_some() || self.ou_theta.is_some();
        let (old_std, old_theta) = match a.exploration {
            NoiseOptions::Gaussian { std } => (std, 0.15),
            NoiseOptions::OrnsteinUhlenbeck { std, theta, .. } => (std, theta),
            NoiseOptions::None => (0.1, 0.15),
        };
        let std = self.noise_std.unwrap_or(old_std);
        let theta = self.ou_theta.unwrap_or(old_theta);
        let kind = self.noise.unwrap_or(match a.exploration {
            NoiseOptions::Gaussian { .. } => NoiseKind::Gaussian,
            NoiseOptions::OrnsteinUhlenbeck { .. } => NoiseKind::Ou,
            NoiseOptions::None => NoiseKind::None,
        });
        a.exploration = match kind {
            _ if !noise_given => a.exploration,
            NoiseKind::Gaussian => NoiseOptions::Gaussian { std },
            NoiseKind::Ou => NoiseOptions::OrnsteinUhlenbeck {
                mean: 0.0,
                theta,
                std,
                initial: 0.0,
            },
            NoiseKind::None => NoiseOptions::None,
        };
        let t = &mut c.train;
        set!(t.max_episodes, self.max_episodes);
        set!(t.max_steps_per_episode, self.max_steps_per_episode);
        set!(t.score_averaging_window_length, self.window);
        set!(t.stop_training_criteria, self.stop_criteria);
        set!(t.stop_training_value, self.stop_value);
        set!(t.warmup_steps, self.warmup_steps);
        set!(t.eval_every_episodes, self.eval_every);
        set!(t.eval_episodes, self.eval_episodes);
        set!(t.resume_every_episodes, self.resume_every_episodes);
        set!(t.resume_every_secs, self.resume_every_secs);
        if !self.checkpoints.is_empty() {
            t.checkpoints = self.checkpoints.clone();
        }
        if self.resume_without_replay {
            t.resume_with_replay = false;
        }
        set!(t.seed, self.seed);
        set!(c.randomize, self.randomize);
    }
}

/// Runs `rlfc train`. With `--resume DIR`, `--env`, `--algo` and `--preset` come from
/// `DIR/options.json`.
pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let (config, out, start) = match &args.resume {
        Some(dir) => {
            let path = dir.join("options.json");
            let text = std::fs::read_to_string(&path).with_context(|| {
                format!(
                    "reading {} (is {} a run directory?)",
                    path.display(),
                    dir.display()
                )
            })?;
            let mut config: RunConfig = serde_json::from_str(&text)
                .with_context(|| format!("parsing {}", path.display()))?;
            // The saved options decide; overrides that change the run are refused by `run`.
            args.apply(&mut config);
            (config, dir.clone(), Start::Resume)
        }
        None => {
            let mut config = RunConfig::preset(args.env, args.algorithm, args.preset);
            args.apply(&mut config);
            let out = args.out.clone().context("--out is required")?;
            (config, out, Start::Fresh)
        }
    };
    config
        .validate()
        .map_err(|e| anyhow::anyhow!("invalid option: {e}"))?;
    let mut env = make(config.env)?;
    let label = format!(
        "{:?} {} seed {}",
        config.algorithm,
        config.env.name(),
        config.train.seed
    );
    let mut progress = if args.quiet {
        Progress::hidden()
    } else {
        Progress::new(&label, config.train.max_episodes as u64, "episodes")
    };
    let summary = train::run(
        &config,
        env.as_mut(),
        &out,
        start,
        args.threads,
        &mut progress,
    )?;
    outln!(
        "{} episodes, {} steps, {:.0} steps/s; final AverageReward {:.2}, EpisodeQ0 {:.2}{}",
        summary.episodes,
        summary.total_agent_steps,
        summary.steps_per_second,
        summary.final_average_reward,
        summary.final_episode_q0,
        summary
            .final_eval_return
            .map_or(String::new(), |e| format!(", last evaluation {e:.2}"))
    );
    outln!("run files in {}", out.display());
    Ok(())
}
