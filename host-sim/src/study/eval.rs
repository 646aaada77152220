//! Greedy evaluation of a checkpoint on fixed seeds: return, distance, fall, speed per episode.

use std::path::Path;

use rlfc_core::policy::NumberFormat;
use serde::{Deserialize, Serialize};

use super::StudyError;
use crate::agent::Td3;
use crate::deploy::{self, ActorDesc, ActorMetadata, LoadedPolicy, PolicyBuildError};
use crate::plant::{Env, EnvSpec};
use crate::train::{self, Actor, ActorFile};

/// Distance that counts as walking in the sense: at least 2 m in the 10 s episode.
pub const WALK_DISTANCE_M: f64 = 2.0;

/// One greedy evaluation episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeEval {
    /// The episode's reset seed.
    pub seed: u64,
    /// Undiscounted return.
    pub ret: f64,
    /// Forward distance of the torso, metres.
    pub distance: f64,
    /// Control steps taken.
    pub steps: usize,
    /// The episode ended in a terminal state (a fall or a physics fault) before the time limit.
    pub fell: bool,
    /// Fingerprint of the first observation ([`train::start_fingerprint`]): episodes with the
    /// same one started from the same state. Absent from evaluations written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<u64>,
}

impl EpisodeEval {
    /// Mean forward speed over the time the biped was up, m/s.
    pub fn speed(&self, sample_time: f64) -> f64 {
        self.distance / (self.steps.max(1) as f64 * sample_time)
    }

    /// Walked in the sense: >= 2 m without falling.
    pub fn walked(&self) -> bool {
        !self.fell && self.distance >= WALK_DISTANCE_M
    }
}

/// The evaluation of one checkpoint of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointEval {
    /// Episodes of training behind the checkpoint.
    pub episode: usize,
    /// Control period of the plant, s.
    pub sample_time: f64,
    /// Every evaluation episode, in seed order.
    pub episodes: Vec<EpisodeEval>,
}

impl CheckpointEval {
    fn mean(&self, f: impl Fn(&EpisodeEval) -> f64) -> f64 {
        let n = self.episodes.len().max(1) as f64;
        self.episodes.iter().map(f).sum::<f64>() / n
    }

    /// Mean return.
    pub fn mean_return(&self) -> f64 {
        self.mean(|e| e.ret)
    }

    /// Mean distance, metres.
    pub fn mean_distance(&self) -> f64 {
        self.mean(|e| e.distance)
    }

    /// Fraction of episodes that ended in a fall.
    pub fn fall_rate(&self) -> f64 {
        self.mean(|e| f64::from(u8::from(e.fell)))
    }

    /// Fraction of episodes that walked (>= 2 m, no fall).
    pub fn walk_rate(&self) -> f64 {
        self.mean(|e| f64::from(u8::from(e.walked())))
    }

    /// Mean forward speed while up, m/s.
    pub fn mean_speed(&self) -> f64 {
        let ts = self.sample_time;
        self.mean(|e| e.speed(ts))
    }

    /// Distinct initial states among the episodes, or `None` for an evaluation that did not
    /// record them.
    pub fn distinct_starts(&self) -> Option<usize> {
        let starts: Option<std::collections::HashSet<u64>> =
            self.episodes.iter().map(|e| e.start).collect();
        starts.map(|s| s.len())
    }

    /// 95 % confidence interval of the walk rate (Wilson score interval).
    pub fn walk_rate_ci(&self) -> (f64, f64) {
        let walked = self.episodes.iter().filter(|e| e.walked()).count();
        wilson_95(walked, self.episodes.len())
    }

    /// 95 % confidence interval of the mean return (Student t, sample standard deviation); the
    /// mean itself for fewer than two episodes.
    pub fn mean_return_ci(&self) -> (f64, f64) {
        let rets: Vec<f64> = self.episodes.iter().map(|e| e.ret).collect();
        t_interval_95(&rets)
    }
}

