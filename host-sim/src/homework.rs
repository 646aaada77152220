//! `rlfc homework`: the whole homework end to end with one report: the finite-MDP part (Tasks
//! 1-12, checked against dynamic programming), DDPG vs TD3 on the biped (Task 13), export of the
//! best policies, and the deployment check (the exported TD3 policy, f32 and fixed point, in the
//! simulated MCU loop against the same plant).
//!
//! The defaults finish in minutes (a short Task 13: 1 seed, 1200 episodes, checkpoints at
//! 600/800/1000/1200, by when TD3 walks); `--full` runs the complete budgets (3 seeds, 6000
//! episodes, checkpoints at
//! 3000/4000/5000/6000, 20 evaluation episodes).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::MultiProgress;
use rlfc_firmware_sim::{BoardConfig, FaultConfig, QemuOptions};

use crate::agent::Algorithm;
use crate::deploy::hil::{DeployOptions, PolicyFigures, deploy};
use crate::nn::gemm::Precision;
use crate::plant::PlantKind;
use crate::plant::biped::BipedOptions;
use crate::study::{self, BipedPreset, Task13Config, Task13Outcome};
use crate::tabular::homework::{HomeworkOptions, run_homework_to_dir};

/// Why `rlfc homework` stopped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// An option outside its allowed range.
    #[error(transparent)]
    Option(#[from] crate::bounds::OptionError),
    /// Tasks 1-12 failed.
    #[error(transparent)]
    Tabular(#[from] crate::tabular::homework::HomeworkError),
    /// Task 13's study failed.
    #[error(transparent)]
    Study(#[from] study::StudyError),
    /// The deployment check failed.
    #[error(transparent)]
    Deploy(#[from] crate::deploy::hil::DeployError),
    /// A file could not be written.
    #[error(transparent)]
    File(#[from] crate::io::FileError),
}

/// What `rlfc homework` runs.
#[derive(Clone, Debug)]
pub struct HomeworkRequest {
    /// Task 13 with the homework's full budgets (3 seeds x 6000 episodes, 20 evaluation
    /// episodes) unless `episodes` and `seeds` say otherwise.
    pub full: bool,
    /// Episodes per Task 13 run (default 1200, or 6000 with `full`).
    pub episodes: Option<usize>,
    /// Seeds per agent (default 1, or 3 with `full`).
    pub seeds: Option<u64>,
    /// Task 13's option preset.
    pub preset: BipedPreset,
    /// Also run the deployment check on the Cortex-M4F firmware under QEMU.
    pub qemu: bool,
    /// Output directory (giving it again resumes interrupted Task 13 runs).
    pub out: PathBuf,
    /// No progress bars.
    pub quiet: bool,
    /// The command line, quoted in the reports.
    pub command: String,
}

/// What [`run`] wrote.
pub struct HomeworkOutcome {
    /// The report, `report.md` in the output directory.
    pub report: PathBuf,
    /// The deployment checks of the exported TD3 policy, in the report's order.
    pub deployments: Vec<DeployCheck>,
}

/// One deployment check: a policy file on one board.
pub struct DeployCheck {
    /// The policy file.
    pub policy: PathBuf,
    /// Its figures.
    pub figures: PolicyFigures,
    /// Where its whole report went (what `rlfc hil --json` writes).
    pub json: PathBuf,
}

/// Runs the homework into `request.out`.
pub fn run(request: &HomeworkRequest) -> Result<HomeworkOutcome, RunError> {
    let t0 = Instant::now();
    let out = &request.out;
    // Task 13's study is checked before Part 1 starts: a bad --episodes or --seeds fails now.
    let episodes = request
        .episodes
        .unwrap_or(if request.full { 6000 } else { 1200 });
    let seeds = request.seeds.unwrap_or(if request.full { 3 } else { 1 });
    crate::bounds::capped(
        "--seeds",
        usize::try_from(seeds).unwrap_or(usize::MAX),
        1,
        study::MAX_SEEDS,
        "each seed trains one run per algorithm",
    )?;
    let config = Task13Config {
        preset: request.preset,
        episodes,
        checkpoints: Task13Config::scaled_checkpoints(episodes),
        seeds: (1..=seeds).collect(),
        algorithms: vec![Algorithm::Ddpg, Algorithm::Td3],
        eval_episodes: if request.full { 20 } else { 10 },
        jobs: std::thread::available_parallelism().map_or(1, usize::from),
        out: out.join("task13"),
        command: request.command.clone(),
        precision: Precision::F32,
        resume_every_episodes: 0,
        randomize: crate::plant::Randomization::default(),
        robustness: true,
    };
    config.validate()?;
    crate::io::step(std::fs::create_dir_all(out), || {
        format!("creating {}", out.display())
    })?;
    let mut md = String::new();
    let _ = writeln!(md, "# The homework with rlfc\n");
    let _ = writeln!(md, "Produced by `{}`.\n", request.command.clone());

    eprintln!("== Tasks 1-12: the finite MDP, Q-learning, dynamic programming");
    tasks_1_to_12(&mut md, out)?;
    eprintln!("== Task 13: DDPG vs TD3 on the biped");
    let outcome = study::run(&config, &MultiProgress::new(), request.quiet)?;
    task_13(&mut md, &config, &outcome);
    let deployments = deployment(&mut md, out, &config, &outcome, request.qemu)?;
    let _ = writeln!(md, "Total wall time: {:.0} s.", t0.elapsed().as_secs_f64());
    let path = out.join("report.md");
    crate::io::write_atomic(&path, md.as_bytes())?;
    Ok(HomeworkOutcome {
        report: path,
        deployments,
    })
}

/// Part 1: Tasks 1-12 into `out/mdp/`, and their section of the report.
fn tasks_1_to_12(md: &mut String, out: &Path) -> Result<(), RunError> {
    let mdp_dir = out.join("mdp");
    let mdp = run_homework_to_dir(&HomeworkOptions::default(), &mdp_dir)?;
    let _ = writeln!(md, "## Tasks 1-12: the finite MDP and Q-learning\n");
    let _ = writeln!(
        md,
        "Trained {} episodes with the {} rule (stopped by {}); final AverageReward {:.2} against \
         the optimal expected return {:.2} (dynamic programming). The greedy policy is optimal in \
         {} non-terminal states. Task 12's simulation from {} collected {:.1} (optimal from there: \
         {:.1}). Details: [mdp/{section}](mdp/{section}).\n",
        mdp.episodes,
        mdp.rule,
        mdp.stop_reason,
        mdp.final_average_reward,
        mdp.optimal_expected_return,
        mdp.optimal_states,
        mdp.sim_start_state,
        mdp.sim_cumulative_reward,
        mdp.sim_optimal_reward,
        section = file_name(&mdp.markdown)
    );
    let _ = writeln!(
        md,
        "{}With the {} rule beside it (same seed and exploration), the greedy policy is optimal in \
         {} of {} states and Task 12's simulation collects {:.1}{}.\n",
        if mdp.diverged {
            "The table diverged: MATLAB's sgdm optimizer with these options overshoots (mdp/report.md \
             says why). "
        } else {
            ""
        },
        mdp.alternative_rule,
        mdp.alternative_optimal_states,
        mdp.non_terminal_states,
        mdp.alternative_sim_cumulative_reward,
        if mdp.alternative_diverged {
            " (diverged)"
        } else {
            ""
        }
    );
    let _ = writeln!(
        md,
        "![MDP learning curve](mdp/{})\n",
        file_name(&mdp.learning_curve)
    );

    Ok(())
}

/// Part 2: Task 13's section of the report, from the study's outcome.
fn task_13(md: &mut String, config: &Task13Config, outcome: &Task13Outcome) {
    let _ = writeln!(md, "## Task 13: DDPG vs TD3 on the walking biped\n");
    let _ = writeln!(
        md,
        "Preset `{}`, {} seed(s) x {} episodes per agent, checkpoints at {:?}. Full report: \
         [task13/report.md](task13/report.md).\n",
        config.preset.name(),
        config.seeds.len(),
        config.episodes,
        config.checkpoint_list()
    );
    let _ = writeln!(md, "What the numbers show:\n");
    for line in &outcome.observations {
        let _ = writeln!(md, "- {line}");
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "![learning curves](task13/learning_curves.png)\n");
    if let Some(r) = &outcome.robustness {
        md.push_str(&study::report::robustness_section(
            r,
            "###",
            "task13/robustness/",
        ));
    }
}

/// Part 3: the exported TD3 policy, f32 and fixed point, on the host-native board (and on
/// QEMU with `qemu`), and its section of the report.
fn deployment(
    md: &mut String,
    out: &Path,
    config: &Task13Config,
    outcome: &Task13Outcome,
    qemu: bool,
) -> Result<Vec<DeployCheck>, RunError> {
    let _ = writeln!(
        md,
        "## Deployment: the exported policy in the simulated MCU loop\n"
    );
    let td3 = outcome.exports.iter().find(|x| x.run.starts_with("td3"));
    let mut deployments = Vec::new();
    match td3 {
        None => {
            let _ = writeln!(md, "No TD3 policy was exported.\n");
        }
        Some(x) => {
            let _ = writeln!(
                md,
                "The best TD3 checkpoint ({} after {} episodes) was exported as `{}` and `{}`; each \
                 ran 3 episodes on the host-native board (12-bit ADC, 4096-count encoders, 10-bit \
                 PWM, no compute delay){} against the biped, beside the same policy run directly \
                 on the host.\n",
                x.run,
                x.episode,
                file_name(&x.f32_file),
                x.fixed_file
                    .as_deref()
                    .map_or_else(|| "(no fixed-point file)".into(), file_name),
                if qemu {
                    " and on the Cortex-M4F under QEMU"
                } else {
                    ""
                }
            );
            let _ = writeln!(
                md,
                "| policy file | device | return on the device | return on the host | ratio | distance, m |\n|---|---|---|---|---|---|"
            );
            let dep = out.join("deploy");
            for file in std::iter::once(&x.f32_file).chain(x.fixed_file.as_ref()) {
                let file = &config.out.join(file);
                let mut devices = vec![false];
                if qemu {
                    devices.push(true);
                }
                for qemu in devices {
                    let json = dep.join(format!(
                        "{}-{}.json",
                        file_name(file).trim_end_matches(".rlfp"),
                        if qemu { "qemu" } else { "native" }
                    ));
                    let figures = deployment_check(file, qemu, &json)?;
                    let _ = writeln!(
                        md,
                        "| `{}` | {} | {:.1} | {:.1} | {:.3} | {:.2} |",
                        file_name(file),
                        figures.device,
                        figures.mean_return,
                        figures.host_mean_return,
                        figures.return_ratio,
                        figures.mean_distance
                    );
                    deployments.push(DeployCheck {
                        policy: file.clone(),
                        figures,
                        json,
                    });
                }
            }
            let _ = writeln!(md);
        }
    }
    Ok(deployments)
}

/// Runs what `rlfc hil --policy FILE --plant biped --episodes 3 [--qemu] --json JSON` runs,
/// writes its JSON, and returns its figures.
fn deployment_check(policy: &Path, qemu: bool, json: &Path) -> Result<PolicyFigures, RunError> {
    let options = DeployOptions {
        plant: PlantKind::Biped,
        biped: BipedOptions::default(),
        board: BoardConfig::default(),
        faults: FaultConfig::default(),
        episodes: 3,
        steps: None,
        seed: 0,
        qemu: qemu.then(|| QemuOptions {
            icount_shift: 3,
            ..QemuOptions::default()
        }),
    };
    let deployment = deploy(policy, &options)?;
    deployment.write_json(json)?;
    Ok(deployment.figures)
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}
