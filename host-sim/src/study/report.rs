//! The Task 13 report: tables per checkpoint, learning curves (mean +- std over seeds of
//! AverageReward and EpisodeQ0, as MATLAB's `comparePerformance` draws them), training speed,
//! the exported policies, and observations computed from the numbers.

use std::fmt::Write as _;

use super::eval::WALK_DISTANCE_M;
use super::{RunRecord, StudyError, Task13Outcome, algo_name, algo_title, read_stats};
use crate::agent::Algorithm;
use crate::nn::gemm::Precision;
use crate::plot::{Figure, Panel, Series};
use crate::train::EpisodeStats;

/// MATLAB's seconds per training step in its biped example (DDPG, TD3; docs/references.md, "MATLAB's biped comparison").
pub const MATLAB_SECONDS_PER_STEP: [(Algorithm, f64); 2] =
    [(Algorithm::Ddpg, 0.11), (Algorithm::Td3, 0.12)];

/// MATLAB's own DDPG vs TD3 comparison on its biped (`comparePerformance`, 5 seeds per agent):
/// the mean over seeds of AverageReward (window 250) and EpisodeQ0 at these episodes, read from
/// the saved runs that ship with the example (docs/references.md, "MATLAB's biped comparison").
/// `(episode, DDPG AverageReward, DDPG Q0, TD3 AverageReward, TD3 Q0)`.
pub const MATLAB_COMPARISON: [(usize, f64, f64, f64, f64); 5] = [
    (600, 12.3, 22.6, 8.1, 8.0),
    (1000, 62.9, 48.1, 26.2, 17.1),
    (1200, 110.7, 56.2, 67.5, 25.7),
    (1600, 125.8, 66.3, 137.3, 35.5),
    (2000, 100.4, 71.4, 176.7, 43.6),
];

/// Mean and population standard deviation.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Per-episode mean and std over seeds of one statistic, for one algorithm.
struct Curve {
    /// `(episode, mean, std)`.
    points: Vec<(f64, f64, f64)>,
}

impl Curve {
    fn of(stats: &[Vec<EpisodeStats>], f: impl Fn(&EpisodeStats) -> f64) -> Self {
        let len = stats.iter().map(Vec::len).min().unwrap_or(0);
        let points = (0..len)
            .map(|i| {
                let v: Vec<f64> = stats.iter().map(|s| f(&s[i])).collect();
                let (m, sd) = mean_std(&v);
                ((i + 1) as f64, m, sd)
            })
            .collect();
        Self { points }
    }

    /// The curve thinned to at most `n` points (every k-th, always the last).
    fn thinned(&self, n: usize) -> Vec<(f64, f64, f64)> {
        let k = self.points.len().div_ceil(n.max(1)).max(1);
        let mut out: Vec<_> = self.points.iter().step_by(k).copied().collect();
        if let Some(&last) = self.points.last()
            && out.last() != Some(&last)
        {
            out.push(last);
        }
        out
    }

    fn series(&self, label: &str) -> Series {
        let pts = self.thinned(800);
        Series {
            label: label.to_string(),
            points: pts.iter().map(|&(x, m, _)| (x, m)).collect(),
            band: pts.iter().map(|&(x, m, s)| (x, m - s, m + s)).collect(),
            markers: false,
        }
    }

    fn max(&self) -> f64 {
        self.points
            .iter()
            .map(|p| p.1)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    fn last(&self) -> f64 {
        self.points.last().map_or(f64::NAN, |p| p.1)
    }
}

struct AlgoData<'a> {
    algorithm: Algorithm,
    runs: Vec<&'a RunRecord>,
    stats: Vec<Vec<EpisodeStats>>,
    average_reward: Curve,
    q0: Curve,
}

