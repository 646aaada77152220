//! `rlfc render`: a biped rollout as an animated GIF, a stick-figure strip PNG, a CSV of the
//! trajectory and a JSON summary.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;

use crate::deploy::{LoadedPolicy, PolicyBuildError};
use crate::io::write_json_atomic;
use crate::plant::Env;
use crate::plant::biped::{Biped, Controller, PlantFlags, controller, draw};

/// Arguments of `rlfc render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Scripted controller: `stand` (PD posture), `zero` (no torque) or `random`.
    #[arg(long, required_unless_present = "policy", conflicts_with = "policy")]
    pub controller: Option<String>,
    /// A trained policy file (`.rlfp`) to run instead of a scripted controller.
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Directory for the GIF, PNG, CSV and JSON files (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Reset seed: the initial state (MATLAB's walkerResetFcn draw) and the random controller.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// One GIF frame every this many control steps (2 = 20 frames per second, real time).
    #[arg(long, default_value_t = 2)]
    pub frame_every: usize,
    /// Plant options.
    #[command(flatten)]
    pub plant: PlantFlags,
}

/// Runs `rlfc render`.
pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    crate::bounds::count("--frame-every", args.frame_every, 1, usize::MAX)?;
    let options = args.plant.options()?;
    crate::io::check_writable(&args.out.join("render.json"))?;
    let mut biped = Biped::new(options).context("building the biped")?;
    let mut ctrl = match (&args.controller, &args.policy) {
        (Some(name), _) => controller::by_name(name, args.seed).with_context(|| {
            format!(
                "unknown controller `{name}`: choose one of {}",
                controller::NAMES.join(", ")
            )
        })?,
        (None, Some(path)) => {
            let policy = crate::deploy::load(path)
                .with_context(|| format!("loading the policy {}", path.display()))?;
            Box::new(PolicyController::new(policy, biped.spec(), path)?)
        }
        (None, None) => bail!("give --controller NAME or --policy FILE"),
    };
    let recorded = draw::record(&mut biped, ctrl.as_mut(), args.seed);
    if let Some(err) = ctrl.failure() {
        bail!("the policy failed during the rollout: {err}");
    }
    let rollout = recorded?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let stem = format!("biped-{}-seed{}", rollout.controller, args.seed);
    let path = |ext: &str| args.out.join(format!("{stem}.{ext}"));
    rollout.write_gif(&path("gif"), (480, 360), args.frame_every)?;
    rollout.write_strip(&path("png"), 6)?;
    rollout.write_csv(&path("csv"))?;
    let summary = rollout.summary();
    write_json_atomic(
        &path("json"),
        &serde_json::json!({ "summary": summary, "options": options, "controller": rollout.controller, "seed": args.seed }),
    )?;
    outln!(
        "{}: {} steps ({:.2} s), distance {:.3} m, return {:.2}, {}; max joint separation {:.2e} m, max foot penetration {:.2e} m",
        rollout.controller,
        summary.steps,
        summary.time,
        summary.distance,
        summary.episode_return,
        summary
            .termination
            .map_or("ran to the time limit".to_string(), |t| format!(
                "terminated ({t})"
            )),
        summary.max_joint_separation,
        summary.max_foot_penetration,
    );
    outln!(
        "wrote {}.{{gif,png,csv,json}}",
        args.out.join(&stem).display()
    );
    Ok(())
}

/// A policy file as a [`Controller`]: the actor's forward pass with the core kernels, the same
/// bits as on the device.
pub struct PolicyController {
    policy: LoadedPolicy,
    name: String,
    failure: Option<PolicyBuildError>,
}

impl PolicyController {
    /// Wraps `policy`, refusing it when its sizes do not match the plant's observation and
    /// action (e.g. a policy trained without the foot contact flags).
    pub fn new(
        policy: LoadedPolicy,
        spec: &crate::plant::EnvSpec,
        path: &std::path::Path,
    ) -> anyhow::Result<Self> {
        if policy.observations() != spec.obs_dim() || policy.actions() != spec.act_dim() {
            bail!(
                "the policy {} maps {} observations to {} actions; the {} plant has {} and {} \
                 (--no-contact-flags drops the 2 contact flags)",
                path.display(),
                policy.observations(),
                policy.actions(),
                spec.name,
                spec.obs_dim(),
                spec.act_dim()
            );
        }
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("policy")
            .to_string();
        Ok(Self {
            policy,
            name,
            failure: None,
        })
    }
}

impl Controller for PolicyController {
    fn name(&self) -> &str {
        &self.name
    }

    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        if let Err(err) = self.policy.forward(obs, action) {
            // The plant refuses a NaN action with an error, which ends the rollout; the
            // policy's own error is reported from `failure`.
            action.fill(f32::NAN);
            self.failure.get_or_insert(err);
        }
    }

    fn failure(&self) -> Option<String> {
        self.failure.as_ref().map(ToString::to_string)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::deploy::{InitStyle, encode_f32, random_actor};
    use crate::plant::biped::BipedOptions;

    fn write_actor(dir: &std::path::Path, sizes: &[usize]) -> std::path::PathBuf {
        let bytes = encode_f32(&random_actor(sizes, InitStyle::Trained, 5)).expect("encodes");
        let path = dir.join("actor.rlfp");
        std::fs::write(&path, bytes).expect("written");
        path
    }

    #[test]
    fn a_policy_file_drives_a_rollout_and_a_mismatched_one_is_refused() {
        let dir = tempfile::tempdir().expect("temp dir");
        let options = BipedOptions {
            final_time: 0.5,
            ..BipedOptions::default()
        };
        let mut biped = Biped::new(options).expect("build");
        let path = write_actor(dir.path(), &[25, 16, 6]);
        let policy = crate::deploy::load(&path).expect("loads");
        let mut ctrl = PolicyController::new(policy, biped.spec(), &path).expect("sizes match");
        let rollout = draw::record(&mut biped, &mut ctrl, 0).expect("runs");
        assert!(ctrl.failure().is_none());
        assert_eq!(rollout.controller, "actor");
        // The trained-scale random actor moves the joints.
        let moved = rollout
            .frames
            .iter()
            .any(|f| f.report.action.iter().any(|a| a.abs() > 0.1));
        assert!(moved);

        let small = write_actor(dir.path(), &[23, 16, 6]);
        let policy = crate::deploy::load(&small).expect("loads");
        let err = PolicyController::new(policy, biped.spec(), &small)
            .err()
            .expect("23 observations refused for a 25-observation plant");
        assert!(err.to_string().contains("--no-contact-flags"), "{err}");
    }
}
