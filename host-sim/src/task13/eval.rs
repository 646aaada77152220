//! Greedy evaluation of a checkpoint on fixed seeds: return, distance, fall, speed per episode.

use serde::{Deserialize, Serialize};

use crate::agent::Td3;
use crate::env::{Env, EnvError};
use crate::train;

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
}

/// Runs the greedy actor of `agent` for one episode per seed and records every episode. When
/// `record` is given, every observation the actor saw is appended to it (row-major), for the
/// calibration of a fixed-point export.
pub fn evaluate_episodes<E: Env + ?Sized>(
    agent: &mut Td3,
    env: &mut E,
    seeds: &[u64],
    mut record: Option<&mut Vec<f32>>,
) -> Result<Vec<EpisodeEval>, EnvError> {
    let limit = env.spec().max_steps;
    seeds
        .iter()
        .map(|&seed| {
            let r = train::rollout(agent, env, seed, limit, record.as_deref_mut())?;
            Ok(EpisodeEval {
                seed,
                ret: r.ret,
                distance: r.distance,
                steps: r.steps,
                fell: r.fell,
            })
        })
        .collect()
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
    }
}