/// Writes every report file into the study's output directory; returns the observations
/// ("What the numbers show"), one statement each.
pub fn write(outcome: &Task13Outcome) -> Result<Vec<String>, StudyError> {
    let cfg = &outcome.config;
    let out = &cfg.out;
    let checkpoints = cfg.checkpoint_list();
    let last = *checkpoints
        .last()
        .ok_or_else(|| StudyError::Invalid("no checkpoints".into()))?;

    let mut algos = Vec::new();
    for &algorithm in &cfg.algorithms {
        let runs: Vec<&RunRecord> = outcome
            .runs
            .iter()
            .filter(|r| r.algorithm == algorithm)
            .collect();
        let stats = runs
            .iter()
            .map(|r| read_stats(out, r, last))
            .collect::<Result<Vec<_>, _>>()?;
        let average_reward = Curve::of(&stats, |s| s.average_reward);
        let q0 = Curve::of(&stats, |s| s.episode_q0);
        algos.push(AlgoData {
            algorithm,
            runs,
            stats,
            average_reward,
            q0,
        });
    }

    figures(outcome, &algos, &checkpoints)?;
    csv_files(outcome, &algos)?;
    crate::io::write_json_atomic(&out.join("summary.json"), outcome)?;
    let notes = observations(outcome, &algos, &checkpoints);
    let md = markdown(outcome, &algos, &checkpoints, &notes);
    crate::io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    Ok(notes)
}

