//! `rlfc eval`: run a trained agent's greedy policy on the fixed evaluation seeds.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::env::make;
use crate::train::{eval_seeds, evaluate, load_agent};

/// Arguments of `rlfc eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A run directory, a checkpoint directory (`checkpoints/episode-N`) or an `agent.bin`.
    pub agent: PathBuf,
    /// Evaluation episodes (seeds `eval_seeds(N)`, the same for every run).
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// Steps per episode at most (0 = the plant's limit).
    #[arg(long, default_value_t = 0)]
    pub max_steps: usize,
    /// Also write the result as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Runs `rlfc eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        anyhow::bail!("--episodes must be at least 1");
    }
    let path = if args.agent.is_dir() {
        args.agent.join("agent.bin")
    } else {
        args.agent.clone()
    };
    let (file, mut agent) = load_agent(&path)?;
    let mut env = make(file.config.env)?;
    let spec = env.spec();
    if spec.obs_dim() != file.obs_dim || spec.act_dim() != file.act_dim {
        anyhow::bail!(
            "{} acts on {} observations and {} actions; the {} plant has {} and {}",
            path.display(),
            file.obs_dim,
            file.act_dim,
            spec.name,
            spec.obs_dim(),
            spec.act_dim()
        );
    }
    let result = evaluate(
        &mut agent,
        env.as_mut(),
        &eval_seeds(args.episodes),
        args.max_steps,
    )?;
    for (i, ((r, s), d)) in result
        .returns
        .iter()
        .zip(&result.steps)
        .zip(&result.distances)
        .enumerate()
    {
        outln!(
            "episode {:>3}: return {r:>10.2}, {s} steps, distance {d:.3} m",
            i + 1
        );
    }
    outln!(
        "mean return {:.2} +- {:.2} over {} episodes; mean steps {:.1}; mean distance {:.3} m",
        result.mean_return,
        result.std_return,
        result.returns.len(),
        result.mean_steps,
        result.mean_distance
    );
    if let Some(out) = &args.json {
        crate::io::write_json_atomic(out, &result)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    Ok(())
}
