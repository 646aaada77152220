//! Training-loop options (MATLAB `rlTrainingOptions`) and the resolved run configuration.

use serde::{Deserialize, Serialize};

use crate::agent::{Algorithm, Preset, Td3Options};
use crate::bounds::{self, OptionError};
use crate::plant::biped::BipedOptions;
use crate::plant::{PlantKind, Randomization};

/// When training stops early (MATLAB `StopTrainingCriteria`), checked after every episode as
/// `value >= StopTrainingValue`. Training always stops at `max_episodes`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum StopCriterion {
    /// Only `max_episodes` stops training.
    None,
    /// The running average reward (window `score_averaging_window_length`).
    AverageReward,
    /// The episode's reward.
    EpisodeReward,
    /// The running average of steps per episode.
    AverageSteps,
    /// Total agent steps.
    GlobalStepCount,
    /// Episodes run.
    EpisodeCount,
}

impl StopCriterion {
    /// Whether the statistic this criterion watches has reached `value` after the episode of
    /// `stats` (never for [`StopCriterion::None`]).
    pub fn met(self, stats: &super::EpisodeStats, value: f64) -> bool {
        let statistic = match self {
            StopCriterion::None => return false,
            StopCriterion::AverageReward => stats.average_reward,
            StopCriterion::EpisodeReward => stats.episode_reward,
            StopCriterion::AverageSteps => stats.average_steps,
            StopCriterion::GlobalStepCount => stats.total_agent_steps as f64,
            StopCriterion::EpisodeCount => stats.episode as f64,
        };
        statistic >= value
    }
}

/// Options of the training loop. Names follow MATLAB's `rlTrainingOptions` where it has one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    /// Episodes to run at most. MATLAB `MaxEpisodes` (biped example: 2000; Task 13: 6000).
    pub max_episodes: usize,
    /// Steps per episode at most; reaching it truncates (bootstraps) the episode. 0 = the
    /// plant's own limit. MATLAB `MaxStepsPerEpisode`.
    pub max_steps_per_episode: usize,
    /// Episodes in the running averages: mean of the last `min(k, N)`. MATLAB
    /// `ScoreAveragingWindowLength` (biped example: 250).
    pub score_averaging_window_length: usize,
    /// Early stop criterion. MATLAB `StopTrainingCriteria`.
    pub stop_training_criteria: StopCriterion,
    /// Threshold of the stop criterion. MATLAB `StopTrainingValue`.
    pub stop_training_value: f64,
    /// Steps of uniform random actions before the actor acts and updates begin (SB3
    /// `learning_starts`; MATLAB has none: 0). Updates start once more steps than this were
    /// taken and the buffer holds a minibatch.
    pub warmup_steps: usize,
    /// Greedy evaluation every this many episodes (0 = never).
    pub eval_every_episodes: usize,
    /// Episodes per greedy evaluation, on fixed seeds shared by every run.
    pub eval_episodes: usize,
    /// Episode counts after which a checkpoint (networks, actor, statistics) is kept, e.g.
    /// `[3000, 4000, 5000, 6000]`. MATLAB `SaveAgentCriteria = "EpisodeCount"` generalised.
    pub checkpoints: Vec<usize>,
    /// Write the resume state every this many episodes (0 = only by time and at the end).
    pub resume_every_episodes: usize,
    /// Write the resume state when this many seconds passed since the last one (0 = never by
    /// time), checked after every episode: a killed run loses at most this much work plus one
    /// episode. Default 60. The content does not depend on when it is written.
    pub resume_every_secs: f64,
    /// Keep the replay buffer in the resume state: needed for a resumed run to continue the same
    /// curve bit for bit; costs `(2 obs + act + 2) x 4` bytes per stored transition.
    pub resume_with_replay: bool,
    /// Seed of the run: networks, exploration, minibatches and episode starts derive from it.
    pub seed: u64,
}

impl Default for TrainOptions {
    /// MATLAB's biped example training options (docs/references.md, "MATLAB's biped training options"): 2000 episodes, window
    /// 250. The example's `StopTrainingCriteria = "EpisodeCount"` at 2000 equals stopping at
    /// `MaxEpisodes`, written here as `None` so that `--max-episodes` alone extends a run.
    fn default() -> Self {
        Self {
            max_episodes: 2000,
            max_steps_per_episode: 0,
            score_averaging_window_length: 250,
            stop_training_criteria: StopCriterion::None,
            stop_training_value: 0.0,
            warmup_steps: 0,
            eval_every_episodes: 0,
            eval_episodes: 10,
            checkpoints: Vec::new(),
            resume_every_episodes: 0,
            resume_every_secs: 60.0,
            resume_with_replay: true,
            seed: 0,
        }
    }
}

