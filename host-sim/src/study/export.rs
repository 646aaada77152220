//! Export of the best checkpoint of each algorithm as policy files, f32 and fixed point.
//!
//! The actor comes from the checkpoint's `agent.bin` or, in a study committed without it, from
//! its f32 policy file ([`CheckpointActor`]): the same layers, so the same files.
//!
//! "Best" is the checkpoint with the highest walk rate (>= 2 m without a fall) over the
//! evaluation episodes, ties broken by the mean return. The fixed-point file is calibrated on
//! the observations the actor saw in its own evaluation episodes, and its action error is
//! measured on held-out observations: further greedy episodes from other seeds, until at least
//! [`HELD_OUT_OBSERVATIONS`] are recorded.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::eval::{CheckpointActor, CheckpointEval};
use super::{RunRecord, Task13Config, algo_name};
use crate::deploy::{self, ActorMetadata, QuantizeOptions, encode_f32};
use crate::plant::{PlantKind, make};
use crate::train;

/// The exported files' folder in the study's output directory.
pub const POLICIES: &str = "policies";

/// Held-out observations the fixed-point error is measured on (at least).
pub const HELD_OUT_OBSERVATIONS: usize = 10_000;

/// One exported policy pair.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Exported {
    /// The run it came from, e.g. `td3-seed2`.
    pub run: String,
    /// Episodes behind the checkpoint.
    pub episode: usize,
    /// Walk rate of the checkpoint's evaluation.
    pub walk_rate: f64,
    /// Mean return of the checkpoint's evaluation.
    pub mean_return: f64,
    /// The f32 policy file, relative to the study's output directory.
    pub f32_file: PathBuf,
    /// The fixed-point policy file, relative to the study's output directory (absent when
    /// quantization refused the actor: see `fixed_failure`).
    pub fixed_file: Option<PathBuf>,
    /// Why there is no fixed-point file.
    pub fixed_failure: Option<String>,
    /// Size of the f32 file, bytes.
    pub f32_bytes: usize,
    /// Size of the fixed-point file, bytes (0 without one).
    pub fixed_bytes: usize,
    /// Largest action error of the fixed-point file against f32 on the held-out
    /// observations, as a fraction of the action range.
    pub fixed_max_error_fraction: f64,
    /// Mean absolute action error of the fixed-point file.
    pub fixed_mean_abs_error: f64,
    /// Observations the error was measured on.
    pub error_samples: usize,
}

fn best<'a>(
    runs: impl Iterator<Item = &'a RunRecord>,
) -> Option<(&'a RunRecord, &'a CheckpointEval)> {
    runs.flat_map(|r| r.evals.iter().map(move |e| (r, e)))
        .max_by(|(_, a), (_, b)| {
            (a.walk_rate(), a.mean_return())
                .partial_cmp(&(b.walk_rate(), b.mean_return()))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
}

/// Exports the best checkpoint of every algorithm into `OUT/policies/`.
pub fn export_best(
    config: &Task13Config,
    runs: &[RunRecord],
) -> Result<Vec<Exported>, super::StudyError> {
    let mut out = Vec::new();
    for &algorithm in &config.algorithms {
        let Some((run, eval)) = best(runs.iter().filter(|r| r.algorithm == algorithm)) else {
            continue;
        };
        let mut env = make(PlantKind::Biped)?;
        let ckpt = run.files(&config.out).checkpoint(eval.episode);
        let mut actor = CheckpointActor::open(&ckpt, env.spec())?;
        let desc = actor.desc(ActorMetadata {
            name: format!("biped {} {}", algo_name(algorithm), config.preset.name()),
            algorithm: algo_name(algorithm).to_string(),
            episodes: eval.episode as u64,
            seed: run.seed,
            observation_names: env.spec().observations.clone(),
            action_names: env.spec().actions.clone(),
        })?;
        let f32_bytes = encode_f32(&desc)?;

        // Calibrate on what the actor sees when it acts: its own evaluation episodes.
        let mut obs = Vec::new();
        let seeds: Vec<u64> = eval.episodes.iter().map(|e| e.seed).collect();
        actor.evaluate(env.as_mut(), &seeds, Some(&mut obs))?;
        // Held out: the evaluation seeds after those the evaluation looked at, episode by
        // episode until enough.
        let mut held_out = Vec::new();
        let n_obs = env.spec().obs_dim();
        let first = train::distinct_eval_seeds(env.as_mut(), seeds.len())?.scanned;
        let mut extra = first;
        while held_out.len() < HELD_OUT_OBSERVATIONS * n_obs && extra < first + 1000 {
            let seed = train::eval_seed(extra);
            actor.evaluate(env.as_mut(), &[seed], Some(&mut held_out))?;
            extra += 1;
        }
        let base = format!("biped-{}-best", algo_name(algorithm));
        let f32_file = Path::new(POLICIES).join(format!("{base}-f32.rlfp"));
        crate::io::write_atomic(&config.out.join(&f32_file), &f32_bytes)?;
        let mut x = Exported {
            run: run.label(),
            episode: eval.episode,
            walk_rate: eval.walk_rate(),
            mean_return: eval.mean_return(),
            f32_file,
            fixed_file: None,
            fixed_failure: None,
            f32_bytes: f32_bytes.len(),
            fixed_bytes: 0,
            fixed_max_error_fraction: f64::NAN,
            fixed_mean_abs_error: f64::NAN,
            error_samples: 0,
        };
        let reference = deploy::LoadedPolicy::from_bytes(f32_bytes.clone())?;
        let quantized = deploy::quantize_and_measure(
            &desc,
            &reference,
            &obs,
            Some(&held_out),
            &QuantizeOptions::default(),
        );
        // A quantizer refusal (e.g. a bias out of the format's range) costs the fixed-point file,
        // not the study.
        match quantized {
            Err(e) => x.fixed_failure = Some(e.to_string()),
            Ok((quantized, error)) => {
                let fixed_file = Path::new(POLICIES).join(format!("{base}-fixed.rlfp"));
                crate::io::write_atomic(&config.out.join(&fixed_file), &quantized.bytes)?;
                x.fixed_file = Some(fixed_file);
                x.fixed_bytes = quantized.bytes.len();
                // Always measured: the held-out observations were given.
                if let Some(error) = error {
                    x.fixed_max_error_fraction = error.max_fraction_of_range;
                    x.fixed_mean_abs_error = error.mean_abs;
                    x.error_samples = error.samples;
                }
            }
        }
        out.push(x);
    }
    Ok(out)
}
