//! `rlfc eval`: run a trained agent's greedy policy on the fixed evaluation seeds.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::plant::biped::PlantFlags;
use crate::plant::make_with;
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
    /// Plant options (biped runs only).
    #[command(flatten)]
    pub plant: PlantFlags,
}

/// Runs `rlfc eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    crate::bounds::eval_episodes("--episodes", args.episodes)?;
    let path = if args.agent.is_dir() {
        args.agent.join("agent.bin")
    } else {
        args.agent.clone()
    };
    let options = args.plant.options()?;
    let (file, mut agent) = load_agent(&path)?;
    let mut env = make_with(file.config.env, &options)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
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
    // Distance only for plants that travel (the biped); the pendulum's is always 0.
    let travels = file.config.env.travels();
    for (i, ((r, s), d)) in result
        .returns
        .iter()
        .zip(&result.steps)
        .zip(&result.distances)
        .enumerate()
    {
        let distance = if travels {
            format!(", distance {d:.3} m")
        } else {
            String::new()
        };
        outln!(
            "episode {:>3}: return {r:>10.2}, {s} steps{distance}",
            i + 1
        );
    }
    let distance = if travels {
        format!("; mean distance {:.3} m", result.mean_distance)
    } else {
        String::new()
    };
    outln!(
        "mean return {:.2} +- {:.2} over {} episodes; mean steps {:.1}{distance}",
        result.mean_return,
        result.std_return,
        result.returns.len(),
        result.mean_steps,
    );
    if let Some(out) = &args.json {
        crate::io::write_json_atomic(out, &result)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    Ok(())
}