impl TrainOptions {
    /// The training options that go with a preset (the loop's half of it).
    pub fn preset(preset: Preset) -> Self {
        match preset {
            Preset::MatlabBiped => Self::default(),
            // SB3 learning_starts = 100; zoo Pendulum: 1e4 of 2e4 steps (100 episodes).
            Preset::Sb3 => Self {
                max_episodes: 100,
                score_averaging_window_length: 100,
                stop_training_criteria: StopCriterion::None,
                warmup_steps: 100,
                ..Self::default()
            },
            Preset::Zoo => Self {
                max_episodes: 100,
                score_averaging_window_length: 100,
                stop_training_criteria: StopCriterion::None,
                warmup_steps: 10_000,
                ..Self::default()
            },
            // RLtools: 10,000 steps (50 Pendulum episodes), 100 random warm-up steps.
            Preset::Rltools => Self {
                max_episodes: 50,
                score_averaging_window_length: 10,
                stop_training_criteria: StopCriterion::None,
                warmup_steps: 100,
                ..Self::default()
            },
        }
    }

    /// Checks every option's range, before anything runs; the error names the option (as in
    /// `options.json`), the value and the allowed range ([`crate::bounds`]).
    pub fn validate(&self) -> Result<(), OptionError> {
        bounds::capped(
            "max_episodes",
            self.max_episodes,
            1,
            bounds::MAX_EPISODES,
            "every episode's statistics stay in memory",
        )?;
        bounds::count(
            "score_averaging_window_length",
            self.score_averaging_window_length,
            1,
            usize::MAX,
        )?;
        if self.stop_training_criteria != StopCriterion::None {
            bounds::finite("stop_training_value", self.stop_training_value)?;
        } else if self.stop_training_value.is_nan() {
            return Err(OptionError::new(
                "stop_training_value",
                self.stop_training_value,
                "a number",
            ));
        }
        if self.eval_every_episodes > 0 {
            bounds::eval_episodes("eval_episodes", self.eval_episodes)?;
        }
        bounds::non_negative("resume_every_secs", self.resume_every_secs)?;
        let mut seen = std::collections::BTreeSet::new();
        for &c in &self.checkpoints {
            bounds::capped(
                "checkpoints",
                c,
                1,
                self.max_episodes,
                "episode counts the run reaches, at most max_episodes",
            )?;
            if !seen.insert(c) {
                return Err(OptionError::new(
                    "checkpoints",
                    c,
                    "each episode count once",
                ));
            }
        }
        Ok(())
    }
}

/// Everything that decides a run: written as `options.json` next to its output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// The plant.
    pub env: PlantKind,
    /// The algorithm.
    pub algorithm: Algorithm,
    /// The preset the options started from (overrides applied after).
    pub preset: Preset,
    /// The agent's options.
    pub agent: Td3Options,
    /// The loop's options.
    pub train: TrainOptions,
    /// Domain randomization: plant parameters drawn anew for every training episode (the
    /// biped only). Empty: the nominal plant. Absent from run files written before it
    /// existed: none.
    #[serde(default)]
    pub randomize: Randomization,
}

impl RunConfig {
    /// The preset's options for `algorithm` on `env`, before overrides.
    pub fn preset(env: PlantKind, algorithm: Algorithm, preset: Preset) -> Self {
        Self {
            env,
            algorithm,
            preset,
            agent: Td3Options::preset(preset, algorithm),
            train: TrainOptions::preset(preset),
            randomize: Randomization::default(),
        }
    }

    /// Checks the agent's and the loop's options and the randomization.
    pub fn validate(&self) -> Result<(), OptionError> {
        self.agent.validate()?;
        self.train.validate()?;
        if self.randomize.is_empty() {
            return Ok(());
        }
        if self.env != PlantKind::Biped {
            return Err(OptionError::new(
                "randomize",
                &self.randomize,
                format!(
                    "none on the {} plant (only the biped has variation axes)",
                    self.env.name()
                ),
            ));
        }
        self.randomize
            .check(&BipedOptions::default())
            .map_err(|e| e.option_error("randomize", &self.randomize))
    }

    /// The options a resumed run must share with the run it continues: everything but the
    /// resume cadence and the episode budget (a run may be extended).
    pub fn same_run_as(&self, other: &RunConfig) -> bool {
        let strip = |c: &RunConfig| {
            let mut c = c.clone();
            c.train.resume_every_episodes = 0;
            c.train.resume_every_secs = 0.0;
            c.train.resume_with_replay = true;
            c.train.max_episodes = 0;
            c.train.checkpoints.clear();
            c
        };
        strip(self) == strip(other)
    }
}
