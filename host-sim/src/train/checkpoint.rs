//! Run files: the episode log, checkpoints, the resume state, the final agent and actor.
//!
//! Binary files (`state.bin`, `agent.bin`) are an 8-byte magic plus a postcard body; every file
//! is written atomically (temp file, fsync, rename), so a run killed at any instant leaves the
//! previous complete version.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{EpisodeStats, LoopState, RunConfig, RunFiles, RunRng, TrainError, TrainSummary};
use crate::agent::{Td3, Td3State};
use crate::deploy::{ActorDesc, ActorMetadata, DenseLayer, encode_f32};
use crate::io::{FileError, step, write_atomic, write_json_atomic};
use crate::nn::Mlp;
use crate::noise::Noise;
use crate::plot::{Figure, Panel, Series};
use crate::replay::ReplayBuffer;

use super::formats::{self, AGENT_MAGIC, Format, Kind, RESUME_MAGIC};

/// A checkpoint or resume file is unusable.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CheckpointError {
    /// The file could not be read. (The I/O error is part of the message, not a `source`, so
    /// that an error chain prints it once.)
    #[error("reading {path}: {error}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The file is not of the expected kind or version.
    #[error("{0} is not an rlfc {1} file (bad magic)")]
    BadMagic(PathBuf, &'static str),
    /// The body does not decode.
    #[error("decoding {path}: {reason}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The saved run was made with other options than the ones given.
    #[error(
        "{0} was written by a run with other options; resume with the same options (see options.json next to it)"
    )]
    ConfigMismatch(PathBuf),
}

/// Borrowed view of [`LoopState`] with the replay buffer passed separately; serializes to the
/// same bytes as the owned struct.
#[derive(Serialize)]
struct LoopStateRef<'a> {
    config: &'a RunConfig,
    agent: &'a Td3State,
    noise: &'a Noise,
    rng: &'a RunRng,
    stats: &'a [EpisodeStats],
    total_steps: u64,
    replay: Option<&'a ReplayBuffer>,
}

/// A trained agent on its own: enough to act, evaluate or export.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AgentFile {
    /// The run's configuration.
    pub config: RunConfig,
    /// Observation elements.
    pub obs_dim: usize,
    /// Action elements.
    pub act_dim: usize,
    /// Networks and optimizer state.
    pub agent: Td3State,
}

/// The actor in plain layers (`actor.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActorFile {
    /// Observation elements.
    pub obs_dim: usize,
    /// Action elements (in `[-1, 1]`).
    pub act_dim: usize,
    /// The layers, input to output.
    pub layers: Vec<DenseLayer>,
}

impl ActorFile {
    /// The plain-layer description of an actor network.
    pub fn from_actor(actor: &Mlp) -> Self {
        let layers = actor
            .layers
            .iter()
            .enumerate()
            .map(|(l, d)| DenseLayer {
                inputs: d.inputs,
                outputs: d.outputs,
                weights: actor.layer_out_in(l),
                bias: actor.params[actor.layer_ranges(l).1].to_vec(),
                activation: d.activation.device(),
            })
            .collect();
        Self {
            obs_dim: actor.inputs,
            act_dim: actor.outputs(),
            layers,
        }
    }
}

impl ActorFile {
    /// The policy builder's description of this actor (issue #3's host builder, in
    /// [`crate::deploy`]): the same row-major `[outputs][inputs]` layers, identity
    /// normalization and scaling (actions stay in `[-1, 1]`; the plant scales them).
    pub fn to_policy_desc(&self, metadata: ActorMetadata) -> ActorDesc {
        ActorDesc {
            metadata,
            ..ActorDesc::new(self.layers.clone())
        }
    }
}

/// The f32 policy file (`policy.rlfp`, format of [`rlfc_core::policy`]) of the actor in `state`,
/// with the run's plant names, algorithm, episode count and seed in its metadata.
pub fn policy_file(
    config: &RunConfig,
    actor: &Mlp,
    episodes: usize,
    spec: Option<&crate::plant::EnvSpec>,
) -> Result<Vec<u8>, crate::deploy::PolicyBuildError> {
    let metadata = ActorMetadata {
        name: format!("{} {}", config.env.name(), config.preset.name()),
        algorithm: match config.algorithm {
            crate::agent::Algorithm::Ddpg => "ddpg".into(),
            crate::agent::Algorithm::Td3 => "td3".into(),
        },
        episodes: episodes as u64,
        seed: config.train.seed,
        observation_names: spec.map_or_else(Vec::new, |s| s.observations.clone()),
        action_names: spec.map_or_else(Vec::new, |s| s.actions.clone()),
    };
    encode_f32(&ActorFile::from_actor(actor).to_policy_desc(metadata))
}