fn figures(
    outcome: &Task13Outcome,
    algos: &[AlgoData<'_>],
    checkpoints: &[usize],
) -> Result<(), StudyError> {
    let cfg = &outcome.config;
    let seeds = cfg.seeds.len();
    let curves = Figure::stacked(vec![
        Panel {
            title: format!(
                "AverageReward (window {}), mean +- std over {seeds} seeds, preset {}",
                super::averaging_window(cfg.episodes),
                cfg.preset.name()
            ),
            x_label: "episode".into(),
            y_label: "average reward".into(),
            series: algos
                .iter()
                .map(|a| a.average_reward.series(algo_title(a.algorithm)))
                .collect(),
            hlines: Vec::new(),
            ..Panel::default()
        },
        Panel {
            title: "EpisodeQ0 (critic's estimate at the first observation), mean +- std".into(),
            x_label: "episode".into(),
            y_label: "Q0".into(),
            series: algos
                .iter()
                .map(|a| a.q0.series(algo_title(a.algorithm)))
                .collect(),
            hlines: Vec::new(),
            ..Panel::default()
        },
    ]);
    curves.save(&cfg.out.join("learning_curves.png"))?;

    // `range` bounds the band where the statistic cannot leave it (a fraction in [0, 1]).
    let per_ckpt =
        |f: &dyn Fn(&super::eval::CheckpointEval) -> f64, range: (f64, f64)| -> Vec<Series> {
            algos
                .iter()
                .map(|a| {
                    let pts: Vec<(f64, f64, f64)> = checkpoints
                        .iter()
                        .map(|&c| {
                            let v: Vec<f64> = a
                                .runs
                                .iter()
                                .filter_map(|r| r.evals.iter().find(|e| e.episode == c))
                                .map(f)
                                .collect();
                            let (m, s) = mean_std(&v);
                            (c as f64, m, s)
                        })
                        .collect();
                    Series {
                        label: algo_title(a.algorithm).to_string(),
                        points: pts.iter().map(|&(x, m, _)| (x, m)).collect(),
                        band: pts
                            .iter()
                            .map(|&(x, m, s)| (x, (m - s).max(range.0), (m + s).min(range.1)))
                            .collect(),
                        markers: true,
                    }
                })
                .collect()
        };
    let evals = Figure::stacked(vec![
        Panel {
            title: format!(
                "Greedy evaluation return ({} episodes per checkpoint), mean +- std over seeds",
                cfg.eval_episodes
            ),
            x_label: "training episodes".into(),
            y_label: "return".into(),
            series: per_ckpt(&|e| e.mean_return(), UNBOUNDED),
            hlines: Vec::new(),
            ..Panel::default()
        },
        Panel {
            title: "Distance walked in 10 s (m)".into(),
            x_label: "training episodes".into(),
            y_label: "distance, m".into(),
            series: per_ckpt(&|e| e.mean_distance(), UNBOUNDED),
            hlines: vec![(format!("{WALK_DISTANCE_M} m"), WALK_DISTANCE_M)],
            ..Panel::default()
        },
        Panel {
            title: "Fall rate".into(),
            x_label: "training episodes".into(),
            y_label: "fraction of episodes".into(),
            series: per_ckpt(&|e| e.fall_rate(), (0.0, 1.0)),
            hlines: Vec::new(),
            y_range: Some(-0.05..1.05 + FRACTION_LEGEND_ROOM),
            ..Panel::default()
        },
    ]);
    evals.save(&cfg.out.join("checkpoints.png"))?;
    Ok(())
}

const UNBOUNDED: (f64, f64) = (f64::NEG_INFINITY, f64::INFINITY);
/// Room above a fraction's 0..1 axis for the legend (two entries).
const FRACTION_LEGEND_ROOM: f64 = 0.25;

fn csv_files(outcome: &Task13Outcome, algos: &[AlgoData<'_>]) -> Result<(), StudyError> {
    let out = &outcome.config.out;
    let mut ck = String::from(
        "algorithm,seed,episode,mean_return,std_return,mean_distance_m,fall_rate,walk_rate,mean_speed_mps\n",
    );
    let mut ev = String::from("algorithm,seed,checkpoint,eval_seed,return,distance_m,steps,fell\n");
    for r in &outcome.runs {
        for e in &r.evals {
            let rets: Vec<f64> = e.episodes.iter().map(|x| x.ret).collect();
            let (m, s) = mean_std(&rets);
            let _ = writeln!(
                ck,
                "{},{},{},{m},{s},{},{},{},{}",
                algo_name(r.algorithm),
                r.seed,
                e.episode,
                e.mean_distance(),
                e.fall_rate(),
                e.walk_rate(),
                e.mean_speed()
            );
            for x in &e.episodes {
                let _ = writeln!(
                    ev,
                    "{},{},{},{},{},{},{},{}",
                    algo_name(r.algorithm),
                    r.seed,
                    e.episode,
                    x.seed,
                    x.ret,
                    x.distance,
                    x.steps,
                    x.fell
                );
            }
        }
    }
    crate::io::write_atomic(&out.join("checkpoints.csv"), ck.as_bytes())?;
    crate::io::write_atomic(&out.join("evaluations.csv"), ev.as_bytes())?;

    let mut cv = String::from(
        "algorithm,episode,average_reward_mean,average_reward_std,episode_q0_mean,episode_q0_std\n",
    );
    for a in algos {
        for (p, q) in a.average_reward.points.iter().zip(&a.q0.points) {
            let _ = writeln!(
                cv,
                "{},{},{},{},{},{}",
                algo_name(a.algorithm),
                p.0,
                p.1,
                p.2,
                q.1,
                q.2
            );
        }
    }
    crate::io::write_atomic(&out.join("curves.csv"), cv.as_bytes())?;
    Ok(())
}

/// How many distinct initial states the evaluation episodes started from.
fn starts_line(outcome: &Task13Outcome) -> String {
    let counts: Option<Vec<usize>> = outcome
        .runs
        .iter()
        .flat_map(|r| &r.evals)
        .map(|e| e.distinct_starts())
        .collect();
    match counts.as_deref() {
        Some([first, rest @ ..]) if rest.iter().all(|c| c == first) => {
            format!("{first} distinct initial states")
        }
        Some(c) if !c.is_empty() => format!(
            "{} to {} distinct initial states",
            c.iter().min().unwrap_or(&0),
            c.iter().max().unwrap_or(&0)
        ),
        Some(_) => "no evaluations".to_string(),
        None => "distinct initial states not recorded".to_string(),
    }
}

/// How many of the runs this invocation trained, and how many at a time.
fn trained_line(outcome: &Task13Outcome) -> String {
    let total = outcome.runs.len();
    let trained = outcome.runs.iter().filter(|r| r.trained_now).count();
    let jobs = outcome.config.jobs.clamp(1, total.max(1));
    match trained {
        0 => format!(
            "This invocation trained none of the {total} runs (all were finished by earlier \
             invocations with the same `--out`); it evaluated them (reusing cached evaluations), \
             exported and reported."
        ),
        t if t == total => format!("{total} runs, up to {jobs} at a time."),
        t => format!(
            "This invocation trained {t} of the {total} runs, up to {jobs} at a time; the others \
             were finished by earlier invocations with the same `--out`."
        ),
    }
}

fn fmt_pm(values: &[f64], digits: usize) -> String {
    let (m, s) = mean_std(values);
    format!("{m:.digits$} +- {s:.digits$}")
}

/// The robustness section: the exported f32 policies' margins side by side, from the study in
/// `robustness/`. `heading` is its Markdown heading marker (`##` in the study's report, `###`
/// in the homework's) and `dir` the study's folder as the report that embeds it links to it.
pub fn robustness_section(r: &crate::robustness::Outcome, heading: &str, dir: &str) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "{heading} Robustness of the exported policies\n");
    let _ = writeln!(
        md,
        "Each exported f32 policy on variations of the biped, one axis at a time ({} episodes \
         per point from {} distinct initial states; `rlfc robustness`, full report in \
         [robustness/report.md]({dir}report.md)).\n",
        r.study.episodes, r.starts.distinct
    );
    md.push_str(&crate::robustness::report::margins_markdown(
        r,
        &r.analysis(),
    ));
    let _ = writeln!(md, "\n![walk rate against each axis]({dir}margins.png)\n");
    md
}