/// The 97.5 % normal quantile (two-sided 95 %).
const Z_95: f64 = 1.959_963_984_540_054;

/// Wilson score interval at 95 % for `successes` of `n` (Wilson 1927; the interval that stays
/// inside [0, 1] and behaves at 0 and n successes). `(0, 1)` for `n = 0`.
pub fn wilson_95(successes: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n) = (successes as f64, n as f64);
    let p = k / n;
    let z2 = Z_95 * Z_95;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z_95 / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Student t interval at 95 % for the mean of `values`.
pub fn t_interval_95(values: &[f64]) -> (f64, f64) {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n.max(1) as f64;
    if n < 2 {
        return (mean, mean);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let t = StudentsT::new(0.0, 1.0, (n - 1) as f64).map_or(Z_95, |d| d.inverse_cdf(0.975));
    let half = t * (var / n as f64).sqrt();
    (mean - half, mean + half)
}

/// Runs `actor` for one episode per seed and records every episode. When `record` is given,
/// every observation the actor saw is appended to it (row-major), for the calibration of a
/// fixed-point export.
pub fn evaluate_episodes<A: Actor + ?Sized, E: Env + ?Sized>(
    actor: &mut A,
    env: &mut E,
    seeds: &[u64],
    mut record: Option<&mut Vec<f32>>,
) -> Result<Vec<EpisodeEval>, A::Error> {
    let limit = env.spec().max_steps;
    let mut first = vec![0.0f32; env.spec().obs_dim()];
    seeds
        .iter()
        .map(|&seed| {
            env.reset(seed, &mut first)?;
            let r = train::rollout(actor, env, seed, limit, record.as_deref_mut())?;
            Ok(EpisodeEval {
                seed,
                ret: r.ret,
                distance: r.distance,
                steps: r.steps,
                fell: r.fell,
                start: Some(train::start_fingerprint(&first)),
            })
        })
        .collect()
}

/// The names of a checkpoint's f32 policy file: the current one, then the one binaries before
/// the `.rlfp` extension wrote (the same format, magic `RLFP`).
pub const POLICY_FILES: [&str; 2] = ["policy.rlfp", "policy.rlfc"];

/// The greedy actor of one checkpoint, from whichever of its files the study holds: the agent
/// training saved (`agent.bin`), or else the checkpoint's f32 policy file, which is all a
/// committed study keeps. Both act alike bit for bit ([`Td3::act`] computes what the policy
/// file computes), so evaluations and exports do not depend on which one was there.
pub enum CheckpointActor {
    /// The agent of `agent.bin`.
    Agent(Box<Td3>),
    /// The f32 policy file.
    Policy(LoadedPolicy),
}

impl CheckpointActor {
    /// Opens the checkpoint in `dir` for a plant of `spec`: `agent.bin` if it is there, else
    /// the first of [`POLICY_FILES`] that is. Refuses a checkpoint with neither, a policy file
    /// that is not f32, and an actor whose sizes are not the plant's.
    pub fn open(dir: &Path, spec: &EnvSpec) -> Result<Self, StudyError> {
        let agent_path = dir.join("agent.bin");
        let (actor, path, sizes) = if agent_path.exists() {
            let (file, agent) = train::load_agent(&agent_path)?;
            let sizes = (file.obs_dim, file.act_dim);
            (Self::Agent(Box::new(agent)), agent_path, sizes)
        } else {
            let Some(path) = POLICY_FILES
                .iter()
                .map(|name| dir.join(name))
                .find(|path| path.exists())
            else {
                return Err(StudyError::NoCheckpoint {
                    agent: agent_path,
                    policy: dir.join(POLICY_FILES[0]),
                });
            };
            let policy = deploy::load(&path)?;
            if policy.format() != NumberFormat::F32 {
                return Err(PolicyBuildError::NotF32(policy.format()).into());
            }
            let sizes = (policy.observations(), policy.actions());
            (Self::Policy(policy), path, sizes)
        };
        if sizes != (spec.obs_dim(), spec.act_dim()) {
            return Err(StudyError::Invalid(format!(
                "{} maps {} observations to {} actions; the {} plant has {} and {}",
                path.display(),
                sizes.0,
                sizes.1,
                spec.name,
                spec.obs_dim(),
                spec.act_dim()
            )));
        }
        Ok(actor)
    }

    /// [`evaluate_episodes`] with this actor.
    pub fn evaluate<E: Env + ?Sized>(
        &mut self,
        env: &mut E,
        seeds: &[u64],
        record: Option<&mut Vec<f32>>,
    ) -> Result<Vec<EpisodeEval>, StudyError> {
        Ok(match self {
            Self::Agent(agent) => evaluate_episodes(agent.as_mut(), env, seeds, record)?,
            Self::Policy(policy) => evaluate_episodes(&mut policy.runner()?, env, seeds, record)?,
        })
    }

    /// The actor as plain layers with `metadata`: the same values from either file, so its f32
    /// policy file ([`deploy::encode_f32`]) is the same bytes.
    pub fn desc(&self, metadata: ActorMetadata) -> Result<ActorDesc, StudyError> {
        Ok(match self {
            Self::Agent(agent) => ActorFile::from_actor(agent.actor()).to_policy_desc(metadata),
            Self::Policy(policy) => ActorDesc {
                metadata,
                ..ActorDesc::from_policy(&policy.policy()?)?
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(distance: f64, steps: usize, fell: bool) -> EpisodeEval {
        EpisodeEval {
            seed: 0,
            ret: distance * 10.0,
            distance,
            steps,
            fell,
            start: Some(steps as u64),
        }
    }

    #[test]
    fn rates_and_speed_follow_the_episodes() {
        let eval = CheckpointEval {
            episode: 100,
            sample_time: 0.025,
            episodes: vec![ep(3.0, 400, false), ep(1.0, 400, false), ep(2.5, 200, true)],
        };
        assert!((eval.fall_rate() - 1.0 / 3.0).abs() < 1e-12);
        // Only the first walked: the second is too short, the third fell.
        assert!((eval.walk_rate() - 1.0 / 3.0).abs() < 1e-12);
        assert!((eval.episodes[0].speed(0.025) - 0.3).abs() < 1e-12);
        assert!((eval.episodes[2].speed(0.025) - 0.5).abs() < 1e-12);
        assert!((eval.mean_distance() - 6.5 / 3.0).abs() < 1e-12);
        // Two of the three episodes share a start (the fingerprint stands in for one).
        assert_eq!(eval.distinct_starts(), Some(2));
    }

    #[test]
    fn wilson_interval_matches_published_values_and_stays_in_range() {
        // Newcombe (1998), Table I: 15 of 148 -> 0.0624 to 0.1605; 0 of 20 -> 0 to 0.1611.
        let (lo, hi) = wilson_95(15, 148);
        assert!(
            (lo - 0.0624).abs() < 5e-5 && (hi - 0.1605).abs() < 5e-5,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson_95(0, 20);
        assert!(lo == 0.0 && (hi - 0.1611).abs() < 5e-5, "{hi}");
        let (lo, hi) = wilson_95(20, 20);
        assert!((lo - 0.8389).abs() < 5e-5 && hi == 1.0, "{lo}");
    }

    #[test]
    fn t_interval_uses_the_t_quantile() {
        // n = 2: t(0.975, 1) = 12.706; mean 1, sample std sqrt(2), half width 12.706.
        let (lo, hi) = t_interval_95(&[0.0, 2.0]);
        assert!((hi - 1.0 - 12.7062).abs() < 1e-3 && (1.0 - lo - 12.7062).abs() < 1e-3);
        assert_eq!(t_interval_95(&[3.0]), (3.0, 3.0));
    }
}