/// Writes `policy.rlfp` into `dir`. A policy the file format cannot hold (e.g. more layers than
/// it takes) is reported on stderr and skipped: it must not end a long training run.
fn write_policy(
    dir: &Path,
    state: &LoopState,
    spec: Option<&crate::plant::EnvSpec>,
) -> Result<(), TrainError> {
    match policy_file(&state.config, &state.agent.actor, state.stats.len(), spec) {
        Ok(bytes) => Ok(write_atomic(&dir.join("policy.rlfp"), &bytes)?),
        Err(e) => {
            eprintln!("warning: no policy.rlfp in {}: {e}", dir.display());
            Ok(())
        }
    }
}

fn encode<T: Serialize + ?Sized>(magic: &[u8; 8], value: &T) -> Result<Vec<u8>, TrainError> {
    let mut bytes = magic.to_vec();
    bytes.extend(postcard::to_allocvec(value).map_err(TrainError::Encode)?);
    Ok(bytes)
}

/// Reads a run file of `kind` in any of the formats ([`formats`]) with `decode`.
fn decode<T>(
    path: &Path,
    kind: Kind,
    decode: impl FnOnce(Format, &[u8]) -> Result<T, postcard::Error>,
) -> Result<T, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|error| CheckpointError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    let name = match kind {
        Kind::Resume => "resume state",
        Kind::Agent => "agent",
    };
    let (format, body) = Format::detect(&bytes, kind)
        .ok_or_else(|| CheckpointError::BadMagic(path.to_path_buf(), name))?;
    decode(format, body).map_err(|e| CheckpointError::Decode {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

/// Reads a resume state (any format; older ones as [`formats`] says).
pub fn load_resume(path: &Path) -> Result<LoopState, CheckpointError> {
    decode(path, Kind::Resume, formats::resume)
}

/// Reads an agent file (`agent.bin` of a run or a checkpoint, any format) and rebuilds the
/// agent.
pub fn load_agent(path: &Path) -> Result<(AgentFile, Td3), CheckpointError> {
    let file = decode(path, Kind::Agent, formats::agent)?;
    let agent = Td3::from_state(
        file.config.agent.clone(),
        file.obs_dim,
        file.act_dim,
        file.agent.clone(),
    );
    Ok((file, agent))
}

pub(super) fn write_resume(
    path: &Path,
    state: &LoopState,
    replay: &ReplayBuffer,
    with_replay: bool,
) -> Result<(), TrainError> {
    let view = LoopStateRef {
        config: &state.config,
        agent: &state.agent,
        noise: &state.noise,
        rng: &state.rng,
        stats: &state.stats,
        total_steps: state.total_steps,
        replay: with_replay.then_some(replay),
    };
    write_atomic(path, &encode(RESUME_MAGIC, &view)?)?;
    Ok(())
}

fn agent_file(state: &LoopState) -> AgentFile {
    AgentFile {
        config: state.config.clone(),
        obs_dim: state.agent.actor.inputs,
        act_dim: state.agent.actor.outputs(),
        agent: state.agent.clone(),
    }
}

/// A checkpoint at an episode count: agent, actor, statistics so far, learning curve.
pub(super) fn write_checkpoint(
    dir: &Path,
    state: &LoopState,
    spec: &crate::plant::EnvSpec,
) -> Result<(), TrainError> {
    write_atomic(
        &dir.join("agent.bin"),
        &encode(AGENT_MAGIC, &agent_file(state))?,
    )?;
    write_policy(dir, state, Some(spec))?;
    write_json_atomic(
        &dir.join("actor.json"),
        &ActorFile::from_actor(&state.agent.actor),
    )?;
    write_json_atomic(&dir.join("stats.json"), &state.stats)?;
    Ok(())
}

/// The final files of a run.
pub(super) fn write_final(
    files: &RunFiles,
    state: &LoopState,
    summary: &TrainSummary,
    spec: &crate::plant::EnvSpec,
) -> Result<(), TrainError> {
    write_atomic(&files.agent(), &encode(AGENT_MAGIC, &agent_file(state))?)?;
    write_policy(&files.dir, state, Some(spec))?;
    write_json_atomic(
        &files.dir.join("actor.json"),
        &ActorFile::from_actor(&state.agent.actor),
    )?;
    write_atomic(&files.episodes_csv(), csv(&state.stats).as_bytes())?;
    if !state.config.randomize.is_empty() {
        write_atomic(
            &files.dir.join("randomization.csv"),
            randomization_csv(&state.config, state.stats.len()).as_bytes(),
        )?;
    }
    write_json_atomic(&files.summary(), summary)?;
    learning_curve(&state.config, &state.stats).save(&files.dir.join("learning_curve.png"))?;
    Ok(())
}

const CSV_HEADER: &str = "episode,episode_reward,episode_steps,average_reward,average_steps,total_agent_steps,episode_q0,discounted_return,eval_return,distance\n";

fn csv_line(s: &EpisodeStats) -> String {
    format!(
        "{},{},{},{},{},{},{},{},{},{}\n",
        s.episode,
        s.episode_reward,
        s.episode_steps,
        s.average_reward,
        s.average_steps,
        s.total_agent_steps,
        s.episode_q0,
        s.discounted_return,
        s.eval_return.map_or(String::new(), |e| e.to_string()),
        s.distance
    )
}

/// The plant variation of each of the first `episodes` episodes of a randomized run, one line
/// per episode (the draws follow from the run seed, see [`super::randomization_seed`]).
fn randomization_csv(config: &RunConfig, episodes: usize) -> String {
    let r = &config.randomize;
    let mut text = String::from("episode");
    for range in &r.ranges {
        text.push(',');
        text.push_str(range.axis.name());
    }
    text.push('\n');
    for episode in 1..=episodes {
        text.push_str(&episode.to_string());
        for (_, v) in r.draw(super::randomization_seed(config.train.seed, episode)) {
            text.push(',');
            text.push_str(&v.to_string());
        }
        text.push('\n');
    }
    text
}

fn csv(stats: &[EpisodeStats]) -> String {
    let mut text = CSV_HEADER.to_string();
    stats.iter().for_each(|s| text.push_str(&csv_line(s)));
    text
}

/// Reads an `episodes.csv` back into the statistics it was written from (every number is written
/// in Rust's shortest round-trip form, so the values are the same bits). A last line without its
/// newline (a run killed while appending) is left out.
pub fn read_episode_log(path: &Path) -> Result<Vec<EpisodeStats>, CheckpointError> {
    let text = std::fs::read_to_string(path).map_err(|error| CheckpointError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    let bad = |line: usize, reason: String| CheckpointError::Decode {
        path: path.to_path_buf(),
        reason: format!("line {line}: {reason}"),
    };
    let Some(body) = text.strip_prefix(CSV_HEADER) else {
        return Err(bad(1, "not the episode log's header".into()));
    };
    let complete = &body[..body.rfind('\n').map_or(0, |i| i + 1)];
    complete
        .lines()
        .enumerate()
        .map(|(i, line)| parse_csv_line(line).map_err(|reason| bad(i + 2, reason)))
        .collect()
}

fn parse_csv_line(line: &str) -> Result<EpisodeStats, String> {
    let fields: Vec<&str> = line.split(',').collect();
    let [ep, rew, steps, avg, avg_steps, total, q0, disc, eval, dist] = fields[..] else {
        return Err(format!("{} fields, 10 expected", fields.len()));
    };
    fn num<T: std::str::FromStr>(name: &str, text: &str) -> Result<T, String> {
        text.parse()
            .map_err(|_| format!("{name} is {text:?}, not a number"))
    }
    Ok(EpisodeStats {
        episode: num("episode", ep)?,
        episode_reward: num("episode_reward", rew)?,
        episode_steps: num("episode_steps", steps)?,
        average_reward: num("average_reward", avg)?,
        average_steps: num("average_steps", avg_steps)?,
        total_agent_steps: num("total_agent_steps", total)?,
        episode_q0: num("episode_q0", q0)?,
        discounted_return: num("discounted_return", disc)?,
        eval_return: if eval.is_empty() {
            None
        } else {
            Some(num("eval_return", eval)?)
        },
        distance: num("distance", dist)?,
    })
}

/// `episodes.csv`, appended one line per episode. Opening rewrites it (atomically) from the
/// statistics of the state the run starts from, so a resumed run drops lines written after its
/// resume state.
pub(super) struct EpisodeLog {
    file: File,
}

impl EpisodeLog {
    pub(super) fn open(path: &Path, stats: &[EpisodeStats]) -> Result<Self, FileError> {
        write_atomic(path, csv(stats).as_bytes())?;
        let file = step(OpenOptions::new().append(true).open(path), || {
            format!("opening {}", path.display())
        })?;
        Ok(Self { file })
    }

    pub(super) fn append(&mut self, s: &EpisodeStats) -> Result<(), FileError> {
        step(self.file.write_all(csv_line(s).as_bytes()), || {
            "appending to episodes.csv".into()
        })
    }
}

/// EpisodeReward and AverageReward (top, with evaluations as markers) and EpisodeQ0 (bottom).
pub fn learning_curve(config: &RunConfig, stats: &[EpisodeStats]) -> Figure {
    let xy = |f: &dyn Fn(&EpisodeStats) -> f64| -> Vec<(f64, f64)> {
        stats.iter().map(|s| (s.episode as f64, f(s))).collect()
    };
    let evals: Vec<(f64, f64)> = stats
        .iter()
        .filter_map(|s| s.eval_return.map(|e| (s.episode as f64, e)))
        .collect();
    let mut rewards = Panel {
        title: format!(
            "{} {} on {} (preset {}, seed {})",
            match config.algorithm {
                crate::agent::Algorithm::Ddpg => "DDPG",
                crate::agent::Algorithm::Td3 => "TD3",
            },
            "training",
            config.env.name(),
            config.preset.name(),
            config.train.seed
        ),
        x_label: "episode".into(),
        y_label: "reward".into(),
        series: vec![
            Series::line("EpisodeReward", xy(&|s| s.episode_reward)),
            Series::line(
                format!(
                    "AverageReward (window {})",
                    config.train.score_averaging_window_length
                ),
                xy(&|s| s.average_reward),
            ),
        ],
        hlines: Vec::new(),
        ..Panel::default()
    };
    if !evals.is_empty() {
        rewards.series.push(Series {
            label: "greedy evaluation".into(),
            points: evals,
            markers: true,
            ..Series::default()
        });
    }
    let q0 = Panel {
        title:
            "EpisodeQ0 (critic estimate at the first observation) vs the actual discounted return"
                .into(),
        x_label: "episode".into(),
        y_label: "discounted return".into(),
        series: vec![
            Series::line("EpisodeQ0", xy(&|s| s.episode_q0)),
            Series::line("actual discounted return", xy(&|s| s.discounted_return)),
        ],
        hlines: Vec::new(),
        ..Panel::default()
    };
    Figure::stacked(vec![rewards, q0])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(episode: usize, eval: Option<f64>) -> EpisodeStats {
        EpisodeStats {
            episode,
            episode_reward: 0.1 + episode as f64 / 3.0,
            episode_steps: 37 * episode,
            average_reward: -1.0 / 7.0,
            average_steps: 40.5,
            total_agent_steps: 80 * episode as u64,
            episode_q0: f64::from(0.1f32),
            discounted_return: -4.941796378029015,
            eval_return: eval,
            distance: f64::from(-0.185_649_02f32),
        }
    }

    #[test]
    fn the_episode_log_reads_back_bit_for_bit_without_a_torn_last_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.csv");
        let written = vec![stats(1, None), stats(2, Some(-123.456)), stats(3, None)];
        let mut text = csv(&written);
        std::fs::write(&path, &text).unwrap();
        assert_eq!(read_episode_log(&path).unwrap(), written);
        // A line cut short by a kill is not an episode.
        text.push_str("4,1.5,3");
        std::fs::write(&path, &text).unwrap();
        assert_eq!(read_episode_log(&path).unwrap(), written);
        std::fs::write(&path, text.replace("\n2,", "\n2,x")).unwrap();
        let err = read_episode_log(&path).unwrap_err().to_string();
        assert!(err.contains("line 3") && err.contains("episode"), "{err}");
    }
}