/// What sets the study apart from the default one, for the report's first line (empty for
/// the default).
fn variant(cfg: &super::Task13Config) -> String {
    let mut s = String::new();
    if cfg.precision == Precision::Bf16 {
        s.push_str(" with bf16 products on the AMX tile unit (`--precision bf16`)");
    }
    if !cfg.randomize.is_empty() {
        let _ = write!(
            s,
            ", trained on a plant randomized per episode (`--randomize {}`; evaluations on the \
             nominal plant)",
            cfg.randomize
        );
    }
    s
}

fn markdown(
    outcome: &Task13Outcome,
    algos: &[AlgoData<'_>],
    checkpoints: &[usize],
    notes: &[String],
) -> String {
    let mut md = String::new();
    title_section(&mut md, outcome, checkpoints);
    training_time(&mut md, outcome);
    checkpoint_tables(&mut md, algos, checkpoints);
    observations_section(&mut md, notes);
    exports_section(&mut md, outcome);
    md
}

/// The title, the command and what the study ran.
fn title_section(md: &mut String, outcome: &Task13Outcome, checkpoints: &[usize]) {
    let cfg = &outcome.config;
    let _ = writeln!(md, "# Task 13: DDPG vs TD3 on the rlfc walking biped\n");
    let _ = writeln!(md, "Produced by:\n\n```\n{}\n```\n", cfg.command);
    let _ = writeln!(
        md,
        "Preset `{}`{}, {} episodes per run, checkpoints at {:?}, seeds {:?}, {} greedy evaluation \
         episodes per checkpoint ({}; the same for every checkpoint). {} Machine: {}. Wall \
         time of this invocation: {:.0} s.\n",
        cfg.preset.name(),
        variant(cfg),
        cfg.episodes,
        checkpoints,
        cfg.seeds,
        cfg.eval_episodes,
        starts_line(outcome),
        trained_line(outcome),
        machine(),
        outcome.wall_seconds
    );
    let _ = writeln!(
        md,
        "Walking means covering at least {WALK_DISTANCE_M} m in the 10 s episode without falling. \
         Speed is distance over the time the biped was up. Per run: mean return +- std over the \
         evaluation episodes with its 95 % confidence interval (Student t), and the walk rate \
         with its 95 % Wilson interval.\n"
    );
}

/// The training time of every run against MATLAB's.
fn training_time(md: &mut String, outcome: &Task13Outcome) {
    let _ = writeln!(md, "## Training time\n");
    let _ = writeln!(
        md,
        "| run | episodes | agent steps | wall time, s | s per 1000 episodes | s per training step | MATLAB s per step | speed-up |\n|---|---|---|---|---|---|---|---|"
    );
    for r in &outcome.runs {
        // The rate of the invocation that finished the run (all of it unless it was resumed).
        let per_step = 1.0 / r.summary.steps_per_second.max(1e-12);
        let per_1000 = per_step * r.summary.total_agent_steps as f64
            / r.summary.episodes.max(1) as f64
            * 1000.0;
        let matlab = matlab_per_step(r.algorithm);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.0} | {:.0} | {:.2e} | {matlab} | {:.0}x |",
            r.label(),
            r.summary.episodes,
            r.summary.total_agent_steps,
            r.wall_seconds,
            per_1000,
            per_step,
            matlab / per_step
        );
    }
    let _ = writeln!(
        md,
        "\nSeconds per training step (an environment step plus one gradient update once the warm-up \
         is over) is the rate of the invocation that finished the run; seconds per 1000 episodes is \
         that rate times the run's steps per episode. Wall time counts completed invocations only \
         (a run that was interrupted and resumed lost the part after its last resume state). Runs \
         shared the machine's cores with each other and whatever else ran, so these are upper \
         bounds. MATLAB's figures are from its example (4 workers).\n"
    );
}

/// The greedy evaluation at each checkpoint, one table per checkpoint.
fn checkpoint_tables(md: &mut String, algos: &[AlgoData<'_>], checkpoints: &[usize]) {
    let _ = writeln!(md, "## Greedy evaluation at each checkpoint\n");
    for &c in checkpoints {
        let _ = writeln!(md, "### After {c} episodes\n");
        let _ = writeln!(
            md,
            "| run | mean return [95 % CI] | distance, m | fall rate | walk rate [95 % CI] | speed, m/s |\n|---|---|---|---|---|---|"
        );
        for a in algos {
            let mut rets = Vec::new();
            let mut dists = Vec::new();
            let mut falls = Vec::new();
            let mut walks = Vec::new();
            let mut speeds = Vec::new();
            for r in &a.runs {
                let Some(e) = r.evals.iter().find(|e| e.episode == c) else {
                    continue;
                };
                let rs: Vec<f64> = e.episodes.iter().map(|x| x.ret).collect();
                let (rl, rh) = e.mean_return_ci();
                let (wl, wh) = e.walk_rate_ci();
                let _ = writeln!(
                    md,
                    "| {} | {} [{rl:.1}, {rh:.1}] | {:.2} | {:.0} % | {:.0} % [{:.0}, {:.0}] | {:.3} |",
                    r.label(),
                    fmt_pm(&rs, 1),
                    e.mean_distance(),
                    100.0 * e.fall_rate(),
                    100.0 * e.walk_rate(),
                    100.0 * wl,
                    100.0 * wh,
                    e.mean_speed()
                );
                rets.push(e.mean_return());
                dists.push(e.mean_distance());
                falls.push(100.0 * e.fall_rate());
                walks.push(100.0 * e.walk_rate());
                speeds.push(e.mean_speed());
            }
            // One seed has no spread over seeds: its row above is all there is.
            if rets.len() >= 2 {
                let _ = writeln!(
                    md,
                    "| **{} (over seeds)** | {} | {} | {} % | {} % | {} |",
                    algo_title(a.algorithm),
                    fmt_pm(&rets, 1),
                    fmt_pm(&dists, 2),
                    fmt_pm(&falls, 0),
                    fmt_pm(&walks, 0),
                    fmt_pm(&speeds, 3)
                );
            }
        }
        let _ = writeln!(md);
    }
    let _ = writeln!(
        md,
        "![learning curves](learning_curves.png)\n\n![checkpoints](checkpoints.png)\n"
    );

    matlab_table(md, algos);
}

/// What the numbers show.
fn observations_section(md: &mut String, notes: &[String]) {
    let _ = writeln!(md, "## What the numbers show\n");
    for line in notes {
        let _ = writeln!(md, "- {line}");
    }
    let _ = writeln!(md);
}

/// The exported policies, the robustness section and the data files.
fn exports_section(md: &mut String, outcome: &Task13Outcome) {
    if !outcome.exports.is_empty() {
        let _ = writeln!(md, "## Exported policies\n");
        let _ = writeln!(
            md,
            "| from | episodes | walk rate | mean return | f32 file | bytes | fixed-point file | bytes | fixed vs f32 max error (of range) | mean abs error |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        for x in &outcome.exports {
            let fixed = match (&x.fixed_file, &x.fixed_failure) {
                (Some(f), _) => format!(
                    "`{}` | {} | {:.3} % | {:.2e}",
                    file_name(f),
                    x.fixed_bytes,
                    100.0 * x.fixed_max_error_fraction,
                    x.fixed_mean_abs_error
                ),
                (None, why) => {
                    format!("not written: {} | - | - | -", why.as_deref().unwrap_or("?"))
                }
            };
            let _ = writeln!(
                md,
                "| {} | {} | {:.0} % | {:.1} | `{}` | {} | {fixed} |",
                x.run,
                x.episode,
                100.0 * x.walk_rate,
                x.mean_return,
                file_name(&x.f32_file),
                x.f32_bytes,
            );
        }
        let samples = outcome.exports.iter().map(|x| x.error_samples).min();
        let _ = writeln!(
            md,
            "\nThe fixed-point file is calibrated on the observations of the checkpoint's \
             evaluation episodes; its error is measured on at least {} held-out observations \
             from further greedy episodes with other seeds.\n",
            samples.unwrap_or(0)
        );
    }
    if let Some(r) = &outcome.robustness {
        md.push_str(&robustness_section(r, "##", "robustness/"));
    }
    let _ = writeln!(
        md,
        "Data: `checkpoints.csv` (one line per run and checkpoint), `evaluations.csv` (every \
         evaluation episode), `curves.csv` (the plotted curves), `summary.json`, and every run's \
         `runs/<run>/episodes.csv`."
    );
}

/// The seed means of AverageReward and EpisodeQ0 beside MATLAB's at the episodes MATLAB
/// reports, for the episodes this study reached.
fn matlab_table(md: &mut String, algos: &[AlgoData<'_>]) {
    let at = |a: Option<&AlgoData<'_>>, e: usize| {
        a.and_then(|a| {
            let avg = a.average_reward.points.get(e - 1)?;
            let q0 = a.q0.points.get(e - 1)?;
            // One seed has no spread over seeds to print.
            Some(if a.runs.len() >= 2 {
                format!("{:.1} +- {:.1} / {:.1}", avg.1, avg.2, q0.1)
            } else {
                format!("{:.1} / {:.1}", avg.1, q0.1)
            })
        })
    };
    let of = |algorithm| algos.iter().find(|a| a.algorithm == algorithm);
    let (ddpg, td3) = (of(Algorithm::Ddpg), of(Algorithm::Td3));
    let rows: Vec<String> = MATLAB_COMPARISON
        .iter()
        .filter_map(|&(e, dm, dq, tm, tq)| {
            let (d, t) = (at(ddpg, e), at(td3, e));
            (d.is_some() || t.is_some()).then(|| {
                let dash = || "-".to_string();
                format!(
                    "| {e} | {} | {dm:.1} / {dq:.1} | {} | {tm:.1} / {tq:.1} |",
                    d.unwrap_or_else(dash),
                    t.unwrap_or_else(dash)
                )
            })
        })
        .collect();
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(md, "## Against MATLAB's example\n");
    let _ = writeln!(
        md,
        "AverageReward (mean +- std over seeds, where there are several) / EpisodeQ0 (mean), \
         here and in MATLAB's own \
         comparison (3-D Simscape biped, 5 seeds per agent, means; docs/references.md). The \
         plants differ (planar rapier2d here), so agreement is in the shape and the ordering, \
         not the digits.\n"
    );
    let _ = writeln!(
        md,
        "| episode | DDPG here | DDPG MATLAB | TD3 here | TD3 MATLAB |\n|---|---|---|---|---|"
    );
    for row in rows {
        let _ = writeln!(md, "{row}");
    }
    let _ = writeln!(md);
}

fn file_name(p: &std::path::Path) -> String {
    p.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}

fn matlab_per_step(algorithm: Algorithm) -> f64 {
    MATLAB_SECONDS_PER_STEP
        .iter()
        .find(|(a, _)| *a == algorithm)
        .map_or(f64::NAN, |(_, s)| *s)
}

fn machine() -> String {
    crate::machine::summary()
}

/// Each seed's mean evaluation return of `d` at checkpoint `c`.
fn at(d: &AlgoData<'_>, c: usize) -> Vec<f64> {
    d.runs
        .iter()
        .filter_map(|r| r.evals.iter().find(|e| e.episode == c))
        .map(|e| e.mean_return())
        .collect()
}

/// Statements computed from the results; each names the numbers behind it.
fn observations(
    outcome: &Task13Outcome,
    algos: &[AlgoData<'_>],
    checkpoints: &[usize],
) -> Vec<String> {
    let mut out = Vec::new();
    let [a, b] = match algos {
        [a, b] => [a, b],
        _ => return out,
    };
    faster(&mut out, outcome, [a, b]);
    higher(&mut out, outcome, [a, b], checkpoints);
    steadiness(&mut out, [a, b], checkpoints);
    more_training(&mut out, [a, b], checkpoints);
    walking_seeds(&mut out, [a, b]);
    q0_against_return(&mut out, [a, b]);
    matlab_context(&mut out, [a, b], checkpoints);
    out
}

/// Which learned faster: the first episode at which the seed-mean AverageReward covers half
/// the way from where both started (after one full averaging window) to the best peak.
fn faster(out: &mut Vec<String>, outcome: &Task13Outcome, [a, b]: [&AlgoData<'_>; 2]) {
    let (ta, tb) = (algo_title(a.algorithm), algo_title(b.algorithm));
    let window = super::averaging_window(outcome.config.episodes);
    let start_at = |c: &Curve| c.points.get(window - 1).map_or(f64::NAN, |p| p.1);
    let base = start_at(&a.average_reward).min(start_at(&b.average_reward));
    let peak = a.average_reward.max().max(b.average_reward.max());
    if base.is_finite() && peak.is_finite() && peak > base {
        let level = base + 0.5 * (peak - base);
        let after = |c: &Curve| {
            c.points
                .iter()
                .skip(window - 1)
                .find(|p| p.1 >= level)
                .map(|p| p.0 as usize)
        };
        let (fa, fb) = (after(&a.average_reward), after(&b.average_reward));
        let show = |f: Option<usize>| f.map_or("never".to_string(), |e| format!("at episode {e}"));
        let verdict = match (fa, fb) {
            (Some(x), Some(y)) if x < y => format!("{ta} learned faster"),
            (Some(x), Some(y)) if y < x => format!("{tb} learned faster"),
            (Some(_), None) => format!("{ta} learned faster"),
            (None, Some(_)) => format!("{tb} learned faster"),
            _ => "Neither learned faster by this measure".to_string(),
        };
        out.push(format!(
            "{verdict}: the seed-mean AverageReward first got half way from {base:.1} (after the \
             first {window} episodes) to the best peak {peak:.1} {} for {ta} and {} for {tb}.",
            show(fa),
            show(fb)
        ));
    }
}

/// Which ends higher, checkpoint by checkpoint, against the spread over seeds.
fn higher(
    out: &mut Vec<String>,
    outcome: &Task13Outcome,
    [a, b]: [&AlgoData<'_>; 2],
    checkpoints: &[usize],
) {
    let (ta, tb) = (algo_title(a.algorithm), algo_title(b.algorithm));
    let (mut a_higher, mut ties) = (0, 0);
    let mut clear = 0;
    let mut parts = Vec::new();
    for &c in checkpoints {
        let (ma, sa) = mean_std(&at(a, c));
        let (mb, sb) = mean_std(&at(b, c));
        match ma.partial_cmp(&mb) {
            Some(std::cmp::Ordering::Greater) => a_higher += 1,
            Some(std::cmp::Ordering::Less) => {}
            _ => ties += 1,
        }
        if (ma - mb).abs() > sa.max(sb) {
            clear += 1;
        }
        parts.push(format!("{c}: {ma:.1} vs {mb:.1}"));
    }
    let n = checkpoints.len();
    let spread = if outcome.config.seeds.len() > 1 {
        format!("; the difference exceeds the larger spread over seeds at {clear} of {n}")
    } else {
        " (one seed: no spread over seeds to compare the difference with)".to_string()
    };
    let b_higher = checkpoints.len() - a_higher - ties;
    let tied = match ties {
        0 => String::new(),
        t => format!(", equal at {t}"),
    };
    out.push(format!(
        "Greedy evaluation return {ta} vs {tb} ({}): {ta} is higher at {a_higher} and {tb} at \
         {b_higher} of {n} checkpoints{tied}{spread}.",
        parts.join(", ")
    ));
}

/// Steadiness: spread over seeds at the last checkpoint, and the fall from each seed's peak.
fn steadiness(out: &mut Vec<String>, [a, b]: [&AlgoData<'_>; 2], checkpoints: &[usize]) {
    let (ta, tb) = (algo_title(a.algorithm), algo_title(b.algorithm));
    if let Some(&c) = checkpoints.last() {
        let steadiness = |d: &AlgoData<'_>| -> (f64, f64) {
            let (_, sd) = mean_std(&at(d, c));
            let drops: Vec<f64> = d
                .stats
                .iter()
                .map(|s| {
                    let peak = s
                        .iter()
                        .map(|e| e.average_reward)
                        .fold(f64::NEG_INFINITY, f64::max);
                    peak - s.last().map_or(peak, |e| e.average_reward)
                })
                .collect();
            (sd, mean_std(&drops).0)
        };
        let (sda, da) = steadiness(a);
        let (sdb, db) = steadiness(b);
        let fall = format!(
            "AverageReward ends {da:.1} ({ta}) and {db:.1} ({tb}) below each run's own peak (mean \
             over seeds)"
        );
        // A spread over seeds needs two seeds per agent; a ranking needs a difference.
        if a.runs.len() < 2 || b.runs.len() < 2 {
            out.push(format!(
                "Steadiness across seeds is not measured: it needs at least two seeds per agent. {fall}."
            ));
        } else {
            let verdict = match (sda + da).partial_cmp(&(sdb + db)) {
                Some(std::cmp::Ordering::Less) => format!("{ta} is the steadier"),
                Some(std::cmp::Ordering::Greater) => format!("{tb} is the steadier"),
                _ => "Neither is the steadier".to_string(),
            };
            out.push(format!(
                "{verdict}: at {c} episodes the evaluation return varies by {sda:.1} ({ta}) and \
                 {sdb:.1} ({tb}) across seeds (std), and {fall}."
            ));
        }
    }
}

/// More training: first to last checkpoint.
fn more_training(out: &mut Vec<String>, [a, b]: [&AlgoData<'_>; 2], checkpoints: &[usize]) {
    if let (Some(&c0), Some(&c1)) = (checkpoints.first(), checkpoints.last()) {
        for d in [a, b] {
            let (m0, _) = mean_std(&at(d, c0));
            let (m1, _) = mean_std(&at(d, c1));
            let trend = if m1 > m0 {
                "improved"
            } else {
                "did not improve"
            };
            out.push(format!(
                "{} {trend} from {c0} to {c1} episodes: mean evaluation return {m0:.1} -> {m1:.1}.",
                algo_title(d.algorithm)
            ));
        }
    }
}

/// Walking seeds.
fn walking_seeds(out: &mut Vec<String>, [a, b]: [&AlgoData<'_>; 2]) {
    for d in [a, b] {
        let walking = d
            .runs
            .iter()
            .filter(|r| r.evals.iter().any(|e| e.walk_rate() >= 0.8))
            .count();
        let best = d
            .runs
            .iter()
            .flat_map(|r| r.evals.iter())
            .map(|e| e.walk_rate())
            .fold(0.0, f64::max);
        out.push(format!(
            "{}: {walking} of {} seeds have a checkpoint that walks (>= {WALK_DISTANCE_M} m, no fall) in at \
             least 80 % of the evaluation episodes; the best checkpoint walks in {:.0} %.",
            algo_title(d.algorithm),
            d.runs.len(),
            100.0 * best
        ));
    }
}

/// Q0 against the real discounted return of the same episodes.
fn q0_against_return(out: &mut Vec<String>, [a, b]: [&AlgoData<'_>; 2]) {
    for d in [a, b] {
        let mut diffs = Vec::new();
        let mut q0s = Vec::new();
        let mut gs = Vec::new();
        for s in &d.stats {
            let tail = &s[s.len() - s.len().div_ceil(10)..];
            for e in tail {
                diffs.push(e.episode_q0 - e.discounted_return);
                q0s.push(e.episode_q0);
                gs.push(e.discounted_return);
            }
        }
        if diffs.is_empty() {
            continue;
        }
        let (md, _) = mean_std(&diffs);
        let (mq, _) = mean_std(&q0s);
        let (mg, _) = mean_std(&gs);
        let verdict = if md > 0.1 * mg.abs().max(1.0) {
            "overestimates"
        } else if md < -0.1 * mg.abs().max(1.0) {
            "underestimates"
        } else {
            "matches (within 10 %)"
        };
        out.push(format!(
            "{}'s EpisodeQ0 {verdict} the discounted return actually received from the same first \
             observation: over the last 10 % of episodes, Q0 {mq:.1} vs return {mg:.1} (mean difference {md:+.1}).",
            algo_title(d.algorithm)
        ));
    }
}

/// MATLAB's published comparison, for context.
fn matlab_context(out: &mut Vec<String>, [a, b]: [&AlgoData<'_>; 2], checkpoints: &[usize]) {
    let (ta, tb) = (algo_title(a.algorithm), algo_title(b.algorithm));
    let last = checkpoints.last().copied().unwrap_or(0);
    let final_avg = |d: &AlgoData<'_>| d.average_reward.last();
    out.push(format!(
        "For comparison, MATLAB's example (3-D Simscape biped, 2000 episodes, 5 seeds) ends at a final \
         average reward of about 100 (DDPG) vs 177 (TD3); here, after {last} episodes on the planar \
         rapier2d biped, the seed-mean AverageReward is {:.1} ({ta}) vs {:.1} ({tb}). The plants differ, \
         so only the ordering is comparable.",
        final_avg(a),
        final_avg(b)
    ));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_std_and_thinning() {
        let (m, s) = mean_std(&[1.0, 3.0]);
        assert_eq!((m, s), (2.0, 1.0));
        let c = Curve {
            points: (1..=1001).map(|i| (i as f64, i as f64, 0.0)).collect(),
        };
        let t = c.thinned(100);
        assert!(t.len() <= 102);
        assert_eq!(t.last().map(|p| p.0), Some(1001.0));
    }
}
